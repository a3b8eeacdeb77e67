#!/usr/bin/env bash
# Build a C host here and run it on an FMU, in a plain C process (no LD_PRELOAD, no Python of its
# own; each host checks that no libpython is mapped):
#   examples/c_host/run.sh [build/SkiSnowContact.fmu [MEMORY]]
#       host.c on the native contact FMU (MEMORY: the parameter, 0 or 1)
#   examples/c_host/run.sh --system [build/SledgeOnSnow.fmu [STOP_TIME [STEP]]]
#       system_host.c: the WC experiment through the container FMU (run_system.sh says more)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
prog=host
default=build/SkiSnowContact.fmu
if [ "${1:-}" = --system ]; then
    shift
    prog=system_host
    default=build/SledgeOnSnow.fmu
fi
fmu=$(realpath "${1:-$default}")
[ $# -gt 0 ] && shift
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
unzip -q "$fmu" -d "$work/fmu"
# the FMI headers come with the FMU's sources; a container FMU ships none: then the vendored
# fmu_src/include. -ldl for glibc before 2.34, -lm for system_host's fabs and friends
include="$work/fmu/sources"
[ -d "$include" ] || include="$here/../../fmu_src/include"
gcc -std=c99 -Wall -Wextra -Werror -O1 -I"$include" -o "$work/$prog" "$here/$prog.c" -ldl -lm
"$work/$prog" "$work/fmu" "$@"
