#!/usr/bin/env bash
# Build the C host and run it on an FMU: examples/c_host/run.sh [build/SkiSnowContact.fmu]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
fmu=$(realpath "${1:-build/SkiSnowContact.fmu}")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
gcc -std=c11 -Wall -O1 -o "$work/host" "$here/host.c" -ldl
python3 -m zipfile -e "$fmu" "$work/fmu"
read -r guid vr_fn vr_z < <(python3 - "$work/fmu/modelDescription.xml" <<'PY'
import sys, xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
vr = {v.get("name"): v.get("valueReference") for v in root.iter("ScalarVariable")}
print(root.get("guid"), vr["ski[2].Fn"], vr["ski[2].seg[0].pos.z"])
PY
)
libpython=$(python3 -c "import sysconfig, os; print(os.path.join(sysconfig.get_config_var('LIBDIR'), sysconfig.get_config_var('INSTSONAME')))")
LD_PRELOAD="$libpython" "$work/host" "$work/fmu/binaries/linux64/SkiSnowContact.so" \
    "file://$work/fmu/resources" "$guid" "$vr_fn" "$vr_z"
