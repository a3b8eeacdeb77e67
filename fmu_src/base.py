"""FMI plumbing shared by the ski-fmu FMUs, once (pythonfmu 0.7 slave base class).

* Variables come from :mod:`fmu_src.variables`; value reference = index in that list.
* All Real values live in one float64 buffer indexed by value reference. With the C guard
  (:mod:`fmu_src.guard`) the buffer is the guard's shared block: the host's fmi2Get/SetReal are
  served in C at memcpy speed, and the guard refuses what the FMI state machine forbids (fixed
  parameters after initialisation, outputs, non-finite or out-of-range values) with fmi2Error.
  Without the guard (pythonfmu's library loaded directly) the vectorised ``get_real`` /
  ``set_real`` below serve the same buffer.
* Errors never escape to pythonfmu (which would return fmi2Fatal and kill the instance): a
  problem in initialisation is reported through the guard as fmi2Error with its message; a
  problem in a step returns fmi2Discard with the message logged.
* ``to_xml`` adds what pythonfmu leaves out: units and display units, min/max, the enumeration
  type, ModelStructure Outputs with their dependencies and InitialUnknowns.
"""
from __future__ import annotations

import traceback
import xml.etree.ElementTree as ET

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from .model_xml import fmt as _fmt
from .model_xml import type_definitions, unit_definitions
from .variables import SNOW_PARAMETERS, Var

_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
              "parameter": Fmi2Causality.parameter}
