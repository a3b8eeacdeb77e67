"""Sledge: the paper's sledge on two segmented skis (ski_fmu.sledge, MuJoCo) as an FMI 2.0
co-simulation slave. Snow forces in, segment poses and velocities out (slope frame S).

The start state is settled on the snow exactly as the in-process engine does
(``ski_fmu.engine.start_state``, with the snow parameters), so a co-simulation at the engine's
step reproduces the engine. A doStep of h advances round(h / dt) multibody steps with the
inputs held: C (``ske_cosim_step``, ski_fmu/csrc/ski_engine.c), which the guard calls directly
(``Block.set_step``), so a step costs no Python. The skier actions' inputs (``edge_angle_deg``,
``lean_m``) are read there at every step: with ``actuated = 1`` they set the servos' targets
(``ske_set_actions``, the code the engine's schedule uses), without it a change fails the step.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import DefaultExperiment

from .base import FmuInputError, SkiFmuSlave
from .variables import BUILD_INPUTS, sledge_variables

VARIABLES = sledge_variables()
_NAMES = {v.name: vr for vr, v in enumerate(VARIABLES)}
LOAD0 = _NAMES["ski[1].seg[0].force.x"]
POSE0 = _NAMES["ski[1].seg[0].pos.x"]
OUT0 = _NAMES["sledge.pos.x"]                  # sledge.pos(3), sledge.vel(3), track.x, track.y, speed, length
EDGE, LEAN = _NAMES["edge_angle_deg"], _NAMES["lean_m"]     # the skier actions' input slots


DEPTH_CHECK_STEPS = 20        # multibody steps between the divergence checks (1 ms at 5e-5 s)


class Sledge(SkiFmuSlave):
    VARIABLES = VARIABLES
    BUILD_INPUTS = BUILD_INPUTS
    description = ("Rigid sledge on two segmented skis (MuJoCo): snow forces in, segment poses and "
                   "velocities out, slope frame S; the reference point is the right ski's seg[10]; "
                   "with actuated = 1 servos follow the skier actions edge_angle_deg and lean_m")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=9.6, step_size=5e-5)
        self._load = self._buf[LOAD0:LOAD0 + 2 * 19 * 6].reshape(2, 19, 6)
        self._pose = self._buf[POSE0:POSE0 + 2 * 19 * 13].reshape(2, 19, 13)
        self._out = self._buf[OUT0:OUT0 + 10]
        self.mbs = None
        self._cosim = None

    def initialize(self):
        from ski_fmu.engine import EngineConfig, start_state
        from ski_fmu.sledge import RunSetup, SledgeModel
        if self._block is not None:
            self._block.set_step(None)   # the old step's context goes with the old physics
        self._cosim = None
        self.mbs = None                  # a failed rebuild leaves no half-built physics behind
        p = self.param
        if p("actuated") not in (0, 1):
            raise FmuInputError(f"actuated = {p('actuated')}: 0 (no servos) or 1 (skier actions)")
        edge0, actuated = p("edge_angle_deg"), p("actuated") == 1
        if not edge0 > 0.0:
            raise FmuInputError(f"edge_angle_deg = {edge0:g} deg at initialisation: the sledge is "
                                "built on its skis' left edges (> 0); a right turn follows by a "
                                "skier action (actuated = 1)")
        if not actuated and p("lean_m") != 0.0:
            raise FmuInputError(f"lean_m = {p('lean_m'):g} m needs actuated = 1 (servos)")
        setup = RunSetup(slope_deg=p("slope_deg"), edge_angle_deg=edge0,
                         heading_deg=p("heading_deg"), v0=p("v0"))
        try:
            self.mbs = SledgeModel(p("ski_left"), p("ski_right"), p("sledge"), setup, dt=p("dt"),
                                   actuated=actuated)
        except ValueError as exc:
            raise FmuInputError(f"ski_left/ski_right/sledge: {exc}") from None
        if actuated:
            # as the engine with a schedule: the centre of mass follows the edges across
            self.mbs.incline_ref_deg = p("incline_ref_deg")
            self.mbs.set_actions(edge0, p("lean_m"))
        contact = self.contact_model(self.mbs.skis)
        # settled by the explicit scheme at the FMU's own step, as the engine's explicit scheme
        # does (a co-simulation couples the contact explicitly anyway)
        cfg = EngineConfig(integrator="explicit", dt=p("dt"))
        start_state(self.mbs, contact, p("heading_deg"), p("v0"), p("settle_time"), config=cfg)
        # the step with the inputs held, natively (ski_fmu/csrc/ski_engine.c, ske_cosim_step): a
        # segment whose base centre is deeper than the ski is thick plus half its width has
        # diverged (the engine checks the edge depth against the thickness, DESIGN 5)
        self._stepper = cfg.stepper(self.mbs, contact)
        self._depth_limit = np.stack([s.thickness + 0.25 * (s.width_front + s.width_rear)
                                      for s in self.mbs.skis]).reshape(-1)
        self._cosim = self._stepper.cosim(self._load.reshape(-1), self._pose.reshape(-1), self._out,
                                          self._depth_limit, DEPTH_CHECK_STEPS)
        # the actions' inputs are read from the value buffer at every step
        self._cosim.actions(self._buf, EDGE, LEAN)
        self.mbs.step1()
        self._cosim.reset_path()
        self._cosim.export()
        if self._block is not None:
            # the guard calls the C step itself: no Python in fmi2DoStep
            self._block.set_step(self._cosim.step_address, self._cosim.address)

    def step(self, t, h):
        # without the guard (pythonfmu's library loaded directly): the same C step, from Python
        msg = self._cosim.step(t, h)
        if msg is not None:
            raise FmuInputError(msg)

    # FMU state: the MuJoCo state, the servos' targets and the travelled length
    def get_extra_state(self):
        if self.mbs is None or self._cosim is None:
            return None
        d = self.mbs.data
        return {"time": float(d.time), "qpos": d.qpos.tolist(), "qvel": d.qvel.tolist(),
                "qpos_spring": self.mbs.model.qpos_spring.tolist(), **self._cosim.path}

    def set_extra_state(self, extra):
        if extra is None or self.mbs is None:
            return
        import mujoco
        d = self.mbs.data
        d.time = extra["time"]
        d.qpos[:] = extra["qpos"]
        d.qvel[:] = extra["qvel"]
        if "qpos_spring" in extra:
            # the targets in force when the state was saved (in place: the C step holds the array)
            self.mbs.model.qpos_spring[:] = extra["qpos_spring"]
        mujoco.mj_forward(self.mbs.model, d)
        self.mbs.step1()
        self._cosim.path = extra       # the outputs come back with the value buffer
