# pythonfmu entry script of SkiSnowContact.fmu. pythonfmu 0.7 runs it again at every fmi2Instantiate and
# takes the deepest Fmi2Slave subclass it defines or imports, so it stays thin.
# Prefer the installed ski-fmu (its numba cache works); fall back to the copy in the FMU resources.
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
    from fmu_src.contact_slave import SkiSnowContact  # noqa: F401
finally:
    sys.path[:] = _saved
