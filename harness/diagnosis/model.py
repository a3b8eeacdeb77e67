"""The model and its fits: simulations of one run (cached, side by side in a process pool), the
whitened residual chi^2 = r.r, least squares over the snow and the terms' parameters, the score
on the held-out points, and step 1 of the method, the baseline's snow fit.

The score of a fit is chi^2_heldout (scaled to all points) + chi^2 of the run time + the snow's
tension^2 + k ln(N) (a BIC-like penalty per parameter); lower is better.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace

import numpy as np

from ski_fmu.effects import EFFECTS, Effects
from ski_fmu.engine import SimulationError

from ..fit import FINAL_CONFIG, Budget, Case, least_squares_fit, simulate_case, tension_sigma
from ..jobs import pool_size
from ..metrics import compare
from .observations import Observations, rough_noise
from .settings import (BASELINE_ROUNDS, BASELINE_TOL, DIAGNOSIS_CONFIG, PARAM, SNOW_FD, SNOW_SPAN,
                       START_GRID, effects_of)


def safe_sim(case):
    """The simulation of a fit's case (None where the engine gave up)."""
    try:
        return simulate_case(case)
    except SimulationError:
        return None


def _simulate(pool, cases: list, lone_to_pool: bool = False) -> list:
    """The cases' simulations (safe_sim), side by side in ``pool`` where there are several (or
    ``lone_to_pool``), else one after another in this process."""
    if pool is not None and (len(cases) > 1 or lone_to_pool):
        return list(pool.map(safe_sim, cases))
    return [safe_sim(c) for c in cases]


class Model:
    """Simulations of one run (cached, in a process pool) and the whitened residuals."""

    def __init__(self, run, law: str, obs: Observations, config=DIAGNOSIS_CONFIG, pool=None,
                 pool_single: bool = False):
        self.run, self.law, self.obs, self.config, self.pool = run, law, obs, config, pool
        # pool_single: a lone simulation goes to the pool too (a refit running in a thread of
        # this process beside others: simulating here would put a third busy process on the
        # workers' cores)
        self.pool_single = pool_single
        # spare: points known to be needed later, simulated on workers a smaller batch leaves
        # idle (a fit's lone trial steps); see sims
        self.spare: list = []
        self.cache: dict = {}
        self.n_sims = 0                  # simulations asked for (the fits' budgets count these)
        self.n_spare = 0                 # spare ones run (asked for later, they are in the cache)
        self.report = None

    # ---- simulations
    def key(self, H, p, eff: Effects):
        """The cache key of a point: the snow and the physical effects (a survey-frame term needs
        no simulation of its own)."""
        phys = {k: v for k, v in eff.to_json().items() if not EFFECTS[k].measurement}
        return (round(H, 3), round(p, 5), json.dumps(phys, sort_keys=True))

    def _case(self, H, p, eff: Effects) -> Case:
        """The simulation of a point: its physical effects only (a survey-frame term acts on
        the points, not on the run)."""
        phys = Effects.from_json({n: v for n, v in eff.to_json().items()
                                  if not EFFECTS[n].measurement})
        return Case(self.run, self.law, H, p, effects=phys.to_json() or None,
                    config=self.config, on_divergence="stop")

    def sims(self, points):
        """points: list of (H, p*, Effects) -> list of SimResult (or None if it diverged)."""
        keys = [self.key(*pt) for pt in points]
        todo = {}
        for k, pt in zip(keys, points):
            if k not in self.cache and k not in todo:
                todo[k] = self._case(*pt)
        spare = set()
        if todo and self.pool is not None and self.spare:
            free = pool_size(self.pool) - len(todo)
            while free > 0 and self.spare:
                pt = self.spare.pop(0)
                k = self.key(*pt)
                if k not in self.cache and k not in todo:
                    todo[k] = self._case(*pt)
                    spare.add(k)
                    free -= 1
        if todo:
            results = _simulate(self.pool, list(todo.values()), self.pool_single)
            for k, res in zip(todo, results):
                self.cache[k] = res
                if k in spare:
                    self.n_spare += 1
                else:
                    self.n_sims += 1
                if self.report:
                    self.report()
        return [self.cache[k] for k in keys]

    # ---- residuals
    def residual(self, sim, eff: Effects, H, p, mask=None, prior=True) -> np.ndarray:
        """Whitened residual vector: positions (mask: which points), run time, point times,
        priors."""
        o, sv = self.obs, self.obs.survey
        idx = np.arange(len(sv)) if mask is None else np.nonzero(mask)[0]
        if sim is None:                      # diverged: far off everywhere
            r = np.full(len(idx), 50.0)
            if o.sigma_T:
                r = np.append(r, 50.0)
            return r
        track = eff.transform_points(sim.ref) if eff.survey_bias != (0.0, 0.0, 0.0) else sim.ref
        c = compare(track, sv.xy[idx], sim_t=sim.t, survey_t=None if sv.t is None else sv.t[idx],
                    sim_run_time=sim.run_time, survey_run_time=sv.run_time)
        parts = [c.offset / o.sigma_pos]
        if o.sigma_T and c.run_time_error is not None:
            # a run that stopped short (diverged or stalled) missed the survey's time by at least 1 s
            rt = c.run_time_error if sim.reached_length else max(c.run_time_error, 1.0)
            parts.append([rt / o.sigma_T])
        if o.sigma_t and c.time_residual is not None:
            parts.append(c.time_residual / o.sigma_t)
        if prior:
            tn = tension_sigma(self.run, H, p)
            parts.append([tn["H"], tn["p_star"]])
        return np.concatenate([np.atleast_1d(np.asarray(x, float)) for x in parts])


