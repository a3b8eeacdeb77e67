# pythonfmu entry script of Sledge.fmu. Kept thin: pythonfmu re-runs it for every instance.
# Prefer the installed ski-fmu (its numba cache works); fall back to the copy in the FMU resources.
import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
_saved = sys.path[:]
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]
try:
    import fmu_src.preload
except ImportError:
    sys.path[:] = _saved
    import fmu_src.preload
try:
    fmu_src.preload.preload("sledge")      # heavy imports in a helper thread: see fmu_src/preload.py
    from fmu_src.sledge_slave import Sledge as _Impl
finally:
    sys.path[:] = _saved

# pythonfmu 0.7 finds the class of a new instance by matching "class <Name>(Fmi2Slave):" in this
# file (a second instance fails otherwise), so the implementation is bound to that name here.
Fmi2Slave = _Impl


class Sledge(Fmi2Slave):
    pass
