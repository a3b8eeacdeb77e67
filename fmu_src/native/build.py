"""Builds the native contact FMUs: ``SkiSnowContact.fmu`` (FMI 2.0) and ``SkiSnowContact3.fmu``
(FMI 3.0), Model Exchange and Co-Simulation, from one model source.

From the one variable table (``fmu_src.variables.contact_variables``) it writes, at build time:

* ``variables.h`` / ``variables.c``: the C table of every variable (value reference, type,
  causality, variability, bounds, the slot of its value in ``ModelData``, the name) and the start
  values, read by ``cosimulation.c`` and ``model.c``;
* ``modelDescription.xml`` for FMI 2.0 and for FMI 3.0 (units, display units, the enumeration,
  ModelStructure with the exact dependencies of the kernel);

so that the XML and the C cannot disagree. The FMU's ``sources/`` hold every file needed (the FMI
layer of this folder, the generated table, the kernel ``ski_fmu/csrc``, the FMI headers), and the
binaries are compiled from exactly those files: linux x86-64 with gcc, and, where zig's C compiler
is installed (``pip install -e '.[cross]'``, package ``ziglang``), Linux aarch64, Windows x86-64
and macOS x86-64 / arm64 with it (``TARGETS``). ``resources/`` holds the shipped skis.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .. import variables as V
from ..model_xml import fmt, type_definitions, unit_definitions

HERE = Path(__file__).resolve().parent
FMI_INCLUDE = HERE.parent / "include"


def kernel_dir() -> Path:
    """ski_fmu/csrc, the C kernel's sources (found without importing ski_fmu)."""
    return Path(importlib.util.find_spec("ski_fmu").submodule_search_locations[0]) / "csrc"


def c_defines(header: Path) -> dict[str, str]:
    """The object-like macros a C header defines, name -> value ('' for a bare flag), with the
    comments left out: the facts this build shares with the C code are read from it."""
    text = re.sub(r"/\*.*?\*/", "", header.read_text(encoding="ascii"), flags=re.S)
    return dict(re.findall(r"^#define[ \t]+(\w+)(?![\w(])[ \t]*(.*?)[ \t]*$", text, flags=re.M))


def kernel_flags() -> list[str]:
    """The C kernel's compiler flags: ski_fmu/csrc/gcc_flags.txt (which setup.py reads too),
    one a line, '#' comments left out."""
    lines = (kernel_dir() / "gcc_flags.txt").read_text(encoding="ascii").splitlines()
    return [line.strip() for line in lines if line.strip() and not line.strip().startswith("#")]


# config.h: the model's identifier and its capabilities (which interfaces, whether directional
# derivatives), so that both modelDescription.xml files say what the C implements
CONFIG = c_defines(HERE / "config.h")
MODEL_IDENTIFIER = CONFIG["MODEL_IDENTIFIER"]
INTERFACES = {"ModelExchange": "MODEL_EXCHANGE", "CoSimulation": "CO_SIMULATION"}
FMU_NAMES = {2: "SkiSnowContact.fmu", 3: "SkiSnowContact3.fmu"}
DEFAULT_STEP = 5e-5      # s, the communication step of the sledge system (fmu_src.build)

# the kernel (ski_fmu/csrc) files that go into the contact FMU's sources/ (the FMI layer: the
# specs' layer_files, FmuSpec below)
KERNEL_FILES = ["ski_contact.h", "ski_contact.c", "ski_kernel.inc", "ski_memory.inc"]
GENERATED = ["variables.h", "variables.c"]
FMI_HEADERS = {2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
               3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]}

# gcc, the only compiler here, with the flags the Python package's kernel is built with (the
# one file both read), so that the FMU's forces equal the in-process ContactModel's to the bit;
# hidden visibility: only the fmi2*/fmi3* functions (FMI2_Export / FMI3_Export) are exported
KERNEL_FLAGS = kernel_flags()
CFLAGS = [*KERNEL_FLAGS, "-fPIC", "-shared", "-fvisibility=hidden"]
LDFLAGS = ["-lm", "-Wl,--no-undefined"]


@dataclass(frozen=True)
class Target:
    """One platform a contact FMU carries a binary for: its folder under binaries/ in FMI 2.0
    (None: FMI 2.0 names no such platform) and in FMI 3.0, zig's -target (None: the native gcc),
    the library's file suffix."""
    fmi2: str | None
    fmi3: str
    zig: str | None
    suffix: str

    def folder(self, fmi_version: int) -> str | None:
        return self.fmi2 if fmi_version == 2 else self.fmi3


# linux x86-64 stays gcc-built: the Python package's kernel is compiled by gcc with the same flags
# (setup.py), and the FMU's forces equal its forces to the bit (tests/test_native_fmu.py). The
# others are cross-compiled by zig's clang from the same sources and flags; the Linux ones against
# glibc 2.17 (manylinux2014's floor), the Windows one against the UCRT (mingw-w64), the macOS ones
# for macOS 10.13 (x86-64) and 11.0 (arm64, the first for Apple silicon).
NATIVE = Target("linux64", "x86_64-linux", None, ".so")
TARGETS = (NATIVE,
           Target(None, "aarch64-linux", "aarch64-linux-gnu.2.17", ".so"),
           Target("win64", "x86_64-windows", "x86_64-windows-gnu", ".dll"),
           Target("darwin64", "x86_64-darwin", "x86_64-macos.10.13", ".dylib"),
           Target(None, "aarch64-darwin", "aarch64-macos.11.0", ".dylib"))
# zig's clang: the kernel's flags; -Wno-strict-prototypes because the FMI 3.0 standard header
# declares fmi3LockPreemptionCallback as `()`, which clang's -Wpedantic reports (gcc's does not);
# -fPIC is implied for Windows DLLs (clang refuses it there). Link: -s strips the symbol table
# and debug sections (no build paths in the binary); SOURCE_DATE_EPOCH=0 sets the PE time stamps
# (lld-link reads it), so that two builds give the same bytes.
ZIG_CFLAGS = [*KERNEL_FLAGS, "-fvisibility=hidden", "-Wno-strict-prototypes"]
ZIG_LDFLAGS = ["-shared", "-s"]


