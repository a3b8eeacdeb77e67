"""Python side of the C guard: the block of memory the guard shares with the pythonfmu slave.

The guard (guard.c, ``binaries/linux64/<modelIdentifier>.so`` of a guarded FMU) allocates one block
per FMU instance *before* it calls pythonfmu's ``fmi2Instantiate``::

    struct {                     offset
        uint32 magic;            0      BLOCK_MAGIC
        uint32 version;          4      BLOCK_VERSION
        uint32 n_vars;           8      number of variables (value references 0 .. n_vars-1)
        int32  error;            12     0 none, 1 -> fmi2Error, 2 -> fmi2Discard (set by Block.fail)
        int  (*step)(...);       16     the slave's native doStep, or NULL (set by Block.set_step)
        void  *step_ctx;         24     its first argument
        char   message[4096];    32     UTF-8, NUL-terminated
        double real[n_vars];     4128   Real values by value reference (other slots unused)
    }

The slave's ``__init__`` calls ``attach(resources, model_identifier, n_vars)`` and, when it gets a
Block, keeps ALL its Real variables in ``block.real`` (start values included: write them there in
``__init__``). The guard then serves fmi2SetReal/fmi2GetReal from that array without calling Python.

Contract for the slave while attached:

* Real values set by the host appear in ``block.real`` without any ``set_real`` call; read parameters
  there in ``exit_initialization_mode`` and inputs there in ``do_step``.
* ``do_step`` writes the outputs into ``block.real`` and must leave them consistent with the current
  inputs (the guard forgets that inputs changed after a successful fmi2DoStep).
* ``get_real(vrs)`` is called by the guard only in initialization or step mode, for one
  direct-feedthrough output (``feedthrough_outputs`` at build time), when a value was set since the
  last recompute or successful step: recompute the outputs into ``block.real`` and return a list of
  ``len(vrs)`` floats (the guard ignores them and copies from the block).
* To refuse something, call ``block.fail(message)`` and return normally: the guard logs the message
  through the host's logger (even with logging off) and returns fmi2Error; the instance then only
  allows fmi2Reset/fmi2FreeInstance/fmi2Terminate/getters. ``block.fail(message, discard=True)``
  gives fmi2Discard instead (from do_step: the step failed, the host may stop cleanly).
* A slave whose step is native C may hand it to the guard (``Block.set_step(fn, ctx)``): the guard
  then calls ``fn(ctx, t, h, msg, msg_size)`` in fmi2DoStep instead of pythonfmu's (no Python per
  step). ``fn`` reads its inputs from and writes its outputs into ``block.real`` as ``do_step``
  would, and returns 0 (done), 1 (the step failed: fmi2Discard) or 2 (fmi2Error) with its message
  written into ``msg``. ``ctx`` must live until ``Block.set_step(None)`` or fmi2FreeInstance; the
  guard clears the hook at fmi2Reset (pythonfmu then makes a new slave). Call ``set_step(None)``
  before the context goes away (e.g. before rebuilding the physics).
* Integer, Enumeration, Boolean and String variables still go through pythonfmu's
  ``get_integer``/``set_integer``/... (the guard checks range, causality and state first).
* Never raise: pythonfmu turns an exception into fmi2Fatal, which kills the instance.
* The block belongs to the instance: do not touch it after fmi2FreeInstance.

``attach`` finds the guard library at ``<resources>/../binaries/linux64/<modelIdentifier>.so`` only if
the host has loaded it already (``RTLD_NOLOAD``), asks it for the pending block
(``skifmu_guard_pending_block``), checks magic, version and n_vars, and confirms the attachment
(``skifmu_guard_confirm``); the guard refuses an instance whose slave did not confirm.

``attach`` returns None when there is no guard: at ``pythonfmu build`` time (resources is a temp dir
without binaries), or when a host loaded pythonfmu's library directly. The slave then uses its own
buffer and pythonfmu's normal get_real/set_real path.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

BLOCK_MAGIC = 0x42474B53          # b"SKGB" little-endian
BLOCK_VERSION = 2
MESSAGE_SIZE = 4096
REAL_OFFSET = 32 + MESSAGE_SIZE
ERROR_NONE, ERROR_ERROR, ERROR_DISCARD = 0, 1, 2
PENDING_SYMBOL = "skifmu_guard_pending_block"
CONFIRM_SYMBOL = "skifmu_guard_confirm"


class _Header(ctypes.Structure):
    _fields_ = [("magic", ctypes.c_uint32), ("version", ctypes.c_uint32), ("n_vars", ctypes.c_uint32),
                ("error", ctypes.c_int32), ("step", ctypes.c_void_p), ("step_ctx", ctypes.c_void_p),
                ("message", ctypes.c_char * MESSAGE_SIZE)]


assert ctypes.sizeof(_Header) == REAL_OFFSET


class Block:
    """One guard instance's shared block. ``real``: float64 view of real[] (zero copy)."""

    __slots__ = ("_header", "real", "address", "n_vars")

    def __init__(self, address: int, n_vars: int):
        self.address = address
        self.n_vars = n_vars
        self._header = _Header.from_address(address)
        arr = (ctypes.c_double * n_vars).from_address(address + REAL_OFFSET)
        self.real = np.ctypeslib.as_array(arr)

    def fail(self, message: str, discard: bool = False) -> None:
        """Make the FMI call in progress return fmi2Error (fmi2Discard if ``discard``), with
        ``message`` logged by the guard. Several calls in one FMI call are joined by newlines;
        an error wins over a discard."""
        h = self._header
        data = str(message).encode("utf-8", "replace")
        if h.error:
            data = h.message + b"\n" + data      # h.message stops at the NUL
        if len(data) > MESSAGE_SIZE - 1:
            data = data[:MESSAGE_SIZE - 1].decode("utf-8", "ignore").encode("utf-8")
        h.message = data                          # copies and NUL-terminates
        h.error = ERROR_ERROR if (h.error == ERROR_ERROR or not discard) else ERROR_DISCARD

    def set_step(self, fn: int | None, ctx: int | None = None) -> None:
        """Hand the guard a native step (the address of a C function
        ``int fn(void *ctx, double t, double h, char *msg, size_t msg_size)`` and its ``ctx``), or
        take it back (``None``): fmi2DoStep then calls the slave's ``do_step`` again."""
        h = self._header
        h.step = None                 # never a new fn with the old ctx, even for a moment
        h.step_ctx = ctx if fn else None
        h.step = fn if fn else None

    @property
    def error(self) -> int:
        """0, ERROR_ERROR or ERROR_DISCARD: what the guard will report after the current call."""
        return self._header.error

    @property
    def message(self) -> str:
        return self._header.message.decode("utf-8", "replace")

    def __repr__(self):
        return f"<guard Block at 0x{self.address:x}, {self.n_vars} variables>"


