"""Fitting a run to a survey: the snow (H, p*) to the track, v0 to the running time.

The snow fit is a bounded, log-scaled least-squares problem (scipy.optimize.least_squares, trust
region reflective) on

    r = [ d_i / sigma_point  (i = 1..n survey points),
          (H - H_m) / sd_H,  (p* - p*_m) / sd_p ]

where d_i is the distance of survey point i to the simulated polyline (Eq. 8 is their maximum)
and H_m +- sd_H, p*_m +- sd_p are the run's measured snow (Table 1): the measurements are Gaussian
priors, and the *tension* of a fit is how far it had to move from them, in their standard
deviations. The parameters are x = ln(H / H_m), ln(p* / p*_m), bounded to [0.02, 3] N/mm^3 and
[5, 800] kPa; the Jacobian is a forward difference of 1 % (a simulation costs seconds, so every
evaluation is counted: a fit stops at ``max_sims`` simulations and returns the best point seen).

``sigma_point`` (default 0.05 m) is the scatter the fit expects between a good model and the
survey: the theodolite's few cm plus the marking of the reference point. It only weighs the track
against the priors: with 20-40 points a fit moves a parameter by several sd when the track asks
for it (the paper's own fit moved WC's H from 0.67 +- 0.08 to 0.40 N/mm^3, -3.4 sd).

Fits run ``FIT_CONFIG``: the converged default step (implicit, dt = 1e-3 s, 16 sub-segments;
1.0-1.8 cm Eq. 8 from the explicit dt 2.5e-5 s reference), recorded every 0.02 s: since the
native implicit step it costs less than the coarse explicit settings fits used before (WC 1.8 s
against 4.3 s, XT 1.7 against 2.7, side by side), so a fit's track is the reported track; the
fitted parameters are still simulated again at ``FINAL_CONFIG`` (the same step, recorded every
0.01 s) for every reported figure.
"""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from ski_fmu.contact import Snow
from ski_fmu.engine import EngineConfig, SimulationError, simulate
from ski_fmu.runs import Run, load_run

from .metrics import compare
from .tracks import Track

# the converged default step. A finite-difference Jacobian in ln H, ln p* needs the track to be
# a smooth function of the snow; the implicit step's discrete decisions (a chattering step redone
# in sub-steps, the contact tangent's branch changes where a sub-segment enters the snow) make it
# rough at the 0.1-2 % level of the cost: measured for H in 0.02 % steps, WC at its fitted snow
# 6.145, 6.149, 6.158, 6.164, 6.170 (smooth), XT at its fitted snow smooth as well, WC at the
# measured snow (Eq. 8 2.4 m, grip nearly lost) 1366, 1390, 1396, 1386, 1398 (rough, where the
# explicit dt 1e-4 s scheme gives 3925.5, 3933.8, 3942.1, ...). The fit's valley (H and p* trade
# off) is narrow, so the difference step is small: 1 % (a 1 % step changes the cost there ~10x
# more than the roughness). Measured on the shipped surveys, 16 simulations a fit, Eq. 8 at the
# fit's best point: step 3 % WC 0.37 m (stalled across the valley); 1 %: WC 0.062 m, XT 0.100 m,
# elastic WC 0.151, XT 0.219; 0.3 %: WC 0.047, XT 0.053 (better here, but within 3x of the
# roughness where grip is nearly lost).
FIT_CONFIG = EngineConfig(record_interval=0.02, energy_check=False)
# Not pose_every=2 (the diagnosis's DIAGNOSIS_CONFIG, 0.76x the cost): its track is rougher at the
# 1 % difference step near WC's valley (Eq. 8 along H at p* 148.7 kPa, x0.98-x1.02: 0.047, 0.047,
# 0.056, 0.073, 0.054 m against 0.047, 0.047, 0.047, 0.050, 0.056), and reproduce's one 16-
# simulation WC fit from the measured snow then stalls at cost 26.2 (0.29 m) instead of 7.0
# (0.047 m).
FINAL_CONFIG = EngineConfig()
SIGMA_POINT = 0.05           # m, expected model-to-survey scatter (see module docstring)
H_BOUNDS = (0.02e9, 3.0e9)   # N/m^3
P_BOUNDS = (5e3, 800e3)      # Pa
DIFF_STEP = 0.01             # relative forward-difference step (in log space, see FIT_CONFIG)
MAX_SIMS = 16                # simulations a snow fit may spend