def zig_available() -> bool:
    """Whether zig's C compiler (PyPI ``ziglang``, the ``cross`` extra) is installed."""
    return importlib.util.find_spec("ziglang") is not None


def cross_skipped() -> str | None:
    """One line saying which platforms a build without zig leaves out and why (None with zig)."""
    if zig_available():
        return None
    missing = [t.fmi3 for t in TARGETS if t.zig]
    return (f"skipped {', '.join(missing)}: zig's C compiler is not installed "
            "(pip install -e '.[cross]')")


def _toolchain(target: Target) -> tuple[list[str], list[str], list[str], list[str]]:
    """(compiler command, compile flags, link flags before the objects, after them) for
    ``target``."""
    if target.zig is None:
        return [compiler()], CFLAGS, CFLAGS, LDFLAGS
    cc = [sys.executable, "-m", "ziglang", "cc", "-target", target.zig]
    flags = [*ZIG_CFLAGS, *([] if target.suffix == ".dll" else ["-fPIC"])]
    return cc, flags, [*flags, *ZIG_LDFLAGS], ["-lm"]

DESCRIPTION = ("Ski-snow contact of Moessner et al. (Eq. 1-7): segment poses and velocities in, "
               "snow forces and torques out, slope frame S (x across, y down the fall line, z up); "
               "native C, no continuous states, outputs direct feedthrough of the inputs; with "
               "memory = 1 one discrete state, the snow's memory, advanced once per doStep / "
               "completed integrator step by the poses given (part of the FMU state)")


class NativeBuildError(RuntimeError):
    """The native FMU could not be generated, compiled or packed."""


# ---------------------------------------------------------------------------------- the table

KERNEL_ARRAYS = {"pos": 3, "quat": 4, "vel": 3, "omega": 3}          # ski_contact.h layouts
SEGMENT_OUTPUTS = {"force": 0, "torque": 3, "depth": 6}              # seg[..][SKC_N_SEG_OUT]
TOTALS = {"Fn": 0, "Fs": 1, "Ff": 2}
COMPONENTS = {"x": 0, "y": 1, "z": 2}
QUAT_COMPONENTS = {"w": 0, "x": 1, "y": 2, "z": 3}
KERNEL_CONSTANTS = c_defines(kernel_dir() / "ski_contact.h")
N_SEG_OUT = int(KERNEL_CONSTANTS["SKC_N_SEG_OUT"])     # values per segment in seg[]
N_TOTALS = int(KERNEL_CONSTANTS["SKC_N_TOTALS"])       # values per ski in totals[]
SEGMENT = re.compile(r"ski\[(\d)\]\.seg\[(\d+)\]\.(\w+)(?:\.(\w))?$")
TOTAL = re.compile(r"ski\[(\d)\]\.(Fn|Fs|Ff)$")
TYPE_CODE = {"Real": "T_FLOAT64", "Integer": "T_INT32", "Enumeration": "T_ENUMERATION",
             "String": "T_STRING"}
CAUSALITY_CODE = {"parameter": "C_PARAMETER", "input": "C_INPUT", "output": "C_OUTPUT",
                  "independent": "C_INDEPENDENT"}
VARIABILITY_CODE = {"fixed": "V_FIXED", "tunable": "V_TUNABLE", "continuous": "V_CONTINUOUS"}


def _kernel_offsets(n_skis: int, n_seg: int) -> dict[str, int]:
    """Start slot of each kernel array in ModelData.real: the inputs pos, quat, vel, omega, then
    the outputs seg (force 3, torque 3, depth per segment) and totals (Fn, Fs, Ff per ski)."""
    off, at = {}, 0
    for name, width in KERNEL_ARRAYS.items():
        off[name] = at
        at += n_skis * n_seg * width
    off["seg"] = at
    at += n_skis * n_seg * N_SEG_OUT
    off["totals"] = at
    at += n_skis * N_TOTALS
    off["end"] = at
    return off


def slots(variables) -> list[int]:
    """The slot of each variable's value: Float64 pose inputs and load outputs at their place in
    the kernel's arrays, then the Real parameters; Integer/Enumeration and String variables
    numbered in their own stores. Checks that the kernel arrays are covered exactly once."""
    off = _kernel_offsets(V.N_SKIS, V.N_SEG)
    out, next_real, next_int, next_str = [], off["end"], 0, 0
    for v in variables:
        m, t = SEGMENT.match(v.name), TOTAL.match(v.name)
        if v.causality == "independent":
            out.append(0)                       # the time is kept by the instance (model.c)
        elif m and m.group(3) in KERNEL_ARRAYS:
            s, i, q, c = int(m.group(1)) - 1, int(m.group(2)), m.group(3), m.group(4)
            comp = (QUAT_COMPONENTS if q == "quat" else COMPONENTS)[c]
            out.append(off[q] + (s * V.N_SEG + i) * KERNEL_ARRAYS[q] + comp)
        elif m and m.group(3) in SEGMENT_OUTPUTS:
            s, i, q, c = int(m.group(1)) - 1, int(m.group(2)), m.group(3), m.group(4)
            out.append(off["seg"] + (s * V.N_SEG + i) * N_SEG_OUT + SEGMENT_OUTPUTS[q]
                       + (COMPONENTS[c] if c else 0))
        elif t:
            out.append(off["totals"] + (int(t.group(1)) - 1) * N_TOTALS + TOTALS[t.group(2)])
        elif v.type == "Real":
            if v.causality != "parameter":
                raise NativeBuildError(f"{v.name}: a Real {v.causality} the contact kernel has no "
                                       "place for")
            out.append(next_real)
            next_real += 1
        elif v.type in ("Integer", "Enumeration"):
            out.append(next_int)
            next_int += 1
        else:
            out.append(next_str)
            next_str += 1
    kernel = sorted(s for s, v in zip(out, variables) if v.type == "Real" and s < off["end"]
                    and v.causality != "independent")
    if kernel != list(range(off["end"])):
        raise NativeBuildError("the pose inputs and load outputs do not cover the kernel's arrays "
                               "exactly once")
    return out


