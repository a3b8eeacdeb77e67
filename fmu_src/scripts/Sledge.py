# pythonfmu entry script of Sledge.fmu. Kept thin: pythonfmu re-runs it for every instance.
# Prefer the installed ski-fmu (its numba cache works); fall back to the copy in the FMU resources.
import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
_path = [p for p in sys.path if os.path.abspath(p or ".") != _here]
_saved, sys.path[:] = sys.path[:], _path
try:
    import ski_fmu.engine  # noqa: F401
    from fmu_src.sledge_slave import Sledge  # noqa: F401
except ImportError:
    sys.path[:] = _saved
    import ski_fmu.engine  # noqa: F401
    from fmu_src.sledge_slave import Sledge  # noqa: F401
else:
    sys.path[:] = _saved
