"""``ski-fmu diagnose``: where a simulation departs from a survey, which unmodelled effect causes
it, and how far the gap shrinks once the effect is added (DESIGN 8).

Observations and their noise (whitened residual r, chi^2 = r.r)
---------------------------------------------------------------
* positions: the signed cross-track offset of every survey point from the simulated track,
  over sigma_pos = sqrt(noise^2 + SIGMA_DISC^2) (noise: the survey header's ``noise_m``, else
  estimated from the residual's point-to-point roughness; SIGMA_DISC: the fit settings' own
  track error, the default step's 1-2 cm against the explicit reference);
* the total running time (header ``run_time_s``), sigma_T = sqrt(run_time_sd^2 + 0.03^2) s;
* point times (column ``t_s``) where the survey has them: the simulated time at the nearest
  track point minus t_s, sigma_t = sqrt(0.02^2 + 0.03^2) s;
* the snow's Table 1 measurements as priors on H and p* (their tension is evidence).

Method
------
1. *Baseline*: H and p* of the baseline law fitted to all of it (``fit_config`` settings), from
   the best of a 3x3 start grid around the measured snow, continued once from its best point.
2. *Where*: the cross-track residual along the track, smoothed over 3 points; the intervals where
   it exceeds 3 sigma_pos / sqrt(3) (3 sd of a 3-point mean), their onset, direction (inward/outward of the turn), phase
   (before/after the fall line) and the model's state there (speed, skid angle, whether the
   shear is saturated, i.e. |skid| > atan(v*/v): demand at capacity, tail depth ratio).
3. *Screening*: each candidate effect simulated once at a probe strength (one simulation per
   candidate, in parallel; survey_bias needs none, and is a candidate only where the track's
   start shows a frame error: FRAME_START_CHI2): a Gauss-Newton step with the baseline's
   Jacobian predicts the chi^2 each could remove. Only the promising ones are refitted
   (plastic_snow, a law switch that no probe at the compensating baseline snow predicts, always).
4. *Refit*: effect parameters and the baseline's H, p* together on 2 of every 3 survey points
   (the refits side by side in the pool; each from the better of the screening's estimate and
   the nested point, the term neutral), then each fitted point simulated at the converged
   settings and scored on the held-out third: score = chi^2_heldout (scaled to all points) +
   chi^2 of the run time + the snow's tension^2 + k ln(N) (a BIC-like penalty per parameter).
5. *Verdict* of the first term: ``none`` when the baseline is at noise level (or no candidate
   gains NONE_GAIN and the residual is near it); ``unexplained`` when the best candidate removes
   less than half of the excess chi^2; the winner by rank_key (the score, plus EFFECT_BURDEN for
   an effect, plus a construction term's squared distance from its estimate); a group of
   candidates when their scores are within GROUP_DELTA of each other either way (the data
   cannot separate them); without point times, a
   speed-effect winner is grouped with the other speed effects that remove SPEED_SHARE of its
   gain (all three are refitted then: positions and one running time cannot tell drag, speed
   friction and a slope offset apart); else the winning effect.
6. *Forward selection*: with the first term in the model, steps 3-5 again for the others (each
   candidate refitted together with the terms found so far and the snow, from their fitted
   values), and a further term is kept when it gains NONE_GAIN in score beyond its own penalty
   against the current model or, where that scores better, its continuation (the current model
   refitted beside the candidates with their budget: CONTINUED); at most MAX_TERMS terms. The
   verdict is then the ordered list of the terms found, and the ``waterfall`` the gap after
   each (baseline -> +A -> +A+B). Every fitted strength carries its standard deviation from
   the fit's Jacobian, (J^T J)^-1 of the whitened residual (a linear estimate: where the track
   responds non-linearly, as near a grip loss, take it as a scale).

The library holds physics effects, construction terms (the ski's bending and torsion scales,
camber, the sledge's load and centre of mass: what our ski and sledge files only estimate) and a
measurement effect (``ski_fmu.effects``). A verdict made of construction terms alone says that
the survey differs from our estimated ski and sledge, not that an unmodelled effect acts.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects
from ski_fmu.engine import RIGHT, SimulationError
from ski_fmu.runs import load_run

from .fit import FINAL_CONFIG, FIT_CONFIG, Budget, Case, least_squares_fit, simulate_case, tension_sigma
from .jobs import make_pool, pool_size
from .metrics import compare, track_length
from .tracks import Track

# The diagnosis's fit settings: FIT_CONFIG with the step's pose block (its contact tangent in p_z
# and the three rotations, about 3/4 of the tangent's cost) renewed every second step. Against
# the default step on the 24 truths of benchmark v2 (perturbed simulators with their effects, at
# the fits' recording): largest track difference 1.70 cm, median 0.02 cm, under SIGMA_DISC; 0.76x
# the wall time, side by side. The paper's WC case, side by side: the same verdict and figures
# (plastic_snow, 129x at the same snow, 98 simulations) in 75 s instead of 95. Benchmark v2 at
# these settings: the same 18 of 24 right as before them (the same six wrong), 33.5 min alone
# (49 min on another day, not side by side). Its track is rougher at the 1 % difference step,
# which the diagnosis's continued fits absorb but reproduce's single fit does not
# (fit.FIT_CONFIG). Not the engine's default: on 100x hard XT snow the turn widens to 11.8 m from
# Howe's 10.2 m (README, the step), beyond the fits' H bounds.
DIAGNOSIS_CONFIG = replace(FIT_CONFIG, pose_every=2)

SIGMA_DISC = 0.02        # m: track error of the fit settings (the default step: 1.0-1.8 cm Eq. 8)
SIGMA_T_DISC = 0.03      # s: their running-time error (XT 7.96 vs 7.93 s)
DEFAULT_NOISE = 0.03     # m, a theodolite survey, when the header does not say
DEFAULT_T_SD = 0.04      # s, video timing of the total running time
POINT_T_SD = 0.02        # s, one video frame
MIN_POINTS = 9           # 6 to fit, 3 held out
GROUP_DELTA = 6.0        # score difference below which two candidates are not separated
EXPLAINED_MIN = 0.5      # share of the excess chi^2 a winner must remove
NONE_CHI2 = 1.6          # baseline chi^2 per observation below which the residual is noise ...
NONE_MAX = 4.0           # ... if also no whitened residual exceeds this
# ... and the fitted snow lies within this many sd of its measurement: a residual at the noise
# with the snow far off is the snow standing in for the effect (first benchmark, seed 1, case 9:
# a WC edge-angle offset of -3.1 deg fitted to the noise by H at -8.0 sd and p* at -4.8 sd, called
# none; the surveys without an effect reached 3.3 sd at most, in both benchmarks)
NONE_TENSION = 5.0
NONE_GAIN = 10.0         # a candidate must gain this much score (strong evidence, as a BIC) ...
NONE_CHI2_WEAK = 3.0     # ... else a residual below this chi^2 per observation is called none
SPEED_EFFECTS = ("air_drag", "speed_friction", "slope_offset")
SPEED_SHARE = 0.9        # without point times: a speed effect removing this share of the winner's gain is grouped
MAX_TERMS = 3            # terms a forward selection may find
NEXT_REFITS = 2          # candidates refitted with the terms found so far, per further step
NEXT_SIMS = 7            # simulations of such a refit (it starts from the terms' fitted values)
NEXT_MIN_GAIN = 0.5 * NONE_GAIN   # predicted gain a candidate needs to be refitted at a further step
# A further term must gain NONE_GAIN times the chi^2 per degree of freedom its fit leaves (when
# above 1): an F-test's scaling. The scores count the residual as independent noise; a misfit
# of model form is not (it is smooth along the track), and any flexible term then gains tens
# in score while the residual stays several times the noise (benchmark v2 at 50cf4a6, case 8: a
# survey-frame error found, then com_lateral +17 and snow_gradient +25 at 2.5 and 1.6 chi^2
# per degree of freedom). A real further effect brings the residual to the noise (about 1).
CLOSE_DELTA = 10.0       # a candidate scoring within this of the winner is reported as a close alternative
TENSION_FLAG = 3.0       # sigma: the snow's tension beyond which the attribution is flagged
EFFECT_BURDEN = CLOSE_DELTA   # score an effect must beat every construction term by to be named
AT_LIMIT = 0.01          # share of a term's allowed range: a fitted value this close to a bound is
                         # at the range's limit (a stand-in for a gap the term does not describe)
# A survey-frame error is a candidate only where the track's start shows it. Every simulation
# starts at the survey's start point with its initial velocity, so a physics or model-form gap
# grows from nothing (its cross-track offset ~ s^2 near the start: a curvature difference),
# while a frame shift is a constant offset there and a rotation about the origin a linear one.
# The start's evidence is the chi^2 that a + b s removes from the offsets of the first
# FRAME_START_SHARE of the track beyond c s^2; it must reach FRAME_START_CHI2 (2 degrees of
# freedom at p = 0.003, a 3-sigma test). Without it a frame error was the flexible extra term of
# benchmark v2 (at b89c5f2: 4 of 13 failures, the paper's case among them). Calibrated on seed 0's
# 24 cases against the nominal model: 0.4-7.2 on the 21 without a frame error, 30-176 on the 3
# with one.
# A further term's own strength must differ from its neutral value by FURTHER_Z of its standard
# deviations (a Wald test, from the fit's Jacobian). Its score gain alone can come from the snow
# refitted with it (the fits stop at their budgets, so the nested fit's snow is not the optimum):
# benchmark v2 case 12 (no effect) took a snow gradient of 0.078 +- 0.037 (2.1 sd) for a gain of
# 32 in score, the snow moving from 0.77 / 202 to 0.72 / 167. The sd is not scaled by the
# dispersion (the needed gain is): scaled, it refused the true further terms of cases 19 and 23
# (benchmark v2 at fb61bc4: 16/24, 8 of 15 above the floor; unscaled 17/24, 9 of 15).
FURTHER_Z = 3.0
# At a further step the current model is refitted beside the candidates, from its own point with
# their budget (its continuation). Every fit stops at its budget, so a candidate's gain holds the
# snow's and the earlier terms' further convergence as well as its own effect: in benchmark v2 a
# bend_fore moving 2.1 of its sd gained 123 in score (case 4), a com_lateral at 0.1 sd 188
# (case 23), where a linear model gives z^2 (4.5). Where the continuation scores better it
# replaces the current model, and a further term must gain its NONE_GAIN against that.
CONTINUED = "(continued)"
# The baseline's snow fit is continued from its best point while a continuation (a fresh trust
# region, a candidate's budget) stopped at its budget still gains BASELINE_TOL in chi^2, at most
# BASELINE_ROUNDS times: in benchmark v2 case 21 (WC) the fit had not left the H-p* valley after
# one continuation (447 in score; 137.5 converged, H 0.154 -> 0.059 N/mm^3).
BASELINE_ROUNDS = 4
BASELINE_TOL = NEXT_MIN_GAIN
FRAME_START_SHARE = 0.3
FRAME_START_CHI2 = 12.0
FRAME_START_MIN_POINTS = 4     # three coefficients and one degree of freedom

# per effect: start value, scale (finite-difference step), span (the size of a first step: the
# optimiser's unit, so that its initial trust region reaches typical values), probe (screening)
SNOW_FD, SNOW_SPAN = 0.04, 0.5      # in ln H, ln p*: 4 % differences, first steps up to ~50 %
PARAM = {
    "air_drag": dict(start=(0.0,), scale=(0.2,), span=(0.5,), probe=(0.3,)),
    "speed_friction": dict(start=(0.0,), scale=(0.003,), span=(0.008,), probe=(0.004,)),
    "edge_angle_offset": dict(start=(0.0,), scale=(1.0,), span=(3.0,), probe=(2.0,)),
    "slope_offset": dict(start=(0.0,), scale=(0.3,), span=(1.0,), probe=(0.5,)),
    "snow_gradient": dict(start=(0.0,), scale=(0.03,), span=(0.1,), probe=(0.05,)),
    # a law switch: set to the paper's e2/e_max = 0.90 (not fitted; counted as one parameter) and
    # refitted from the *measured* snow, since the elastic baseline's snow compensates the law
    "plastic_snow": dict(start=(0.90,), scale=(0.02,), span=(0.05,), probe=(0.90,), fixed=True,
                         from_measured=True),
    "survey_bias": dict(start=(0.0, 0.0, 0.0), scale=(0.1, 0.1, 0.3), span=(0.3, 0.3, 1.0), probe=None),
    # construction terms: factors on the files' estimates (start 1) and offsets (start 0), each
    # with its estimate's sd (half the library's typical range, see ESTIMATED_TERMS below)
    "bend_fore": dict(start=(1.0,), scale=(0.05,), span=(0.3,), probe=(1.2,), estimate_sd=0.1),
    "bend_tail": dict(start=(1.0,), scale=(0.05,), span=(0.3,), probe=(1.2,), estimate_sd=0.1),
    "torsion": dict(start=(1.0,), scale=(0.05,), span=(0.3,), probe=(1.2,), estimate_sd=0.1),
    "camber": dict(start=(1.0,), scale=(0.1,), span=(0.5,), probe=(1.4,), estimate_sd=0.15),
    "com_height": dict(start=(0.0,), scale=(0.005,), span=(0.03,), probe=(0.02,), estimate_sd=0.015),
    "com_lateral": dict(start=(0.0,), scale=(0.003,), span=(0.02,), probe=(0.015,), estimate_sd=0.01),
    "extra_mass": dict(start=(0.0,), scale=(3.0,), span=(15.0,), probe=(10.0,), estimate_sd=10.0),
    # a model-form switch (the ski bending under the boot): not fitted, counted as one parameter
    "plate_binding": dict(start=(1.0,), scale=(1.0,), span=(1.0,), probe=(1.0,), fixed=True),
}
# Construction terms are estimates: the library gives a typical range for each (ski_fmu.effects:
# bending and torsion 0.8-1.2, camber 0.7-1.3, centre of mass +-3 cm high and +-2 cm sideways, up
# to 20 kg of load), read as the estimate's 2-sigma interval (estimate_sd). A term fitted beyond
# TENSION_FLAG of them is flagged: a torsion x2.07 stood in for a true 3 deg edge-angle offset in
# benchmark v2 case 4. As a prior in the fits and scores (tried at 758c99d: benchmark v2 9 of 15
# above the floor against 10, median shrink 2.8x against 6.9x) it kept the construction terms
# from absorbing the perturbed simulators' model-form gaps, which then went unexplained or to an
# effect; so it only flags, and orders the candidates (rank_key).
ESTIMATED_TERMS = tuple(n for n, info in PARAM.items() if "estimate_sd" in info)


class DiagnosisError(ValueError):
    """Bad input for a diagnosis (one line for the user)."""


@dataclass
class Observations:
    survey: Track
    sigma_pos: float                   # the sigmas are built by set_noise
    sigma_T: float | None              # None: the survey has no run time
    sigma_t: float | None              # None: no point times
    held: np.ndarray                   # bool (n,): held-out points
    noise_source: str = ""
    noise_pos: float = DEFAULT_NOISE   # m: the survey's own point noise (sigma_pos without the model's)
    sd_T: float = DEFAULT_T_SD         # s: the survey's run-time noise
    disc_pos: float = SIGMA_DISC       # m: the fit settings' track error
    disc_T: float = SIGMA_T_DISC       # s: their run-time (and point-time) error
    disc_source: str = "assumed (SIGMA_DISC, SIGMA_T_DISC)"

    def set_noise(self, noise_pos=None, disc_pos=None, disc_T=None) -> None:
        """Update the survey noise or the fit settings' error and the sigmas built from them."""
        if noise_pos is not None:
            self.noise_pos = noise_pos
        if disc_pos is not None:
            self.disc_pos = disc_pos
        if disc_T is not None:
            self.disc_T = disc_T
        self.sigma_pos = math.hypot(self.noise_pos, self.disc_pos)
        self.sigma_T = math.hypot(self.sd_T, self.disc_T) if self.survey.run_time is not None else None
        self.sigma_t = math.hypot(POINT_T_SD, self.disc_T) if self.survey.t is not None else None

    @property
    def n_obs(self) -> int:
        return len(self.survey) * (2 if self.sigma_t else 1) + (1 if self.sigma_T else 0)