@dataclass(frozen=True)
class Case:
    """One simulation, picklable (for process pools): snow in SI units, optional effects (JSON)."""

    run: object                  # a shipped run name, a path, or a Run
    law: str
    H: float
    p_star: float
    v0: float | None = None
    effects: dict | None = None
    config: EngineConfig = FINAL_CONFIG
    on_divergence: str = "raise"     # "stop": fits take a diverged run up to where it stopped
    stop_time: float | None = None   # s: stop then instead of at the run's track length

    def snow(self) -> Snow:
        return Snow(H=self.H, p_star=self.p_star)

    def simulate(self, progress: bool | None = False):
        kw = {}
        if self.effects:
            from ski_fmu.effects import Effects
            kw["effects"] = Effects.from_json(self.effects)
        return simulate(self.run, law=self.law, snow=self.snow(), v0=self.v0, config=self.config,
                        progress=progress, on_divergence=self.on_divergence,
                        stop_time=self.stop_time, **kw)


def simulate_case(case: Case):
    """Module-level (picklable) entry for worker processes."""
    return case.simulate()


def tension_sigma(run: Run, H: float, p_star: float) -> dict:
    """How far (H, p*) lie from the run's measured snow, in its standard deviations (signed)."""
    return {"H": (H - run.H_measured) / run.H_sd if run.H_sd > 0 else 0.0,
            "p_star": (p_star - run.p_star_measured) / run.p_star_sd if run.p_star_sd > 0 else 0.0}


def largest_tension(t: dict) -> float:
    """The signed tension of the parameter furthest from its measurement."""
    k = max(t, key=lambda name: abs(t[name]))
    return float(t[k])


@dataclass
class SnowFit:
    """The result of :func:`fit_snow` (SI units; ``history`` has one row per simulation)."""

    run: object                  # a shipped run name, a path, or a Run
    law: str
    H: float
    p_star: float
    v0: float
    tension: dict
    max_deviation: float          # at the fit's settings (FIT_CONFIG)
    rms: float
    run_time: float
    n_sims: int
    message: str
    history: list = field(default_factory=list)

    @property
    def snow(self) -> Snow:
        return Snow(H=self.H, p_star=self.p_star)

    def to_json(self) -> dict:
        d = asdict(self)
        d.update(H_N_mm3=self.H / 1e9, p_star_kPa=self.p_star / 1e3,
                 tension_sigma=largest_tension(self.tension))
        return d


class Budget(Exception):
    """Raised by a fit's evaluation when its simulation budget is spent (the best point seen is
    returned)."""


@dataclass
class LsqResult:
    """What :func:`least_squares_fit` found: the best point seen (not necessarily the last
    iterate), its residual vector and payload, and the Jacobian there if one was computed."""

    x: np.ndarray
    cost: float                  # r . r at x
    r: np.ndarray
    payload: object
    J: np.ndarray | None         # d r / d x (forward differences) at x, or at the iterate nearest
                                 # to x when none was taken at x; None if none was taken at all
    message: str
    budget_spent: bool

    def covariance(self) -> np.ndarray | None:
        """(J^T J)^-1: the covariance of x when r is whitened (unit variance) and the model is
        linear near x; None without a Jacobian or if J^T J is singular."""
        if self.J is None:
            return None
        JTJ = self.J.T @ self.J
        try:
            cov = np.linalg.inv(JTJ)
        except np.linalg.LinAlgError:
            return None
        return cov if np.all(np.isfinite(cov)) and np.all(np.diag(cov) >= 0) else None


