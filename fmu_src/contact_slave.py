"""SkiSnowContact: the contact model (ski_fmu.contact) as an FMI 2.0 co-simulation slave.

Thin adapter: maps the variable table onto the physics; outputs depend directly on the inputs
(feedthrough): they are valid after initialisation and whenever inputs were set.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .base import FmuInputError, SkiFmuSlave
from .variables import contact_variables

VARIABLES = contact_variables()
_NAMES = {v.name: vr for vr, v in enumerate(VARIABLES)}
POSE0 = _NAMES["ski[1].seg[0].pos.x"]          # 2 x 19 x 13 pose inputs from here
LOAD0 = _NAMES["ski[1].seg[0].force.x"]        # 2 x 19 x 6 force/torque outputs from here
DEPTH0 = _NAMES["ski[1].seg[0].depth"]         # 2 x 19 depths, then Fn, Fs, Ff per ski
TOT0 = _NAMES["ski[1].Fn"]


def _default_pose():
    """Start values of the pose inputs: two WC skis straight on their left edges, touching the snow."""
    import math

    from ski_fmu import load_ski
    from ski_fmu.geometry import straight_pose
    ski = load_ski("WC")
    p = np.zeros((2, 19, 13))
    for s, x in enumerate((-0.15, 0.15)):
        pos, quat = straight_pose(ski, 0.0, math.radians(35.0), origin=(x, 0.0))
        p[s, :, 0:3], p[s, :, 3:7] = pos, quat
    return p


class SkiSnowContact(SkiFmuSlave):
    VARIABLES = VARIABLES
    FEEDTHROUGH = True
    description = ("Ski-snow contact of Moessner et al. (Eq. 1-7): segment poses and velocities in, "
                   "snow forces and torques out, slope frame S (x across, y down the fall line, z up)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=5e-5)
        self._pose = self._buf[POSE0:POSE0 + 2 * 19 * 13].reshape(2, 19, 13)
        self._load = self._buf[LOAD0:LOAD0 + 2 * 19 * 6].reshape(2, 19, 6)
        self._depth = self._buf[DEPTH0:DEPTH0 + 2 * 19].reshape(2, 19)
        self._tot = self._buf[TOT0:TOT0 + 6].reshape(2, 3)
        self._pose[...] = _default_pose()
        self._computed_pose = np.full_like(self._pose, np.nan)
        self._warned_unconnected = False
        self.model = None

    def initialize(self):
        from ski_fmu import load_ski
        try:
            skis = [load_ski(self.param("ski_left")), load_ski(self.param("ski_right"))]
        except ValueError as exc:
            raise FmuInputError(f"ski_left/ski_right: {exc}") from None
        self.model = self.contact_model(skis)
        self._result = self.model.new_result()
        try:
            self.compute()
        except ValueError:          # the inputs may not be valid yet; exitInitializationMode reports
            self._dirty = True

    def compute(self):
        p = self._pose
        self._computed_pose[...] = p
        if not p.any():
            # every pose input exactly 0: not connected yet (FMPy's SSP master starts all
            # connectors at 0 and steps the contact before the first pose arrives): no snow forces
            self._load[...] = 0.0
            self._depth[...] = 0.0
            self._tot[...] = 0.0
            if not self._warned_unconnected:
                self._warned_unconnected = True
                self.log("all pose inputs are 0 (not connected yet?): snow forces set to 0",
                         Fmi2Status.warning)
            return
        out = self.model.evaluate_into(p[..., 0:3], p[..., 3:7], p[..., 7:10], p[..., 10:13], self._result)
        self._load[..., 0:3] = out.force
        self._load[..., 3:6] = out.torque
        self._depth[...] = out.depth
        self._tot[:, 0], self._tot[:, 1], self._tot[:, 2] = out.Fn, out.Fs, out.Ff

    def step(self, t, h):
        # outputs are computed whenever inputs change (feedthrough: on the next getReal); a step
        # only has to make sure they match the current inputs
        if not np.array_equal(self._pose, self._computed_pose):
            self.compute()
