"""Work-around for a reference-count bug of pythonfmu 0.7, used by the FMU entry scripts.

pythonfmu 0.7's ``findClass`` (run at every fmi2Instantiate) re-executes the FMU script with the
module's dict as globals and then ``Py_DECREF``s that dict, which ``PyModule_GetDict`` only lent
it: one reference lost per instance. Once the dict is freed the interpreter's heap is corrupt.
Seen here: a second instance crashed inside findClass; ``fmpy simulate`` of the container FMU
crashed in a later garbage collection (12 of 12 runs) or aborted at exit ("corrupted
double-linked list"). With :func:`pin` called on every execution of the script, 16 of 16 runs
of the same cases were clean.
"""
from __future__ import annotations

_PINNED = []


def pin(module_globals: dict) -> None:
    """Hold one more reference to an FMU script's module dict (call once per execution)."""
    _PINNED.append(module_globals)