@dataclass
class Fit:
    terms: tuple                       # the library terms in the model, in the order found
    values: dict                       # name -> fitted parameter values (tuple)
    H: float
    p_star: float
    chi2_fit: float
    chi2_held: float
    score: float
    n_params: int
    sims: int
    sim: object = field(repr=False, default=None)
    coarse_score: float | None = None
    sd: dict = field(default_factory=dict)     # name -> standard deviations (tuple; nan: unknown)
    cov: dict = field(default_factory=dict)    # name -> its parameters' covariance (rows, tuples)
    snow_sd: tuple = (math.nan, math.nan)      # of ln H, ln p* (relative sd of H, p*)
    n_fit: int = 0                             # whitened values of the fit (points, times, priors)
    chi2_pos: float = math.nan                 # of the fit points' cross-track offsets alone
    n_pos: int = 0                             # fit points
    budget_spent: bool = False                 # the fit stopped at its budget, not its tolerance

    @property
    def dispersion(self) -> float:
        """chi^2 per degree of freedom of the fit's positions (1 when the model fits to the noise;
        larger when a structured misfit is left; 1 if unknown). Positions only: the point times
        are fitted to the noise by the snow wherever the track is not, and would dilute a misfit
        of the track."""
        dof = self.n_pos - self.n_params
        if dof > 0 and math.isfinite(self.chi2_pos):
            return self.chi2_pos / dof
        dof = self.n_fit - self.n_params
        return self.chi2_fit / dof if dof > 0 else 1.0

    @property
    def effects(self) -> Effects:
        return effects_of(self.values)

    @property
    def effect(self) -> str | None:
        """The term this fit added last (None for the baseline)."""
        return self.terms[-1] if self.terms else None

    @property
    def theta(self) -> tuple:
        return self.values[self.effect] if self.terms else ()


def score_of(model: Model, H, p, eff: Effects, sim, n_params: int):
    """(held-out chi^2 scaled to all points, score): held-out positions and point times, plus the
    run time's chi^2, the snow's tension^2 and n_params ln N."""
    obs = model.obs
    r_held = model.residual(sim, eff, H, p, mask=obs.held, prior=False)
    n_held_pts = int(obs.held.sum())
    rt_part = 1 if obs.sigma_T else 0
    pos_held = np.concatenate([r_held[:n_held_pts], r_held[n_held_pts + rt_part:]])
    chi2_held = float(pos_held @ pos_held) * len(obs.survey) / max(n_held_pts, 1)
    rt = float(r_held[n_held_pts] ** 2) if rt_part else 0.0
    tn = tension_sigma(model.run, H, p)
    score = chi2_held + rt + tn["H"] ** 2 + tn["p_star"] ** 2 + n_params * math.log(max(obs.n_obs, 2))
    return chi2_held, score


def _terms(terms) -> tuple:
    if terms is None:
        return ()
    return (terms,) if isinstance(terms, str) else tuple(terms)


@dataclass
class _Layout:
    """A fit's parameter vector z: ln(H / H0), ln(p* / p0) and the terms' free parameters, each
    over its span (the optimiser's unit), within the snow's and the terms' allowed ranges."""
    terms: tuple
    H0: float
    p0: float
    free: list                         # (name, k) per free parameter
    fixed: dict                        # name -> values of a switch (not fitted)
    scale: np.ndarray                  # the spans: z = x / scale
    lo: np.ndarray
    hi: np.ndarray
    x0: np.ndarray                     # the start, in z
    steps: np.ndarray                  # the finite-difference steps, in z

    def unpack(self, z):
        """(H, p*, {name: values}) of a point z."""
        x = np.asarray(z) * self.scale
        values = {name: list(v) for name, v in self.fixed.items()}
        for name in self.terms:
            if name not in self.fixed:
                values[name] = list(PARAM[name]["start"])
        for (name, k), v in zip(self.free, x[2:]):
            values[name][k] = float(v)
        values = {name: tuple(values[name]) for name in self.terms}
        return self.H0 * math.exp(x[0]), self.p0 * math.exp(x[1]), values

    def at(self, values: dict) -> np.ndarray:
        """The point z of the snow at (H0, p0) and the terms at ``values`` (their start where
        absent)."""
        return np.clip(np.array([0.0, 0.0] + [values.get(name, PARAM[name]["start"])[k] for name, k in self.free])
                       / self.scale, self.lo + 1e-9, self.hi - 1e-9)