_pending_functions: dict[str, object] = {}


def guard_library_path(resources_dir: str, model_identifier: str) -> str:
    """``<resources>/../binaries/linux64/<modelIdentifier>.so``."""
    return os.path.normpath(os.path.join(os.fspath(resources_dir), os.pardir, "binaries", "linux64",
                                         model_identifier + ".so"))


def _pending_function(path: str):
    fn = _pending_functions.get(path)
    if fn is None:
        try:
            # only if the host has loaded it already (an FMU instantiated through the guard); never load
            # it ourselves. Same handle as the host's; ctypes never unloads it again.
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
        except OSError:
            return None
        try:
            fn = getattr(lib, PENDING_SYMBOL)
        except AttributeError:
            return None                            # an unguarded pythonfmu library at that path
        try:
            confirm = getattr(lib, CONFIRM_SYMBOL)
        except AttributeError:
            return None                            # a guard of another version
        fn.restype = ctypes.c_void_p
        fn.argtypes = []
        confirm.restype = ctypes.c_int
        confirm.argtypes = [ctypes.c_void_p]
        fn = (fn, confirm, lib)                    # lib: keep the CDLL alive
        _pending_functions[path] = fn
    return fn


def attach(resources_dir: str, model_identifier: str, n_vars: int) -> Block | None:
    """The guard's block for the instance being created, or None when the FMU runs unguarded.

    Call it from the slave's ``__init__`` (the guard hands out the block only during its
    fmi2Instantiate/fmi2Reset). Never raises. If the block does not fit (another layout version, or
    built for another number of variables) None is returned and the guard refuses the instance
    (fmi2Instantiate returns NULL, fmi2Reset fmi2Error, with a message).
    """
    try:
        if not resources_dir or not model_identifier:
            return None
        path = guard_library_path(resources_dir, model_identifier)
        if not os.path.isfile(path):
            return None
        fns = _pending_function(path)
        if fns is None:
            return None
        pending, confirm, _ = fns
        address = pending()
        if not address:
            return None
        h = _Header.from_address(address)
        if h.magic != BLOCK_MAGIC or h.version != BLOCK_VERSION:
            return None                                # the guard then says "did not attach"
        if h.n_vars != n_vars:
            Block(address, 0).fail(f"the guard of {model_identifier} was built for {h.n_vars} variables, "
                                   f"the Python slave has {n_vars}: rebuild the FMU")
            return None
        block = Block(address, n_vars)
        if not confirm(address):
            return None
        return block
    except Exception:           # never let pythonfmu see an exception (fmi2Fatal)
        return None