def _c_name(name: str) -> str:
    if not re.fullmatch(r"[A-Za-z_]\w*", name):
        raise NativeBuildError(f"{name}: not a C identifier")
    return name


def _c_string(s: str) -> str:
    if not s.isascii() or any(ch in s for ch in '"\\?') or not s.isprintable():
        raise NativeBuildError(f"{s!r}: only printable ASCII without quotes, backslashes or '?' "
                               "goes into the generated C")
    return f'"{s}"'


def _c_double(x) -> str:
    r = repr(float(x))
    return r if any(ch in r for ch in ".en") else r + ".0"


def shipped_skis() -> dict[str, Path]:
    """The shipped ski files (resources/<name>.json): name -> path."""
    import ski_fmu
    root = Path(ski_fmu.__file__).resolve().parent / "data" / "skis"
    return {p.stem: p for p in sorted(root.glob("*.json"))}


def snow_macros() -> list[str]:
    """The contact parameters an FMU does not expose, as C macros: ski_fmu.contact's values."""
    from ski_fmu.contact import STEP_WIDTH, Snow
    return ["/* the contact parameters the FMU does not expose: ski_fmu.contact's values */",
            f"#define V_MU {_c_double(Snow.__dataclass_fields__['v_mu'].default)}"
            "             /* m/s, Snow.v_mu: smooth friction crossing */",
            f"#define STEP_WIDTH {_c_double(STEP_WIDTH)}"
            "        /* m, ski_fmu.contact.STEP_WIDTH (the hardness step is off) */"]


def contact_macros(variables, sl) -> list[str]:
    """The contact FMU's macros beyond the named variables: where the kernel's arrays sit."""
    off = _kernel_offsets(V.N_SKIS, V.N_SEG)
    macros = ["/* where the kernel's arrays (ski_contact.h layouts) sit in ModelData.real */"]
    macros += [f"#define SLOT_{k.upper()} {o}" for k, o in off.items() if k != "end"]
    macros[macros.index(f"#define SLOT_SEG {off['seg']}")] += \
        "            /* [2][19][7]: force 3, torque 3, depth */"
    return macros + [""] + snow_macros()


def c_identifier(name: str) -> str:
    """A variable's name as a C identifier: sledge.pos.x -> sledge_pos_x."""
    return _c_name(re.sub(r"[^A-Za-z0-9_]", "_", name))


def generate_table(variables, spec=None) -> tuple[str, str]:
    """(variables.h, variables.c) of the variable table, with the instantiation token (a hash
    of the table: a new table is a new token). ``spec`` (an :class:`FmuSpec`, default the
    contact FMU) gives the slots, which variables are named in C, and the FMU's own macros."""
    spec = spec or CONTACT
    sl = spec.slots(variables)
    n_real = max([s + 1 for s, v in zip(sl, variables) if v.type == "Real"]
                 + [spec.min_real_slots])
    # at least one slot of each kind: C has no arrays of size 0 (an unused slot then)
    n_int = max(1, sum(v.type in ("Integer", "Enumeration") for v in variables))
    n_str = max(1, sum(v.type == "String" for v in variables))
    named = [(vr, v) for vr, v in enumerate(variables) if spec.named(v)]
    rows, starts = [], [0.0] * n_real
    int_starts, str_starts = [0] * n_int, [""] * n_str
    for vr, (v, s) in enumerate(zip(variables, sl)):
        bounds = []
        lo = v.min if v.min is not None and v.type != "String" else None
        hi = v.max if v.max is not None and v.type != "String" else None
        if lo is not None:
            bounds.append("B_MIN")
            if v.min_exclusive:
                bounds.append("B_MIN_EXCLUSIVE")
        if hi is not None:
            bounds.append("B_MAX")
        rows.append(f"    {{{TYPE_CODE[v.type]}, {CAUSALITY_CODE[v.causality]}, "
                    f"{VARIABILITY_CODE[v.variability]}, {' | '.join(bounds) or '0'}, {s}, "
                    f"{_c_double(lo or 0.0)}, {_c_double(hi or 0.0)}, {_c_string(v.name)}}}, "
                    f"/* {vr} */")
        if v.start is not None:
            if v.type == "Real":
                starts[s] = float(v.start)
            elif v.type == "String":
                str_starts[s] = str(v.start)
            else:
                int_starts[s] = int(v.start)
    skis = list(shipped_skis())
    macros = ["/* where the named variables sit in ModelData.real / .ints / .strings */"]
    for vr, v in named:
        if v.causality != "independent":
            macros.append(f"#define SLOT_{c_identifier(v.name).upper()} {sl[vr]}")
    macros += ["", *spec.macros(variables, sl)]
    enum = [f"    vr_{c_identifier(v.name)} = {vr}," for vr, v in named]
    table_c = "\n".join([
        "const VariableInfo VARIABLES[N_VARIABLES] = {", *rows, "};", "",
        "const double FLOAT64_START[N_FLOAT64_SLOTS] = {",
        *[f"    {_c_double(x)}, /* {i} */" for i, x in enumerate(starts)], "};", "",
        "const int INT_START[N_INT_SLOTS] = {" + ", ".join(map(str, int_starts)) + "};", "",
        "const char *const STRING_START[N_STRING_SLOTS] = {"
        + ", ".join(map(_c_string, str_starts)) + "};", "",
        "const char *const SHIPPED_SKIS[N_SHIPPED_SKIS] = {" + ", ".join(map(_c_string, skis))
        + "};", ""])
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "ski-fmu/" + spec.identifier + "/"
                                 + hashlib.sha256(table_c.encode()).hexdigest())) + "}"
    header = "\n".join([
        "/*",
        " * variables.h -- GENERATED by fmu_src/native/build.py from the variable table",
        " * fmu_src/variables.py (with modelDescription.xml); do not edit: ski-fmu build writes it",
        " * again. The table itself (VARIABLES, start values) is in variables.c.",
        " */",
        "#ifndef VARIABLES_H", "#define VARIABLES_H", "",
        f'#define INSTANTIATION_TOKEN "{token}"', "",
        f"#define N_VARIABLES {len(variables)}",
        "/* FMI 2.0 declares no independent variable (the table's last, if any) */",
        f"#define N_FMI2_VARIABLES {len(fmi_variables(variables, 2))}",
        f"#define N_FLOAT64_SLOTS {n_real}",
        f"#define N_INT_SLOTS {n_int}",
        f"#define N_STRING_SLOTS {n_str}",
        f"#define N_SHIPPED_SKIS {len(skis)}", "",
        *macros, "",
        "/* value references of the named variables (the others, ski[k].seg[i].* and the like,",
        " * are found in VARIABLES by their slots) */",
        "typedef enum {", *enum, "    vr_end_of_named_variables", "} ValueReference;", "",
        "#endif /* VARIABLES_H */", ""])
    source = "\n".join([
        "/*",
        " * variables.c -- GENERATED by fmu_src/native/build.py from the variable table",
        " * fmu_src/variables.py; do not edit. Value reference = index in VARIABLES.",
        " */",
        '#include "model.h"', "", table_c])
    return header, source


