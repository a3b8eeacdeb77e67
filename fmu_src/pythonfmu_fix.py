"""Work-around for a reference-count bug of pythonfmu 0.7, used by the FMU entry scripts.

pythonfmu 0.7's ``findClass`` (run at every fmi2Instantiate) re-executes the FMU script with the
module's dict as globals and then ``Py_DECREF``s that dict, which ``PyModule_GetDict`` only lent
it: one reference lost per instance. Once the dict is freed the interpreter's heap is corrupt.
Seen here: a second instance crashed inside findClass; ``fmpy simulate`` of the container FMU
crashed in a later garbage collection (12 of 12 runs) or aborted at exit ("corrupted
double-linked list"). With :func:`pin` called on every execution of the script, 16 of 16 runs
of the same cases were clean. :func:`warm_up` loads the physics on a plain thread first.
"""
from __future__ import annotations

_PINNED = []


def pin(module_globals: dict) -> None:
    """Hold one more reference to an FMU script's module dict (call once per execution)."""
    _PINNED.append(module_globals)


def _warm_contact():
    import numpy as np

    from ski_fmu import ContactModel, Snow, load_ski
    model = ContactModel([load_ski("WC")] * 2, Snow(H=4e8, p_star=1.4e5))
    q = np.zeros((2, 19, 4))
    q[..., 0] = 1.0
    z = np.zeros((2, 19, 3))
    model.evaluate_into(z + [0.0, 0.0, 1.0], q, z, z, model.new_result())


def _warm_sledge():
    import numpy as np

    from ski_fmu.sledge import RunSetup, SledgeModel
    _warm_contact()
    mbs = SledgeModel("WC", "WC", "default", RunSetup())
    mbs.segment_state()
    mbs.apply_forces(np.zeros((2, 19, 3)), np.zeros((2, 19, 3)))


_warm = set()


def warm_up(kind: str) -> None:
    """Load the physics the ``kind`` FMU ('contact', 'sledge'; 'schedule' has none) uses (the C
    kernels, MuJoCo), once per process, on an ordinary thread. Seen here after the dict fix, when
    the sledge model still had numba kernels: a process whose first use of the kernels happened
    inside a pythonfmu call (cold numba cache) sometimes aborted at exit with 'corrupted
    double-linked list' (1 of 4 fresh-clone CI runs of ``ski-fmu check``)."""
    if kind in _warm:
        return
    import threading
    err = []

    def run():
        try:
            if kind == "schedule":
                import ski_fmu.schedule  # noqa: F401  (numpy only: no kernels)
            else:
                (_warm_sledge if kind == "sledge" else _warm_contact)()
        except BaseException as exc:          # re-raised in the calling thread
            err.append(exc)

    t = threading.Thread(target=run, name="ski-fmu-warm-up")
    t.start()
    t.join()
    if err:
        raise err[0]
    _warm.add(kind)