def least_squares_fit(evaluate_many, x0, lo, hi, steps, *, ftol=1e-3, xtol=1e-3, gtol=1e-8,
                      max_nfev=None) -> LsqResult:
    """The one least-squares loop of the fits (the snow fits of reproduce and the diagnosis's
    fits of snow and effects): scipy's trust-region reflective method on a residual that is a
    simulated track, with forward differences of ``steps`` (towards the inside of the bounds:
    scipy's own steps are ~1e-8 relative, far below what a simulated track resolves).

    ``evaluate_many(xs)`` returns ``[(r, payload), ...]`` for a list of points (a point and its
    Jacobian columns come together, so that a caller can simulate them side by side); it raises
    :class:`Budget` when the simulation budget is spent. Returns the best point seen."""
    from scipy.optimize import least_squares
    lo, hi, steps = (np.asarray(a, float) for a in (lo, hi, steps))
    best: dict = {}
    jacobians: dict = {}

    def many(xs):
        out = evaluate_many(xs)
        for x, (r, payload) in zip(xs, out):
            cost = float(r @ r)
            if not best or cost < best["cost"]:
                best.update(x=np.array(x, float), cost=cost, r=r, payload=payload)
        return [r for r, _ in out]

    def fun(x):
        return many([x])[0]

    def jac(x):
        x = np.array(x, float)
        xs = [x]
        h = np.where(x + steps <= hi, steps, -steps)
        for k in range(len(x)):
            xk = x.copy()
            xk[k] += h[k]
            xs.append(xk)
        rs = many(xs)
        J = np.empty((len(rs[0]), len(x)))
        for k in range(len(x)):
            J[:, k] = (rs[k + 1] - rs[0]) / h[k]
        jacobians[x.tobytes()] = J
        return J

    spent = False
    try:
        sol = least_squares(fun, np.asarray(x0, float), jac=jac, bounds=(lo, hi), method="trf",
                            x_scale=1.0, ftol=ftol, xtol=xtol, gtol=gtol, max_nfev=max_nfev)
        message = sol.message
    except Budget as exc:
        message, spent = str(exc) or "stopped at the simulation budget (best point returned)", True
    x = best["x"]
    J = jacobians.get(x.tobytes())
    if J is None and jacobians:
        # the best point was a trial step (or the budget ran out before its Jacobian): the
        # Jacobian of the nearest iterate, a linear estimate all the same
        near = min(jacobians, key=lambda k: float(np.sum((np.frombuffer(k) - x) ** 2)))
        J = jacobians[near]
    return LsqResult(x=x, cost=best["cost"], r=best["r"], payload=best["payload"], J=J,
                     message=message, budget_spent=spent)


