"""Steps 3 and 4, *screening* and *refits*.

Screening: each candidate term simulated once at a probe strength (one simulation per candidate,
side by side; survey_bias needs none, and is a candidate only where the track's start shows a
frame error: FRAME_START_CHI2), and a Gauss-Newton step with the current model's snow columns
predicts the chi^2 each could remove. Refits: the promising candidates (the selection picks
them) refitted, each together with the terms found so far and the snow, from their fitted
values and the screening's estimate, side by side; their simulations share the pool.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ski_fmu.effects import EFFECTS

from ..metrics import compare
from .model import Fit, Model, best_start, fit_model, start_grid
from .settings import (CONTINUED, FRAME_START_CHI2, FRAME_START_MIN_POINTS, FRAME_START_SHARE, PARAM,
                       effects_of)


def frame_at_start(model: Model, sim) -> float:
    """The evidence of the track's start for a survey-frame error (FRAME_START_SHARE): the
    chi^2 that a + b s removes from the whitened cross-track offsets of the survey points in the
    first FRAME_START_SHARE of the simulated track beyond c s^2 (s the arc length from the start).
    inf when the start has too few points to tell (the frame error stays a candidate)."""
    if sim is None:
        return math.inf
    sv = model.obs.survey
    c = compare(sim.ref, sv.xy)
    s = c.s_sim
    w = s <= FRAME_START_SHARE * float(np.max(s))
    if int(w.sum()) < FRAME_START_MIN_POINTS:
        return math.inf
    s, y = s[w], c.offset[w] / model.obs.sigma_pos

    def rss(X):
        r = y - X @ np.linalg.lstsq(X, y, rcond=None)[0]
        return float(r @ r)
    return rss(np.column_stack([s * s])) - rss(np.column_stack([np.ones_like(s), s, s * s]))


def _frame_fit(residual, info) -> np.ndarray:
    """The survey-frame parameters (dx, dy, rot_deg) minimising |residual(theta)| on one track
    (no simulation: the points only move)."""
    from scipy.optimize import least_squares
    rng = np.array(EFFECTS["survey_bias"].ranges, float)
    r_none = residual(np.zeros(3))
    sol = least_squares(residual, np.zeros(3), bounds=(rng[:, 0], rng[:, 1]),
                        x_scale=np.array(info["scale"], float), diff_step=1e-4, max_nfev=200)
    return sol.x if float(sol.fun @ sol.fun) < float(r_none @ r_none) else np.zeros(3)


def _bounded_step(J, r0, lo, hi) -> np.ndarray:
    """The Gauss-Newton step minimising |r0 + J step| with the snow's two columns free and the
    term's within [lo, hi] (scipy's bounded linear least squares)."""
    from scipy.optimize import lsq_linear
    inf = np.full(2, np.inf)
    lo_all = np.concatenate([-inf, np.minimum(lo, 0.0)])
    hi_all = np.concatenate([inf, np.maximum(hi, 0.0)])
    if np.all(hi_all - lo_all > 0):
        return lsq_linear(J, -r0, bounds=(lo_all, hi_all), method="bvls").x
    return np.linalg.lstsq(J, -r0, rcond=None)[0]   # pragma: no cover (a degenerate range)


@dataclass
class _Screen:
    """The current model's point as the screening sees it: its simulations (the point, H x 1.04,
    p* x 1.04, then one probe per candidate), its residual r0 and its snow columns Js, and r_snow,
    what the snow alone could reach linearly."""
    model: Model
    cur: Fit
    pts: list
    probes: dict                       # name -> index of its probe in pts
    sims: list
    r0: np.ndarray
    Js: list
    r_snow: np.ndarray

    def plus(self, name, theta):
        """The current model's effects with ``name`` at ``theta``."""
        v = dict(self.cur.values)
        v[name] = tuple(theta)
        return effects_of(v)

    def entry(self, cols, r_ref, base_theta, lo, hi, rng) -> dict:
        """The screening's estimate for a term whose columns ``cols`` are linearised at
        ``base_theta`` (residual ``r_ref``), its step bounded to [lo, hi] from there."""
        J = np.column_stack(self.Js + cols)
        step = _bounded_step(J, r_ref, lo, hi)
        r1 = r_ref + J @ step
        theta = np.clip(base_theta + step[2:], rng[:, 0], rng[:, 1])
        return {"theta": tuple(float(t) for t in theta), "predicted_gain": float(self.r_snow @ self.r_snow - r1 @ r1),
                "predicted_score": float(r1 @ r1)}