def _rough_noise(offsets) -> float:
    """Point scatter from second differences (robust): for white noise sd(d2) = sqrt(6) sigma."""
    d2 = np.diff(offsets, 2)
    if len(d2) < 3:
        return DEFAULT_NOISE
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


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
    def _key(self, H, p, eff: Effects):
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
        keys = [self._key(*pt) for pt in points]
        todo = {}
        for k, pt in zip(keys, points):
            if k not in self.cache and k not in todo:
                todo[k] = self._case(*pt)
        spare = set()
        if todo and self.pool is not None and self.spare:
            free = pool_size(self.pool) - len(todo)
            while free > 0 and self.spare:
                pt = self.spare.pop(0)
                k = self._key(*pt)
                if k not in self.cache and k not in todo:
                    todo[k] = self._case(*pt)
                    spare.add(k)
                    free -= 1
        if todo:
            cases = list(todo.values())
            if self.pool is not None and (len(cases) > 1 or self.pool_single):
                results = list(self.pool.map(_safe_sim, cases))
            else:
                results = [_safe_sim(c) for c in cases]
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


def construction_tension(eff: Effects) -> np.ndarray:
    """The construction terms' distances from their estimates in the estimates' sd
    (ESTIMATED_TERMS order; 0 where a term is off)."""
    return np.array([(getattr(eff, n) - PARAM[n]["start"][0]) / PARAM[n]["estimate_sd"]
                     for n in ESTIMATED_TERMS])


