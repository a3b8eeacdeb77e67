"""``ski-fmu build``: the native contact FMUs SkiSnowContact.fmu (FMI 2.0) and SkiSnowContact3.fmu
(FMI 3.0), Sledge.fmu, the container SledgeOnSnow.fmu and the SSP.

Every variable list comes from :mod:`fmu_src.variables`. The contact FMUs are C, compiled with gcc
from their own sources (:mod:`fmu_src.native.build`); the Sledge FMU is built with pythonfmu, then
the C guard (:mod:`fmu_src.guard`) is put in front of pythonfmu's library (linux64). The container
and the SSP use the FMI 2.0 contact FMU.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from . import variables as V

HERE = Path(__file__).resolve().parent
ADAPTERS = {"Sledge": ("sledge_slave", "sledge")}         # the pythonfmu FMUs

# The pythonfmu entry script of each FMU, written at build time. pythonfmu 0.7 runs it again at
# every fmi2Instantiate and takes the deepest Fmi2Slave subclass it defines or imports, so it stays
# thin. It prefers the installed ski-fmu (its numba cache works) over the copy in the resources.
SCRIPT = """\
# pythonfmu entry script of {name}.fmu, written by fmu_src/build.py.
import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
_saved = sys.path[:]
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]
try:
    import fmu_src.pythonfmu_fix
except ImportError:
    sys.path[:] = _saved
    import fmu_src.pythonfmu_fix
fmu_src.pythonfmu_fix.pin(globals())     # pythonfmu 0.7 drops a reference to this dict per instance
try:
    fmu_src.pythonfmu_fix.warm_up("{kind}")   # numba kernels loaded outside the pythonfmu call
    from fmu_src.{module} import {name}  # noqa: F401
finally:
    sys.path[:] = _saved
"""
COMM_STEP = 5e-5          # s, the communication step of the system = the engine's converged dt


def _project_dirs() -> list[Path]:
    """Packages bundled into the FMU resources (used only if the host has no ski-fmu installed)."""
    import ski_fmu
    return [HERE, Path(ski_fmu.__file__).resolve().parent]


def build_component(name: str, out: Path, guard: bool = True) -> Path:
    """Build one pythonfmu component FMU (``Sledge``) into ``out``."""
    if name not in ADAPTERS:
        raise ValueError(f"unknown FMU {name!r}: use one of {', '.join(ADAPTERS)}")
    from pythonfmu.builder import FmuBuilder
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="skifmu_build_") as tmp:
        script = Path(tmp) / "script" / f"{name}.py"
        script.parent.mkdir()
        module, kind = ADAPTERS[name]
        script.write_text(SCRIPT.format(name=name, module=module, kind=kind))
        # copy the packages without caches (pythonfmu skips __pycache__ itself; be explicit)
        dirs = []
        for d in _project_dirs():
            dst = Path(tmp) / d.name
            shutil.copytree(d, dst, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.fmu"))
            dirs.append(dst)
        fmu = FmuBuilder.build_FMU(script, dest=out / f"{name}.fmu", project_files=dirs,
                                   handle_state=True, serialize_state=True)
    if guard:
        from .guard.build import install_guard
        install_guard(fmu, V.sledge_variables(), feedthrough_outputs=False)
    return Path(fmu)


def build_all(out="build", guard: bool = True, progress=print) -> dict[str, Path]:
    from .native.build import build_native
    out = Path(out)
    paths = {}
    for version, name in ((2, "SkiSnowContact"), (3, "SkiSnowContact3")):
        progress(f"building {name}.fmu (native C, FMI {version}.0) ...")
        paths[name] = build_native(out, version)
    progress("building Sledge.fmu (pythonfmu) ...")
    paths["Sledge"] = build_component("Sledge", out, guard=guard)
    from .system import build_container, build_ssp
    progress("building SledgeOnSnow.fmu (FMPy container) ...")
    paths["SledgeOnSnow"] = build_container(paths["SkiSnowContact"], paths["Sledge"],
                                            out / "SledgeOnSnow.fmu", step=COMM_STEP)
    progress("building SledgeOnSnow.ssp (SSP 1.0) ...")
    paths["ssp"] = build_ssp(paths["SkiSnowContact"], paths["Sledge"], out / "SledgeOnSnow.ssp",
                             step=COMM_STEP)
    return paths
