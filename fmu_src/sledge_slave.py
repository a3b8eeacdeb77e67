"""Sledge: the paper's sledge on two segmented skis (ski_fmu.sledge, MuJoCo) as an FMI 2.0
co-simulation slave. Snow forces in, segment poses and velocities out (slope frame S).

The start state is settled on the snow exactly as the in-process engine does
(``ski_fmu.engine.start_state``, with the snow parameters), so a co-simulation at the engine's
step reproduces the engine. A doStep of h advances round(h / dt) multibody steps with the
inputs held.
"""
from __future__ import annotations

import math

import mujoco
import numba
import numpy as np
from pythonfmu import DefaultExperiment

from .base import FmuInputError, SkiFmuSlave
from .variables import sledge_variables

VARIABLES = sledge_variables()
_NAMES = {v.name: vr for vr, v in enumerate(VARIABLES)}
LOAD0 = _NAMES["ski[1].seg[0].force.x"]
POSE0 = _NAMES["ski[1].seg[0].pos.x"]
OUT0 = _NAMES["sledge.pos.x"]                  # sledge.pos(3), sledge.vel(3), track.x, track.y, speed, length


DEPTH_CHECK_STEPS = 20        # multibody steps between the divergence checks (1 ms at 5e-5 s)


@numba.njit(cache=True)
def _pack_pose(pos, quat, vel, omega, P):
    """The segment state into the pose outputs (n, 19, 13): one call instead of four copies."""
    for s in range(P.shape[0]):
        for i in range(P.shape[1]):
            for c in range(3):
                P[s, i, c] = pos[s, i, c]
                P[s, i, 7 + c] = vel[s, i, c]
                P[s, i, 10 + c] = omega[s, i, c]
            for c in range(4):
                P[s, i, 3 + c] = quat[s, i, c]


class Sledge(SkiFmuSlave):
    VARIABLES = VARIABLES
    description = ("Rigid sledge on two segmented skis (MuJoCo): snow forces in, segment poses and "
                   "velocities out, slope frame S; the reference point is the right ski's seg[10]")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=9.6, step_size=5e-5)
        self._load = self._buf[LOAD0:LOAD0 + 2 * 19 * 6].reshape(2, 19, 6)
        self._pose = self._buf[POSE0:POSE0 + 2 * 19 * 13].reshape(2, 19, 13)
        self._out = self._buf[OUT0:OUT0 + 10]
        self.mbs = None
        # views made once: a step is tens of microseconds, making a view costs a few tenths
        self._pose_z = self._pose[..., 2]
        self._steps = 0

    def initialize(self):
        from ski_fmu.engine import EngineConfig, start_state
        from ski_fmu.sledge import RunSetup, SledgeModel
        p = self.param
        setup = RunSetup(slope_deg=p("slope_deg"), edge_angle_deg=p("edge_angle_deg"),
                         heading_deg=p("heading_deg"), v0=p("v0"))
        try:
            self.mbs = SledgeModel(p("ski_left"), p("ski_right"), p("sledge"), setup, dt=p("dt"))
        except ValueError as exc:
            raise FmuInputError(f"ski_left/ski_right/sledge: {exc}") from None
        contact = self.contact_model(self.mbs.skis)
        # settled by the explicit scheme at the FMU's own step, as the engine's explicit scheme
        # does (a co-simulation couples the contact explicitly anyway)
        cfg = EngineConfig(integrator="explicit", dt=p("dt"))
        start_state(self.mbs, contact, p("heading_deg"), p("v0"), p("settle_time"), config=cfg)
        # the step with the inputs held, natively (ski_fmu/csrc/ski_engine.c, ske_step_loads)
        self._stepper = cfg.stepper(self.mbs, contact)
        self._loads = np.zeros((2 * 19, 6))
        # a segment whose base centre is deeper than the ski is thick plus half its width: the run
        # has diverged (the engine checks the edge depth against the thickness, DESIGN 5)
        self._depth_limit = np.stack([s.thickness + 0.25 * (s.width_front + s.width_rear)
                                      for s in self.mbs.skis])
        self._lowest_z = -self._depth_limit
        self._dt = self.mbs.dt          # a property reading MuJoCo's options
        self.mbs.step1()
        self._length = 0.0
        self._last_xy = self.mbs.data.xpos[self.mbs.ref_body, 0:2].copy()
        self._export()

    def _export(self):
        mbs = self.mbs
        state = mbs.segment_state()
        _pack_pose(*state, self._pose)
        vel = state[2]
        d = mbs.data
        xy = d.xpos[mbs.ref_body, 0:2]
        self._length += math.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1])
        self._last_xy[:] = xy
        v = vel[1, 10]
        o = self._out
        o[0:3] = d.subtree_com[mbs.sledge_body]
        mujoco.mj_subtreeVel(mbs.model, d)
        o[3:6] = d.subtree_linvel[mbs.sledge_body]
        o[6:8] = xy
        o[8] = math.hypot(v[0], v[1])
        o[9] = self._length

    def step(self, t, h):
        mbs = self.mbs
        n = max(1, int(round(h / self._dt)))
        # the loads are finite: the C guard refuses a non-finite value at fmi2SetReal
        self._loads[...] = self._load.reshape(2 * 19, 6)
        self._stepper.step_loads(self._loads.ctypes.data, n)
        self._export()
        # divergence: a NaN anywhere in the state reaches the reference point within a step (the
        # joints couple every body), and the travelled length keeps it, so that one number is the
        # check; the depth check (a numpy comparison, several microseconds against a coupled step
        # of a few tens) runs every DEPTH_CHECK_STEPS steps, as the engine's every check_interval
        if not math.isfinite(self._length):
            raise FmuInputError(f"the multibody state diverged (NaN) at t = {t + h:.6g} s; reduce dt")
        self._steps += n
        if self._steps >= DEPTH_CHECK_STEPS:
            self._steps = 0
            self._check_depth(t + h)

    def _check_depth(self, t):
        if (self._pose_z < self._lowest_z).any():
            over = -self._pose[..., 2] - self._depth_limit
            s_, i_ = np.unravel_index(int(np.argmax(over)), over.shape)
            raise FmuInputError(f"the simulation diverged at t = {t:.6g} s: ski[{s_ + 1}].seg[{i_}] "
                                f"is {-self._pose[s_, i_, 2] * 1e3:.1f} mm below the snow; reduce dt or "
                                "use harder snow")

    # FMU state: the MuJoCo state and the travelled length
    def get_extra_state(self):
        if self.mbs is None:
            return None
        d = self.mbs.data
        return {"time": float(d.time), "qpos": d.qpos.tolist(), "qvel": d.qvel.tolist(),
                "length": self._length, "last_xy": self._last_xy.tolist()}

    def set_extra_state(self, extra):
        if extra is None or self.mbs is None:
            return
        import mujoco
        d = self.mbs.data
        d.time = extra["time"]
        d.qpos[:] = extra["qpos"]
        d.qvel[:] = extra["qvel"]
        mujoco.mj_forward(self.mbs.model, d)
        self.mbs.step1()
        self._length = extra["length"]
        self._last_xy[:] = extra["last_xy"]
