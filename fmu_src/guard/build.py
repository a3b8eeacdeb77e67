"""Build helper for the C guard (guard.c): per-FMU variable table and installation into a .fmu.

``install_guard(fmu_path, variables, feedthrough_outputs)`` rewrites a pythonfmu-built FMU in place:

* ``binaries/linux64/<id>.so`` (pythonfmu's library) becomes ``binaries/linux64/<id>_pythonfmu.so``;
* guard.c, compiled with the table from ``generate_header(variables, feedthrough_outputs)``, becomes
  ``binaries/linux64/<id>.so``;
* every other ``binaries/<platform>/`` folder is removed (pythonfmu also ships win64; those libraries
  would be unguarded and are untested): a guarded FMU is **linux64 only**;
* everything else (modelDescription.xml, resources/, documentation/) is kept byte for byte.

``variables`` is the FMU's list of ``fmu_src.variables.Var`` (value reference = index). It is checked
against modelDescription.xml (same count, names, types, causalities, variabilities, value references)
before anything is changed.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Collection, Sequence
from pathlib import Path

GUARD_DIR = Path(__file__).resolve().parent
GUARD_SOURCE = GUARD_DIR / "guard.c"
FMI_INCLUDE = GUARD_DIR.parent / "include"     # the FMI standard headers, shared with fmu_src/native
HEADER_NAME = "skifmu_vars.h"
INNER_SUFFIX = "_pythonfmu"

# codes shared with guard.c
TYPE_CODES = {"Real": 1, "Integer": 2, "Enumeration": 3, "Boolean": 4, "String": 5}
CAUSALITY_CODES = {"parameter": 1, "calculatedParameter": 2, "input": 3, "output": 4, "local": 5,
                   "independent": 6}
VARIABILITY_CODES = {"constant": 1, "fixed": 2, "tunable": 3, "discrete": 4, "continuous": 5}

CFLAGS = ["-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden",
          "-Wl,--no-undefined"]
LIBS = ["-ldl", "-lpthread"]


class GuardBuildError(RuntimeError):
    """The guard could not be generated, compiled or installed."""


def _c_string(s: str) -> str:
    out = []
    for b in s.encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127 and ch != "?":          # '?' avoids trigraphs
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _c_double(x: float) -> str:
    return float(x).hex() if x else "0.0"       # exact (C99 hex float literal)


def _bound(var, attr: str) -> float | None:
    x = getattr(var, attr, None)
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        raise GuardBuildError(f"{var.name}: {attr} is NaN")
    if math.isinf(x):
        if (attr == "min") == (x < 0):
            return None                          # min = -inf / max = +inf: no bound
        raise GuardBuildError(f"{var.name}: {attr} = {x} leaves no admissible value")
    return x


def _feedthrough_set(variables: Sequence, feedthrough_outputs) -> set[int]:
    real_outputs = {vr for vr, v in enumerate(variables) if v.type == "Real" and v.causality == "output"}
    if isinstance(feedthrough_outputs, bool):
        return real_outputs if feedthrough_outputs else set()
    names = {v.name: vr for vr, v in enumerate(variables)}
    chosen = set()
    for name in feedthrough_outputs:
        vr = names.get(name)
        if vr is None or vr not in real_outputs:
            raise GuardBuildError(f"feedthrough output {name!r} is not a Real output of this FMU")
        chosen.add(vr)
    return chosen


def generate_header(variables: Sequence, feedthrough_outputs: bool | Collection[str]) -> str:
    """C header with the guard's per-value-reference table (``skifmu_vars.h``).

    ``variables``: list of ``Var`` (name, type, causality, variability, min, max, min_exclusive), value
    reference = index. ``feedthrough_outputs``: True if the Real outputs depend directly on the inputs
    (an fmi2GetReal after an fmi2Set* then asks the Python side to recompute them), False if they
    change only in do_step; a collection of output names flags just those.
    """
    feed = _feedthrough_set(variables, feedthrough_outputs)
    rows = []
    for vr, v in enumerate(variables):
        try:
            t = TYPE_CODES[v.type]
            c = CAUSALITY_CODES[v.causality]
            var = VARIABILITY_CODES[v.variability]
        except KeyError as e:
            raise GuardBuildError(f"{v.name}: unsupported type/causality/variability {e}") from None
        lo, hi = _bound(v, "min"), _bound(v, "max")
        if lo is not None and hi is not None and (hi < lo or (hi == lo and v.min_exclusive)):
            raise GuardBuildError(f"{v.name}: max {hi} is below min {lo}")
        if (lo is not None or hi is not None) and v.type not in ("Real", "Integer", "Enumeration"):
            raise GuardBuildError(f"{v.name}: min/max on a {v.type} variable")
        excl = bool(getattr(v, "min_exclusive", False)) and lo is not None
        rows.append(f"    {{{t}, {c}, {var}, {int(lo is not None)}, {int(excl)}, {int(hi is not None)}, "
                    f"{int(vr in feed)}, {_c_double(lo or 0.0)}, {_c_double(hi or 0.0)}, "
                    f"{_c_string(v.name)}}}, /* {vr} */")
    n = len(variables)
    body = "\n".join(rows) if rows else "    {0, 0, 0, 0, 0, 0, 0, 0.0, 0.0, \"\"}"
    return (
        "/* generated by fmu_src/guard/build.py: the guard's variable table (value reference = index).\n"
        "   columns: type, causality, variability, has_min, min_exclusive, has_max, feedthrough, min, max,\n"
        "   name */\n"
        "#ifndef SKIFMU_VARS_H\n#define SKIFMU_VARS_H\n"
        f"#define SKIFMU_N_VARS {n}\n"
        f"static const skifmu_var skifmu_vars[{max(n, 1)}] = {{\n{body}\n}};\n"
        "#endif\n")


def find_compiler() -> str:
    """The C compiler: $CC if set, else gcc."""
    cc = os.environ.get("CC") or "gcc"
    path = shutil.which(cc)
    if path is None:
        raise GuardBuildError(
            f"C compiler {cc!r} not found: building a guarded FMU needs gcc "
            "(Debian/Ubuntu: apt-get install gcc; or set CC)")
    return path


def compile_guard(header: str, out_path: str | os.PathLike) -> Path:
    """Compile guard.c with the given generated header into the shared library ``out_path``."""
    cc = find_compiler()
    out_path = Path(out_path)
    with tempfile.TemporaryDirectory(prefix="skifmu_guard_") as tmp:
        (Path(tmp) / HEADER_NAME).write_text(header, encoding="utf-8")
        lib = Path(tmp) / "guard.so"
        cmd = [cc, *CFLAGS, f"-I{tmp}", f"-I{FMI_INCLUDE}", "-o", str(lib), str(GUARD_SOURCE), *LIBS]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise GuardBuildError(f"compiling the guard failed ({' '.join(cmd)}):\n{r.stdout}{r.stderr}")
        out_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(lib, out_path)
    return out_path


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _check_model_description(xml_bytes: bytes, variables: Sequence) -> str:
    """modelIdentifier of the co-simulation FMU; raises if the variables do not match the table."""
    root = ET.fromstring(xml_bytes)
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise GuardBuildError("modelDescription.xml has no CoSimulation modelIdentifier")
    mv = root.find("ModelVariables")
    svs = list(mv) if mv is not None else []
    problems = []
    if len(svs) != len(variables):
        problems.append(f"modelDescription.xml has {len(svs)} variables, the table {len(variables)}")
    for i, (sv, v) in enumerate(zip(svs, variables)):
        tag = _local(sv[0].tag) if len(sv) else "?"
        got = (sv.get("name"), sv.get("valueReference"), tag, sv.get("causality", "local"),
               sv.get("variability", "continuous"))
        types = {v.type} | ({"Integer"} if v.type == "Enumeration" else set())
        if got[0] != v.name or got[1] != str(i) or got[2] not in types or got[3] != v.causality \
                or got[4] != v.variability:
            problems.append(f"variable {i}: modelDescription.xml has (name, vr, type, causality, variability) = "
                            f"{got}, the table ({v.name!r}, {i}, {v.type}, {v.causality}, {v.variability})")
        if len(problems) >= 5:
            break
    if problems:
        raise GuardBuildError("the variable table does not match the FMU:\n  " + "\n  ".join(problems))
    return cs.get("modelIdentifier")


def install_guard(fmu_path: str | os.PathLike, variables: Sequence,
                  feedthrough_outputs: bool | Collection[str]) -> Path:
    """Put the guard in front of pythonfmu's library in an existing pythonfmu-built FMU (in place).

    Idempotent: on an FMU that is already guarded only the guard library is rebuilt. Returns the path.
    """
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as z:
        infos = z.infolist()
        names = {i.filename for i in infos}
        if "modelDescription.xml" not in names:
            raise GuardBuildError(f"{fmu_path} has no modelDescription.xml")
        mid = _check_model_description(z.read("modelDescription.xml"), variables)
        outer = f"binaries/linux64/{mid}.so"
        inner = f"binaries/linux64/{mid}{INNER_SUFFIX}.so"
        if inner not in names and outer not in names:
            raise GuardBuildError(f"{fmu_path} has no {outer} (not built by pythonfmu for linux64?)")
        with tempfile.TemporaryDirectory(prefix="skifmu_guard_") as tmp:
            guard_so = compile_guard(generate_header(variables, feedthrough_outputs), Path(tmp) / f"{mid}.so")
            fd, tmp_fmu = tempfile.mkstemp(prefix=fmu_path.name + ".", suffix=".tmp", dir=fmu_path.parent)
            os.close(fd)
            try:
                with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as out:
                    for info in infos:
                        n = info.filename
                        if n.startswith("binaries/") and not n.startswith("binaries/linux64/") \
                                and n != "binaries/":
                            continue                  # other platforms: unguarded, dropped
                        if n == outer:
                            if inner in names:
                                continue              # already guarded: replace the guard only
                            info2 = zipfile.ZipInfo(inner, date_time=info.date_time)
                            info2.external_attr = info.external_attr
                            info2.compress_type = zipfile.ZIP_DEFLATED
                            out.writestr(info2, z.read(info))
                            continue
                        out.writestr(info, z.read(info), compress_type=info.compress_type)
                    gi = zipfile.ZipInfo(outer, date_time=infos[0].date_time)
                    gi.external_attr = 0o100755 << 16
                    gi.compress_type = zipfile.ZIP_DEFLATED
                    out.writestr(gi, guard_so.read_bytes())
                os.replace(tmp_fmu, fmu_path)
            except BaseException:
                if os.path.exists(tmp_fmu):
                    os.unlink(tmp_fmu)
                raise
    return fmu_path
