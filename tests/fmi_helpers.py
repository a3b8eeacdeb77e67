"""Helpers for driving FMUs with FMPy's FMU2Slave in tests: a recording logger, status codes."""
from fmpy import calloc, free
from fmpy import fmi2
from fmpy.fmi1 import FMICallException

OK = 0


class Log:
    """FMI logger callback that records (status, category, message)."""

    last = None

    def __init__(self):
        Log.last = self
        self.records = []
        self.callbacks = fmi2.fmi2CallbackFunctions()
        self.callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(free)

    def _log(self, env, instance, status, category, message):
        self.records.append((status, category.decode() if category else None, message.decode()))

    def messages(self, status=None):
        return [m for s, _, m in self.records if status is None or s == status]

    def clear(self):
        self.records.clear()


def status_of(call, *args):
    try:
        call(*args)
    except FMICallException as e:
        return e.status
    return OK


def to_step_mode(s):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