# ---------------------------------------------------------------------------- ModelStructure

def output_dependencies(variables) -> dict[int, list[int]]:
    """The inputs (value references) each output depends on, exactly as the kernel computes:

    * the running surface of segment i is the Hermite curve through the centres of segments
      i-1, i, i+1 with their x axes, so its sub-segments' edges depend on their pos and quat;
    * the hypoplastic frontal maximum (Eq. 4, memory = 0) of a sub-segment is the deepest edge
      in front of it on the same ski: through it the force of seg[i] depends on the pos and
      quat of every segment in front, seg[0] .. seg[i+1]. With the snow's memory (memory = 1)
      e_max is the depth remembered at the sub-segment's own edge point: a discrete state, not
      an input, so the force of seg[i] depends on i-1 .. i+1 only, as with the elastic law;
    * the velocities of seg[i]'s points come from its own vel and omega only;
    * depth of seg[i]: pos and quat of i-1 .. i+1; the totals: every input of the ski.

    law and memory are parameters and one modelDescription serves every value: it declares the
    union, seg[0] .. seg[i+1] (FMI 3.0 section 2.2.10: ModelStructure is "independent of the
    FMU's current operating point and parameter settings"; FMI 2.0 has nothing else). A
    stricter declaration per setting is possible only at run time, in FMI 3.0
    (providesPerElementDependencies, fmi3GetVariableDependencies; not provided here), or with
    one FMU per setting, which the standard does not ask for: the union is true for both.
    """
    names = {v.name: vr for vr, v in enumerate(variables)}

    def inputs(k, segs, quantities):
        return [names[f"ski[{k}].seg[{i}].{q}.{c}"] for i in segs for q in quantities
                for c in (V.WXYZ if q == "quat" else V.XYZ)]

    last = V.N_SEG - 1
    deps = {}
    for vr, v in enumerate(variables):
        if v.causality != "output":
            continue
        m, t = SEGMENT.match(v.name), TOTAL.match(v.name)
        if m:
            k, i, q = int(m.group(1)), int(m.group(2)), m.group(3)
            if q == "depth":
                d = inputs(k, range(max(0, i - 1), min(i + 1, last) + 1), ("pos", "quat"))
            else:
                d = (inputs(k, range(0, min(i + 1, last) + 1), ("pos", "quat"))
                     + inputs(k, [i], ("vel", "omega")))
        elif t:
            d = inputs(int(t.group(1)), range(V.N_SEG), KERNEL_ARRAYS)
        else:
            raise NativeBuildError(f"{v.name}: an output whose dependencies are not known")
        deps[vr] = sorted(d)
    return deps


# ------------------------------------------------------------------------ modelDescription

def _capabilities(fmi_version: int, spec) -> dict[str, str]:
    derivatives = "true" if "PROVIDES_DIRECTIONAL_DERIVATIVE" in spec.config else "false"
    common = {"modelIdentifier": spec.identifier, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false"}
    if fmi_version == 2:
        common.update(canNotUseMemoryManagementFunctions="false", canGetAndSetFMUstate="true",
                      canSerializeFMUstate="true", providesDirectionalDerivative=derivatives)
    else:
        common.update(canGetAndSetFMUState="true", canSerializeFMUState="true",
                      providesDirectionalDerivatives=derivatives,
                      providesAdjointDerivatives="false")
    return common


def _variable_attributes(v, vr: int) -> dict[str, str]:
    a = {"name": v.name, "valueReference": str(vr)}
    if v.description:
        a["description"] = v.description
    a["causality"] = v.causality
    a["variability"] = v.variability
    return a


def _value_attributes(v) -> dict[str, str]:
    a = {}
    if v.type == "Enumeration":
        a["declaredType"] = v.declared_type
    if v.start is not None and v.type != "String":
        a["start"] = fmt(float(v.start)) if v.type == "Real" else str(int(v.start))
    if v.unit:
        a["unit"] = v.unit
    if v.display_unit:
        a["displayUnit"] = v.display_unit
    if v.type != "String":
        if v.min is not None:
            a["min"] = fmt(float(v.min)) if v.type == "Real" else str(int(v.min))
        if v.max is not None:
            a["max"] = fmt(float(v.max)) if v.type == "Real" else str(int(v.max))
    return a


# what each interface element says besides _capabilities, by (element, FMI version); Model
# Exchange: completedIntegratorStep advances the snow's memory (memory = 1, a parameter of this
# one modelDescription), so the importer must call it after every accepted step
INTERFACE_ATTRIBUTES = {
    ("ModelExchange", 2): {"completedIntegratorStepNotNeeded": "false"},
    ("ModelExchange", 3): {"needsCompletedIntegratorStep": "true"},
    ("CoSimulation", 2): {"canHandleVariableCommunicationStepSize": "true",
                          "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
                          "canRunAsynchronuously": "false"},
    ("CoSimulation", 3): {"canHandleVariableCommunicationStepSize": "true",
                          "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
                          "canReturnEarlyAfterIntermediateUpdate": "false",
                          "hasEventMode": "false"},
}

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration",
             "String": "String"}