def _layout(terms: tuple, start: dict, H0, p0) -> _Layout:
    free, fixed = [], {}
    spans, fds, los, his, t0 = [SNOW_SPAN] * 2, [SNOW_FD] * 2, [], [], []
    for name in terms:
        info = PARAM[name]
        vals = tuple(start.get(name, info["start"]))
        if info.get("fixed"):
            fixed[name] = vals
            continue
        for k, (v, (lo, hi)) in enumerate(zip(vals, EFFECTS[name].ranges)):
            free.append((name, k))
            spans.append(info["span"][k])
            fds.append(info["scale"][k])
            los.append(lo)
            his.append(hi)
            t0.append(v)
    scale = np.array(spans)
    lo = np.array([math.log(0.02e9 / H0), math.log(5e3 / p0)] + los) / scale
    hi = np.array([math.log(3e9 / H0), math.log(800e3 / p0)] + his) / scale
    x0 = np.clip(np.array([0.0, 0.0] + t0) / scale, lo + 1e-9, hi - 1e-9)
    return _Layout(terms, H0, p0, free, fixed, scale, lo, hi, x0, np.array(fds) / scale)


def _uncertainty(res, lay: _Layout) -> tuple:
    """(sd {name: list}, covariance blocks {name: rows}, sd of x) of a fit's parameters from its
    Jacobian, (J^T J)^-1 of the whitened residual (nan where unknown)."""
    cov = res.covariance()
    sd_x = np.sqrt(np.diag(cov)) * lay.scale if cov is not None else np.full(len(lay.scale), math.nan)
    sd = {name: [math.nan] * len(EFFECTS[name].params) for name in lay.terms}
    for (name, k), v in zip(lay.free, sd_x[2:]):
        sd[name][k] = float(v)
    blocks = {}
    if cov is not None:
        for name in lay.terms:
            idx = [2 + j for j, (n, _) in enumerate(lay.free) if n == name]
            if idx and len(idx) == len(EFFECTS[name].params):
                c = cov[np.ix_(idx, idx)] * np.outer(lay.scale[idx], lay.scale[idx])
                blocks[name] = tuple(tuple(float(v) for v in row) for row in c)
    return sd, blocks, sd_x


def fit_model(model: Model, terms, *, H0, p0, theta0=None, max_sims=14, score: bool = True,
              fallback: dict | None = None) -> Fit:
    """Least squares over ln H, ln p* and the parameters of ``terms`` (None, a library name or a
    tuple of names) on the fit points, with the Jacobian's columns simulated side by side
    (:func:`harness.fit.least_squares_fit`, the loop of every fit). ``theta0``: the start values,
    a tuple for a single term or {name: tuple}. Returns the best point seen within ``max_sims``
    (scored on the held-out points unless ``score`` is false: then chi2_held and score are nan),
    with its parameters' standard deviations. ``fallback``: other start values {name: tuple}
    (the nested model's point, where the added term does nothing), simulated beside the start;
    the fit starts from the better of the two, so that a far extrapolated start cannot make the
    larger model fit worse than the smaller one."""
    terms = _terms(terms)
    if isinstance(theta0, dict):
        start = dict(theta0)
    else:
        start = {terms[0]: tuple(theta0)} if (theta0 is not None and terms) else {}
    fitmask = ~model.obs.held
    lay = _layout(terms, start, H0, p0)
    start_sims = model.n_sims
    seen = []

    def evaluate_many(zs):
        pts = [lay.unpack(z) for z in zs]
        effs = [effects_of(v) for _, _, v in pts]
        new = len({model.key(H, p, e) for (H, p, _), e in zip(pts, effs)} - set(model.cache))
        if model.n_sims - start_sims + new > max_sims and seen:
            raise Budget(f"stopped at the budget of {max_sims} simulations (best point returned)")
        sims = model.sims([(H, p, e) for (H, p, _), e in zip(pts, effs)])
        seen.append(True)
        return [(model.residual(sim, e, H, p, mask=fitmask), (H, p, v, sim, e))
                for (H, p, v), e, sim in zip(pts, effs, sims)]

    x0 = lay.x0
    if fallback is not None:
        xf = lay.at(fallback)
        (r_start, _), (r_fb, _) = evaluate_many([x0, xf])
        if float(r_fb @ r_fb) < float(r_start @ r_start):
            x0 = xf
    res = least_squares_fit(evaluate_many, x0, lay.lo, lay.hi, lay.steps, max_nfev=50)
    H, p, values, sim, eff = res.payload
    sd, blocks, sd_x = _uncertainty(res, lay)
    n_params = 2 + sum(len(EFFECTS[n].params) for n in terms)
    n_pos = int(fitmask.sum())          # the residual's first entries (Model.residual)
    chi2_held, total = score_of(model, H, p, eff, sim, n_params) if score else (math.nan, math.nan)
    return Fit(terms=terms, values=values, H=H, p_star=p, chi2_fit=res.cost, chi2_held=chi2_held,
               score=total, n_params=n_params, sims=model.n_sims - start_sims, sim=sim,
               sd={n: tuple(v) for n, v in sd.items()}, cov=blocks,
               snow_sd=(float(sd_x[0]), float(sd_x[1])),
               n_fit=len(res.r), chi2_pos=float(res.r[:n_pos] @ res.r[:n_pos]), n_pos=n_pos,
               budget_spent=res.budget_spent)