def fit_snow(run, survey: Track, law: str = "hypoplastic", *, v0: float | None = None,
             effects: dict | None = None, config: EngineConfig = FIT_CONFIG,
             sigma_point: float = SIGMA_POINT, start: tuple | None = None,
             max_sims: int = MAX_SIMS, prior: bool = True, report=None) -> SnowFit:
    """Fit H and p* of ``law`` to the survey's points (see the module docstring).

    ``start`` (H, p*) in SI defaults to the measured snow; ``report(n_sims, best_eq8)`` is called
    after every simulation (progress display)."""
    run = load_run(run)
    Hm, pm = run.H_measured, run.p_star_measured
    lo = np.log([H_BOUNDS[0] / Hm, P_BOUNDS[0] / pm])
    hi = np.log([H_BOUNDS[1] / Hm, P_BOUNDS[1] / pm])
    x0 = np.zeros(2) if start is None else np.log([start[0] / Hm, start[1] / pm])
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    cache: dict = {}
    history: list = []
    best_row: dict = {}

    def evaluate(x):
        key = tuple(np.round(x, 12))
        if key in cache:
            return cache[key]
        if len(history) >= max_sims:
            raise Budget(f"stopped at the budget of {max_sims} simulations (best point returned)")
        H, p = Hm * math.exp(x[0]), pm * math.exp(x[1])
        case = Case(run=run, law=law, H=H, p_star=p, v0=v0, effects=effects,
                    config=config)
        try:
            sim = case.simulate()
            c = compare(sim.ref, survey.xy)
            d = c.dist
            row = dict(H_N_mm3=H / 1e9, p_star_kPa=p / 1e3, max_deviation_m=c.max_deviation,
                       rms_m=c.rms, run_time_s=sim.run_time)
        except SimulationError as exc:   # a diverged trial: as bad as the survey's extent
            d = np.full(len(survey.xy), 10.0)
            row = dict(H_N_mm3=H / 1e9, p_star_kPa=p / 1e3, max_deviation_m=math.inf,
                       rms_m=math.inf, run_time_s=math.nan, error=str(exc))
        r = d / sigma_point
        if prior:
            r = np.concatenate([r, [(H - Hm) / run.H_sd, (p - pm) / run.p_star_sd]])
        row["cost"] = 0.5 * float(r @ r)
        history.append(row)
        if not best_row or row["cost"] < best_row["cost"]:
            best_row.update(row)
        cache[key] = (r, row)
        if report is not None:
            report(len(history), best_row["max_deviation_m"])
        return cache[key]

    res = least_squares_fit(lambda xs: [evaluate(x) for x in xs], x0, lo, hi, [DIFF_STEP] * 2,
                            gtol=1e-6)
    x, row = res.x, res.payload
    H, p = Hm * math.exp(x[0]), pm * math.exp(x[1])
    return SnowFit(run=run.name, law=law, H=H, p_star=p, v0=run.v0 if v0 is None else v0,
                   tension=tension_sigma(run, H, p), max_deviation=row["max_deviation_m"],
                   rms=row["rms_m"], run_time=row["run_time_s"], n_sims=len(history),
                   message=res.message, history=history)


def fit_v0(run, law: str, snow: Snow, run_time: float, *, config: EngineConfig = FIT_CONFIG,
           effects: dict | None = None, tol: float = 0.01, max_sims: int = 6, report=None):
    """The start speed v0 whose simulated running time equals ``run_time`` (s), by the secant
    method on T(v0) (monotone: a faster start reaches s sooner). Returns (v0, T(v0), n_sims)."""
    run = load_run(run)
    if not (math.isfinite(run_time) and run_time > 0):
        raise ValueError(f"run_time must be a positive time, got {run_time!r}")

    def T(v0):
        c = Case(run=run, law=law, H=snow.H, p_star=snow.p_star, v0=v0,
                 effects=effects, config=config)
        return c.simulate().run_time

    a, Ta = run.v0, T(run.v0)
    b = max(0.0, a + (0.5 if Ta > run_time else -0.5))
    Tb = T(b)
    n = 2
    while abs(Tb - run_time) > tol and n < max_sims and Tb != Ta:
        c = b + (run_time - Tb) * (b - a) / (Tb - Ta)
        c = max(0.0, min(c, b + 3.0, 30.0))
        a, Ta, b = b, Tb, c
        Tb = T(b)
        n += 1
        if report is not None:
            report(n, Tb)
    return b, Tb, n


def progress_printer(label: str, enabled: bool | None = None):
    """A ``report`` callback that writes one status line per simulation to stderr."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None

    def report(n, best):
        print(f"  {label}: {n} simulations, best Eq. 8 {best:.3f} m", file=sys.stderr, flush=True)
    return report


__all__ = ["Budget", "Case", "FINAL_CONFIG", "FIT_CONFIG", "LsqResult", "SnowFit", "fit_snow",
           "least_squares_fit", "fit_v0", "largest_tension",
           "simulate_case", "tension_sigma"]