def fmi_variables(variables, fmi_version: int):
    """The variables a version's model description declares: FMI 2.0 leaves out the independent
    time (optional there; FMI Library, libcosim's XML reader, logs an error for it), which the
    table puts last so that every other value reference is the same in both versions."""
    if fmi_version == 3:
        return list(variables)
    if any(v.causality == "independent" for v in variables[:-1]):
        raise NativeBuildError("the independent variable must be the table's last")
    return [v for v in variables if v.causality != "independent"]


def model_description(variables, fmi_version: int, token: str, spec=None) -> bytes:
    """modelDescription.xml of FMI version 2 or 3 from the variable table (``spec``: the FMU,
    default the contact FMU)."""
    spec = spec or CONTACT
    variables = fmi_variables(variables, fmi_version)
    root = ET.Element("fmiModelDescription")
    root.set("fmiVersion", "2.0" if fmi_version == 2 else "3.0")
    root.set("modelName", spec.identifier)
    root.set("guid" if fmi_version == 2 else "instantiationToken", token)
    root.set("description", spec.description)
    root.set("author", "ski-fmu developers")
    root.set("version", "0.1.0")
    root.set("license", "MIT")
    root.set("generationTool", "ski-fmu build (fmu_src/native)")
    root.set("variableNamingConvention", "structured")
    if fmi_version == 2:
        root.set("numberOfEventIndicators", "0")
    for tag, macro in INTERFACES.items():
        if macro in spec.config:        # the interfaces config.h says the C has
            el = ET.SubElement(root, tag, {**_capabilities(fmi_version, spec),
                                           **INTERFACE_ATTRIBUTES[tag, fmi_version]})
            if fmi_version == 2 and spec.ship_sources:
                files = ET.SubElement(el, "SourceFiles")
                for f in spec.source_files(2):
                    ET.SubElement(files, "File", name=f)
    root.append(unit_definitions(variables))
    td = type_definitions(variables, fmi_version)
    if td is not None:
        root.append(td)
    cats = ET.SubElement(root, "LogCategories")
    for name, desc in (("logStatusError", "errors (always logged, also with logging off)"),
                       ("logStatusWarning", "warnings"),
                       ("logEvents", spec.log_events)):
        ET.SubElement(cats, "Category", name=name, description=desc)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=repr(spec.stop_time),
                  stepSize=repr(DEFAULT_STEP))
    mv = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        if fmi_version == 2:
            sv = ET.SubElement(mv, "ScalarVariable", _variable_attributes(v, vr))
            el = ET.SubElement(sv, "Integer" if v.type == "Integer" else v.type,
                               _value_attributes(v))
            if v.type == "String" and v.start is not None:
                el.set("start", str(v.start))
        else:
            el = ET.SubElement(mv, FMI3_TYPE[v.type], {**_variable_attributes(v, vr),
                                                      **_value_attributes(v)})
            if v.type == "String" and v.start is not None:
                ET.SubElement(el, "Start", value=str(v.start))
    ms = ET.SubElement(root, "ModelStructure")
    ms.append(ET.Comment(spec.structure_comment))
    deps = spec.dependencies(variables)
    if fmi_version == 2:
        outs = ET.SubElement(ms, "Outputs")
        for vr, d in deps.items():
            ET.SubElement(outs, "Unknown", index=str(vr + 1),
                          dependencies=" ".join(str(x + 1) for x in d))
        init = ET.SubElement(ms, "InitialUnknowns")
        for vr in deps:
            ET.SubElement(init, "Unknown", index=str(vr + 1))
    else:
        for vr, d in deps.items():
            ET.SubElement(ms, "Output", valueReference=str(vr),
                          dependencies=" ".join(map(str, d)))
        for vr in deps:
            ET.SubElement(ms, "InitialUnknown", valueReference=str(vr))
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


C_SOURCES = ["cosimulation.c", "storage.c", "snow.c", "model.c", "variables.c", "ski_json.c",
             "ski_contact.c"]
SOURCE_FILES = {v: [f"fmi{v}Functions.c", *C_SOURCES] for v in (2, 3)}


def build_description(spec=None) -> bytes:
    """sources/buildDescription.xml (FMI 3.0): ONE SourceFileSet (FMPy's source build reads only
    the first); no preprocessor definitions are needed (each FMI version has its own
    fmiNFunctions.c, and the functions carry no prefix unless the importer defines one)."""
    spec = spec or CONTACT
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=spec.identifier,
                       description="C99, libc and libm only")
    fs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for f in spec.source_files(3):
        ET.SubElement(fs, "SourceFile", name=f)
    ET.SubElement(bc, "Library", name="m", external="true",
                  description="the C math library (part of the C library on Windows and macOS)")
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


# ---------------------------------------------------------------------------- lint, compile

def lint(path: Path) -> list[str]:
    """The Reference-FMUs' source rules: ASCII only, no tabs, no trailing white space, no CR."""
    problems = []
    for n, line in enumerate(path.read_bytes().split(b"\n"), 1):
        if any(b > 127 for b in line):
            problems.append(f"{path.name}:{n}: non-ASCII character")
        if b"\t" in line:
            problems.append(f"{path.name}:{n}: tab")
        if b"\r" in line:
            problems.append(f"{path.name}:{n}: carriage return")
        if line.rstrip() != line:
            problems.append(f"{path.name}:{n}: white space at the end of the line")
    return problems


def compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise NativeBuildError(f"{cc} not found: building the native contact FMUs needs gcc (the "
                               "only compiler used and tested here; set CC to use another)")
    return cc


# Object files by what made them (the compiler, the flags, and the bytes of the source and of every
# file it includes): the kernel (ski_contact.c, about 27 s at -O2 here, nine tenths of a build) is
# the same file with the same flags in both FMI versions' sources, so one compile serves both
# FMUs of a process. Kept in memory only: nothing outlives the process that compiled it.
_OBJECTS: dict[str, bytes] = {}


def _run(cmd, cwd: Path, what: str, env=None) -> str:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise NativeBuildError(f"{what} failed:\n{' '.join(cmd)}\n{res.stderr}")
    return res.stdout


def _object(sources: Path, name: str, target: Target = NATIVE, extra=()) -> bytes:
    """The object file of sources/``name`` for ``target`` (compiled in sources/, so that the
    binary names its files as the FMU lists them, wherever it was built); ``extra``: more
    compiler flags (an FMU's include folders)."""
    cc, flags, _, _ = _toolchain(target)
    flags = [*flags, *extra]
    deps = _run([*cc, *flags, "-MM", name], sources, f"listing the includes of {name}")
    files = sorted(set(deps.replace("\\\n", " ").split(":", 1)[1].split()))
    key = hashlib.sha256("\0".join([*cc, *flags]).encode())
    for f in files:
        key.update(f.encode() + b"\0" + (sources / f).read_bytes())
    key = key.hexdigest()
    if key not in _OBJECTS:
        obj = Path(name).with_suffix(".o").name
        _run([*cc, *flags, "-c", name, "-o", obj], sources, f"compiling {name}")
        _OBJECTS[key] = (sources / obj).read_bytes()
        (sources / obj).unlink()
    return _OBJECTS[key]


def compile_binary(sources: Path, out: Path, fmi_version: int, target: Target = NATIVE,
                   spec=None) -> Path:
    """Compile the FMU's sources/ (exactly the files the FMU lists) into the shared library for
    ``target``: each source to an object (``_object``), then one link, in a scratch folder and to
    the file name ``out`` has (zig writes an import library beside a DLL, and a Mach-O library
    records the path it was linked to as its install name: the name alone, not the folder)."""
    spec = spec or CONTACT
    cc, _, link, libs = _toolchain(target)
    libs = [*libs, *spec.libs]
    env = None if target.zig is None else {**os.environ, "SOURCE_DATE_EPOCH": "0"}
    with tempfile.TemporaryDirectory(prefix="skifmu_obj_") as tmp:
        objects = []
        for f in spec.source_files(fmi_version):
            objects.append(Path(tmp) / Path(f).with_suffix(".o").name)
            objects[-1].write_bytes(_object(sources, f, target, spec.cflags()))
        lib = Path(tmp) / "lib"
        lib.mkdir()
        _run([*cc, *link, "-o", Path(out).name, *(f"../{o.name}" for o in objects), *libs], lib,
             f"linking {Path(out).name} for {target.fmi3}", env)
        shutil.copyfile(lib / Path(out).name, out)
        os.chmod(out, 0o755)
    return out


def _check_platform():
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise NativeBuildError(f"the native FMU binary is built for linux x86-64 only (this is "
                               f"{platform.system()} {platform.machine()}); compile it from the "
                               "FMU's sources/ on other platforms")


def stage_sources(dest: Path, fmi_version: int, header: str, source: str,
                  spec=None) -> list[Path]:
    """Write sources/ for one FMI version; returns our files (the ones the lint covers)."""
    spec = spec or CONTACT
    dest.mkdir(parents=True)
    ours = []
    for f in spec.layer_files + [f"fmi{fmi_version}Functions.c"]:
        ours.append(Path(shutil.copy(HERE / f, dest / f)))
    for f in ("config.h", "model.c"):
        ours.append(Path(shutil.copy(spec.folder / f, dest / f)))
    for f in spec.kernel_files:
        ours.append(Path(shutil.copy(kernel_dir() / f, dest / f)))
    for name, text in zip(GENERATED, (header, source)):
        (dest / name).write_text(text, encoding="ascii")
        ours.append(dest / name)
    for f in FMI_HEADERS[fmi_version]:
        shutil.copy(FMI_INCLUDE / f, dest / f)
    if fmi_version == 3:
        (dest / "buildDescription.xml").write_bytes(build_description(spec))
    return ours


def build_native(out, fmi_version: int, cross: bool | None = None) -> Path:
    """Build SkiSnowContact.fmu (fmi_version 2) or SkiSnowContact3.fmu (3) into ``out``, with
    the binaries of every platform in ``TARGETS`` the version names if ``cross`` (default: if
    zig is installed), else of linux x86-64 alone."""
    return build_fmu(CONTACT, out, fmi_version, cross)


