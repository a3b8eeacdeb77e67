"""The in-process engine: fixed-step coupling of the MuJoCo sledge and the contact model.

One step (explicit coupling, DESIGN 5)::

    mj_step1   kinematics of the current state
    contact    ContactModel.evaluate(segment poses and velocities)   -> forces, torques in S
    mj_step2   dynamics with the snow forces applied, integrate by dt

Start (DESIGN 5): the skis are carved to Howe's shape, lowered onto the snow and *settled*
under the snow-normal component of gravity with the sledge at rest (``settle_time``), so that
the run starts at the static penetration without a start-up bounce; then the reference point
(the right ski's seg[10]) is put at the origin and the whole sledge is given the speed v0 along
the start heading psi = phi. The run ends at the track length s of the run file (the predicted
running time is the time at which the reference point has travelled s) or at a time limit.

A run that diverges (NaN, a segment deeper in the snow than the ski is thick, energy growth)
raises :class:`SimulationError` with a one-line message.
"""
from __future__ import annotations

import math
import sys
import time as _time
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from .contact import ContactModel, Snow
from .effects import AIR_DENSITY, Effects
from .runs import Run, load_run
from .sledge import DEFAULT_DT, DEFAULT_INTEGRATOR, REFERENCE_SEGMENT, RunSetup, SledgeModel, load_sledge
from .ski import N_SEGMENTS

RIGHT = 1                    # array index of the right (outside) ski, ski[2]
# s, settling time with the extra_mass effect: the default 0.3 s suits the shipped sledge (WC:
# normal force at t = 0 within 1.1 % of the weight) but not another mass (WC + 20 kg: -5.0 %;
# the bounce's phase, not its decay); at 0.8 s WC with -20 .. +50 kg was within 0.1 %
EXTRA_MASS_SETTLE_TIME = 0.8


class SimulationError(RuntimeError):
    """A simulation that diverged or cannot run; the message is one line for the user."""


@dataclass(frozen=True)
class EngineConfig:
    """Numerical settings of a run. The defaults are the converged ones (see README, ``ski-fmu
    bench convergence``); tests use coarser ones where they say so."""

    dt: float = DEFAULT_DT                 # s, MuJoCo step = coupling step
    integrator: str = DEFAULT_INTEGRATOR
    n_sub: int = 16                        # sub-segments per segment (paper: 16)
    record_interval: float = 0.01          # s between recorded samples
    check_interval: float = 1e-3           # s between divergence / stop checks
    settle_time: float = 0.3               # s of settling before t = 0
    time_limit_factor: float = 2.0         # stop at this multiple of the run's T if s is not reached
    energy_check: bool = True

    def __post_init__(self):
        if not (0 < self.dt < 0.01):
            raise ValueError(f"dt must be in (0, 0.01) s, got {self.dt!r}")
        if self.record_interval < self.dt or self.check_interval < self.dt:
            raise ValueError("record_interval and check_interval must not be below dt")