def tension2(eff: Effects) -> float:
    """The sum of the construction terms' squared distances from their estimates, in sd: their
    Gaussian priors' -2 ln density up to a constant, in the score's units (rank_key)."""
    return float(np.sum(construction_tension(eff) ** 2))


def _safe_sim(case):
    try:
        return simulate_case(case)
    except SimulationError:
        return None


def effects_of(values: dict) -> Effects:
    """The Effects of fitted term values {name: (v, ...)}, each value clipped to its range."""
    out = {}
    for name, theta in values.items():
        vals = [min(max(float(v), lo), hi) for v, (lo, hi) in zip(theta, EFFECTS[name].ranges)]
        out[name] = vals if len(vals) > 1 else vals[0]
    return Effects.from_json(out)


def _terms(terms) -> tuple:
    if terms is None:
        return ()
    return (terms,) if isinstance(terms, str) else tuple(terms)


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
        are fitted to the noise by the snow wherever the track is not (a misfit of 2.5 per degree
        of freedom in the positions read 1.7 with the times, benchmark v2 case 8)."""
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
    obs = model.obs
    fitmask = ~obs.held
    free, fixed = [], {}                 # free: (name, k) per free parameter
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
    start_sims = model.n_sims
    seen = []

    def unpack(z):
        x = np.asarray(z) * scale
        values = {name: list(v) for name, v in fixed.items()}
        for name in terms:
            if name not in fixed:
                values[name] = list(PARAM[name]["start"])
        for (name, k), v in zip(free, x[2:]):
            values[name][k] = float(v)
        values = {name: tuple(values[name]) for name in terms}
        return H0 * math.exp(x[0]), p0 * math.exp(x[1]), values

    def evaluate_many(zs):
        pts = [unpack(z) for z in zs]
        effs = [effects_of(v) for _, _, v in pts]
        new = len({model._key(H, p, e) for (H, p, _), e in zip(pts, effs)} - set(model.cache))
        if model.n_sims - start_sims + new > max_sims and seen:
            raise Budget(f"stopped at the budget of {max_sims} simulations (best point returned)")
        sims = model.sims([(H, p, e) for (H, p, _), e in zip(pts, effs)])
        seen.append(True)
        return [(model.residual(sim, e, H, p, mask=fitmask), (H, p, v, sim, e))
                for (H, p, v), e, sim in zip(pts, effs, sims)]

    if fallback is not None:
        xf = np.clip(np.array([0.0, 0.0] + [fallback.get(name, PARAM[name]["start"])[k] for name, k in free])
                     / scale, lo + 1e-9, hi - 1e-9)
        (r_start, _), (r_fb, _) = evaluate_many([x0, xf])
        if float(r_fb @ r_fb) < float(r_start @ r_start):
            x0 = xf
    res = least_squares_fit(evaluate_many, x0, lo, hi, np.array(fds) / scale, max_nfev=50)
    H, p, values, sim, eff = res.payload
    cov = res.covariance()
    sd_x = np.sqrt(np.diag(cov)) * scale if cov is not None else np.full(len(scale), math.nan)
    sd = {name: [math.nan] * len(EFFECTS[name].params) for name in terms}
    for (name, k), v in zip(free, sd_x[2:]):
        sd[name][k] = float(v)
    blocks = {}
    if cov is not None:
        for name in terms:
            idx = [2 + j for j, (n, _) in enumerate(free) if n == name]
            if idx and len(idx) == len(EFFECTS[name].params):
                c = cov[np.ix_(idx, idx)] * np.outer(scale[idx], scale[idx])
                blocks[name] = tuple(tuple(float(v) for v in row) for row in c)
    n_params = 2 + sum(len(EFFECTS[n].params) for n in terms)
    n_pos = int(fitmask.sum())          # the residual's first entries (Model.residual)
    chi2_held, total = score_of(model, H, p, eff, sim, n_params) if score else (math.nan, math.nan)
    return Fit(terms=terms, values=values, H=H, p_star=p, chi2_fit=res.cost, chi2_held=chi2_held,
               score=total, n_params=n_params, sims=model.n_sims - start_sims, sim=sim,
               sd={n: tuple(v) for n, v in sd.items()}, cov=blocks,
               snow_sd=(float(sd_x[0]), float(sd_x[1])),
               n_fit=len(res.r), chi2_pos=float(res.r[:n_pos] @ res.r[:n_pos]), n_pos=n_pos,
               budget_spent=res.budget_spent)


START_GRID = ((0.6, 1.0, 1.6), (0.75, 1.0, 1.33))   # x measured H, x measured p*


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


def _refit_job(run, law, obs, config, terms, H0, p0, theta0, max_sims, fallback=None, seed=None,
               pool=None, report=None):
    """One candidate's refit: its own Model and cache (``seed``: a point already simulated,
    (H, p*, Effects, SimResult), put in that cache), its simulations in ``pool`` (None: in this
    process, one after another; see refit_candidates). ``report``: called after each
    simulation. Returns (Fit, simulations)."""
    m = Model(run, law, obs, config=config, pool=pool, pool_single=pool is not None)
    m.report = report
    if seed is not None and seed[3] is not None:
        m.cache[m._key(*seed[:3])] = seed[3]
    f = fit_model(m, terms, H0=H0, p0=p0, theta0=theta0, max_sims=max_sims, fallback=fallback)
    return f, m.n_sims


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
    if model.pool is not None and len(cases) > 1:
        sims = list(model.pool.map(_safe_sim, cases))
    else:
        sims = [_safe_sim(c) for c in cases]
    for f, sim in zip(fits, sims):
        if model.report:
            model.report()
        f.coarse_score, f.sim = f.score, sim
        f.chi2_held, f.score = score_of(model, f.H, f.p_star, f.effects, sim, f.n_params)


# ---------------------------------------------------------------------------------------------
def observations(run, survey: Track) -> Observations:
    if len(survey) < MIN_POINTS:
        raise DiagnosisError(f"{survey.path or 'the survey'} has {len(survey)} points: a diagnosis "
                             f"needs at least {MIN_POINTS} (a third is held out from the fits)")
    if survey.run is not None and survey.run != run.name:
        raise DiagnosisError(f"{survey.path or 'the survey'} is a track of run {survey.run!r}, "
                             f"not of {run.name!r} (header 'run')")
    length = float(track_length(survey.xy)[-1])
    if not 0.6 * run.track_length <= length <= 1.4 * run.track_length or np.hypot(*survey.xy[0]) > 2.0:
        raise DiagnosisError(
            f"{survey.path or 'the survey'} does not look like a track of run {run.name}: it is "
            f"{length:.1f} m long (the run's s = {run.track_length:g} m) and starts "
            f"{np.hypot(*survey.xy[0]):.1f} m from the origin")
    meta = survey.meta
    held = (np.arange(len(survey)) % 3) == 1
    noise = meta.get("noise_m")
    src = "survey header noise_m"
    try:
        noise = float(noise) if noise is not None else None
    except ValueError:
        noise = None
    if noise is None:
        noise, src = DEFAULT_NOISE, "default (header has no noise_m)"
    try:
        t_sd = float(meta.get("run_time_noise_s", DEFAULT_T_SD))
    except ValueError:
        t_sd = DEFAULT_T_SD
    obs = Observations(survey=survey, sigma_pos=math.nan, sigma_T=None, sigma_t=None, held=held,
                       noise_source=src, noise_pos=noise, sd_T=t_sd)
    obs.set_noise()                    # the sigmas from the noise and the fit settings' error
    return obs


def where(model: Model, fit: Fit) -> dict:
    """The residual along the track and the intervals beyond what survey noise explains."""
    sim, sv, o = fit.sim, model.obs.survey, model.obs
    if sim is None:
        return {"intervals": [], "s_m": [], "offset_m": []}
    c = compare(sim.ref, sv.xy, sim_t=sim.t, survey_t=sv.t)
    off = c.offset
    sm = np.convolve(np.pad(off, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    thr = 3.0 * o.sigma_pos / math.sqrt(3.0)      # 3 sd of a 3-point mean of the noise
    over = np.abs(sm) > thr
    cum = track_length(sim.ref)
    k_fall = int(np.argmin(np.abs(sim.heading)))
    s_fall = float(cum[k_fall])
    turn = np.sign(np.nanmean(np.diff(np.unwrap(np.radians(sim.heading))))) or -1.0
    # heading decreasing = counter-clockwise seen from +z = turn centre on the left (+ offsets)
    inward_sign = 1.0 if turn < 0 else -1.0
    intervals = []
    k = 0
    n = len(off)
    while k < n:
        if not over[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and over[j + 1]:
            j += 1
        s0, s1 = float(c.s_sim[k]), float(c.s_sim[j])
        i_t = int(np.argmin(np.abs(cum - s0)))
        v = float(sim.speed[i_t])
        skid = float(sim.attack[i_t])
        d = sim.depth[i_t, RIGHT]
        mean_off = float(np.mean(sm[k:j + 1]))
        intervals.append({
            "s_from_m": s0, "s_to_m": s1, "onset_s_m": s0, "onset_t_s": float(sim.t[i_t]),
            "peak_offset_m": float(off[k:j + 1][np.argmax(np.abs(off[k:j + 1]))]),
            "direction": "inward" if mean_off * inward_sign > 0 else "outward",
            "phase": "before the fall line" if s0 < s_fall else "after the fall line",
            "model_there": {"speed_m_s": v, "skid_angle_deg": skid,
                            "shear_saturated": bool(abs(math.radians(skid)) > math.atan2(0.03, max(v, 1e-3))),
                            "tail_to_max_depth": float(d[14:19].mean() / max(d.max(), 1e-12))}})
        k = j + 1
    # growth: a steady drift grows along the track, a threshold jumps
    absoff = np.abs(sm)
    first, last = absoff[: max(1, n // 3)].mean(), absoff[-max(1, n // 3):].mean()
    return {"s_m": c.s_sim.tolist(), "offset_m": off.tolist(), "smoothed_offset_m": sm.tolist(),
            "time_residual_s": None if c.time_residual is None else c.time_residual.tolist(),
            "threshold_m": thr, "intervals": intervals, "fall_line_s_m": s_fall,
            "growth": {"first_third_mean_abs_m": float(first), "last_third_mean_abs_m": float(last),
                       "shape": _shape(absoff, thr)}}


def _shape(absoff, thr) -> str:
    """How the smoothed |residual| runs along the track, against the noise threshold ``thr``."""
    n = len(absoff)
    if absoff.max() < thr:
        return "at noise level"
    d = np.diff(absoff)
    jump = d.max() if len(d) else 0.0
    if jump > 0.5 * absoff.max() and absoff.max() > 3.3 * thr:
        return "a jump (threshold, e.g. a grip loss)"
    if absoff[: n // 3].max() > thr and abs(absoff[-n // 3:].mean() - absoff[: n // 3].mean()) < 0.67 * thr:
        return "present from the start, roughly constant (an offset of the frame or of the start)"
    return "a steady drift growing along the track"


def separating_measurement(names) -> str:
    names = set(names)
    if names <= set(SPEED_EFFECTS):
        return ("times along the track (GNSS or synchronised video point times) would separate them: "
                "drag grows with v^2, speed friction with v, a slope offset acts from the start")
    if "survey_bias" in names:
        return "a control point of the survey frame (or the start and end points measured twice)"
    return "speed and penetration measurements along the track (times, groove depth)"


def check_candidates(baseline: str, candidates) -> list:
    """The candidate terms (default: the whole library; plastic_snow for an elastic baseline
    only), checked."""
    if baseline not in ("elastic", "hypoplastic"):
        raise DiagnosisError(f"unknown baseline {baseline!r}: use elastic or hypoplastic")
    cands = list(candidates) if candidates else [n for n in LIBRARY if not (n == "plastic_snow" and baseline == "hypoplastic")]
    for n in cands:
        if n not in EFFECTS or not EFFECTS[n].library:
            raise DiagnosisError(f"unknown effect {n!r}: the library has {', '.join(LIBRARY)}")
        if n == "plastic_snow" and baseline == "hypoplastic":
            raise DiagnosisError("plastic_snow is a candidate for an elastic baseline only "
                                 "(the hypoplastic law has it)")
    return cands


def fit_baseline(model: Model, *, max_sims, max_sims_continue, rounds: int = BASELINE_ROUNDS) -> Fit:
    """Step 1: H and p* of the baseline law, from the best of the start grid, then continued from
    its best point with a candidate's budget, again while a continuation stopped at its budget
    still gained BASELINE_TOL, at most ``rounds`` times (every candidate's refit also continues
    the snow fit, so an unconverged baseline would make any extra parameter look useful, and the
    floor's evidence is measured against this baseline too)."""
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
        est = _rough_noise(compare(base.sim.ref, survey.xy).offset)
        obs.set_noise(noise_pos=max(est, 0.01))
        obs.noise_source = f"estimated from the residual's roughness ({est:.3f} m)"
    return base


def screened_tension2(name: str, entry: dict) -> float:
    """The squared distance from its estimate (in sd, as in rank_key) of a construction term at
    its screened value ``entry["theta"]``; 0 for any other term (construction_tension is 0 there)."""
    return tension2(effects_of({name: tuple(entry["theta"])}))


def _refit_names(screen: dict, cands, n_refit: int, obs: Observations, first: bool) -> list:
    """Which candidates to refit: the n_refit most promising (a law switch always at the first
    step; at a further step only those predicted to gain NEXT_MIN_GAIN, since a further term
    must gain NONE_GAIN to be kept), and without point times every speed effect once one of
    them is among them."""
    order = sorted(screen, key=lambda n: -screen[n]["predicted_gain"])
    always = [n for n in order if PARAM[n].get("from_measured")] if first else []
    floor = 0.0 if first else NEXT_MIN_GAIN
    names = (always + [n for n in order if screen[n]["predicted_gain"] > floor
                       and n not in always])[:max(n_refit, len(always))]
    # the nuisance alternative: an effect is named only if it beats the construction terms by
    # EFFECT_BURDEN in rank_key, which charges a construction value its squared distance from
    # its estimate, so the construction term that screens best *by that key* (its predicted gain
    # less its screened value's tension^2) is refitted beside the effects. At the first step it
    # is added unless it is among them. At a further step (which keeps its cost) it takes the
    # last effect's place, if no construction term is among them and the screening ranks it
    # above that effect by the same key (the effect's predicted gain less EFFECT_BURDEN). By
    # gain alone, benchmark v2 case 22 (no effect) refitted a torsion x1.4 (screened gain 96,
    # 4.5 sd from its estimate) as the only alternative to an edge-angle offset (104), while
    # bend_tail screened 92 at 1.1 sd; and case 4's second step refitted com_lateral (screened
    # 112) in place of its true air drag (162, beside a slope offset at 165).
    def key(n):                  # rank_key's charges at the screened value, against the gain
        return screen[n]["predicted_gain"] - burden(n) - screened_tension2(n, screen[n])
    nuisance = sorted((n for n in order if EFFECTS[n].construction and screen[n]["predicted_gain"] > floor),
                      key=lambda n: -key(n))
    if nuisance and names and nuisance[0] not in names:
        if first or len(names) < 2:
            names.append(nuisance[0])
        elif not any(EFFECTS[n].construction for n in names) and key(nuisance[0]) > key(names[-1]):
            names[-1] = nuisance[0]
    if obs.sigma_t is None and any(n in SPEED_EFFECTS for n in names):
        # without point times the speed effects leave nearly the same signature (DESIGN 8):
        # refit them all, so that the verdict can name the group they form
        names += [n for n in SPEED_EFFECTS if n in cands and n not in names]
    return names


def refit_candidates(model: Model, cur: Fit, names, screen: dict, *, max_sims: int,
                     continuation: bool = False) -> dict:
    """Each candidate refitted together with the terms of ``cur`` and the snow, from their fitted
    values and the screening's estimate, side by side (threads here, their simulations in the
    pool). {name: Fit}; with
    ``continuation`` also cur's own terms refitted from its point with the same budget, under the
    key CONTINUED (the reference a further term's gain is taken against, see select_terms)."""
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
            # worse than the one it contains. Before, only an estimate beyond one span was
            # checked. Measured on benchmark v2 (with the nuisance rules of _refit_names): the
            # same 18 of 24 right, four verdicts changed in form, 3 % fewer simulations; it can also
            # cost: case 4's bend_tail, started from the nested point, ended at a score of 464
            # where its estimate's start had reached 314
            fallback = dict(cur.values)
            fallback[n] = tuple(PARAM[n]["start"])
        args[n] = (run, model.law, obs, model.config, cur.terms + (n,), H0, p0, theta0, max_sims,
                   fallback, seed)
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


def at_limit(fit: Fit) -> list:
    """The parameters of the term ``fit`` added that ended within AT_LIMIT of their allowed
    range's ends: [(name, value, bound), ...]."""
    if not fit.terms or PARAM[fit.effect].get("fixed"):
        return []
    info = EFFECTS[fit.effect]
    out = []
    for pname, v, (lo, hi) in zip(info.params, fit.theta, info.ranges):
        tol = AT_LIMIT * (hi - lo)
        if v <= lo + tol or v >= hi - tol:
            out.append((pname, float(v), lo if v <= lo + tol else hi))
    return out


def _limit_text(fit: Fit) -> str:
    return ", ".join(f"{p} {v:.3g} at {b:g}" for p, v, b in at_limit(fit)) or "inside its range"


def _ranked(fits: dict) -> list:
    """The refits that may win, best first. A term that ended at the limit of its allowed
    range may not: what it fits is not the effect it describes (seen in the benchmark: a snow
    gradient of 0.50 per 10 m, its range's end, on a survey holding none). An effect is ranked
    behind a construction term unless it scores EFFECT_BURDEN better: the ski and sledge files
    are estimates, so a construction term's value is expected to be off, while naming an effect
    is a claim (scores are chi^2 + k ln N, so 10 is a likelihood ratio of e^5, about 150); by less
    where the construction value is fitted far from its estimate (rank_key)."""
    ok = [f for f in fits.values() if not at_limit(f)]
    return sorted(ok, key=rank_key)


def rank_key(fit: Fit) -> float:
    """What the ranking of the refits at one step sorts by: the score, plus EFFECT_BURDEN if the
    added term is an effect, plus the construction terms' squared distances from their estimates
    (their prior's -2 ln density up to a constant, in the score's units). The fits themselves are
    not held near the estimates (tried at 758c99d: the construction terms then no longer take up
    the perturbed simulators' model-form gaps), but a construction value fitted several sd off is
    as much a claim as an effect: benchmark v2 case 4 took a torsion x2.07 (10.7 sd, score 258)
    over its true edge-angle offset (3.0 deg, fitted 5.0 at a score of 310)."""
    return fit.score + burden(fit.effect) + tension2(fit.effects)


def burden(name: str) -> float:
    """EFFECT_BURDEN for an effect, 0 for a construction term (see _ranked)."""
    return 0.0 if EFFECTS[name].construction else EFFECT_BURDEN


def strength_z(fit: Fit) -> float:
    """The Wald test's z of the term ``fit`` added: |value - neutral| / sd for one parameter (the
    sd the Jacobian's at the noise the survey states; not scaled by the fit's dispersion: the
    score gain a further term needs already grows with it, see further_gain_needed, and scaling
    both refused the true further terms of benchmark v2 cases 19 and 23 at fb61bc4). For several
    parameters the joint test, W = d' C^-1 d with their covariance C, as the z of the same
    p-value: a frame error's shift and rotation are strongly correlated, each sd alone is large
    (5.6 m, 16 deg in case 23) while together they are well determined. inf for a switch, which
    has no sd, and where the sd is unknown: the test cannot refuse it."""
    if not fit.terms or PARAM[fit.effect].get("fixed"):
        return math.inf
    d = np.array(fit.theta, float) - np.array(PARAM[fit.effect]["start"], float)
    sds = fit.sd.get(fit.effect, ())
    if len(sds) != len(d) or not all(isinstance(s, float) and math.isfinite(s) and s > 0.0 for s in sds):
        return math.inf
    if len(d) == 1:
        return float(abs(d[0]) / sds[0])
    C = fit.cov.get(fit.effect)
    try:
        W = float(d @ np.linalg.solve(np.array(C, float), d)) if C is not None else math.nan
    except np.linalg.LinAlgError:
        W = math.nan
    if not (math.isfinite(W) and W >= 0.0):
        return float(np.max(np.abs(d) / np.array(sds)))      # the marginal test: conservative
    from scipy.stats import chi2, norm
    p = float(chi2.sf(W, len(d)))
    return math.inf if p <= 0.0 else float(norm.isf(0.5 * p))


def further_gain_needed(fit: Fit) -> float:
    """The score a further term's fit must gain to be kept: NONE_GAIN, times the chi^2 per degree
    of freedom the fit leaves when that is above 1 (see the constants)."""
    return NONE_GAIN * max(1.0, fit.dispersion)


def _law_first(base: Fit, fits: dict, at_noise: bool):
    """The law before the terms within it: a law switch (plastic_snow for an elastic baseline)
    that gains NONE_GAIN is the first term, whatever else scores better alone; construction
    terms and effects are then sought within that law. Without this a form switch that also
    keeps the elastic runs' grip (the plate binding: 40 % more edge capacity) was chosen first on
    the paper's case from the perturbed simulator, and the law's screening at the next step, at
    a snow that compensates the elastic law, never asked for its refit. ((term, note), fit) or
    None."""
    if at_noise:
        return None
    laws = [f for n, f in fits.items() if PARAM[n].get("from_measured") and not at_limit(f)]
    if not laws:
        return None
    f = min(laws, key=lambda x: x.score)
    gain = base.score - f.score
    if gain < NONE_GAIN:
        return None
    better = [g.effect for g in fits.values() if g.score < f.score]
    note = (f"the law first: {f.effect} gains {gain:.0f} in score"
            + (f" ({', '.join(better)} scored better alone; sought within the law next)" if better else ""))
    return (f.effect, note), f


def _term(best: Fit, ranked: list, cur_score: float, obs: Observations) -> tuple:
    """(term, note) of the winner ``best`` among the ``ranked`` refits: its name, or the group
    of candidates the data cannot separate from it (names, best first) with the measurement
    that would separate them."""
    limit = 2 if obs.sigma_t else 3
    gain = cur_score - best.score
    # without point times the speed effects differ only where the skis skid, by less than the
    # refits' own error: those that remove nearly as much as the winner (SPEED_SHARE of its
    # gain) join its group
    speed = not obs.sigma_t and best.effect in SPEED_EFFECTS
    # within GROUP_DELTA either way: a candidate ranked behind the winner (by the burden or its
    # estimate's tension, rank_key) that fits better by more is separated by the data, and a
    # flag reports it (attribution_flags)
    group = [f.effect for f in ranked if abs(f.score - best.score) < GROUP_DELTA
             or (speed and f.effect in SPEED_EFFECTS and cur_score - f.score >= SPEED_SHARE * gain)][:limit]
    if len(group) > 1:
        return group, "the data cannot separate " + ", ".join(group) + "; " + separating_measurement(group)
    return best.effect, ""


def select_terms(model: Model, base: Fit, cands, screen0: dict, *, n_refit: int, max_sims: int,
                 max_terms: int, final_config, at_noise: bool, chi2_per: float, log) -> list:
    """Steps 3-6: screening, refits and the decision, first for one term, then for each further
    term with those found so far in the model (forward selection). Returns the steps: dicts with
    the screening, the refitted fits, the decision (``term``: a name, a group list or None;
    ``note``) and the chosen fit."""
    obs = model.obs
    steps, cur, remaining = [], base, list(cands)
    for level in range(max_terms):
        first = level == 0
        # every remaining candidate is screened again: what the first screening ranked low can
        # be what is left once a large gap is fitted (a drag's run time behind a model-form gap
        # of a metre, seen in the benchmark)
        screen = screen0 if first else _screen(model, cur, remaining)
        names = _refit_names(screen, list(screen), n_refit if first else NEXT_REFITS, obs, first)
        log(("screening: " if first else f"term {level + 1}, screening with {', '.join(cur.terms)}: ")
            + ", ".join(f"{n} {screen[n]['predicted_gain']:.0f}"
                        for n in sorted(screen, key=lambda n: -screen[n]["predicted_gain"])))
        if not names:
            if first:
                term, note, winner = _verdict(base, {}, at_noise, obs, chi2_per)
                steps.append(dict(screen=screen, fits={}, term=term, note=note, fit=winner))
            break
        log(f"refits: {', '.join(names)} ...")
        fits = refit_candidates(model, cur, names, screen,
                                max_sims=max_sims if first else min(max_sims, NEXT_SIMS),
                                continuation=not first)
        if final_config is not None:
            rescore_converged(model, list(fits.values()), config=final_config)
        cont = fits.pop(CONTINUED, None)
        if cont is not None and cont.score < cur.score:
            # the current model itself was not converged: its continuation replaces it, and
            # every candidate's gain is taken against that (see CONTINUED)
            log(f"{' + '.join(cur.terms)} continued: score {cur.score:.1f} -> {cont.score:.1f}")
            steps[-1]["fit"] = cont
            steps[-1]["continued_from_score"] = cur.score
            cur = cont
        if first:
            law = _law_first(base, fits, at_noise)
            if law is not None:
                (term, note), winner = law
            else:
                # provisional: a first term that removes less than half of the excess on its own
                # is kept while further terms are sought, and judged with them at the end
                term, note, winner = _verdict(base, fits, at_noise, obs, chi2_per, provisional=max_terms > 1)
            if winner is None:
                steps.append(dict(screen=screen, fits=fits, term=term, note=note, fit=None))
                break
        else:
            z = {f.effect: strength_z(f) for f in fits.values()}
            ranked = _ranked(fits)
            weak = [f for f in ranked if z[f.effect] < FURTHER_Z]
            ranked = [f for f in ranked if z[f.effect] >= FURTHER_Z]
            if not ranked:
                why = ("every further term refitted ends at the limit of its range" if not weak else
                       "no further term's strength is " + f"{FURTHER_Z:g} sd from its neutral value ("
                       + ", ".join(f"{f.effect} {z[f.effect]:.1f} sd" for f in weak) + ")")
                steps.append(dict(screen=screen, fits=fits, term=None, fit=None, note=why))
                break
            best = ranked[0]
            gain = cur.score - best.score
            need = further_gain_needed(best)
            if gain < need:
                steps.append(dict(screen=screen, fits=fits, term=None, fit=None,
                                  note=f"no further term gains {need:.0f} in score (best: "
                                       f"{best.effect}, {gain:+.1f}; {NONE_GAIN:g} times the chi^2 "
                                       f"per degree of freedom left, {best.dispersion:.2f})"))
                break
            (term, note), winner = _term(best, ranked, cur.score, obs), best
        steps.append(dict(screen=screen, fits=fits, term=term, note=note, fit=winner))
        cur = winner
        named = term if isinstance(term, list) else [term]
        remaining = [n for n in remaining if n not in named and n not in cur.terms]
        if not remaining:
            break
    found = [st for st in steps if st["fit"] is not None]
    if found:
        excess = base.score - obs.n_obs
        share = (base.score - found[-1]["fit"].score) / excess if excess > 0 else 0.0
        if share < EXPLAINED_MIN:
            terms = " + ".join("/".join(t) if isinstance(t, list) else t for t in (st["term"] for st in found))
            steps.insert(0, dict(screen=steps[0]["screen"], fits=steps[0]["fits"], term="unexplained",
                                 fit=None, unexplained=True,
                                 note=f"the best terms found ({terms}) remove {100 * max(share, 0):.0f} % of "
                                      "the excess chi^2 (less than half)"))
    return steps


def attribution_flags(run, steps: list, final: Fit | None) -> list:
    """What the verdict cannot vouch for: close alternatives to a term found, a group mixing a
    construction term with an effect, the final snow's tension beyond TENSION_FLAG sigma (the
    terms may stand in for something the library lacks)."""
    flags = []
    for st in steps:
        win = st.get("fit")
        if win is None:
            continue
        named = st["term"] if isinstance(st["term"], list) else [st["term"]]
        if len(named) > 1 and len({EFFECTS[n].construction for n in named}) > 1:
            flags.append(f"{' / '.join(named)}: a construction estimate and an effect leave the same "
                         "track here; which one acts the survey cannot say")
        close = [(f.effect, f.score - win.score) for f in st["fits"].values()
                 if f.effect not in named and f.score - win.score < CLOSE_DELTA]
        for name, d in sorted(close, key=lambda x: x[1]):
            if d < 0:
                f = st["fits"][name]
                why = ("it ends at its range's limit" if at_limit(f) else
                       f"an effect must beat a construction term by {EFFECT_BURDEN:g}, and a construction "
                       "value pays its squared distance from its estimate" if rank_key(f) > rank_key(win) else
                       "the selection's rules (a law first, a further term's Wald test) did not keep it")
                flags.append(f"{win.effect}: {name} fits better (score {d:+.1f}) but is not named: {why}")
            else:
                flags.append(f"{win.effect}: {name} fits nearly as well (score +{d:.1f})")
    if final is not None:
        tn = tension_sigma(run, final.H, final.p_star)
        worst = max(tn, key=lambda k: abs(tn[k]))
        if abs(tn[worst]) > TENSION_FLAG:
            flags.append(f"the fitted snow's {'H' if worst == 'H' else 'p*'} is {tn[worst]:+.1f} sigma from its "
                         "measurement: the terms found may stand in for something the library lacks")
        for n, z in zip(ESTIMATED_TERMS, construction_tension(final.effects)):
            if abs(z) > TENSION_FLAG:
                flags.append(f"{n} is fitted {z:+.1f} sigma from its estimate ({final.values[n][0]:.3g}): "
                             "it may stand in for something the library lacks")
    return flags


def diagnose(run, survey: Track, baseline: str = "hypoplastic", *, candidates=None, workers=None,
             config=DIAGNOSIS_CONFIG, progress=None, log=None, max_sims_baseline=12, max_sims_refit=10,
             n_refit: int = 2, final_config=FINAL_CONFIG, max_terms: int = MAX_TERMS,
             scheduler: str | None = None) -> dict:
    """The diagnosis (see the module docstring); returns the JSON document of DESIGN 9.
    ``workers``: local processes (default one per core; 1: this process only); ``scheduler``:
    a Dask scheduler's address (default $SKI_FMU_SCHEDULER) to run the simulations there."""
    wall0 = time.perf_counter()
    run = load_run(run)
    cands = check_candidates(baseline, candidates)
    obs = observations(run, survey)
    log = log or (lambda m: None)
    pool = make_pool(workers, scheduler)
    bar = None
    if progress is None:
        progress = sys.stderr.isatty()
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_sims_baseline + len(cands) + n_refit * max_sims_refit, unit="sim",
                   desc=f"diagnose {run.name}", file=sys.stderr, leave=False)
    try:
        model = Model(run, baseline, obs, config=config, pool=pool)
        if bar is not None:
            def tick():
                if bar.n >= bar.total:
                    bar.total += 10
                bar.update(1)
            model.report = tick
        # a law switch's refit starts from the best of the start grid with the switch on, which
        # does not depend on the baseline: those simulations fill the cores the baseline fit's
        # lone trial steps leave idle (it has 10 on the paper's WC case)
        model.spare = [(h, q, effects_of({n: PARAM[n]["probe"]})) for n in cands
                       if PARAM[n].get("from_measured") for h, q in start_grid(run)]
        log(f"baseline {baseline}: fitting H and p* ...")
        base = fit_baseline(model, max_sims=max_sims_baseline, max_sims_continue=max_sims_refit)
        chi2_per, at_noise = _noise_test(model, base)
        log(f"baseline: chi2/obs {chi2_per:.1f} (fit settings)")
        screen0 = _screen(model, base, cands)
        # the fits' own settings may be the converged ones but for what is recorded and the pose
        # block's renewal (DIAGNOSIS_CONFIG): then their scores stand and nothing is simulated again
        rescore = None if final_config is None or scores_stand(config, final_config) else final_config
        if rescore is not None:
            rescore_converged(model, [base], config=rescore)
        chi2_per, at_noise = _noise_test(model, base)
        steps = select_terms(model, base, cands, screen0, n_refit=n_refit, max_sims=max_sims_refit,
                             max_terms=max_terms, final_config=rescore, at_noise=at_noise,
                             chi2_per=chi2_per, log=log)
        found = [st for st in steps if st["fit"] is not None]
        if steps and steps[0].get("unexplained"):
            found = []
        final = found[-1]["fit"] if found else None
        first = found[0]["fit"] if found else None
        same_snow = None
        if first is not None and final_config is not None:
            # the paper's comparison: the baseline law at the first term's (fitted) snow
            sim = _safe_sim(Case(run, baseline, first.H, first.p_star, config=final_config,
                                 on_divergence="stop"))
            if sim is not None:
                same_snow = compare(sim.ref, survey.xy).max_deviation
    finally:
        if pool is not None:
            pool.shutdown()
        if bar is not None:
            bar.close()
    return _document(run, survey, baseline, model, base, steps, final, same_snow, config,
                     final_config, cands, time.perf_counter() - wall0)


