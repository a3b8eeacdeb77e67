"""Heavy imports and numba warm-up for the FMUs, done in a helper thread.

Seen here (FMPy 0.3.32 container under ``fmpy simulate``, a host that has not imported these
packages itself): importing ``mujoco`` inside a pythonfmu call corrupted the interpreter's heap
and the process crashed later in a garbage collection. pythonfmu runs our code under
``PyGILState_Ensure`` on the host thread, whose thread state ctypes has released; doing the
imports on an ordinary ``threading.Thread`` avoids it (10 of 10 runs clean, against 12 of 12
crashing before). The numba kernels are loaded from their cache (or compiled) in the same thread: compiling one inside a
pythonfmu call ended the process with 'corrupted double-linked list' at exit (seen here).
"""
from __future__ import annotations

import threading


def _in_thread(fn):
    err = []

    def run():
        try:
            fn()
        except BaseException as exc:          # re-raised in the calling thread
            err.append(exc)

    t = threading.Thread(target=run, name="ski-fmu-preload")
    t.start()
    t.join()
    if err:
        raise err[0]


def _warm_contact():
    import numpy as np

    from ski_fmu import ContactModel, Snow, load_ski
    model = ContactModel([load_ski("WC")] * 2, Snow(H=4e8, p_star=1.4e5))
    q = np.zeros((2, 19, 4))
    q[..., 0] = 1.0
    z = np.zeros((2, 19, 3))
    model.evaluate_into(z + [0.0, 0.0, 1.0], q, z, z, model.new_result())


def _warm_sledge():
    import mujoco  # noqa: F401
    import numpy as np

    from ski_fmu.sledge import RunSetup, SledgeModel
    _warm_contact()
    mbs = SledgeModel("WC", "WC", "default", RunSetup())
    mbs.segment_state()                                   # the export and force kernels
    mbs.apply_forces(np.zeros((2, 19, 3)), np.zeros((2, 19, 3)))


_done = set()


def preload(kind: str) -> None:
    """Import and warm up (numba: load from the cache or compile) what the ``kind`` ('contact' or
    'sledge') FMU needs, in a helper thread, once per process. Cheap when the host already did."""
    if kind in _done:
        return
    _in_thread(_warm_sledge if kind == "sledge" else _warm_contact)
    _done.add(kind)