def _screen_point(model: Model, cur: Fit, cands) -> _Screen:
    H, p = cur.H, cur.p_star
    E = cur.effects
    sc = _Screen(model, cur, [(H, p, E), (H * 1.04, p, E), (H, p * 1.04, E)], {}, [], None, [], None)
    for n in cands:
        pr = PARAM[n]["probe"]
        if pr is not None:
            sc.probes[n] = len(sc.pts)
            sc.pts.append((H, p, sc.plus(n, pr)))
    sc.sims = model.sims(sc.pts)
    sc.r0 = model.residual(sc.sims[0], E, H, p)
    sc.Js = [(model.residual(sc.sims[k], E, *sc.pts[k][:2]) - sc.r0) / 0.04 for k in (1, 2)]
    sc.r_snow = sc.r0 + np.column_stack(sc.Js) @ np.linalg.lstsq(np.column_stack(sc.Js), -sc.r0, rcond=None)[0]
    return sc


def _screen_frame(sc: _Screen, n: str, info: dict, rng) -> dict:
    """A survey-frame error: tested at the track's start, then fitted exactly on the current
    track (it needs no simulation; linear in the frame it is not, the points' normal distances
    to a curved track), then linearised there together with the snow, at most a third of a span
    from it."""
    model, H, p, sim = sc.model, sc.cur.H, sc.cur.p_star, sc.sims[0]
    start_chi2 = frame_at_start(model, sim)
    if start_chi2 < FRAME_START_CHI2:
        return {"theta": tuple(info["start"]), "predicted_gain": 0.0,
                "predicted_score": float(sc.r0 @ sc.r0), "frame_start_chi2": start_chi2}
    base_theta = _frame_fit(lambda th: model.residual(sim, sc.plus(n, th), H, p), info)
    r_ref = model.residual(sim, sc.plus(n, base_theta), H, p)
    cols = []
    for k in range(3):
        th = base_theta.copy()
        th[k] += info["scale"][k]
        cols.append((model.residual(sim, sc.plus(n, th), H, p) - r_ref) / info["scale"][k])
    reach = np.array(info["span"], float) / 3
    lo = np.maximum(-reach, rng[:, 0] - base_theta)
    hi = np.minimum(reach, rng[:, 1] - base_theta)
    return sc.entry(cols, r_ref, base_theta, lo, hi, rng)


def _screen_probe(sc: _Screen, n: str, info: dict, rng) -> dict:
    """A term with a probe: a switch (law or form) is its probe; any other term is linearised
    between the current point and its probe, its step bounded to 3 spans and its range and
    solved *with* those bounds (a linear extrapolation can run far out, a grip loss is not
    linear; and clipping an unbounded step afterwards is no solution when the columns are
    correlated)."""
    k = sc.probes[n]
    pr = np.array(info["probe"], float)
    st = np.array(info["start"], float)
    rp = sc.model.residual(sc.sims[k], sc.pts[k][2], sc.cur.H, sc.cur.p_star)
    if info.get("fixed"):
        return {"theta": tuple(pr), "predicted_gain": float(sc.r0 @ sc.r0 - rp @ rp),
                "predicted_score": float(rp @ rp)}
    cols = [(rp - sc.r0) / (pr - st)[0]]
    span = np.array(info["span"], float)
    lo = np.maximum(st - 3 * span, rng[:, 0]) - st
    hi = np.minimum(st + 3 * span, rng[:, 1]) - st
    return sc.entry(cols, sc.r0, st, lo, hi, rng)