def _params(fit: Fit, name: str) -> dict:
    return dict(zip(EFFECTS[name].params, [float(v) for v in fit.values[name]]))


def _params_sd(fit: Fit, name: str) -> dict:
    return dict(zip(EFFECTS[name].params, [float(v) for v in fit.sd.get(name, ())]))


def _document(run, survey, baseline, model, base, steps, final, same_snow, config, final_config,
              cands, wall) -> dict:
    """Step 7: the JSON document (DESIGN 9) from the steps."""
    obs = model.obs
    chi2_per, _ = _noise_test(model, base)
    loc = where(model, base)
    before = _metrics(base, survey)
    first = steps[0] if steps else {"screen": {}, "fits": {}, "term": "unexplained", "note": ""}
    ranking = []
    for n in cands:
        f = first["fits"].get(n)
        sc = first["screen"].get(n, {"predicted_gain": None, "theta": PARAM[n]["start"]})
        row = {"effect": n, "construction": EFFECTS[n].construction,
               "screened_gain": sc["predicted_gain"], "refitted": f is not None}
        if f is not None:
            m = _metrics(f, survey)
            row.update(params=_params(f, n), params_sd=_params_sd(f, n),
                       score=f.score, score_gain=base.score - f.score,
                       at_range_limit=[p for p, _, _ in at_limit(f)],
                       max_deviation_after_m=m["max_deviation_m"],
                       heldout_rms_after_m=_heldout_rms(f, model),
                       run_time_error_after_s=m["run_time_error_s"], time_rms_after_s=m["time_rms_s"],
                       tension_sigma=tension_sigma(run, f.H, f.p_star),
                       fitted_snow={"H_N_mm3": f.H / 1e9, "p_star_kPa": f.p_star / 1e3})
        else:
            row.update(params=dict(zip(EFFECTS[n].params, [float(v) for v in sc["theta"]])),
                       score=None, score_gain=None, max_deviation_after_m=None,
                       heldout_rms_after_m=None)
        ranking.append(row)
    ranking.sort(key=lambda r: (r["score"] is None, r["score"] if r["score"] is not None
                                else -(r["screened_gain"] or 0.0)))
    unexplained = bool(steps) and steps[0].get("unexplained", False)
    tried = [st for st in steps if st["fit"] is not None]
    found = [] if unexplained else tried
    terms = [st["term"] for st in found]
    if not found:
        verdict = first["term"]
    elif len(found) == 1:
        verdict = terms[0]
    else:
        verdict = terms
    note = "; ".join(st["note"] for st in found if st.get("note")) if found else first.get("note", "")
    waterfall = [{"terms": [], "added": None, "score": base.score,
                  "max_deviation_m": before["max_deviation_m"], "rms_m": before["rms_m"],
                  "heldout_rms_m": _heldout_rms(base, model), "run_time_error_s": before["run_time_error_s"],
                  "time_rms_s": before["time_rms_s"], "shrink_max_deviation": 1.0,
                  "fitted_snow": {"H_N_mm3": base.H / 1e9, "p_star_kPa": base.p_star / 1e3,
                                  "H_rel_sd": base.snow_sd[0], "p_star_rel_sd": base.snow_sd[1]},
                  "params": {}, "params_sd": {}}]
    for st in tried:
        f = st["fit"]
        m = _metrics(f, survey)
        waterfall.append({
            "terms": list(f.terms), "added": st["term"], "kept": not unexplained, "score": f.score,
            "score_before_continuation": st.get("continued_from_score"),
            "max_deviation_m": m["max_deviation_m"], "rms_m": m["rms_m"],
            "heldout_rms_m": _heldout_rms(f, model), "run_time_error_s": m["run_time_error_s"],
            "time_rms_s": m["time_rms_s"],
            "shrink_max_deviation": shrink_ratio(before["max_deviation_m"], m["max_deviation_m"]),
            "fitted_snow": {"H_N_mm3": f.H / 1e9, "p_star_kPa": f.p_star / 1e3,
                            "H_rel_sd": f.snow_sd[0], "p_star_rel_sd": f.snow_sd[1]},
            "params": {n: _params(f, n) for n in f.terms},
            "params_sd": {n: _params_sd(f, n) for n in f.terms}})
    after = _metrics(final, survey) if final is not None else before
    named = [n for t in terms for n in (t if isinstance(t, list) else [t])]
    doc = {
        "run": run.name, "baseline": baseline, "verdict": verdict,
        "verdict_kind": ("terms" if len(found) > 1 else "group" if found and isinstance(terms[0], list)
                         else "effect" if found else verdict),
        "verdict_terms": terms, "verdict_note": note,
        "construction_only": bool(named) and all(EFFECTS[n].construction for n in named),
        "attribution_flags": attribution_flags(run, found, final),
        "waterfall": waterfall,
        "where": [{"s_from_m": iv["s_from_m"], "s_to_m": iv["s_to_m"]} for iv in loc["intervals"]],
        "where_detail": loc,
        "ranking": ranking,
        "further_steps": [{"screened": {n: v["predicted_gain"] for n, v in st["screen"].items()},
                           "refitted": {n: {"score": f.score, "params": _params(f, n),
                                            "params_sd": _params_sd(f, n)}
                                        for n, f in st["fits"].items()},
                           "term": st["term"], "note": st.get("note", "")}
                          for st in steps[(2 if unexplained else 1):]],
        "baseline_fit": {"H_N_mm3": base.H / 1e9, "p_star_kPa": base.p_star / 1e3,
                         "tension_sigma": tension_sigma(run, base.H, base.p_star), "score": base.score,
                         "chi2_per_observation": chi2_per},
        "max_deviation_before_m": before["max_deviation_m"], "max_deviation_after_m": after["max_deviation_m"],
        "rms_before_m": before["rms_m"], "rms_after_m": after["rms_m"],
        "heldout_rms_before_m": _heldout_rms(base, model),
        "heldout_rms_after_m": _heldout_rms(final, model) if final is not None else _heldout_rms(base, model),
        "run_time_error_before_s": before["run_time_error_s"], "run_time_error_after_s": after["run_time_error_s"],
        "max_deviation_baseline_at_winner_snow_m": same_snow,
        "noise": {"sigma_pos_m": obs.sigma_pos, "source": obs.noise_source, "sigma_run_time_s": obs.sigma_T,
                  "sigma_point_time_s": obs.sigma_t, "survey_noise_m": obs.noise_pos,
                  "fit_settings_error_m": obs.disc_pos, "fit_settings_time_error_s": obs.disc_T,
                  "fit_settings_error_source": obs.disc_source},
        "survey": {"path": survey.path, "points": len(survey), "held_out_points": int(obs.held.sum()),
                   "observations": obs.n_obs,
                   "has_point_times": survey.t is not None, "run_time_s": survey.run_time},
        "simulations": model.n_sims + model.n_spare + (0 if final_config is None or final is None else 1),
        "settings": {"dt_s": config.dt, "n_sub": config.n_sub,
                     "scored_at": None if final_config is None else {"dt_s": final_config.dt, "n_sub": final_config.n_sub}},
        "wall_time_s": wall,
    }
    if survey.t is not None:
        doc["time_rms_before_s"] = before["time_rms_s"]
        doc["time_rms_after_s"] = after["time_rms_s"]
    doc["shrink"] = _shrink(doc)
    doc["_sims"] = {"before": base.sim, "after": final.sim if final is not None else None,
                    "winner_effects": final.effects if final is not None else Effects()}
    return doc


