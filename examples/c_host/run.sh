#!/usr/bin/env bash
# Build the C host and run it on the native contact FMU:
#   examples/c_host/run.sh [build/SkiSnowContact.fmu [MEMORY]]   (MEMORY: the parameter, 0 or 1)
# A plain C process: no LD_PRELOAD, no Python (the host checks that no libpython is mapped).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
fmu=$(realpath "${1:-build/SkiSnowContact.fmu}")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
unzip -q "$fmu" -d "$work/fmu"
# the FMI headers come with the FMU's sources; -ldl for glibc before 2.34
gcc -std=c99 -Wall -Wextra -Werror -O1 -I"$work/fmu/sources" -o "$work/host" "$here/host.c" -ldl
"$work/host" "$work/fmu" ${2:+"$2"}
