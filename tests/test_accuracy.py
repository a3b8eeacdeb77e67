"""The C contact kernel's accuracy against the high-precision reference (tests/oracles/mp_contact.py:
the same physics at 40 digits, its derivatives by central differences at 60), per law and per
class of edging angle: sin(beta) exactly 0 (a flat base), about 1e-12, 1e-9, 1e-6, 1e-3 (a ski
rolled by that angle) and edged from 0.5 to 70 degrees (issue 33, deliverable 1).

What is compared, per segment: the force (3) and the torque about the segment origin (3) of
ContactModel.evaluate, and their directional derivatives of ContactModel.tangents along a random
pose direction (dpos, dquat) and a random velocity direction (dvel, domega). The criterion:
|C - reference| <= RTOL * scale, relative where the value is not itself near zero and absolute
otherwise, which for a vector of sub-segment contributions comes to one scale per segment:
- force: the segment's load (``segment_load``), the sizes of the forces its sub-segments add
  up: the pressure force and the normal damping, mu times that (friction) and the shear
  capacity p* e_bar L. It bounds |F| and so each |F_c| (the relative bound never binds); where
  sub-segment forces cancel, or the smooth crossings make shear or friction small (v_lat near
  0), it is still the size of the numbers the kernel works with;
- torque: the load times the segment's length l, the largest lever a sub-segment force has
  about the segment origin (|r| <= sqrt((l/2)^2 + (w/2)^2 + e^2) < l), so |tau| <= l * load;
- derivatives (``derivative_load``): the sum over the sub-segments of the norms of their force
  derivatives plus the capacities times the rates of the crossings' arguments (near |x| = 1
  the crossings' slope, and with it the derivative, goes to 0, its error does not); for the
  torque the larger of the sum of the torque derivatives' norms and l times that.
The tolerance also has COND = 10 times the change of the reference between the pose and its
ulp neighbour (every input one ulp up or down, ``ulp_neighbour``): what the inputs' own rounding
makes of the exact value, which no kernel can beat. It matters for the hypoplastic law: its
ramp's pressure falls by 80 H per metre of e_max - e_bar, so the edges' depths, which the inputs
give to ~1e-17 m, set 1e-12 of the force; and where the ramp's ends (local depths e1, e2, where
the pressure's slope jumps ninefold) lie inside a narrow depth range across the base,
min(e_bar, w sin(beta)), the derivative changes over that range, and an input ulp moves it by
~1e-15 m / range (measured: the neighbour's change reaches 0.4 RTOL scale in the hypoplastic
forces and 0.9 in their derivatives; counted, "ill-conditioned": values whose tolerance the ulps
set). The plan positions are within 3 m of the origin for the same reason: a position at
distance |p| is given to eps |p|.
Also checked: each segment's depth (relative, floor E_MIN), the ski's totals (Fn, |sum Fs|,
|sum Ff|, scale the sum of the loads) and, on the edged poses where the closed forms are
well-conditioned (ORACLE_FLATNESS), the numba oracle against the reference (ORACLE_RTOL).

What is left out, and why:
- segments barely in the snow, deepest edge 0 < e_bar < E_MIN = 0.1 mm: their load is a function
  of e_bar alone, which the inputs give only to some 1e-17 m (ulps of the edge's z), so its
  relative error is ~1e-17 m / e_bar whatever the kernel does (counted, "shallow");
- for the derivatives, segments with a sub-segment within KINK_MARGIN = 1e-9 (relative; see
  mp_contact.KINKS and RefResult.kink) of a branch boundary: the edge entering the snow, the base
  fully penetrated, e_max - e_bar = DEPTH_TOL (within 1e-15 m), a tie of the frontal maximum, the
  ramp's ends e1, e2 at the edge or the upper end, Fn clipped to 0, |x| = 1 of the smooth
  crossings, the snow factor's floor. The C tangent is the derivative of the branch its primal
  takes, decided on doubles; within round-off of a boundary that may be the other one (counted,
  "kink"). The C kernel's own switch to the flat formula (sin(beta) <= 1e-9) is not one: the
  model has no boundary there, and that is what this test checks.
The poses (``make_pose``) keep their distance from the boundaries by construction where they can
(the counts are asserted small): at sin(beta) = 0 the pose directions stay in the ski's x-z plane
(dpos_y = 0, dquat a rotation about y plus a part along q), since rolling the flat base either
way moves the lower edge, where the shear acts, from one side to the other.

Fast tier: the explicit classes (``test_the_c_kernel_is_accurate_at_sin_beta``, a few poses per
class and law) and the oracle's parity; the full survey (N_POSES poses per law, both tangent
directions, on 2 processes) is slow. A failure's table names the pose (law, index) and the
segment; one pose again, with its table:
    PYTHONPATH=$PWD python3 -c "import sys; sys.path.insert(0, 'tests'); import test_accuracy as t;
    print(t.survey_poses('hypoplastic', [1061]).table())"
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from ski_fmu import ContactModel, Snow, load_ski
from ski_fmu.geometry import quat_to_matrix

from oracles.mp_contact import (I_CAP, I_D, I_EB, I_FNRAW, I_FP, I_SB, I_U1, I_U2, I_ULO, I_W,
                                I_XF, I_XS, Reference)
from oracles.numba_contact import Oracle

SNOW = Snow.paper_units(0.40, 140.0)
RTOL = 1e-11            # issue 33: relative error of forces, torques and their derivatives
E_MIN = 1e-4            # m: segments whose deepest edge is shallower are not compared (docstring)
KINK_MARGIN = 1e-9      # relative distance from a branch boundary below which no derivative is compared
COND = 10               # times the reference's change at the inputs' ulp neighbour: added to the tolerance
ORACLE_RTOL = 1e-12     # the reference against the numba oracle where both are well-conditioned:
ORACLE_FLATNESS = 0.1   # edged, every sub-segment in the snow with w sin(beta) >= this * e_bar and
                        # e_bar, u_lo this much (relative) from the ramp's ends
N_POSES = 2000          # per law, the slow survey
SEED = 20260433
LAWS = ("elastic", "hypoplastic")
FLAT_CLASSES = ("0", "1e-12", "1e-9", "1e-6", "1e-3")
CLASSES = FLAT_CLASSES + ("edged",)
# the models: one ski each, few sub-segments (the reference costs ~5 ms an evaluation for 38)
SETUPS = {
    "WC/2": (("WC",), 2, {}),
    "XT/1": (("XT",), 1, {}),
    "WC/2 forms": (("WC",), 2, {"forms": ("centroid", "shear_mid"), "snow_gradient": 0.3,
                                "snow_y0": 20.0, "hardness_step": (0.3, 25.0)}),
}
SETUP_WEIGHTS = (0.45, 0.4, 0.15)
# what is compared (the report's columns; "oracle": the numba oracle against the reference on
# the edged poses, in units of ORACLE_RTOL)
KINDS = ("force", "torque", "d force", "d torque", "depth", "totals", "oracle")


# ----------------------------------------------------------------------------- poses

def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _axis_quat(axis, angle):
    q = [math.cos(angle / 2), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(angle / 2)
    return tuple(q)


def pose_spec(law, index):
    """(setup name, class, rng) of pose ``index`` of ``law``: deterministic, the same whichever
    process makes it. A third of the poses near flat (the five classes in turn), the rest edged."""
    rng = np.random.default_rng([SEED, LAWS.index(law), index])
    cls = CLASSES[index % 15] if index % 15 < 5 else "edged"
    setup = list(SETUPS)[rng.choice(len(SETUPS), p=SETUP_WEIGHTS)]
    return setup, cls, rng


def make_pose(rng, ski, cls):
    """A pose of one ski of class ``cls`` and two directions: ((pos, quat, vel, omega), pose
    direction (dpos, dquat), velocity direction (dvel, domega)), arrays of shape (1, 19, .).

    The ski is a chain of segments heading psi, pitched and bent in its own x-z plane, rolled
    by beta_i about its x_s (class "0": not at all, psi = 0 or pi, so that y_s = (0, +-1, 0) and
    every z of the cross direction is exactly 0; the near-flat classes: sign * c * (1..3) with
    a little torsion; "edged": 0.5 to 70 degrees log-uniform, torsion up to 10 % of it), its
    lower edge at a depth of 0.2-5 mm (near flat) or -1..10 mm (edged; a fifth of them 1-4 cm:
    the whole width in) at a random segment, the depth falling or rising along the ski by up to
    30 % (front deeper than tail: the hypoplastic unloading ramp), some segments lifted out of
    the snow; velocities carving or skidding, slow enough in part for the smooth crossings
    (|x| < 1) and fast in part (|x| > 1), penetration rates that clip Fn in part; quaternions
    off unit length by up to 1e-3 (the kernel normalises them)."""
    n = 19
    flat0 = cls == "0"
    psi = rng.choice([0.0, math.pi]) if flat0 else rng.uniform(-math.pi, math.pi)
    qz = (1.0, 0.0, 0.0, 0.0) if psi == 0.0 else ((0.0, 0.0, 0.0, 1.0) if flat0 else _axis_quat(2, psi))
    if flat0:
        beta = np.zeros(n)
    elif cls == "edged":
        b0 = math.exp(rng.uniform(math.log(math.radians(0.5)), math.log(math.radians(70.0))))
        beta = rng.choice([-1.0, 1.0]) * b0 * (1.0 + np.cumsum(rng.normal(0.0, 0.02, n)).clip(-0.1, 0.1))
    else:
        c = float(cls) * (1.0 if rng.random() < 0.25 else rng.uniform(1.0, 3.0))
        beta = rng.choice([-1.0, 1.0]) * c * (1.0 + rng.uniform(-0.2, 0.2, n))
    # pitch: the depth falls or rises along the ski by up to 30 % of the edge depth (front
    # deeper than tail: the hypoplastic unloading ramp), plus a random bend in the x-z plane
    if cls == "edged":
        e0 = rng.uniform(0.01, 0.04) if rng.random() < 0.2 else rng.uniform(-0.001, 0.01)
    else:
        e0 = rng.uniform(2e-4, 5e-3)
    bend = math.radians(rng.choice([0.0, 0.02, 0.1, 0.5]))
    theta = rng.uniform(-0.3, 0.3) * max(e0, 1e-3) / ski.length.sum() \
        + np.cumsum(rng.normal(0.0, bend, n))
    # a carving arc (yaw about z_s) for the edged poses only: near flat it would let the cross
    # direction's z change sign between segments
    yaw = psi + (np.cumsum(rng.normal(0.0, math.radians(rng.choice([0.0, 0.5, 2.0])), n))
                 if cls == "edged" else np.zeros(n))
    quat = np.array([_qmul(_qmul(qz if cls != "edged" else _axis_quat(2, yaw[i]),
                                 _axis_quat(1, theta[i])), _axis_quat(0, beta[i]))
                     for i in range(n)])
    if flat0:                               # the zeros exact (a rotation about y, then z by pi)
        zero = [1, 3] if psi == 0.0 else [0, 2]
        quat[:, zero] = 0.0
    R = quat_to_matrix(quat)
    pos = np.zeros((n, 3))
    p = np.array([rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), 0.0])
    for i in range(n):
        if i:
            p = p - R[i - 1, :, 0] * ski.length[i - 1] / 2 - R[i, :, 0] * ski.length[i] / 2
        pos[i] = p
    # depth: the lower edge of segment k at e0
    half = 0.25 * (ski.width_front + ski.width_rear)
    low = pos[:, 2] - half * np.abs(R[:, 2, 1])
    pos[:, 2] -= low[rng.integers(n)] + e0
    if rng.random() < 0.3:
        lifted = rng.random(n) < 0.3
        pos[lifted, 2] += rng.uniform(0.0, 0.03, lifted.sum())
    # velocities
    x_axis, y_axis = R[:, :, 0], R[:, :, 1]
    speed = rng.choice([0.0, 0.004, 0.02, rng.uniform(1.0, 20.0)])
    lat = rng.uniform(-1.0, 1.0) if rng.random() < 0.3 else rng.normal(0.0, 0.02)
    vel = speed * x_axis + lat * y_axis + rng.normal(0.0, 0.005, (n, 3))
    vel[:, 2] += rng.normal(0.0, 0.3 if rng.random() < 0.3 else 0.03)
    omega = rng.normal(0.0, 0.3, (n, 3))
    quat *= 1.0 + rng.uniform(-1e-3, 1e-3, (n, 1))
    # directions; at sin(beta) = 0 in the x-z plane: dpos_y = 0, dquat = a d/dtheta q + b q
    dpos = rng.normal(size=(n, 3))
    if flat0:
        dpos[:, 1] = 0.0
        qw, qx, qy, qz_ = quat.T
        dtheta = np.column_stack([-qy, -qz_, qw, qx])           # q (x) (0, 0, 1, 0): about y
        dquat = rng.normal(size=(n, 1)) * dtheta + rng.normal(size=(n, 1)) * quat
    else:
        dquat = rng.normal(size=(n, 4))
    pose = tuple(a[None] for a in (pos, quat, vel, omega))
    return pose, (dpos[None], dquat[None]), (rng.normal(size=(1, n, 3)), rng.normal(size=(1, n, 3)))


# ----------------------------------------------------------------------------- comparison

class Survey:
    """The largest error / (RTOL * scale) per (law, class, kind) with where it is, and counts
    per (law, class): poses, segments compared / in the snow, left out (shallow, kink), and what
    the poses exercised (flat-formula sub-segments of the C kernel, whole width, unloading, the
    ramp, Fn clipped, crossings inside |x| < 1)."""

    COUNTS = ("poses", "segments", "in snow", "compared", "shallow", "kink", "ill-conditioned",
              "whole width",
              "partial", "unloading", "ramp", "Fn clipped", "|x_s|<1", "|x_f|<1", "C flat")

    def __init__(self):
        self.worst = {}
        self.counts = {}

    def add(self, law, cls, kind, ratio, where):
        key = (law, cls, kind)
        if ratio > self.worst.get(key, (-1.0, None))[0]:
            self.worst[key] = (float(ratio), where)

    def count(self, law, cls, name, n):
        c = self.counts.setdefault((law, cls), dict.fromkeys(self.COUNTS, 0))
        c[name] += int(n)

    def merge(self, other):
        for (law, cls, kind), (ratio, where) in other.worst.items():
            self.add(law, cls, kind, ratio, where)
        for key, c in other.counts.items():
            for name, n in c.items():
                self.count(*key, name, n)
        return self

    def failures(self):
        return {k: v for k, v in self.worst.items() if v[0] > 1.0}

    def table(self):
        """One line per law and class: the largest error in units of RTOL * scale per kind."""
        head = f"{'law':12s}{'sin beta':>9s}" + "".join(f"{k:>11s}" for k in KINDS)
        lines = [f"errors / ({RTOL:g} * scale); > 1 fails", head]
        for law in LAWS:
            for cls in CLASSES:
                if (law, cls) not in self.counts:
                    continue
                cells = [self.worst.get((law, cls, k), (0.0, None))[0] for k in KINDS]
                lines.append(f"{law:12s}{cls:>9s}" + "".join(f"{v:11.3g}" for v in cells))
        lines.append("worst (ratio, where: pose, setup, segment, component, sin beta, e_bar max):")
        for (law, cls, kind), (ratio, where) in sorted(self.failures().items(),
                                                        key=lambda kv: -kv[1][0]):
            lines.append(f"  {law} {cls} {kind}: {ratio:.3g} at {where}")
        lines.append("counts: " + "; ".join(f"{law} {cls} " + ", ".join(
            f"{k} {v}" for k, v in c.items()) for (law, cls), c in sorted(self.counts.items())))
        return "\n".join(lines)


_MODELS = {}


def _model(setup, law):
    """(ContactModel, Reference, ski, segment lengths, Oracle) of a setup and law, made once per
    process."""
    key = (setup, law)
    if key not in _MODELS:
        names, n_sub, opts = SETUPS[setup]
        skis = [load_ski(s) for s in names]
        model = ContactModel(skis, SNOW, law=law, n_sub=n_sub, **opts)
        _MODELS[key] = (model, Reference(model), skis[0], skis[0].length, Oracle(model))
    return _MODELS[key]


def segment_load(info, mu):
    """Per segment (19,), the sizes of the forces its sub-segments add up: the pressure force
    and the normal damping (|F_p| + |F_p - F_n|; the normal force is their difference), the
    friction capacity mu times that, and the shear capacity p* e_bar L (what the smooth
    crossing multiplies: near v_lat = 0 the shear itself is small, its error that of v_lat
    times the capacity's slope)."""
    ins = info[..., I_EB] > 0
    fp, fn = info[..., I_FP], info[..., I_FNRAW]
    normal = np.where(ins, np.abs(fp) + np.abs(fp - fn), 0.0)
    return ((1.0 + mu) * normal + np.where(ins, info[..., I_CAP], 0.0)).sum(-1)


def derivative_load(info, dsub, dinfo, mu):
    """Per segment (19,), the sizes of the derivatives its sub-segments add up: the norms of
    their force derivatives and the capacities times the rates of the smooth crossings'
    arguments, 1.5 (p* e_bar L |dx_s| + mu F_n |dx_f|) (1.5 the crossings' largest slope: near
    |x| = 1 the slope, and with it the derivative, goes to 0 while its error stays that of x --
    relative positions of segments ~50 m from the origin, and velocities of 20 m/s, are given
    to some 1e-15 m and m/s, and x is v / v*, v / v_mu)."""
    ins = info[..., I_EB] > 0
    fn = np.maximum(info[..., I_FNRAW], 0.0)
    cross = np.where(ins, info[..., I_CAP] * np.abs(dinfo[..., I_XS])
                     + mu * fn * np.abs(dinfo[..., I_XF]), 0.0)
    return (np.linalg.norm(dsub[..., :3], axis=-1) + 1.5 * np.nan_to_num(cross)).sum(-1)


def ulp_neighbour(pose, rng, flat):
    """The pose with every input moved by one ulp up or down at random; zeros stay 0, and for
    a ``flat`` pose (sin(beta) exactly 0) the y of the positions stay as they are: across the
    flat base's plane the model is discontinuous (the lower edge, where the shear acts, changes
    sides), so its conditioning is taken within the plane."""
    out = tuple(a * (1.0 + rng.choice([-1.0, 1.0], a.shape) * 2.0 ** -52) for a in pose)
    if flat:
        out[0][..., 1] = pose[0][..., 1]
    return out


def _ratios(c, r, scale, r_ulp=None):
    """|c - r| / (RTOL scale + COND |r_ulp - r|): r_ulp the reference at the ulp neighbour"""
    tol = RTOL * scale if r_ulp is None else RTOL * scale + COND * np.abs(r_ulp - r)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.abs(c - r) / tol
    return np.where(np.abs(c - r) == 0.0, 0.0, q)


def _ill(scale, r, r_ulp, mask):
    """How many values of the segments in ``mask`` have a tolerance set by the inputs' ulps."""
    return int((mask[:, None] & (COND * np.abs(r_ulp - r) > RTOL * scale)).sum())


def check_pose(survey, law, index, tangents=True):
    """Compare the C kernel with the reference at pose ``index`` of ``law`` into ``survey``."""
    setup, cls, rng = pose_spec(law, index)
    model, ref, ski, lengths, oracle = _model(setup, law)
    pose, dpose, dvel = make_pose(rng, ski, cls)
    res = model.evaluate(*pose)
    r = ref.evaluate(*pose)
    pose_u = ulp_neighbour(pose, np.random.default_rng([SEED, 7, LAWS.index(law), index]),
                           cls == "0")
    ru = ref.evaluate(*pose_u)
    info = r.info[0]                                 # (19, n_sub, N_INFO)
    eb, sb, w, D = info[..., I_EB], info[..., I_SB], info[..., I_W], info[..., I_D]
    ins = eb > 0
    load = segment_load(info, model.mu)
    deep = eb.max(-1)
    shallow = (deep > 0) & (deep < E_MIN)
    kinked = (r.kink[0].min(axis=-1) < KINK_MARGIN).any(-1)
    survey.count(law, cls, "poses", 1)
    survey.count(law, cls, "segments", 19)
    survey.count(law, cls, "in snow", (deep > 0).sum())
    survey.count(law, cls, "compared", (~shallow).sum())
    survey.count(law, cls, "shallow", shallow.sum())
    survey.count(law, cls, "kink", (kinked & ~shallow).sum())
    survey.count(law, cls, "whole width", (ins & (eb > w * sb)).sum())
    survey.count(law, cls, "partial", (ins & (eb < w * sb)).sum())
    survey.count(law, cls, "unloading", (ins & (D > 0)).sum())
    # the ramp e1 < e <= e2 somewhere across the width
    survey.count(law, cls, "ramp", (ins & (D > 0) & (eb > info[..., I_U1])
                                    & (info[..., I_ULO] < info[..., I_U2])).sum())
    survey.count(law, cls, "Fn clipped", (ins & (info[..., I_FNRAW] < 0)).sum())
    survey.count(law, cls, "|x_s|<1", (ins & (np.abs(info[..., I_XS]) < 1)).sum())
    survey.count(law, cls, "|x_f|<1", (ins & (info[..., I_FNRAW] > 0)
                                       & (np.abs(info[..., I_XF]) < 1)).sum())
    survey.count(law, cls, "C flat", (ins & (sb <= 1e-9)).sum())

    def where(i, c):
        return (index, setup, int(i), int(c), f"{sb[i].min():.3g}", f"{deep[i]:.3g}")

    def report(kind, ratios, mask):
        """ratios (19, m) of the segments in ``mask``"""
        q = np.where(mask[:, None], ratios, 0.0)
        i, c = np.unravel_index(int(np.argmax(q)), q.shape)
        survey.add(law, cls, kind, q[i, c], where(i, c))

    ok = ~shallow
    for kind, c, a, b, scale in (("force", res.force, r.force, ru.force, load[:, None]),
                                 ("torque", res.torque, r.torque, ru.torque,
                                  (load * lengths)[:, None])):
        report(kind, _ratios(c[0], a[0], scale, b[0]), ok)
        survey.count(law, cls, "ill-conditioned", _ill(scale, a[0], b[0], ok))
    report("depth", _ratios(res.depth[0][:, None], r.depth[0][:, None],
                            np.maximum(r.depth[0], E_MIN)[:, None]), ok)
    if not shallow.any():
        tot = _ratios(res._tot[0], r.totals[0], load.sum(), ru.totals[0])
        survey.add(law, cls, "totals", tot.max(), (index, setup, "totals", int(np.argmax(tot))))
    if cls == "edged":                              # sin(beta) > 7e-3 everywhere
        # where the closed forms are well-conditioned: on a trapezoid (the whole width in) they
        # cancel by e_bar / (w sin(beta)), the centre of pressure by its square; the ramp's
        # expanded G, M by (u / (u - u1))^2 near its lower end u1 (k: e_bar, u_lo against u1, u2)
        closed_ok = (~ins | ((w * sb >= ORACLE_FLATNESS * eb)
                             & (r.kink[0][..., 4:8].min(-1) >= ORACLE_FLATNESS))).all(-1)
        _, o = oracle.evaluate(*pose)
        q = np.maximum(_ratios(o.force[0], r.force[0], load[:, None]).max(-1),
                       _ratios(o.torque[0], r.torque[0], (load * lengths)[:, None]).max(-1))
        q = np.where(ok & closed_ok, q * (RTOL / ORACLE_RTOL), 0.0)
        survey.add(law, cls, "oracle", q.max(), where(int(np.argmax(q)), 0))
    if not tangents:
        return
    _, derivs = model.tangents(*pose, [(dpose[0], dpose[1], None, None),
                                       (None, None, dvel[0], dvel[1])])
    dirs = [(dpose[0], dpose[1], None, None), (None, None, dvel[0], dvel[1])]
    for d, dr, dru in zip(derivs, ref.derivatives(*pose, dirs), ref.derivatives(*pose_u, dirs)):
        dload = derivative_load(info, dr.sub[0], dr.info[0], model.mu)
        dtq = np.maximum(np.linalg.norm(dr.sub[0][..., 3:6], axis=-1).sum(-1), lengths * dload)
        okd = ~kinked
        for kind, c, a, b, scale in (("d force", d.force, dr.force, dru.force, dload[:, None]),
                                     ("d torque", d.torque, dr.torque, dru.torque,
                                      dtq[:, None])):
            report(kind, _ratios(c[0], a[0], scale, b[0]), okd)
            survey.count(law, cls, "ill-conditioned", _ill(scale, a[0], b[0], okd))


def survey_poses(law, indices, tangents=True):
    s = Survey()
    for index in indices:
        check_pose(s, law, index, tangents)
    return s


def _survey_job(args):
    return survey_poses(*args)


def parallel_survey(jobs, workers=2):
    """Surveys of (law, indices) jobs on ``workers`` processes, merged."""
    out = Survey()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for s in pool.map(_survey_job, jobs):
            out.merge(s)
    return out


def class_indices(cls, n, start=0):
    """The first n pose indices (from ``start`` on) of class ``cls``."""
    k = CLASSES.index(cls)
    if cls == "edged":
        base = [i for i in range(15) if i >= 5]
        return [15 * (m // 10) + base[m % 10] for m in range(start, start + n)]
    return [15 * m + k for m in range(start, start + n)]


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("cls", CLASSES)
def test_the_c_kernel_is_accurate_at_sin_beta(cls, law):
    """A few poses of one class: force, torque, depth, totals and the two directions'
    derivatives within RTOL of the reference (the fast tier's check of every class)."""
    s = survey_poses(law, class_indices(cls, 6 if cls != "edged" else 12))
    c = s.counts[(law, cls)]
    assert c["in snow"] > 5 * c["poses"]
    assert c["shallow"] + c["kink"] <= 0.1 * c["in snow"]
    assert s.failures() == {}, "\n" + s.table()


@pytest.mark.slow
def test_the_c_kernel_is_accurate_on_2000_poses_per_law():
    """The survey: N_POSES poses per law, a third of them near flat, with both tangent
    directions, on two processes; the table per class is printed (pytest -s) and is the
    assertion's message."""
    t0 = time.perf_counter()
    chunks = 8
    jobs = [(law, list(range(k, N_POSES, chunks))) for law in LAWS for k in range(chunks)]
    s = parallel_survey(jobs, workers=min(2, os.cpu_count() or 1))
    elapsed = time.perf_counter() - t0
    print(f"\n{2 * N_POSES} poses in {elapsed:.1f} s\n" + s.table())
    for law in LAWS:
        total = {k: sum(s.counts[(law, c)][k] for c in CLASSES) for k in Survey.COUNTS}
        assert total["poses"] == N_POSES
        assert sum(s.counts[(law, c)]["poses"] for c in FLAT_CLASSES) >= N_POSES // 3
        # the poses exercise what they should, and little is left out
        assert total["whole width"] > 0 and total["partial"] > 0 and total["Fn clipped"] > 0
        assert total["|x_s|<1"] > 0 and total["|x_f|<1"] > 0 and total["C flat"] > 0
        assert (total["ramp"] > 0) == (law == "hypoplastic")
        assert total["shallow"] + total["kink"] < 0.05 * total["in snow"]
        # values whose tolerance the inputs' ulps set (COND): few
        assert total["ill-conditioned"] < 0.01 * 6 * total["compared"]
    assert s.failures() == {}, "\n" + s.table()


def test_the_reference_matches_the_numba_oracle_where_both_are_well_conditioned():
    """Edged poses (sin(beta) > 7e-3), segments whose closed forms are well-conditioned (w
    sin(beta) >= ORACLE_FLATNESS e_bar, the ramp's ends ORACLE_FLATNESS away): the reference
    and the numba oracle agree to round-off (ORACLE_RTOL of the load): the reference computes
    the oracle's model."""
    s = Survey()
    for law in LAWS:
        for index in class_indices("edged", 20):
            check_pose(s, law, index, tangents=False)
    worst = max(s.worst[(law, "edged", "oracle")][0] for law in LAWS)
    print(f"\nreference vs numba oracle: largest difference {worst * ORACLE_RTOL:.3g} of the load")
    assert worst <= 1.0, s.table()


def test_the_two_arithmetic_backends_agree():
    """gmpy2 and mpmath (40 digits each) give the same reference to far below RTOL."""
    pytest.importorskip("gmpy2")
    law = "hypoplastic"
    for index in (0, 1, 3, 7):
        setup, cls, rng = pose_spec(law, index)
        model, ref, ski = _model(setup, law)[:3]
        pose, _, _ = make_pose(rng, ski, cls)
        a, b = ref.evaluate(*pose), Reference(model, "mpmath").evaluate(*pose)
        assert ref.bk.name == "gmpy2"
        scale = np.abs(a.seg).max()
        assert np.abs(a.seg - b.seg).max() <= 1e-15 * scale