def screen_candidates(model: Model, cur: Fit, cands) -> dict:
    """Predicted chi^2 gain of each candidate added to ``cur`` (the baseline, or the terms found
    so far) from one probe simulation: Gauss-Newton with the candidate's column and the snow
    columns, on all points, at the fit settings (``cur``'s own point simulated there too: its
    fit may have run in a worker, and its score at the converged settings).
    {name: {theta, predicted_gain, predicted_score}}."""
    sc = _screen_point(model, cur, cands)
    out = {}
    for n in cands:
        info = PARAM[n]
        rng = np.array(EFFECTS[n].ranges, float)
        out[n] = _screen_frame(sc, n, info, rng) if n == "survey_bias" else _screen_probe(sc, n, info, rng)
    return out


def _refit_job(run, law, obs, config, terms, H0, p0, theta0, max_sims, fallback=None, seed=None,
               pool=None, report=None):
    """One candidate's refit: its own Model and cache (``seed``: a point already simulated,
    (H, p*, Effects, SimResult), put in that cache), its simulations in ``pool`` (None: in this
    process, one after another; see refit_candidates). ``report``: called after each
    simulation. Returns (Fit, simulations)."""
    m = Model(run, law, obs, config=config, pool=pool, pool_single=pool is not None)
    m.report = report
    if seed is not None and seed[3] is not None:
        m.cache[m.key(*seed[:3])] = seed[3]
    f = fit_model(m, terms, H0=H0, p0=p0, theta0=theta0, max_sims=max_sims, fallback=fallback)
    return f, m.n_sims


def _refit_args(model: Model, cur: Fit, names, screen: dict, max_sims: int, continuation: bool) -> dict:
    """The arguments of each refit's _refit_job, by name (CONTINUED: cur's own continuation)."""
    run, obs = model.run, model.obs
    # cur's own simulation goes with every refit: its point is the continuation's start and
    # every candidate's nested point, so neither costs a simulation in the worker
    seed = (cur.H, cur.p_star, cur.effects, cur.sim)
    args = {}
    if continuation:
        args[CONTINUED] = (run, model.law, obs, model.config, cur.terms, cur.H, cur.p_star,
                           dict(cur.values), max_sims, None, seed)
    for n in names:
        H0, p0 = cur.H, cur.p_star
        theta0 = dict(cur.values)
        theta0[n] = tuple(screen[n]["theta"])
        fallback = None
        if PARAM[n].get("from_measured"):
            # a law switch: the best of the start grid and the current snow
            H0, p0 = best_start(model, effects_of(theta0), start_grid(run) + [(cur.H, cur.p_star)])
        else:
            # the screening's linear estimate is checked against the nested point (cur, with the
            # term at its neutral value; its simulation comes with the refit), and the fit
            # starts from the better on the fit points, so that a larger model does not start
            # worse than the one it contains
            fallback = dict(cur.values)
            fallback[n] = tuple(PARAM[n]["start"])
        args[n] = (run, model.law, obs, model.config, cur.terms + (n,), H0, p0, theta0, max_sims,
                   fallback, seed)
    return args


def refit_candidates(model: Model, cur: Fit, names, screen: dict, *, max_sims: int,
                     continuation: bool = False) -> dict:
    """Each candidate refitted together with the terms of ``cur`` and the snow, from their fitted
    values and the screening's estimate, side by side (threads here, their simulations in the
    pool). {name: Fit}; with
    ``continuation`` also cur's own terms refitted from its point with the same budget, under the
    key CONTINUED (the reference a further term's gain is taken against, see select_terms)."""
    args = _refit_args(model, cur, names, screen, max_sims, continuation)
    live = model.pool is not None and len(args) > 1
    if live:
        # the refits run side by side in threads of this process and send every simulation to
        # the shared pool, so that their Jacobian columns and trial steps fill all the cores
        # (one refit per worker process left a core idle once fewer refits than workers were
        # left, and ran a refit's own columns one after another). The numbers are the same:
        # each refit has its own cache, and a simulation does not depend on where it ran
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=len(args)) as threads:
            futs = {n: threads.submit(_refit_job, *a, pool=model.pool, report=model.report)
                    for n, a in args.items()}
            done = {n: f.result() for n, f in futs.items()}
    else:
        done = {n: _refit_job(*a) for n, a in args.items()}
    fits = {}
    for n, (f, k) in done.items():
        fits[n] = f
        model.n_sims += k
        if not live and model.report:
            for _ in range(k):
                model.report()
    return fits