_VARIABILITY = {"continuous": Fmi2Variability.continuous, "discrete": Fmi2Variability.discrete,
                "fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable}


class FmuInputError(Exception):
    """A parameter or input the physics refuses; its message names the variable."""


class SkiFmuSlave(Fmi2Slave):
    """Base class: subclasses set ``VARIABLES`` (a list of :class:`Var`) and implement
    ``initialize()`` (build the physics from the parameters, compute the outputs) and
    ``step(t, h)``. Outputs change in doStep only (no direct feedthrough: the contact FMU, the
    one feedthrough FMU, is native C, fmu_src/native)."""

    VARIABLES: list[Var] = []
    BUILD_INPUTS: tuple = ()
    author = "ski-fmu developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        vars_ = self.VARIABLES
        n = len(vars_)
        self._block = None
        try:
            from .guard.attach import attach
            self._block = attach(self.resources, self.modelName, n)
        except Exception:            # no guard (build time, or the plain pythonfmu library)
            self._block = None
        self._buf = self._block.real if self._block is not None else np.zeros(n)
        self._other = {}             # vr -> value of Integer/Enumeration/String variables
        self._failed = None          # message of a problem that makes the instance unusable
        self._initialized = False
        self._in_init_mode = False
        self._init_key = None
        self._idx_cache = {}
        self.vr = {}
        for vr, v in enumerate(vars_):
            self._register(vr, v)

    # ------------------------------------------------------------------ registration
    def _register(self, vr: int, v: Var):
        kw = dict(causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                  description=v.description)
        if v.is_real:
            self._buf[vr] = 0.0 if v.start is None else float(v.start)
            var = Real(v.name, getter=lambda vr=vr: float(self._buf[vr]),
                       setter=lambda x, vr=vr: self._buf.__setitem__(vr, x), **kw)
        else:
            if v.type in ("Integer", "Enumeration"):
                self._other[vr] = int(v.start)
                cls = Integer
            else:
                self._other[vr] = str(v.start)
                cls = String
            var = cls(v.name, getter=lambda vr=vr: self._other[vr],
                      setter=lambda x, vr=vr: self._set_other(vr, x), **kw)
        self.register_variable(var, nested=False)
        if var.value_reference != vr:
            raise RuntimeError(f"value reference of {v.name} is {var.value_reference}, expected {vr}")
        self.vr[v.name] = vr

    def _set_other(self, vr, value):
        self._other[vr] = value

    def param(self, name: str):
        """Current value of a parameter by name (Real from the buffer, others from their store)."""
        vr = self.vr[name]
        return float(self._buf[vr]) if self.VARIABLES[vr].is_real else self._other[vr]

    # ------------------------------------------------------------------ fast get/set (no guard)
    def _index(self, vrs):
        key = (len(vrs), vrs[0] if vrs else -1, vrs[-1] if vrs else -1)
        hit = self._idx_cache.get(key)
        if hit is not None and hit[0] == vrs:
            return hit[1]
        a = np.asarray(vrs, dtype=np.intp)
        idx = slice(int(a[0]), int(a[-1]) + 1) if len(a) > 1 and np.all(np.diff(a) == 1) else a
        if len(self._idx_cache) > 64:
            self._idx_cache.clear()
        self._idx_cache[key] = (list(vrs), idx)
        return idx

    def get_real(self, vrs):
        if self._in_init_mode:
            # initialisation mode: outputs follow from the parameters (and inputs) set so far; the
            # container reads them before it calls exitInitializationMode (FMI 2.0 sec. 4.2.4)
            self._ensure_initialized()
        return self._buf[self._index(vrs)].tolist()

    def set_real(self, vrs, values):
        self._buf[self._index(vrs)] = values

    # ------------------------------------------------------------------ lifecycle
    def enter_initialization_mode(self):
        self._in_init_mode = True
        # build the physics here, not lazily inside a getReal: heavy Python work inside pythonfmu's
        # fmi2GetReal called from the FMPy container corrupted the heap (GC crash, seen here)
        self._ensure_initialized()

    def exit_initialization_mode(self):
        self._ensure_initialized()
        self._in_init_mode = False

    def _parameter_values(self) -> tuple:
        """What builds the physics: the parameters and the BUILD_INPUTS (inputs whose value at
        initialisation sets the model up; a host may set them until exitInitializationMode)."""
        return tuple(self.param(v.name) for v in self.VARIABLES
                     if v.causality == "parameter" or v.name in self.BUILD_INPUTS)

    def _ensure_initialized(self):
        """Build the physics from the parameters (again if they changed since): errors -> fmi2Error."""
        key = self._parameter_values()
        if self._initialized and key == self._init_key:
            return
        self._initialized = False
        if self._safe(self.initialize):
            self._initialized = True
            self._init_key = key

    def do_step(self, current_time, step_size):
        if self._failed is not None:
            self.log(f"instance unusable: {self._failed}", Fmi2Status.error)
            return False
        if not self._initialized:
            return False
        ok = self._safe(lambda: self.step(current_time, step_size), discard=True)
        return bool(ok)

    def _safe(self, fn, discard: bool = False) -> bool:
        """Run fn; report a problem as fmi2Error (initialisation) or fmi2Discard (step) through the
        guard with its message, or log it when there is no guard. Never raises."""
        try:
            fn()
            return True
        except FmuInputError as exc:
            msg = str(exc)
        except ValueError as exc:          # the physics names the variable (ski, segment, quantity)
            msg = str(exc)
        except Exception:
            msg = "internal error: " + traceback.format_exc(limit=4)
        if not discard:
            self._failed = msg
        if self._block is not None:
            self._block.fail(msg, discard=discard)
        else:
            self.log(msg, Fmi2Status.error)
        return False

    def contact_model(self, skis):
        """The ContactModel of the snow parameters (``law``, ``H`` ... ``c_n``, ``n_sub``); bad
        values raise FmuInputError naming the parameter."""
        from ski_fmu.contact import LAWS, ContactModel, Snow
        law = self.param("law")
        names = {code: name for name, code in LAWS.items()}
        if law not in names:
            raise FmuInputError(f"law = {law} is not 1 (elastic) or 2 (hypoplastic)")
        try:
            snow = Snow(**{k: self.param(k) for k in SNOW_PARAMETERS})
        except ValueError as exc:
            raise FmuInputError(str(exc).replace("Snow.", "")) from None
        return ContactModel(skis, snow, law=names[law], n_sub=int(self.param("n_sub")))

    # ------------------------------------------------------------------ subclass hooks
    def initialize(self):
        raise NotImplementedError

    def step(self, t: float, h: float):
        raise NotImplementedError

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        return {"buf": self._buf.tolist(), "other": {str(k): v for k, v in self._other.items()},
                "initialized": self._initialized, "extra": self.get_extra_state()}

    def _set_fmu_state(self, state):
        self._buf[:] = state["buf"]
        self._other.update({int(k): v for k, v in state["other"].items()})
        self._initialized = state["initialized"]
        self.set_extra_state(state["extra"])

    def get_extra_state(self):
        return None

    def set_extra_state(self, extra):
        pass

    # ------------------------------------------------------------------ modelDescription.xml
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        vars_ = self.VARIABLES
        pos = list(root).index(root.find("CoSimulation")) + 1
        root.insert(pos, unit_definitions(vars_))
        td = type_definitions(vars_, fmi_version=2)
        if td is not None:
            root.insert(pos + 1, td)
        for sv in root.find("ModelVariables"):
            v = vars_[int(sv.get("valueReference"))]
            el = sv[0]
            if v.type == "Enumeration":
                el.tag = "Enumeration"
                el.set("declaredType", v.declared_type)
            if v.unit:
                el.set("unit", v.unit)
            if v.display_unit:
                el.set("displayUnit", v.display_unit)
            if v.min is not None and v.type != "String":
                el.set("min", _fmt(v.min) if v.is_real else str(int(v.min)))
            if v.max is not None and v.type != "String":
                el.set("max", _fmt(v.max) if v.is_real else str(int(v.max)))
        ms = root.find("ModelStructure")
        for child in list(ms):
            ms.remove(child)
        index = {vr: vr + 1 for vr in range(len(vars_))}
        outs = [vr for vr, v in enumerate(vars_) if v.causality == "output"]
        o = ET.SubElement(ms, "Outputs")
        for vr in outs:
            # computed in doStep only: no direct feedthrough
            ET.SubElement(o, "Unknown", {"index": str(index[vr]), "dependencies": ""})
        iu = ET.SubElement(ms, "InitialUnknowns")
        for vr in outs:
            ET.SubElement(iu, "Unknown", {"index": str(index[vr])})
        return root
