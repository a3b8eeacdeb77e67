"""A module imported in a forked child process while this process works, its functions then
called there.

``simulate`` writes its track plot with ``ski_fmu.plots``, whose import (matplotlib, 0.35-0.5 s)
is the largest share of the command's time outside the engine. Forked before the command imports
anything heavy, a child imports the module on the machine's other core while the parent imports
the engine and simulates (a separate process: no interpreter lock shared, the engine's wall time
untouched); the parent then sends the function's name and arguments through a pipe (pickled) and
the child calls it and sends back its value or its exception. The same function draws the same
figure: the files are the same bytes as when it runs in the parent.

Where there is no fork (only Linux is used: it forks a single-threaded interpreter here), no
second CPU to run the child on, or the child is gone (its import failed, it was killed),
:meth:`ForkedModule.call` calls the function in this process instead, as without a child: the
same value, the same exception.

The child shares the machine with the parent: on a machine whose cores are all busy with other
work it takes CPU from the parent (the engine's ``wall_time_s`` grows with it) and costs its own
numpy import, 0.1 s of CPU, for little gain; on a machine with a free core it hides matplotlib's
import behind the engine.
"""
from __future__ import annotations

import importlib
import os
import pickle
import signal
import sys


class ForkedModule:
    """``module`` imported in a child forked by :meth:`start`; :meth:`call` runs its functions
    there (or here, without a child); :meth:`close` ends the child."""

    def __init__(self, module: str):
        self.module = module
        self.pid = None
        self._to_child = self._from_child = None

    def start(self) -> None:
        """Fork the child, which imports the module and waits for calls. Nothing happens off
        Linux, with a single usable CPU, or when a child runs already."""
        if (self.pid is not None or not sys.platform.startswith("linux")
                or len(os.sched_getaffinity(0)) < 2):
            return
        sys.stdout.flush()
        sys.stderr.flush()
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        pid = os.fork()
        if pid == 0:                                   # the child: never returns
            code = 1
            try:
                os.close(down_w)
                os.close(up_r)
                _serve(self.module, down_r, up_w)
                code = 0
            except BaseException:                      # noqa: BLE001 - the parent calls it again itself
                pass
            finally:
                os._exit(code)                         # no atexit handlers, no flush of the parent's buffers
        os.close(down_r)
        os.close(up_w)
        self.pid = pid
        self._to_child = os.fdopen(down_w, "wb")
        self._from_child = os.fdopen(up_r, "rb")

    def call(self, name: str, *args, **kwargs):
        """``module.name(*args, **kwargs)``: in the child if it runs, else here. Returns its value
        or raises its exception."""
        if self.pid is not None:
            try:
                pickle.dump((name, args, kwargs), self._to_child, protocol=pickle.HIGHEST_PROTOCOL)
                self._to_child.flush()
                ok, value = pickle.load(self._from_child)
            except (OSError, EOFError, pickle.PickleError):   # the child is gone: do it here
                self.close()
            else:
                if ok:
                    return value
                raise value
        return getattr(importlib.import_module(self.module), name)(*args, **kwargs)

    def close(self) -> None:
        """End the child (it exits on the closed pipe; killed if it is still busy importing) and
        reap it."""
        if self.pid is None:
            return
        for f in (self._to_child, self._from_child):
            try:
                f.close()
            except OSError:
                pass
        pid, self.pid = self.pid, None
        if os.waitpid(pid, os.WNOHANG) == (0, 0):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)


def _serve(module: str, down: int, up: int) -> None:
    """The child: import ``module``, then answer calls until the parent closes the pipe."""
    mod = importlib.import_module(module)
    with os.fdopen(down, "rb") as requests, os.fdopen(up, "wb") as replies:
        while True:
            try:
                name, args, kwargs = pickle.load(requests)
            except EOFError:
                return
            try:
                reply = (True, getattr(mod, name)(*args, **kwargs))
            except Exception as exc:                   # noqa: BLE001 - raised in the parent
                reply = (False, exc)
            try:
                data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:                          # noqa: BLE001 - an unpicklable value or exception
                return                                 # the parent sees EOF and calls it itself
            replies.write(data)
            replies.flush()