def scores_stand(a, b) -> bool:
    """Whether fits made at EngineConfig ``a`` need no second simulation at ``b`` to be scored:
    they differ at most in what is recorded and checked (the record interval, the energy check:
    the same track to the bit, measured) and in how often the step renews its pose block
    (``pose_every`` 1 or 2: within the fit settings' own error SIGMA_DISC, which the weights
    already hold; measured at DIAGNOSIS_CONFIG)."""
    if max(a.pose_every, b.pose_every) > 2:
        return False
    return replace(a, record_interval=b.record_interval, energy_check=b.energy_check,
                   pose_every=b.pose_every) == b


def rescore_converged(model: Model, fits: list, config=FINAL_CONFIG) -> None:
    """Simulate each fit's point at the converged settings (in parallel) and score with those
    tracks: the fits' coarse settings have a discretisation error of their own (a few cm) that an
    extra parameter (a frame rotation, say) could otherwise absorb."""
    cases = []
    for f in fits:
        e = f.effects
        phys = {k: v for k, v in e.to_json().items() if not EFFECTS[k].measurement}
        cases.append(Case(model.run, model.law, f.H, f.p_star, effects=phys or None, config=config,
                          on_divergence="stop"))
    for f, sim in zip(fits, _simulate(model.pool, cases)):
        if model.report:
            model.report()
        f.coarse_score, f.sim = f.score, sim
        f.chi2_held, f.score = score_of(model, f.H, f.p_star, f.effects, sim, f.n_params)


def start_grid(run) -> list:
    """Starting points for a snow fit: the measured snow times START_GRID (9 points, simulated
    side by side): a fit from the measurement alone can stall in the long H-p* valley."""
    return [(run.H_measured * a, run.p_star_measured * b) for a in START_GRID[0] for b in START_GRID[1]]


def best_start(model: Model, eff: Effects, points) -> tuple:
    """The (H, p*) among ``points`` whose simulation (with ``eff``) fits the fit points best."""
    sims = model.sims([(h, q, eff) for h, q in points])
    costs = []
    for sim, (h, q) in zip(sims, points):
        r = model.residual(sim, eff, h, q, mask=~model.obs.held)
        costs.append(float(r @ r))
    return points[int(np.argmin(costs))]


def fit_baseline(model: Model, *, max_sims, max_sims_continue, rounds: int = BASELINE_ROUNDS) -> Fit:
    """Step 1: H and p* of the baseline law, from the best of the start grid, then continued from
    its best point with a candidate's budget, again while a continuation stopped at its budget
    still gained BASELINE_TOL, at most ``rounds`` times (every candidate's refit also continues
    the snow fit, so an unconverged baseline would make any extra parameter look useful, and the
    floor's evidence is measured against this baseline too). Where the survey states no noise,
    it is estimated from the baseline residual's roughness."""
    run, obs, survey = model.run, model.obs, model.obs.survey
    H0, p0 = best_start(model, Effects(), start_grid(run))
    base = fit_model(model, None, H0=H0, p0=p0, max_sims=max_sims)
    for _ in range(max(rounds, 1)):
        cont = fit_model(model, None, H0=base.H, p0=base.p_star, max_sims=max_sims_continue)
        gain = base.chi2_fit - cont.chi2_fit
        if gain > 0:
            base = cont
        if gain < BASELINE_TOL or not cont.budget_spent:
            break
    if obs.noise_source.startswith("default") and base.sim is not None:
        est = rough_noise(compare(base.sim.ref, survey.xy).offset)
        obs.set_noise(noise_pos=max(est, 0.01))
        obs.noise_source = f"estimated from the residual's roughness ({est:.3f} m)"
    return base