def build_fmu(spec, out, fmi_version: int, cross: bool | None = None) -> Path:
    """Build the FMU ``spec`` (an :class:`FmuSpec`) of FMI version ``fmi_version`` into
    ``out``: its variable table and model description, its sources, the binaries of the
    platforms the spec takes (all of ``TARGETS`` with zig if ``cross``, default: if zig is
    installed), its resources."""
    if fmi_version not in spec.fmu_names:
        raise NativeBuildError(f"{spec.identifier}: FMI version {fmi_version!r}: use one of "
                               f"{', '.join(map(str, spec.fmu_names))}")
    _check_platform()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    variables = spec.variables()
    header, source = generate_table(variables, spec)
    token = re.search(r'INSTANTIATION_TOKEN "(\{[^"]+\})"', header).group(1)
    with tempfile.TemporaryDirectory(prefix="skifmu_native_") as tmp:
        root = Path(tmp) / "fmu"
        ours = stage_sources(root / "sources", fmi_version, header, source, spec)
        problems = [p for f in ours for p in lint(f)]
        if problems:
            raise NativeBuildError("source lint: " + "; ".join(problems[:10]))
        if cross is None:
            cross = zig_available()
        for target in spec.targets if cross else (NATIVE,):
            folder = target.folder(fmi_version)
            if folder is None:
                continue
            binary = root / "binaries" / folder / f"{spec.identifier}{target.suffix}"
            binary.parent.mkdir(parents=True)
            compile_binary(root / "sources", binary, fmi_version, target, spec)
            spec.bundle(binary.parent)
        if not spec.ship_sources:
            shutil.rmtree(root / "sources")
        (root / "modelDescription.xml").write_bytes(model_description(variables, fmi_version,
                                                                      token, spec))
        (root / "resources").mkdir()
        spec.resources(root / "resources")
        fmu = out / spec.fmu_names[fmi_version]
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(root).as_posix())
    return fmu


# ------------------------------------------------------------------------------ the FMUs

def _no_bundle(folder: Path) -> None:
    """An FMU whose binary needs nothing beside it."""


def _contact_resources(resources: Path) -> None:
    for name, path in shipped_skis().items():
        shutil.copy(path, resources / f"{name}.json")


@dataclass(frozen=True)
class FmuSpec:
    """One native FMU built from fmu_src/native: its identifier and the folder of its own
    config.h and model.c (the shared plumbing is model.h, wrapper.h, cosimulation.c,
    storage.c and the version files), its variable table, what its sources hold and how
    its binaries are linked, its model description's words, its resources."""
    identifier: str
    folder: Path
    variables: object                      # () -> list[Var]
    fmu_names: dict                        # FMI version -> file name
    description: str
    layer_files: list                      # shared files of this folder (besides config.h, model.c)
    kernel_files: list                     # files of ski_fmu/csrc
    c_sources: list                        # compiled, besides fmiNFunctions.c
    slots: object                          # (variables) -> [slot]
    named: object                          # (Var) -> bool: named in C (SLOT_*, vr_*)
    macros: object                         # (variables, slots) -> [C lines]
    dependencies: object                   # (variables) -> {output vr: [input vr]}
    structure_comment: str
    resources: object                      # (resources folder) -> None
    log_events: str
    min_real_slots: int = 0
    targets: tuple = TARGETS
    ship_sources: bool = True
    libs: tuple = ()
    bundle: object = _no_bundle            # (binary folder) -> None: what the binary loads
    stop_time: float = 1.0
    include: tuple = ()                    # folders given to the compiler with -isystem

    @property
    def config(self) -> dict:
        return c_defines(self.folder / "config.h")

    def source_files(self, fmi_version: int) -> list[str]:
        return [f"fmi{fmi_version}Functions.c", *self.c_sources]

    def cflags(self) -> list[str]:
        return [f for d in self.include for f in ("-isystem", str(d))]


CONTACT = FmuSpec(
    identifier=MODEL_IDENTIFIER, folder=HERE, variables=V.contact_variables,
    fmu_names=FMU_NAMES, description=DESCRIPTION,
    layer_files=["model.h", "wrapper.h", "cosimulation.c", "storage.c", "snow.h", "snow.c",
                 "ski_json.h", "ski_json.c"],
    kernel_files=KERNEL_FILES, c_sources=C_SOURCES, slots=slots,
    named=lambda v: not (SEGMENT.match(v.name) or TOTAL.match(v.name)),
    macros=contact_macros, dependencies=output_dependencies,
    structure_comment=(" force/torque of ski[k].seg[i]: pos, quat of ski[k].seg[0..i+1] (the "
                       "hypoplastic frontal maximum looks at every segment in front; with "
                       "memory = 1 only seg[i-1..i+1] are used: the union of both is declared), "
                       "vel, omega of ski[k].seg[i]; depth: pos, quat of seg[i-1..i+1]; Fn, Fs, "
                       "Ff: all inputs of the ski "),
    resources=_contact_resources, log_events="what the FMU does: skis read",
    min_real_slots=_kernel_offsets(V.N_SKIS, V.N_SEG)["end"])


# ------------------------------------------------------------------------ the Sledge FMU

SLEDGE_FOLDER = HERE / "sledge"
SLEDGE_DESCRIPTION = (
    "The paper's rigid sledge on two segmented skis (MuJoCo, native C: the engine's own step): "
    "snow forces in, segment poses and velocities out, slope frame S; the reference point is "
    "the right ski's seg[10]; with actuated = 1 servos follow the skier actions edge_angle_deg "
    "and lean_m. The multibody models of the configurations in resources/configurations.txt "
    "are built in; linux x86-64 only (MuJoCo's C library is bundled)")


def mujoco_files() -> tuple[Path, Path, list[Path]]:
    """(MuJoCo's include folder, its C library, its licence files) from the installed mujoco
    wheel: the Sledge FMU is compiled against those headers and carries that library."""
    import mujoco
    here = Path(mujoco.__file__).resolve().parent
    libs = sorted(here.glob("libmujoco.so.*"))
    include = here / "include"
    if not libs or not (include / "mujoco" / "mujoco.h").is_file():
        raise NativeBuildError(f"MuJoCo's C library or headers not found in {here}: the Sledge "
                               "FMU is built against the mujoco wheel's")
    dist = [p for p in here.parent.glob("mujoco-*.dist-info")
            if p.name.startswith(f"mujoco-{mujoco.__version__}")]
    licences = sorted(p for d in dist for p in d.rglob("*") if p.is_file()
                      and p.name.upper().startswith(("LICENSE", "LICENCE")))
    if not licences:
        raise NativeBuildError(f"MuJoCo's licence not found beside {here}: the Sledge FMU "
                               "bundles MuJoCo only with its licence")
    return include, libs[-1], licences