def _metrics(fit: Fit, survey: Track) -> dict:
    if fit.sim is None:
        return {"max_deviation_m": math.inf, "rms_m": math.inf, "run_time_error_s": None, "time_rms_s": None}
    track = fit.effects.transform_points(fit.sim.ref)
    c = compare(track, survey.xy, sim_t=fit.sim.t, survey_t=survey.t, sim_run_time=fit.sim.run_time,
                survey_run_time=survey.run_time)
    return {"max_deviation_m": c.max_deviation, "rms_m": c.rms, "run_time_error_s": c.run_time_error,
            "time_rms_s": c.time_rms}


def _heldout_rms(fit: Fit, model: Model):
    if fit is None or fit.sim is None:
        return None
    sv, held = model.obs.survey, model.obs.held
    track = fit.effects.transform_points(fit.sim.ref)
    return compare(track, sv.xy[held]).rms


def _screen(model: Model, cur: Fit, cands) -> dict:
    """Predicted chi^2 gain of each candidate added to ``cur`` (the baseline, or the terms found
    so far) from one probe simulation: Gauss-Newton with the candidate's column and the snow
    columns, on all points, at the fit settings (``cur``'s own point simulated there too: its
    fit may have run in a worker, and its score at the converged settings)."""
    H, p = cur.H, cur.p_star
    E = cur.effects

    def plus(name, theta):
        v = dict(cur.values)
        v[name] = tuple(theta)
        return effects_of(v)
    pts = [(H, p, E), (H * 1.04, p, E), (H, p * 1.04, E)]
    probes = {}
    for n in cands:
        pr = PARAM[n]["probe"]
        if pr is not None:
            probes[n] = len(pts)
            pts.append((H, p, plus(n, pr)))
    sims = model.sims(pts)
    r0 = model.residual(sims[0], E, H, p)
    Js = [(model.residual(sims[k], E, *pts[k][:2]) - r0) / 0.04 for k in (1, 2)]
    r_snow = r0 + np.column_stack(Js) @ np.linalg.lstsq(np.column_stack(Js), -r0, rcond=None)[0]
    out = {}
    for n in cands:
        info = PARAM[n]
        rng = np.array(EFFECTS[n].ranges, float)
        if n == "survey_bias":
            start_chi2 = frame_at_start(model, sims[0])
            if start_chi2 < FRAME_START_CHI2:
                out[n] = {"theta": tuple(info["start"]), "predicted_gain": 0.0,
                          "predicted_score": float(r0 @ r0), "frame_start_chi2": start_chi2}
                continue
            # a frame error needs no simulation, so it is fitted exactly on cur's track first:
            # linear in the frame it is not (the points' normal distances to a curved track: a
            # 0.4 m bias's linear estimate predicted chi^2 98 where its point scored 3252), then
            # linearised there together with the snow, at most a third of a span from it
            base_theta = _frame_fit(lambda th: model.residual(sims[0], plus(n, th), H, p), info)
            r_ref = model.residual(sims[0], plus(n, base_theta), H, p)
            cols = []
            for k in range(3):
                th = base_theta.copy()
                th[k] += info["scale"][k]
                cols.append((model.residual(sims[0], plus(n, th), H, p) - r_ref) / info["scale"][k])
            reach = np.array(info["span"], float) / 3
            lo = np.maximum(-reach, rng[:, 0] - base_theta)
            hi = np.minimum(reach, rng[:, 1] - base_theta)
        else:
            k = probes[n]
            pr = np.array(info["probe"], float)
            st = np.array(info["start"], float)
            rp = model.residual(sims[k], pts[k][2], H, p)
            if info.get("fixed"):        # a switch (law or form): the probe is the candidate
                out[n] = {"theta": tuple(pr), "predicted_gain": float(r0 @ r0 - rp @ rp),
                          "predicted_score": float(rp @ rp)}
                continue
            cols = [(rp - r0) / (pr - st)[0]]
            base_theta, r_ref = st, r0
            # a linear extrapolation can run far out (a grip loss is not linear): the step is
            # bounded to 3 spans and the term's range, and solved *with* those bounds (clipping
            # an unbounded step afterwards is no solution when the columns are correlated: a
            # frame rotation about the origin against its shift sent a 0.4 m survey bias to the
            # corner (-0.9, -0.9 m, -3 deg), worse than no bias, while the gain was that of the
            # free step)
            span = np.array(info["span"], float)
            lo = np.maximum(base_theta - 3 * span, rng[:, 0]) - base_theta
            hi = np.minimum(base_theta + 3 * span, rng[:, 1]) - base_theta
        J = np.column_stack(Js + cols)
        step = _bounded_step(J, r_ref, lo, hi)
        r1 = r_ref + J @ step
        theta = np.clip(base_theta + step[2:], rng[:, 0], rng[:, 1])
        out[n] = {"theta": tuple(float(t) for t in theta), "predicted_gain": float(r_snow @ r_snow - r1 @ r1),
                  "predicted_score": float(r1 @ r1)}
    return out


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