@dataclass
class SimResult:
    """Recorded time series of a run (slope frame S, SI units), sampled every record_interval.

    t (n,); ref (n, 2) reference point x, y; sledge_pos (n, 3) sledge centre of mass;
    speed (n,) of the reference point; heading (n,) deg of the reference segment's x_s;
    attack (n,) deg, skid (attack) angle of the reference segment: angle from its x_s to its
    velocity, in the snow plane; depth (n, 2, 19) m; force (n, 2, 19, 3) N; Fn, Fs, Ff (n, 2) N;
    capacity (n, 2) N, the shear the edges could hold, sum of p* e_bar L over the sub-segments
    (Eq. 6 at full crossing, with the local p* where the snow varies); roll (n,) deg, sledge roll
    about its forward axis relative to the start; energy (n,) J.
    """

    run: str
    law: str
    snow: Snow
    v0: float
    heading_deg: float
    config: EngineConfig
    t: np.ndarray
    ref: np.ndarray
    sledge_pos: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    attack: np.ndarray
    depth: np.ndarray
    force: np.ndarray
    Fn: np.ndarray
    Fs: np.ndarray
    Ff: np.ndarray
    capacity: np.ndarray
    roll: np.ndarray
    energy: np.ndarray
    track_length: float              # m travelled by the reference point
    run_time: float                  # s, time at which the track length was reached (or stopped)
    reached_length: bool
    target_length: float
    wall_time: float
    extra: dict = field(default_factory=dict)

    @property
    def final_speed(self) -> float:
        return float(self.speed[-1])

    def track(self) -> np.ndarray:
        """(n, 3) rows [t, x, y] of the reference point."""
        return np.column_stack([self.t, self.ref])

    def to_json(self) -> dict:
        """The ``simulate`` JSON of DESIGN 9 (and more)."""
        sn = self.snow
        return {
            "run": self.run, "law": self.law, "v0_m_s": self.v0, "heading_deg": self.heading_deg,
            "snow": {"H_N_mm3": sn.H / 1e9, "p_star_kPa": sn.p_star / 1e3, "mu": sn.mu,
                     "v_star_m_s": sn.v_star, "c_n_Pa_s_m": sn.c_n, "e1_ratio": sn.e1_ratio,
                     "e2_ratio": sn.e2_ratio},
            "dt_s": self.config.dt, "integrator": self.config.integrator, "n_sub": self.config.n_sub,
            "track_length_m": self.track_length, "run_time_s": self.run_time,
            "reached_track_length": self.reached_length, "target_track_length_m": self.target_length,
            "final_speed_m_s": self.final_speed,
            "max_attack_angle_deg": float(np.max(np.abs(self.attack))),
            "max_roll_deg": float(np.max(np.abs(self.roll))),
            "min_inside_ski_Fn_N": float(self.Fn[len(self.Fn) // 20:, 0].min()),
            "wall_time_s": self.wall_time,
            "track": self.track().round(5).tolist(),
            **self.extra,
        }


def _progress(total: float, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=round(total, 2), desc=desc, unit="s sim", file=sys.stderr, leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}<{remaining}]")


def _attack_deg(vel_ref, x_axis) -> float:
    """Angle (deg) from the segment's x_s (projected on the snow) to its velocity, in the plane."""
    vx, vy = vel_ref[0], vel_ref[1]
    ax, ay = x_axis[0], x_axis[1]
    return math.degrees(math.atan2(ax * vy - ay * vx, ax * vx + ay * vy))


def coupled_step(mbs: SledgeModel, contact: ContactModel, result, hook=None):
    """One explicit coupling step from the kinematics last computed: contact forces of the current
    state, mj_step2 with them applied, then mj_step1 so that the kinematics (and what is recorded)
    belong to the new time. Returns the contact result of the state the step started from.

    ``hook`` (optional, e.g. :class:`EffectHook`): ``hook.before_contact(state)`` gets the segment
    state before the contact evaluation, ``hook.after_forces()`` runs after the snow forces are
    applied and before mj_step2 (to add forces of its own). Without it the step is unchanged."""
    state = mbs.segment_state()
    if hook is not None:
        hook.before_contact(state)
    out = contact.evaluate_into(*state, result)
    mbs.apply_forces(out.force, out.torque)
    if hook is not None:
        hook.after_forces()
    mbs.step2()
    mbs.step1()
    return out


@numba.njit(cache=True)
def _drag_kernel(cvel, subtree_com, xipos, xfrc, body, root, k_drag, add):
    """Air drag -k |v| v (k = rho CdA / 2) at the centre of mass of ``body``, v its velocity
    (cvel: angular, linear at the root's subtree CoM); added to (``add``) or set as its
    xfrc_applied force (torque about the CoM: none)."""
    wx, wy, wz = cvel[body, 0], cvel[body, 1], cvel[body, 2]
    rx = xipos[body, 0] - subtree_com[root, 0]
    ry = xipos[body, 1] - subtree_com[root, 1]
    rz = xipos[body, 2] - subtree_com[root, 2]
    vx = cvel[body, 3] + wy * rz - wz * ry
    vy = cvel[body, 4] + wz * rx - wx * rz
    vz = cvel[body, 5] + wx * ry - wy * rx
    c = -k_drag * math.sqrt(vx * vx + vy * vy + vz * vz)
    if add:
        xfrc[body, 0] += c * vx
        xfrc[body, 1] += c * vy
        xfrc[body, 2] += c * vz
    else:
        for i in range(6):
            xfrc[body, i] = 0.0
        xfrc[body, 0] = c * vx
        xfrc[body, 1] = c * vy
        xfrc[body, 2] = c * vz


class EffectHook:
    """The per-step part of the effects (ski_fmu.effects) for :func:`coupled_step`: speed
    friction (mu = mu0 + dmu_dv v of the reference point, written into the contact model's
    parameters before each evaluation) and air drag (on the sledge body's centre of mass, after
    the snow forces are applied). The other effects change the model set-up (``build_models``)."""

    def __init__(self, mbs: SledgeModel, contact: ContactModel, effects: Effects):
        self.mbs, self.contact = mbs, contact
        self.mu0 = contact.snow.mu
        self.k_mu = float(effects.speed_friction)
        self.k_drag = 0.5 * AIR_DENSITY * float(effects.air_drag)
        b = mbs.sledge_body
        # apply_forces writes xfrc_applied of the segment bodies only: if the sledge body is not
        # among them nobody else writes its row, and the drag is set (adding would accumulate)
        self._add = bool(np.any(mbs._body == b))
        d = mbs.data
        self._args = (d.cvel, d.subtree_com, d.xipos, d.xfrc_applied, b,
                      int(mbs.model.body_rootid[b]), self.k_drag, self._add)

    @property
    def active(self) -> bool:
        return self.k_mu != 0.0 or self.k_drag != 0.0

    def before_contact(self, state):
        if self.k_mu != 0.0:
            v = state[2][RIGHT, REFERENCE_SEGMENT]
            mu = self.mu0 + self.k_mu * math.hypot(v[0], v[1])
            self.contact.set_mu(mu if mu > 0.0 else 0.0)

    def after_forces(self):
        if self.k_drag != 0.0:
            _drag_kernel(*self._args)


def start_state(mbs: SledgeModel, contact: ContactModel, heading_deg: float, v0: float,
                settle_time: float, bend: str = "howe") -> None:
    """The start of a run (DESIGN 5): skis carved to Howe's shape (``bend="rest"``: left in
    their rest shape), set on the snow and settled at rest under the snow-normal component of
    gravity for ``settle_time`` (coupled with ``contact``), then the reference point put at the
    origin and the whole sledge given ``v0`` along the heading. Leaves ``mbs`` at t = 0 with its
    kinematics computed. Shared by the engine and the Sledge FMU."""
    import mujoco
    m, d = mbs.model, mbs.data
    mbs.reset(heading_deg, 0.0, bend="howe" if bend == "howe" else None)
    g_full = m.opt.gravity.copy()
    m.opt.gravity[:] = (0.0, 0.0, g_full[2])
    result = contact.new_result()
    try:
        mbs.step1()
        for _ in range(int(round(settle_time / m.opt.timestep))):
            coupled_step(mbs, contact, result)
    finally:
        m.opt.gravity[:] = g_full
    if not np.all(np.isfinite(d.qpos)):
        raise SimulationError("the settling phase diverged (NaN); try a smaller dt")
    mujoco.mj_kinematics(m, d)
    d.qpos[0:2] -= d.xpos[mbs.ref_body, 0:2]
    d.qvel[:] = 0.0
    psi = math.radians(heading_deg)
    d.qvel[0:3] = v0 * np.array([math.sin(psi), math.cos(psi), 0.0])
    d.time = 0.0
    mbs.clear_forces()
    mujoco.mj_forward(m, d)


def build_models(run, law: str, snow: Snow, heading_deg: float, v0: float, config: EngineConfig,
                 sledge=None, effects: Effects | None = None, form=None):
    """The models of a run with the set-up part of the effects: ``(law, snow, mbs, contact,
    hook)``. slope_offset / edge_angle_offset go into the RunSetup, extra_mass into the sledge
    body, plastic_snow switches the law to hypoplastic with its e-ratios, snow_gradient and
    hardness_step into the contact model; ``hook`` (an :class:`EffectHook`, or None when no
    per-step effect is on) does speed friction and air drag in :func:`coupled_step`. ``form``
    (:class:`ski_fmu.modelform.ModelForm`) goes into the sledge model and the contact's forms."""
    from .contact import LAWS
    effects = Effects() if effects is None else effects
    if not isinstance(effects, Effects):
        raise TypeError("effects must be an ski_fmu.effects.Effects instance")
    if law not in LAWS:
        raise ValueError(f"unknown contact law {law!r}: use one of {', '.join(LAWS)}")
    if effects.plastic_snow is not None:
        law = "hypoplastic"
        snow = replace(snow, e1_ratio=effects.plastic_snow - 0.01, e2_ratio=effects.plastic_snow)
    setup = RunSetup(slope_deg=run.slope_deg + effects.slope_offset,
                     edge_angle_deg=run.edge_angle_deg + effects.edge_angle_offset,
                     heading_deg=heading_deg, v0=v0)
    sledge = sledge or run.sledge
    if effects.extra_mass != 0.0:
        sl = load_sledge(sledge)
        if sl.mass + effects.extra_mass <= 0.0:
            raise ValueError(f"extra_mass {effects.extra_mass:g} kg leaves the sledge "
                             f"({sl.mass:g} kg) without mass")
        sledge = replace(sl, mass=sl.mass + effects.extra_mass)
    mbs = SledgeModel(run.ski, run.ski, sledge, setup, integrator=config.integrator,
                      dt=config.dt, form=form)   # energy() computes it on demand: no per-step cost
    contact = ContactModel(mbs.skis, snow, law=law, n_sub=config.n_sub,
                           snow_gradient=effects.snow_gradient, hardness_step=effects.hardness_step,
                           forms=mbs.form.contact_forms)
    hook = EffectHook(mbs, contact, effects)
    return law, snow, mbs, contact, (hook if hook.active else None)


def simulate(run="WC", law: str = "hypoplastic", snow: Snow | None = None, v0: float | None = None,
             heading_deg: float | None = None, *, config: EngineConfig | None = None,
             stop_time: float | None = None, sledge: str | None = None, progress: bool | None = None,
             effects: Effects | None = None, on_divergence: str = "raise", form=None) -> SimResult:
    """Simulate a run of the sledge in-process.

    ``run``: a shipped run name or path, or a :class:`Run`. ``snow`` defaults to the paper's fitted
    snow of the run, ``v0`` to Table 1's, ``heading_deg`` to phi. Without ``stop_time`` the run
    ends when the reference point has travelled the run's track length s (at the latest after
    ``time_limit_factor`` x T); with it, at that time. ``effects`` (:class:`ski_fmu.effects.Effects`)
    adds model extensions (none by default; survey_bias does not act on a simulation); they are
    recorded in ``extra["effects"]``, and ``law``/``snow`` of the result are the ones simulated
    (plastic_snow: hypoplastic with its ratios). A run that diverges raises
    :class:`SimulationError`; with ``on_divergence="stop"`` (fits, which explore parameters where
    a spinning ski digs in) it returns the run up to there instead, not reaching the track length,
    with the message in ``extra["diverged"]``. ``form`` (:class:`ski_fmu.modelform.ModelForm`)
    changes modelling choices and construction estimates (the model-form study); its changes
    are recorded in ``extra["model_form"]``.
    """
    wall0 = _time.perf_counter()
    run = load_run(run)
    config = config or EngineConfig()
    snow = snow or run.paper_snow()
    v0 = run.v0 if v0 is None else float(v0)
    if not (math.isfinite(v0) and v0 >= 0):
        raise ValueError(f"v0 must be a finite speed >= 0 m/s, got {v0!r}")
    heading = run.phi_deg if heading_deg is None else float(heading_deg)
    effects = Effects() if effects is None else effects
    law, snow, mbs, contact, hook = build_models(run, law, snow, heading, v0, config, sledge, effects,
                                                 form)
    thickness = np.stack([s.thickness for s in mbs.skis])
    sub_len = np.stack([s.length for s in mbs.skis]) / config.n_sub       # (2, 19) m
    d = mbs.data

    result = contact.new_result()
    rec_result = contact.new_result()

    settle = config.settle_time
    if effects.extra_mass != 0.0:
        settle = max(settle, EXTRA_MASS_SETTLE_TIME)
    start_state(mbs, contact, heading, v0, settle, bend=mbs.form.prebend)
    roll0 = math.asin(max(-1.0, min(1.0, d.xmat[mbs.sledge_body].reshape(3, 3)[2, 1])))
    t_end = stop_time if stop_time is not None else config.time_limit_factor * run.run_time
    n_steps = int(math.ceil(t_end / config.dt - 1e-9))
    rec_every = max(1, int(round(config.record_interval / config.dt)))
    chk_every = max(1, int(round(config.check_interval / config.dt)))
    n_rec = n_steps // rec_every + 2
    buf = {k: np.zeros((n_rec, *shape)) for k, shape in dict(
        t=(), ref=(2,), sledge_pos=(3,), speed=(), heading=(), attack=(), depth=(2, N_SEGMENTS),
        force=(2, N_SEGMENTS, 3), Fn=(2,), Fs=(2,), Ff=(2,), capacity=(2,), roll=(),
        energy=()).items()}
    vary = contact.snow_gradient != 0.0 or contact.hardness_step is not None
    n_done = 0
    length = 0.0
    last_xy = np.zeros(2)
    reached = False
    run_time = t_end
    e0 = None
    e_kin_max = 0.0
    bar = _progress(t_end, progress, f"{run.name} {law}")

    def record():
        nonlocal n_done, e0, e_kin_max
        r = n_done
        state = mbs.segment_state()
        if hook is not None:
            hook.before_contact(state)                               # speed friction at this state
        out = contact.evaluate_into(*state, rec_result)             # contact at this state
        pos, quat, vel, _ = mbs.segment_state()
        R = d.xmat[mbs.ref_body].reshape(3, 3)
        buf["t"][r] = d.time
        buf["ref"][r] = pos[RIGHT, REFERENCE_SEGMENT, :2]
        buf["sledge_pos"][r] = d.subtree_com[mbs.sledge_body]
        v = vel[RIGHT, REFERENCE_SEGMENT]
        buf["speed"][r] = math.hypot(v[0], v[1])
        buf["heading"][r] = math.degrees(math.atan2(R[0, 0], R[1, 0]))
        buf["attack"][r] = _attack_deg(v, R[:, 0]) if buf["speed"][r] > 1e-3 else 0.0
        buf["depth"][r] = out.depth
        buf["force"][r] = out.force
        buf["Fn"][r], buf["Fs"][r], buf["Ff"][r] = out.Fn, out.Fs, out.Ff
        e_len = out.edge_depth * sub_len[:, :, None]                    # e_bar L per sub-segment
        if vary:
            e_len = e_len * contact.snow_factor(out.edge_point[..., 1])
        buf["capacity"][r] = contact.snow.p_star * e_len.sum(axis=(1, 2))   # Eq. 6, |x| >= 1
        # roll: change of the sledge's lateral axis elevation since the start (deg)
        lat_z = d.xmat[mbs.sledge_body].reshape(3, 3)[2, 1]
        buf["roll"][r] = math.degrees(math.asin(max(-1.0, min(1.0, lat_z))) - roll0)
        if config.energy_check:
            pe, ke = mbs.energy()
            buf["energy"][r] = pe + ke
            e_kin_max = max(e_kin_max, ke)
            if e0 is None:
                e0 = pe + ke
            elif pe + ke > e0 + 20.0 + 0.05 * e_kin_max:
                raise SimulationError(
                    f"simulation diverged at t = {d.time:.3f} s: the total energy grew by "
                    f"{pe + ke - e0:.0f} J (no source in the model); try a smaller dt")
        n_done += 1

    if on_divergence not in ("raise", "stop"):
        raise ValueError(f"on_divergence must be 'raise' or 'stop', got {on_divergence!r}")
    diverged = None
    mbs.step1()
    record()
    last_xy[:] = buf["ref"][0]
    try:
        try:
            for k in range(1, n_steps + 1):
                out = coupled_step(mbs, contact, result, hook)
                if k % chk_every == 0 or k == n_steps:
                    xy = d.xpos[mbs.ref_body, 0:2]
                    if not np.all(np.isfinite(xy)):
                        raise SimulationError(f"simulation diverged at t = {d.time:.3f} s (NaN in the "
                                              "state); try a smaller dt")
                    step_len = math.hypot(xy[0] - last_xy[0], xy[1] - last_xy[1])
                    over = out.depth - thickness
                    if np.any(over > 0):
                        s_, i_ = np.unravel_index(int(np.argmax(over)), over.shape)
                        raise SimulationError(
                            f"simulation diverged at t = {d.time:.3f} s: ski[{s_ + 1}].seg[{i_}] is "
                            f"{out.depth[s_, i_] * 1e3:.1f} mm deep in the snow, more than the ski is "
                            f"thick ({thickness[s_, i_] * 1e3:.1f} mm); try a smaller dt or harder snow")
                    if stop_time is None and length + step_len >= run.track_length:
                        frac = (run.track_length - length) / step_len if step_len > 0 else 1.0
                        run_time = d.time - (1.0 - frac) * chk_every * config.dt
                        length = run.track_length
                        reached = True
                        last_xy[:] = xy
                        record()
                        break
                    length += step_len
                    last_xy[:] = xy
                    if bar is not None and k % (chk_every * 50) == 0:
                        bar.update(round(d.time - bar.n, 2))
                if k % rec_every == 0:
                    record()
        except SimulationError as exc:
            if on_divergence == "raise" or n_done < 2:
                raise
            diverged = str(exc)
    finally:
        if bar is not None:
            bar.close()
    if not reached:
        run_time = float(d.time)
    res = SimResult(run=run.name, law=law, snow=snow, v0=v0, heading_deg=heading, config=config,
                    **{k: v[:n_done].copy() for k, v in buf.items()},
                    track_length=float(length), run_time=float(run_time), reached_length=reached,
                    target_length=run.track_length, wall_time=_time.perf_counter() - wall0,
                    extra={"effects": effects.to_json(), "total_mass_kg": mbs.total_mass})
    if not mbs.form.is_default:
        res.extra["model_form"] = mbs.form.changes()
    if diverged:
        res.extra["diverged"] = diverged
    return res