def _mujoco_bundle(folder: Path) -> None:
    _, lib, licences = mujoco_files()
    shutil.copy(lib, folder / lib.name)
    for f in licences:
        shutil.copy(f, folder / f"MuJoCo-{f.name}")


def sequential_slots(variables) -> list[int]:
    """Each type's variables numbered in table order: the loads, poses and the run's outputs
    are then contiguous Float64 runs, in ske_cosim's layouts (checked by _sledge_macros)."""
    counters, out = {}, []
    for v in variables:
        kind = "Real" if v.type == "Real" else ("String" if v.type == "String" else "Int")
        out.append(counters.get(kind, 0))
        counters[kind] = out[-1] + 1
    return out


def _sledge_macros(variables, sl) -> list[str]:
    names = {v.name: vr for vr, v in enumerate(variables)}
    blocks = {"LOADS": ([v.name for v in V.load_variables("input")], "[2][19][6]: force, torque"),
              "POSES": ([v.name for v in V.pose_variables("output")],
                        "[2][19][13]: pos, quat, vel, omega"),
              "OUTPUTS": (["sledge.pos.x", "sledge.pos.y", "sledge.pos.z", "sledge.vel.x",
                           "sledge.vel.y", "sledge.vel.z", "track.x", "track.y", "speed",
                           "track.length"], "[10]: ske_cosim's outputs")}
    out = ["/* the blocks ske_cosim reads and writes in place (ski_engine.h) */"]
    for key, (block, what) in blocks.items():
        first = sl[names[block[0]]]
        if [sl[names[n]] for n in block] != list(range(first, first + len(block))):
            raise NativeBuildError(f"the Sledge's {key.lower()} are not contiguous in ModelData")
        out.append(f"#define SLOT_{key} {first}            /* {what} */")
    _, lib, _ = mujoco_files()
    out += ["", *snow_macros(), "",
            "/* MuJoCo's C library, beside this FMU's binary (bundled by ski-fmu build) */",
            f'#define MUJOCO_LIBRARY "{lib.name}"']
    return out


# The Sledge's linux x86-64 binary, cross-built by zig against glibc 2.27 (MuJoCo's own floor:
# its library needs GLIBC_2.27); gcc here would tie it to this machine's glibc 2.35 (hypot and
# the dl functions have new symbol versions since 2.34/2.35). Without zig, gcc builds it and the
# FMU then needs a glibc as new as the build machine's.
SLEDGE_LINUX = Target("linux64", "x86_64-linux", "x86_64-linux-gnu.2.27", ".so")


def sledge_spec(configs=None) -> FmuSpec:
    """The Sledge FMU with the sledge configurations ``configs`` (``sledge_data.SledgeConfig``;
    None: ``default_configs()``) built in."""
    from .sledge_data import default_configs, write_configurations
    configs = list(configs) if configs else default_configs()
    include, _, _ = mujoco_files()
    return FmuSpec(
        identifier="Sledge", folder=SLEDGE_FOLDER, variables=V.sledge_variables,
        fmu_names={2: "Sledge.fmu", 3: "Sledge3.fmu"}, description=SLEDGE_DESCRIPTION,
        layer_files=["model.h", "wrapper.h", "cosimulation.c", "storage.c", "snow.h", "snow.c"],
        kernel_files=[*KERNEL_FILES, "ski_engine.h", "ski_engine.c"],
        c_sources=["cosimulation.c", "storage.c", "snow.c", "model.c", "variables.c",
                   "ski_contact.c", "ski_engine.c"],
        slots=sequential_slots, named=lambda v: not SEGMENT.match(v.name), macros=_sledge_macros,
        dependencies=lambda variables: {vr: [] for vr, v in enumerate(variables)
                                        if v.causality == "output"},
        structure_comment=" no output depends directly on an input: the loads act in the "
                          "next step ",
        resources=lambda folder: write_configurations(folder, configs),
        log_events="what the FMU does: the sledge model loaded and settled",
        targets=(SLEDGE_LINUX,), ship_sources=False, libs=("-ldl",), bundle=_mujoco_bundle,
        stop_time=9.6, include=(include,))


# ---------------------------------------------------------------- the SkierSchedule FMU

SCHEDULE_DESCRIPTION = (
    "Skier actions from a schedule table (t_s,edge_angle_deg,lean_m, linear between rows, held "
    "after the last): the Sledge FMU's edge_angle_deg and lean_m inputs; native C, the table "
    "in resources/schedule.csv or the CSV file named by the String parameter schedule")


def schedule_spec(schedule=None) -> FmuSpec:
    """SkierSchedule.fmu with the CSV ``schedule`` (default: the shipped S-turn) built in,
    checked by ski_fmu.schedule.load_schedule here, at build time."""
    from ski_fmu.schedule import load_schedule

    from ..build import DEFAULT_SCHEDULE
    src = Path(schedule or DEFAULT_SCHEDULE)
    load_schedule(src)                      # a bad table fails the build, not the host

    def resources(folder: Path) -> None:
        shutil.copyfile(src, folder / "schedule.csv")

    return FmuSpec(
        identifier="SkierSchedule", folder=HERE / "schedule", variables=V.schedule_variables,
        fmu_names={2: "SkierSchedule.fmu", 3: "SkierSchedule3.fmu"},
        description=SCHEDULE_DESCRIPTION,
        layer_files=["model.h", "wrapper.h", "cosimulation.c", "storage.c"], kernel_files=[],
        c_sources=["cosimulation.c", "storage.c", "model.c", "variables.c"],
        slots=sequential_slots,
        named=lambda v: True, macros=lambda variables, sl: [],
        dependencies=lambda variables: {vr: [] for vr, v in enumerate(variables)
                                        if v.causality == "output"},
        structure_comment=" the outputs are the table at the time: no inputs ",
        resources=resources, log_events="what the FMU does: the table read",
        stop_time=9.5)