def _noise_test(model: Model, base: Fit) -> tuple:
    """(chi^2 per observation of the baseline without priors, whether it is at noise level: that,
    no whitened residual beyond NONE_MAX and the snow within NONE_TENSION sd of its measurement)."""
    r = model.residual(base.sim, Effects(), base.H, base.p_star, prior=False)
    chi2_per = float(r @ r) / model.obs.n_obs
    tn = tension_sigma(model.run, base.H, base.p_star)
    calm = max(abs(tn["H"]), abs(tn["p_star"])) < NONE_TENSION
    return chi2_per, chi2_per < NONE_CHI2 and float(np.max(np.abs(r))) < NONE_MAX and calm


def _verdict(base: Fit, fits: dict, at_noise: bool, obs: Observations, chi2_per: float = math.inf,
             provisional: bool = False):
    """The first term's verdict: (verdict, note, winning fit or None). With ``provisional``, a
    winner that gains NONE_GAIN but removes less than EXPLAINED_MIN of the excess chi^2 is
    returned so that further terms may be sought; the caller then checks the share of all terms
    together."""
    if at_noise:
        return "none", "the baseline's residual is at the survey's noise level", None
    if not fits:
        return "unexplained", "no candidate effect promises to reduce the residual", None
    ranked = _ranked(fits)
    if not ranked:
        return ("unexplained", "every candidate refitted ends at the limit of its range ("
                + ", ".join(f"{n} {_limit_text(f)}" for n, f in fits.items()) + ")", None)
    best = ranked[0]
    excess = base.score - obs.n_obs
    gain = base.score - best.score
    if gain < NONE_GAIN and chi2_per < NONE_CHI2_WEAK:
        return ("none", f"no candidate improves the score by {NONE_GAIN:g} or more (best: {best.effect}, "
                f"{gain:+.1f}) and the residual is close to the noise (chi^2 per observation "
                f"{chi2_per:.1f})", None)
    weak = gain < EXPLAINED_MIN * excess
    kept = provisional and weak and gain >= NONE_GAIN and excess > 0
    if not kept and (gain <= 0 or excess <= 0 or weak):
        return ("unexplained", f"the best candidate ({best.effect}) removes {100 * max(gain, 0) / max(excess, 1e-9):.0f} % "
                "of the excess chi^2 (less than half)", None)
    term, note = _term(best, ranked, base.score, obs)
    return term, note, best


def shrink_ratio(a, b):
    """|before| / |after| (None if either is unknown; 1 for no gap before or after)."""
    if a is None or b is None:
        return None
    a, b = abs(a), abs(b)
    return float(a / b) if b > 0 else (1.0 if a == 0 else math.inf)


def _shrink(doc) -> dict:
    return {"max_deviation": shrink_ratio(doc["max_deviation_before_m"], doc["max_deviation_after_m"]),
            "max_deviation_at_same_snow": shrink_ratio(doc.get("max_deviation_baseline_at_winner_snow_m"),
                                                       doc["max_deviation_after_m"]),
            "run_time_error": shrink_ratio(doc["run_time_error_before_s"], doc["run_time_error_after_s"]),
            "time_rms": shrink_ratio(doc.get("time_rms_before_s"), doc.get("time_rms_after_s"))}
