"""The diagnosis's settings: the fit settings it simulates at, the noise it assumes where the
survey does not say, the thresholds of its tests, and the library terms' parameters (PARAM).

Each constant says what it is and why; how its figure was reached (which benchmark case, which
run, what was measured) is the calibration record, ``docs/diagnosis-calibration.md``. Scores are
chi^2 + k ln N (a BIC), so a score difference of 10 is a likelihood ratio of e^5, about 150.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects

from ..fit import FIT_CONFIG


class DiagnosisError(ValueError):
    """Bad input for a diagnosis (one line for the user)."""


# ---- the unit of evidence
NONE_GAIN = 10.0         # a candidate must gain this much score (strong evidence, as a BIC) ...

# ---- the observations and their noise (observations)
SIGMA_DISC = 0.02        # m: track error of the fit settings (the default step: 1.0-1.8 cm Eq. 8)
SIGMA_T_DISC = 0.03      # s: their running-time error (XT 7.96 vs 7.93 s)
DEFAULT_NOISE = 0.03     # m, a theodolite survey, when the header does not say
DEFAULT_T_SD = 0.04      # s, video timing of the total running time
POINT_T_SD = 0.02        # s, one video frame
MIN_POINTS = 9           # 6 to fit, 3 held out

# ---- the fits (model)
# FIT_CONFIG with the step's pose block (its contact tangent in p_z and the three rotations,
# about 3/4 of the tangent's cost) renewed every second step: 0.76x the wall time, its track
# within SIGMA_DISC of the default step's. Not the engine's default: on very hard snow the
# turn widens beyond the fits' H bounds.
DIAGNOSIS_CONFIG = replace(FIT_CONFIG, pose_every=2)
# per effect: start value, scale (finite-difference step), span (the size of a first step: the
# optimiser's unit, so that its initial trust region reaches typical values), probe (screening)
SNOW_FD, SNOW_SPAN = 0.04, 0.5      # in ln H, ln p*: 4 % differences, first steps up to ~50 %
START_GRID = ((0.6, 1.0, 1.6), (0.75, 1.0, 1.33))   # x measured H, x measured p*
# The baseline's snow fit is continued from its best point while a continuation (a fresh trust
# region, a candidate's budget) stopped at its budget still gains BASELINE_TOL in chi^2, at most
# BASELINE_ROUNDS times: the H-p* valley is long and curved.
BASELINE_ROUNDS = 4
BASELINE_TOL = 0.5 * NONE_GAIN   # what a candidate needs to be refitted at a further step

# ---- the screening (screening)
# A survey-frame error is a candidate only where the track's start shows it. Every simulation
# starts at the survey's start point with its initial velocity, so a physics or model-form gap
# grows from nothing (its cross-track offset ~ s^2 near the start: a curvature difference),
# while a frame shift is a constant offset there and a rotation about the origin a linear one.
# The start's evidence is the chi^2 that a + b s removes from the offsets of the first
# FRAME_START_SHARE of the track beyond c s^2; it must reach FRAME_START_CHI2 (2 degrees of
# freedom at p = 0.003, a 3-sigma test).
FRAME_START_SHARE = 0.3
FRAME_START_CHI2 = 12.0
FRAME_START_MIN_POINTS = 4     # three coefficients and one degree of freedom
NEXT_REFITS = 2          # candidates refitted with the terms found so far, per further step
NEXT_SIMS = 7            # simulations of such a refit (it starts from the terms' fitted values)
NEXT_MIN_GAIN = 0.5 * NONE_GAIN   # predicted gain a candidate needs to be refitted at a further step

# ---- the verdict (selection)
NONE_CHI2 = 1.6          # baseline chi^2 per observation below which the residual is noise ...
NONE_MAX = 4.0           # ... if also no whitened residual exceeds this
# ... and the fitted snow lies within this many sd of its measurement: a residual at the noise
# with the snow far off is the snow standing in for the effect
NONE_TENSION = 5.0
NONE_CHI2_WEAK = 3.0     # ... else (no gain of NONE_GAIN) a residual below this chi^2 per observation is none
EXPLAINED_MIN = 0.5      # share of the excess chi^2 a winner must remove
GROUP_DELTA = 6.0        # score difference below which two candidates are not separated
SPEED_EFFECTS = ("air_drag", "speed_friction", "slope_offset")
SPEED_SHARE = 0.9        # without point times: a speed effect removing this share of the winner's gain is grouped
CLOSE_DELTA = 10.0       # a candidate scoring within this of the winner is reported as a close alternative
TENSION_FLAG = 3.0       # sigma: the snow's tension beyond which the attribution is flagged
# score an effect must beat every construction term by to be named: the ski and sledge files are
# estimates, so a construction value is expected to be off, while naming an effect is a claim
EFFECT_BURDEN = CLOSE_DELTA
AT_LIMIT = 0.01          # share of a term's allowed range: a fitted value this close to a bound is
                         # at the range's limit (a stand-in for a gap the term does not describe)

# ---- the forward selection (selection)
MAX_TERMS = 3            # terms a forward selection may find
# A further term must gain NONE_GAIN times the chi^2 per degree of freedom its fit leaves (when
# above 1): an F-test's scaling. The scores count the residual as independent noise; a misfit of
# model form is not (it is smooth along the track), and a real further effect brings it to ~1.
# A further term's own strength must also differ from its neutral value by FURTHER_Z of its
# standard deviations (a Wald test, from the fit's Jacobian, not scaled by the dispersion): its
# score gain alone can come from the snow refitted with it (the fits stop at their budgets).
FURTHER_Z = 3.0
# At a further step the current model is refitted beside the candidates, from its own point with
# their budget (its continuation): every fit stops at its budget, so a candidate's gain holds the
# snow's and the earlier terms' further convergence as well as its own effect. Where the
# continuation scores better it replaces the current model, and a further term must gain its
# NONE_GAIN against that.
CONTINUED = "(continued)"

# ---- the library's terms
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
# TENSION_FLAG of them is flagged, and the ranking charges its squared distance (rank_key); the
# fits are not held near the estimates, so that construction terms can still take up a gap of
# model form.
ESTIMATED_TERMS = tuple(n for n, info in PARAM.items() if "estimate_sd" in info)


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


def effects_of(values: dict) -> Effects:
    """The Effects of fitted term values {name: (v, ...)}, each value clipped to its range."""
    out = {}
    for name, theta in values.items():
        vals = [min(max(float(v), lo), hi) for v, (lo, hi) in zip(theta, EFFECTS[name].ranges)]
        out[name] = vals if len(vals) > 1 else vals[0]
    return Effects.from_json(out)


def construction_tension(eff: Effects) -> np.ndarray:
    """The construction terms' distances from their estimates in the estimates' sd
    (ESTIMATED_TERMS order; 0 where a term is off)."""
    return np.array([(getattr(eff, n) - PARAM[n]["start"][0]) / PARAM[n]["estimate_sd"]
                     for n in ESTIMATED_TERMS])


def tension2(eff: Effects) -> float:
    """The sum of the construction terms' squared distances from their estimates, in sd: their
    Gaussian priors' -2 ln density up to a constant, in the score's units (rank_key)."""
    return float(np.sum(construction_tension(eff) ** 2))


def burden(name: str) -> float:
    """EFFECT_BURDEN for an effect, 0 for a construction term (see selection.rank_key)."""
    return 0.0 if EFFECTS[name].construction else EFFECT_BURDEN
