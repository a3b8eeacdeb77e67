"""``ski-fmu diagnose-benchmark``: blind virtual surveys, diagnosed without being told the truth.

Two populations (``--population``):

``perturbed`` (the default, benchmark v2): every survey is made by a *perturbed* simulator, a
different but honest implementation of the same design: per case, its modelling choices
(binding, joint rule, plate cells, damping, pre-bend, edge roll, contact forms) and its
construction values (bending and torsion scales, camber, masses, inertia, centre of mass) are
drawn within their uncertainty (NUISANCE below) and not told to the diagnosis. A case holds no
effect (nuisance only), one or two library effects (physics or the survey frame, at a strength
drawn from the effect's typical range), or one effect outside the library (a hardness step);
half have point times. Rules fixed before the run (DESIGN 8, the issue's rulings): a case counts
towards the accuracy figure when the survey's own evidence for its truth (the true effects
refitted from their true strengths with the snow, on the diagnosis's points, noise and priors)
removes chi^2 >= FLOOR_CHI2; below it a verdict is right when it is ``none``, ``unexplained``,
the truth or a group that holds it. Right: no effect -> ``none`` or construction terms only;
library effects -> every true effect named (alone or in a group, order free), no other
physics term (construction terms may join: the perturbed ski is not ours); an outside effect ->
``none``/``unexplained``, construction terms only, or a verdict whose report flags its
attribution (a close alternative, a mixed group, the snow's tension beyond 3 sigma), never a
confident single name. Shrink against the noise-free truth (the sim-to-real gap), and against
the survey beside it.

A wrong case above the floor is told apart further: the truth's refit (the evidence fit) is
scored as the diagnosis scores its candidates and compared with the best score among every model
the diagnosis fitted. ``search``: the truth scores better and removes at least half the
baseline's excess chi^2, so a better search (screening, starts, budgets) could have named it;
``weak``: it scores better but removes less than half (the rules would call it `unexplained`:
the form gap dominates the residual); ``form``: it scores no better, so the survey, seen
through our model, is explained at least as well by something else, and no rule that picks by
the score names the truth (the perturbed simulator's form gap is taken up by other terms).

``own`` (the first benchmark, kept for comparison): surveys of our own model.
Each case: a run (WC or XT), a truth (one library effect at a random strength, no effect, or an
effect outside the library: a step change of hardness or a heavier sledge), random survey noise
(2-5 cm) and spacing (1.5-3 m), point times in half of the cases. A library effect's strength is
drawn from its typical range and raised (x1.6, up to MAX_RAISES times, within the effect's range)
until it moves what the survey observes - positions, its run time, point times where present - by
at least 3x that observable's noise *beyond what the baseline's own snow fit absorbs*: the
diagnosis's baseline fit of H and p* (its priors, weights and fit settings, 10 simulations) is run
on a noise-free survey of the truth simulated at those same fit settings, and the largest change
left is what counts. The refit of H and p* mimics part of many effects (a gradient, a run time
shifted by drag), and what it absorbs to noise level no diagnosis can see. The raw change at the
same snow is recorded too. An effect outside the library is raised (its first parameter) until
the survey sees it at all, 3x raw: an invisible one would test nothing. The survey itself is
sampled from the truth simulated at the converged settings (finer than the diagnosis's fit
settings), and the diagnosis runs on the survey alone.

Correct: the true effect named alone or within a group the diagnosis says it cannot separate
(<= 2 with point times, <= 3 without); ``none`` for no effect; for an effect outside the library,
``unexplained``/``none`` or an attribution whose shrink is small (< 2x, against the survey and
against the truth).

Shrink: the gap of the refitted baseline over that of the winner, in the observable the effect
moves (max deviation for path effects, the run-time / point-time error for speed effects); both
against the survey (noise included: a fit at noise level caps it at about the before-gap over
2.5 sd) and against the case's noise-free truth (the sim-to-real gap itself).
"""
from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects
from ski_fmu.engine import EngineConfig, simulate
from ski_fmu.runs import load_run

from .diagnosis import DIAGNOSIS_CONFIG, EXPLAINED_MIN, PARAM, Model, diagnose, fit_model, shrink_ratio
from .diagnosis.observations import observations
from .diagnosis.report import verdict_text
from .jobs import make_pool
from .metrics import compare, track_length
from .synth import sample_along, survey_from_result
from .tracks import Track

TRUTH_CONFIG = EngineConfig()          # converged: the default step, recorded every 0.01 s
OUTSIDE = ("hardness_step", "extra_mass")   # the own population's outside effects (extra_mass
                                            # is a construction term of the library since v2)
# the own population's library: the physics and measurement effects of the first benchmark
OWN_LIBRARY = ("air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
               "plastic_snow", "survey_bias")
FLOOR_CHI2 = 25.0                      # perturbed population: the evidence a case needs to count
STRENGTH = {                           # typical magnitudes drawn (sign random where it has one)
    "air_drag": lambda g: (g.uniform(0.25, 0.6),),
    "speed_friction": lambda g: (g.uniform(0.003, 0.008),),
    "edge_angle_offset": lambda g: (g.choice([-1, 1]) * g.uniform(1.5, 4.0),),
    "slope_offset": lambda g: (g.choice([-1, 1]) * g.uniform(0.4, 1.0),),
    "snow_gradient": lambda g: (g.choice([-1, 1]) * g.uniform(0.05, 0.12),),
    "plastic_snow": lambda g: (g.uniform(0.86, 0.94),),
    "survey_bias": lambda g: (g.uniform(-0.4, 0.4), g.uniform(-0.4, 0.4), g.uniform(-1.5, 1.5)),
    # the step's place: a fraction of the track's extent down the fall line (build_case makes it m)
    "hardness_step": lambda g: (g.choice([-1, 1]) * g.uniform(0.25, 0.4), g.uniform(0.3, 0.8)),
    "extra_mass": lambda g: (g.uniform(12, 25),),
}
MAX_RAISES = 6                         # x1.6 each, within the effect's range
VISIBLE = 3.0                          # x noise: a library effect's change beyond the snow, an outside one's raw
SCALABLE = {"air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
            "survey_bias"}
# outside effects are raised (their first parameter: the step's size, the mass) until the survey
# sees them at all (raw change >= VISIBLE): how much of them the snow absorbs is part of the test
RAISED_OUTSIDE = {"hardness_step": 1, "extra_mass": 1}
# the summary's detection curve: library cases by their change beyond the snow fit, x noise (a
# case is drawn at >= VISIBLE; how the share of correct verdicts grows with it is the diagnosis's power)
VISIBILITY_BANDS = ((0.0, 6.0), (6.0, 12.0), (12.0, math.inf))


def make_cases(n: int, seed: int, quick: bool = False) -> list[dict]:
    """The blind cases (kinds balanced: about 1/6 none, 1/8 outside the library, the rest spread
    over the library's effects)."""
    g = np.random.default_rng(seed)
    n_none = max(1, round(n / 6))
    n_out = max(1, round(n / 8)) if n >= 4 else 0
    kinds = ["none"] * n_none + [OUTSIDE[k % 2] for k in range(n_out)]
    lib = list(OWN_LIBRARY)
    g.shuffle(lib)
    while len(kinds) < n:
        kinds.append(lib[(len(kinds) - n_none - n_out) % len(lib)])
    kinds = kinds[:n]
    g.shuffle(kinds)
    cases = []
    for k, kind in enumerate(kinds):
        cases.append({
            "case": k, "truth": kind, "run": "XT" if quick or g.random() < 0.5 else "WC",
            "noise_m": float(g.uniform(0.02, 0.05)), "spacing_m": float(g.uniform(1.5, 3.0)),
            "times": bool(k % 2 == 0), "seed": int(g.integers(1 << 30)),
            "params": None if kind == "none" else [float(v) for v in STRENGTH[kind](g)]})
    return cases


def _truth_effects(kind, params) -> Effects:
    if kind == "none":
        return Effects()
    return Effects.from_json({kind: params if len(params) > 1 else params[0]})


SNOW_FIT_SIMS = 10                     # budget of the benchmark's snow-absorption fit
EVIDENCE_SIMS = 10                     # budget of the truth-evidence fit (truth_evidence)


def _obs_vector(track_res, pts_xy, pts_t, run_time, times: bool, noise: float) -> np.ndarray:
    """What a survey with points ``pts_xy`` (times ``pts_t``) and total time ``run_time`` sees of
    the simulated ``track_res``, whitened: offsets / noise, run time / 0.04 s, point times / 0.02 s."""
    c = compare(track_res.ref, pts_xy, sim_t=track_res.t, survey_t=pts_t if times else None,
                sim_run_time=track_res.run_time, survey_run_time=run_time)
    parts = [np.asarray(c.offset) / noise, [c.run_time_error / 0.04]]
    if times and c.time_residual is not None:
        parts.append(np.asarray(c.time_residual) / 0.02)
    return np.concatenate(parts)


def _survey_points(res, eff: Effects, case) -> tuple:
    """Noise-free survey points of ``res`` at the case's spacing (in the survey's frame) and their times."""
    s_pts = np.arange(0.0, track_length(res.ref)[-1], max(case["spacing_m"], 1.0))
    pts, t_pts = sample_along(res.ref, res.t, s_pts)
    return eff.transform_points(pts), t_pts


def _observed_change(res, ref, eff: Effects, case) -> float:
    """How far the effect (``res``: the run with it) moves what this survey observes away from
    the no-effect run ``ref``, at the same snow, in units of that observable's noise: the largest
    whitened change over positions, run time and point times."""
    pts, t_pts = _survey_points(res, eff, case)
    return float(np.max(np.abs(_obs_vector(ref, pts, t_pts, res.run_time, case["times"], case["noise_m"]))))


def snow_absorbed_change(run, law: str, res, eff: Effects, case, *, max_sims=SNOW_FIT_SIMS,
                         pool=None) -> tuple[float, dict]:
    """What is left of an effect after the baseline's own refit of the snow: the diagnosis's
    baseline fit (``fit_model`` with its priors and weights, at its fit settings, from the
    truth's snow) on a noise-free survey of ``res`` (the truth simulated at those same settings,
    so that the settings' own error does not count as change), then the largest whitened change
    left, as in ``_observed_change``. ``(net, fitted snow)``."""
    pts, t_pts = _survey_points(res, eff, case)
    survey = Track(xy=pts, t=t_pts if case["times"] else None,
                   meta={"run": run.name, "run_time_s": f"{res.run_time:.6f}", "noise_m": f"{case['noise_m']:.4f}"},
                   path=f"case {case.get('case', '')} (noise-free)")
    obs = observations(run, survey)
    obs.held = np.zeros(len(survey), bool)          # the absorption fit sees every point
    model = Model(run, law, obs, config=DIAGNOSIS_CONFIG, pool=pool)
    snow = run.paper_snow()
    fit = fit_model(model, None, H0=snow.H, p0=snow.p_star, max_sims=max_sims, score=False)
    if fit.sim is None:
        return math.inf, {}
    net = float(np.max(np.abs(_obs_vector(fit.sim, pts, t_pts, res.run_time, case["times"], case["noise_m"]))))
    return net, {"H_N_mm3": fit.H * 1e-9, "p_star_kPa": fit.p_star * 1e-3}


def build_case(case: dict, refs: dict, config=TRUTH_CONFIG, pool=None):
    """Simulate the case's truth (raising a weak effect's strength until the survey sees it beyond
    what the baseline's own snow fit absorbs) and sample its survey: ``(case, survey, truth)``."""
    kind, run = case["truth"], load_run(case["run"])
    law = "hypoplastic"
    baseline = "elastic" if kind == "plastic_snow" else "hypoplastic"
    params = case["params"]
    if kind == "hardness_step":        # drawn as a fraction of the track's extent down the slope
        params = [params[0], params[1] * float(np.max(refs[run.name].ref[:, 1]))]
    raw = net = 0.0
    absorbed_snow = res_fit = None
    for _ in range(MAX_RAISES + 1):
        eff = _truth_effects(kind, params)
        if kind == "plastic_snow":
            res_eff = simulate(run, law="hypoplastic", snow=run.paper_snow(e1_ratio=params[0] - 0.01,
                                                                            e2_ratio=params[0]),
                               config=config, progress=False)
        elif kind == "survey_bias":
            res_eff = refs[run.name]
        else:
            res_eff = simulate(run, law=law, effects=eff, config=config, progress=False) \
                if eff.active() else refs[run.name]
        if kind != "none":
            raw = net = _observed_change(res_eff, refs[run.name], eff, case)
        if kind not in SCALABLE and kind not in RAISED_OUTSIDE:
            break
        if raw >= VISIBLE:
            if kind in RAISED_OUTSIDE:     # seen: how much the snow absorbs is part of the test
                break
            # worth the fit: what does the baseline's snow absorb? (a survey-frame error has no
            # physics: its truth at the fit settings is the plain run, the same every attempt)
            if res_fit is None or kind != "survey_bias":
                phys = Effects() if kind == "survey_bias" else eff
                res_fit = simulate(run, law=law, effects=phys, config=DIAGNOSIS_CONFIG, progress=False)
            net, absorbed_snow = snow_absorbed_change(run, law, res_fit, eff, case, pool=pool)
            if net >= VISIBLE:
                break
        n_raised = RAISED_OUTSIDE.get(kind, len(params))
        new = [min(max(p * (1.6 if k < n_raised else 1.0), lo), hi)
               for k, (p, (lo, hi)) in enumerate(zip(params, EFFECTS[kind].ranges))]
        if new == params:              # at the end of the effect's range
            break
        params = new
    case = dict(case, params=params, observed_change_noise=raw, observed_change_net_noise=net,
                baseline=baseline)
    if absorbed_snow:
        case["absorbing_snow"] = absorbed_snow
    survey, truth = survey_from_result(res_eff, eff if kind == "survey_bias" else None,
                                       noise=case["noise_m"], spacing=case["spacing_m"],
                                       times=case["times"], seed=case["seed"])
    survey.meta.update({"run": run.name, "synthetic": "true", "noise_m": f"{case['noise_m']:.3f}",
                        "run_time_noise_s": "0.04", "source": "diagnose-benchmark (blind case)"})
    survey.path = f"case {case['case']}"
    return case, survey, truth


def truth_evidence(case: dict, survey: Track, doc: dict, pool=None, max_sims: int = EVIDENCE_SIMS,
                   with_score: bool = False):
    """The survey's own evidence for the truth, to tell a miss of the diagnosis from a survey that
    cannot show the effect: the chi^2 (on the diagnosis's fit points, with its noise, fit-settings
    error and priors, at its fit settings) that the true effect removes when it is fitted, with the
    snow, from its true strength (and, for the law switch plastic_snow, from the truth's snow),
    against the diagnosis's own baseline at its fitted snow. A library effect only (else None).
    The diagnosis needs a score gain of NONE_GAIN beyond the k ln N penalty of its parameters.
    ``with_score``: (evidence, the truth refit's score), see _evidence."""
    kind = case["truth"]
    if kind not in LIBRARY or not case.get("params"):
        return (None, None) if with_score else None
    ev = _evidence(case, survey, doc, {kind: tuple(case["params"])}, pool, max_sims)
    return ev if with_score else ev[0]


def _evidence(case: dict, survey: Track, doc: dict, truth: dict, pool, max_sims: int) -> tuple:
    """(evidence, score): the chi^2 that the terms ``truth`` ({name: values}) remove when they are
    fitted with the snow from those values (a law switch from the truth's snow), on the
    diagnosis's fit points with its noise, fit-settings error and priors, against its baseline at
    its fitted snow; and that refit's score as the diagnosis scores its candidates (held-out
    points, run time, the snow's tension, k ln N: diagnosis.model.score_of, from the same simulation),
    to compare with the best model the diagnosis tried (best_score_tried)."""
    run = load_run(case["run"])
    obs = observations(run, survey)
    nz = doc["noise"]
    obs.set_noise(noise_pos=nz["survey_noise_m"], disc_pos=nz["fit_settings_error_m"],
                  disc_T=nz["fit_settings_time_error_s"])
    model = Model(run, case["baseline"], obs, config=DIAGNOSIS_CONFIG, pool=pool)
    H, p = doc["baseline_fit"]["H_N_mm3"] * 1e9, doc["baseline_fit"]["p_star_kPa"] * 1e3
    (sim0,) = model.sims([(H, p, Effects())])
    r0 = model.residual(sim0, Effects(), H, p, mask=~obs.held)
    if "plastic_snow" in truth:
        snow = run.paper_snow()
        H, p = snow.H, snow.p_star
    fit = fit_model(model, tuple(truth), H0=H, p0=p, theta0=dict(truth), max_sims=max_sims)
    return float(r0 @ r0 - fit.chi2_fit), float(fit.score)


def best_score_tried(doc: dict) -> float:
    """The best score among every model the diagnosis fitted (its baseline, each refit of the
    first step, each further step's refits and the terms it kept): if the truth's refit scores
    no better, no rule that picks by the score could have named it; the survey, through our
    model, is explained at least as well by something else (the form gap)."""
    scores = [w["score"] for w in doc.get("waterfall", [])]
    scores += [r["score"] for r in doc.get("ranking", []) if r.get("score") is not None]
    scores += [f["score"] for st in doc.get("further_steps", []) for f in st.get("refitted", {}).values()]
    scores = [x for x in scores if x is not None and math.isfinite(x)]
    return min(scores) if scores else math.inf


def miss_kind(doc: dict, truth_score) -> str | None:
    """Why a wrong verdict is wrong (module docstring): ``form`` when the truth's refit scores no
    better than the best model the diagnosis tried; ``weak`` when it scores better but removes
    less than EXPLAINED_MIN of the baseline's excess chi^2 (what the rules call `unexplained`:
    the form gap dominates the residual); ``search`` when it scores better and would explain
    enough (a better search could have named it). None when unknown."""
    best = best_score_tried(doc)
    if truth_score is None or not math.isfinite(best):
        return None
    if truth_score >= best:
        return "form"
    base = doc["baseline_fit"]["score"]
    excess = base - doc["survey"]["observations"]      # as the diagnosis's own excess (select_terms)
    return "search" if excess > 0 and base - truth_score >= EXPLAINED_MIN * excess else "weak"


def gap_to_truth(sim, eff: Effects, truth: dict, times: bool) -> dict:
    """A model's gap to the case's reality, without the survey's noise: the noise-free survey
    points (in the survey's frame) against the simulated track as the diagnosis presents it."""
    if sim is None:
        return {"max_deviation_m": math.inf, "run_time_error_s": math.inf, "time_rms_s": math.inf}
    pts = np.asarray(truth["points"])
    xy = Effects.from_json(truth["effects"]).transform_points(pts[:, 1:3])
    c = compare(eff.transform_points(sim.ref), xy, sim_t=sim.t, survey_t=pts[:, 0] if times else None,
                sim_run_time=sim.run_time, survey_run_time=truth["run_time_s"])
    return {"max_deviation_m": c.max_deviation, "run_time_error_s": c.run_time_error,
            "time_rms_s": c.time_rms if times else None}


def correct(case: dict, doc: dict) -> bool:
    """The own population's rule (the first benchmark): see the module docstring."""
    if case.get("population") == "perturbed":
        return correct_perturbed(case, doc)
    v, kind = doc["verdict"], case["truth"]
    if kind == "none":
        return v == "none"
    if kind in OUTSIDE:
        if v in ("unexplained", "none"):
            return True
        # small against the survey and (where known) against the noise-free truth
        shs = [doc["shrink"]] + ([doc["shrink_to_truth"]] if "shrink_to_truth" in doc else [])
        return all(x is None or x < 2.0 for sh in shs
                   for x in (sh["max_deviation"], sh["run_time_error"], sh.get("time_rms")))
    if isinstance(v, list):
        return kind in v and len(v) <= (2 if case["times"] else 3)
    return v == kind


def _shrinks(before: dict, after: dict) -> dict:
    return {"max_deviation": shrink_ratio(before["max_deviation_m"], after["max_deviation_m"]),
            "run_time_error": shrink_ratio(before["run_time_error_s"], after["run_time_error_s"]),
            "time_rms": shrink_ratio(before.get("time_rms_s"), after.get("time_rms_s"))}


def case_shrink(case: dict, doc: dict, key: str = "shrink"):
    """The shrink of the observable the effect moves most: max deviation for path effects, the
    run-time / point-time error for speed effects (``key``: against the survey, ``shrink``, or
    against the case's noise-free truth, ``shrink_to_truth``)."""
    sh = doc[key]
    names = list(case["effects"]) if case.get("population") == "perturbed" else [case["truth"]]
    if names and all(n in ("air_drag", "speed_friction", "slope_offset") for n in names):
        vals = [x for x in (sh.get("time_rms"), sh["run_time_error"]) if x is not None]
        return max(vals) if vals else None
    return sh["max_deviation"]


# ---------------------------------------------------------------------------------------------
# benchmark v2: the perturbed simulator

PHYSICS = ("air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
           "survey_bias")        # the library effects a perturbed case may hold (hypoplastic truth)


def draw_form(g) -> dict:
    """The perturbed simulator's modelling choices and construction values (ModelForm fields),
    each within its uncertainty: the choices DESIGN 3-5 leave open (the model-form study's
    alternatives) and the estimates of the ski and sledge files (about +-15 %, camber +-25 %,
    centre of mass +-2 cm high and +-1 cm sideways)."""
    from ski_fmu.contact import CONTACT_FORMS
    plate = bool(g.random() < 0.25)
    return {
        # a plate bending under the boot flutters unless its joints are damped more (the study)
        "binding": "plate" if plate else "block",
        "damping_scale": 5.0 if plate else float(np.exp(g.uniform(math.log(0.5), math.log(2.0)))),
        "plate_cells": bool(g.random() < 0.5),
        "joint_rule": str(g.choice(["joint", "cell"])),
        "prebend": str(g.choice(["howe", "rest"])),
        "edge_roll": str(g.choice(["centre", "edge"])),
        "contact_forms": [f for f in CONTACT_FORMS if g.random() < 0.3],
        "bend_scale_fore": float(g.uniform(0.85, 1.15)),
        "bend_scale_tail": float(g.uniform(0.85, 1.15)),
        "torsion_scale": float(g.uniform(0.85, 1.15)),
        "camber_scale": float(g.uniform(0.75, 1.25)),
        "ski_mass_scale": float(g.uniform(0.9, 1.1)),
        "binding_mass_scale": float(g.uniform(0.85, 1.15)),
        "sledge_inertia_scale": float(g.uniform(0.85, 1.15)),
        "com_height_offset": float(g.uniform(-0.02, 0.02)),
        "com_lateral_offset": float(g.uniform(-0.01, 0.01)),
    }


def make_perturbed_cases(n: int, seed: int) -> list[dict]:
    """The v2 cases: about 1/6 nuisance only, 1/8 an outside effect, 1/5 two library effects,
    1/12 the paper's case (an elastic baseline on the hypoplastic survey: plastic_snow is
    missing), the rest one effect (every PHYSICS effect in turn); half with point times; each
    with its own perturbed simulator (draw_form)."""
    g = np.random.default_rng(seed)
    n_none, n_out = max(1, round(n / 6)), max(1, round(n / 8))
    n_two = max(1, round(n / 5)) if n >= 5 else 0
    n_paper = max(1, round(n / 12)) if n >= 8 else 0
    kinds = ["none"] * n_none + ["outside"] * n_out + ["two"] * n_two + ["paper"] * n_paper
    kinds += ["one"] * max(0, n - len(kinds))
    kinds = kinds[:n]
    g.shuffle(kinds)
    lib = list(PHYSICS)
    g.shuffle(lib)
    cases, k1 = [], 0
    for k, kind in enumerate(kinds):
        if kind in ("none", "paper"):
            effects = {}
        elif kind == "outside":
            effects = {"hardness_step": [float(g.choice([-1, 1]) * g.uniform(0.25, 0.4)), float(g.uniform(0.3, 0.8))]}
        elif kind == "one":
            name = lib[k1 % len(lib)]
            k1 += 1
            effects = {name: [float(v) for v in STRENGTH[name](g)]}
        else:
            a, b = (str(x) for x in g.choice(lib, size=2, replace=False))
            effects = {a: [float(v) for v in STRENGTH[a](g)], b: [float(v) for v in STRENGTH[b](g)]}
        terms = ["plastic_snow"] if kind == "paper" else [n for n in effects if n in LIBRARY]
        truth = "+".join(sorted(terms)) or ("none" if kind == "none" else "+".join(effects))
        cases.append({"case": k, "population": "perturbed", "kind": kind, "truth": truth,
                      "effects": effects, "truth_terms": terms,
                      "baseline": "elastic" if kind == "paper" else "hypoplastic",
                      "run": "XT" if g.random() < 0.5 else "WC",
                      "noise_m": float(g.uniform(0.02, 0.05)), "spacing_m": float(g.uniform(1.5, 3.0)),
                      "times": bool(k % 2 == 0), "seed": int(g.integers(1 << 30)),
                      "form": draw_form(g)})
    return cases


def _effects_json(effects: dict) -> dict:
    return {n: (v if len(v) > 1 else v[0]) for n, v in effects.items()}


def build_perturbed_case(case: dict, refs: dict, config=TRUTH_CONFIG):
    """The case's truth by its perturbed simulator, and its survey: ``(case, survey, truth)``."""
    from ski_fmu.modelform import ModelForm
    run = load_run(case["run"])
    effects = {n: list(v) for n, v in case["effects"].items()}
    if "hardness_step" in effects:     # drawn as a fraction of the track's extent down the slope
        rel, frac = effects["hardness_step"]
        effects["hardness_step"] = [rel, frac * float(np.max(refs[run.name].ref[:, 1]))]
    eff = Effects.from_json(_effects_json(effects))
    form = ModelForm(**dict(case["form"], contact_forms=tuple(case["form"]["contact_forms"])))
    res = simulate(run, effects=eff, form=form, config=config, progress=False, on_divergence="stop")
    case = dict(case, effects=effects, truth_reached_length=bool(res.reached_length))
    survey, truth = survey_from_result(res, eff, noise=case["noise_m"], spacing=case["spacing_m"],
                                       times=case["times"], seed=case["seed"])
    survey.meta.update({"run": run.name, "synthetic": "true", "noise_m": f"{case['noise_m']:.3f}",
                        "run_time_noise_s": "0.04",
                        "source": "diagnose-benchmark (blind case, perturbed simulator)"})
    survey.path = f"case {case['case']}"
    truth["effects"] = eff.to_json()
    return case, survey, truth


def evidence_perturbed(case: dict, survey: Track, doc: dict, pool=None, max_sims: int = EVIDENCE_SIMS,
                       with_score: bool = False):
    """The survey's evidence for its truth in the perturbed population: the chi^2 (on the
    diagnosis's fit points, noise and priors) that the true library effects remove, refitted
    from their true strengths together with the snow, against the diagnosis's baseline at its
    fitted snow. None without a library effect. ``with_score``: (evidence, the truth refit's
    score), see _evidence."""
    lib = {n: tuple(case["effects"][n] if n in case["effects"] else PARAM[n]["start"])
           for n in case.get("truth_terms", [])}
    if not lib:
        return (None, None) if with_score else None
    ev = _evidence(case, survey, doc, lib, pool, max_sims)
    return ev if with_score else ev[0]


def _verdict_terms(doc: dict) -> list:
    """The verdict's terms, each a list of names (a group or a single name)."""
    return [t if isinstance(t, list) else [t] for t in doc.get("verdict_terms", [])]


def correct_perturbed(case: dict, doc: dict) -> bool:
    """The v2 rules (module docstring): construction terms are never wrong, an extra physics
    term is."""
    terms = _verdict_terms(doc)
    physics_terms = [t for t in terms if not all(EFFECTS[n].construction for n in t)]
    kind, truth = case["kind"], list(case["truth_terms"])
    quiet = doc["verdict"] in ("none", "unexplained") or not physics_terms
    if kind == "none":
        return doc["verdict"] == "none" or (bool(terms) and not physics_terms)
    if kind == "outside":
        return quiet or bool(doc.get("attribution_flags"))
    found = all(any(t in term for term in physics_terms) for t in truth) and \
        all(any(n in truth for n in term) for term in physics_terms)
    ev = case.get("truth_evidence_chi2")
    if ev is not None and ev < FLOOR_CHI2:          # below the floor: quiet is right too
        return found or quiet
    return found


def _case_job(case: dict, spec: dict, pool, scheduler) -> tuple:
    """One benchmark case: its survey, its diagnosis, its evidence and its row. Run in a worker
    (``pool`` None, ``scheduler`` "": the diagnosis in that process) or here with the pool.
    Returns (row, diagnosis document, log line)."""
    perturbed, kw = spec["perturbed"], spec["kw"]
    workers = 1 if pool is None else None
    t_build = time.perf_counter()
    if perturbed:
        case, survey, truth = build_perturbed_case(case, spec["refs"])
    else:
        case, survey, truth = build_case(case, spec["refs"], pool=pool)
    t0 = time.perf_counter()
    case["build_time_s"] = t0 - t_build
    cands = [n for n in OWN_LIBRARY if n != "plastic_snow" or case["baseline"] == "elastic"] \
        if spec["own_quick"] else None
    doc = diagnose(case["run"], survey, baseline=case["baseline"], progress=False, candidates=cands,
                   workers=workers, scheduler=scheduler, **kw)
    sims = doc.pop("_sims", None) or {}
    gap_before = gap_to_truth(sims.get("before"), Effects(), truth, case["times"])
    gap_after = gap_before if sims.get("after") is None else \
        gap_to_truth(sims["after"], sims["winner_effects"], truth, case["times"])
    doc["shrink_to_truth"] = _shrinks(gap_before, gap_after)
    t_ev = time.perf_counter()
    evidence = truth_score = None
    if spec["evidence_fit"]:
        evidence, truth_score = (evidence_perturbed if perturbed else truth_evidence)(
            case, survey, doc, pool=pool, with_score=True)
    case["truth_evidence_chi2"] = evidence
    t_ev = time.perf_counter() - t_ev
    ok = correct(case, doc)
    best = best_score_tried(doc)
    row = dict(case, verdict=doc["verdict"], verdict_terms=doc.get("verdict_terms"),
               truth_score=truth_score, best_score_tried=best if math.isfinite(best) else None,
               miss=None if ok else miss_kind(doc, truth_score),
               attribution_flags=doc.get("attribution_flags"), correct=ok,
               above_floor=None if not perturbed else (evidence is not None and evidence >= FLOOR_CHI2),
               shrink=case_shrink(case, doc), shrink_to_truth=case_shrink(case, doc, "shrink_to_truth"),
               gap_to_truth_before=gap_before, gap_to_truth_after=gap_after,
               max_deviation_before_m=doc["max_deviation_before_m"],
               max_deviation_after_m=doc["max_deviation_after_m"],
               run_time_error_before_s=doc["run_time_error_before_s"],
               run_time_error_after_s=doc["run_time_error_after_s"],
               waterfall=[{k: w[k] for k in ("added", "max_deviation_m", "shrink_max_deviation")}
                          for w in doc.get("waterfall", [])],
               simulations=doc["simulations"], wall_time_s=time.perf_counter() - t0 - t_ev,
               evidence_time_s=t_ev, noise=doc["noise"], in_worker=pool is None)
    seen = (f"evidence chi^2 {evidence:.0f}" if evidence is not None else "no library effect") if perturbed \
        else (f"{case['observed_change_noise']:.0f}x noise, {case['observed_change_net_noise']:.0f}x beyond the snow")
    line = (f"case {case['case']:2d} {case['run']} truth {case['truth']:<28} "
            f"({'times' if case['times'] else 'no times'}, {seen}) -> "
            f"{verdict_text(doc):<34} {'ok' if ok else 'WRONG'}"
            f"{'' if row['miss'] is None else ' (' + row['miss'] + ')'} "
            f"[{row['wall_time_s']:.0f} s, truth {case['build_time_s']:.0f} s, evidence {t_ev:.0f} s]")
    return row, doc, line


def run_benchmark(n: int, seed: int, json_path=None, out=None, quick: bool = False, progress=True,
                  log=print, cases: list | None = None, evidence_fit: bool | None = None,
                  population: str = "perturbed", scheduler: str | None = None,
                  parallel_cases: bool = True) -> dict:
    """``n`` blind cases from ``seed`` (or the given ``cases``, dicts like make_cases' or
    make_perturbed_cases'), each diagnosed; then the survey's own evidence for its truth (the
    perturbed population always: its floor needs it; the own one unless ``evidence_fit`` is
    false, default: not in quick mode). The cases run side by side, one per worker of the pool
    (local processes, or the Dask cluster of ``scheduler`` / $SKI_FMU_SCHEDULER), unless
    ``parallel_cases`` is false: then one after the other, each diagnosis using the pool."""
    if population not in ("perturbed", "own"):
        raise ValueError(f"population must be 'perturbed' or 'own', got {population!r}")
    wall0 = time.perf_counter()
    if cases is None:
        cases = make_perturbed_cases(n, seed) if population == "perturbed" else make_cases(n, seed, quick=quick)
    cases = [dict(c) for c in cases]
    perturbed = bool(cases) and cases[0].get("population") == "perturbed"
    evidence_fit = (perturbed or not quick) if evidence_fit is None else (evidence_fit or perturbed)
    refs = {name: simulate(name, config=TRUTH_CONFIG, progress=False)
            for name in sorted({c["run"] for c in cases})}
    # budgets: the CI-sized version XT only with small fit budgets; the full one a single
    # diagnosis's defaults (12 / 10), so that it measures what `ski-fmu diagnose` does
    kw = dict(max_sims_baseline=8, max_sims_refit=6, n_refit=2) if quick else {}
    # the CI-sized own population: the first benchmark's library (its surveys hold nothing of
    # the construction terms), which keeps it at its old size
    own_quick = quick and not perturbed
    spec = dict(refs=refs, perturbed=perturbed, own_quick=own_quick, kw=kw, evidence_fit=evidence_fit)
    results = []

    def record(row, doc, line):
        results.append(row)
        log(line)
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f"case{row['case']:02d}.json").write_text(json.dumps(doc, default=str, indent=1))
        if json_path:                  # after every case: a long benchmark keeps what it has
            rows = sorted(results, key=lambda r: r["case"])
            Path(json_path).write_text(json.dumps({"cases": rows, "summary": summarise(rows)},
                                                  default=str, indent=1))

    pool = make_pool(None, scheduler)
    try:
        if pool is not None and parallel_cases and len(cases) > 1:
            # one case per worker, each diagnosed in its worker's process: a diagnosis alone keeps
            # both cores busy only part of the time (a fit's single trial steps, its sequential
            # refits), cases side by side keep every worker busy
            futs = [pool.submit(_case_job, case, spec, None, "") for case in cases]
            for fut in as_completed(futs):
                record(*fut.result())
        else:
            for case in cases:
                record(*_case_job(case, spec, pool, scheduler))
    finally:
        if pool is not None:
            pool.shutdown()
    results.sort(key=lambda r: r["case"])
    summary = summarise(results)
    summary["wall_time_s"] = time.perf_counter() - wall0
    log(format_summary(summary))
    if json_path:
        Path(json_path).write_text(json.dumps({"cases": results, "summary": summary}, default=str, indent=1))
    return {"cases": results, "summary": summary}


def _label(v) -> str:
    return "group" if isinstance(v, list) else str(v)


EVIDENCE_BANDS = ((0.0, FLOOR_CHI2), (FLOOR_CHI2, 100.0), (100.0, 400.0), (400.0, math.inf))


def summarise(results) -> dict:
    if results and results[0].get("population") == "perturbed":
        return summarise_perturbed(results)
    truths = sorted({r["truth"] for r in results})
    labels = sorted({_label(r["verdict"]) for r in results})
    matrix = {t: {lab: 0 for lab in labels} for t in truths}
    for r in results:
        matrix[r["truth"]][_label(r["verdict"])] += 1
    lib = [r for r in results if r["truth"] in OWN_LIBRARY]
    def median(key):
        v = [r[key] for r in lib if r.get(key) is not None and math.isfinite(r[key])]
        return float(np.median(v)) if v else None
    none = [r for r in results if r["truth"] == "none"]
    bands = []
    for lo, hi in VISIBILITY_BANDS:
        rows = [r for r in lib if lo <= r.get("observed_change_net_noise", math.nan) < hi]
        bands.append({"net_noise_from": lo, "net_noise_to": hi if math.isfinite(hi) else None,
                      "cases": len(rows),
                      "correct": sum(r["correct"] for r in rows)})
    return {"cases": len(results), "correct": sum(r["correct"] for r in results),
            "accuracy": sum(r["correct"] for r in results) / max(len(results), 1),
            "none_called_none": (sum(r["verdict"] == "none" for r in none) / len(none)) if none else None,
            "median_shrink_library": median("shrink"),
            "median_shrink_to_truth_library": median("shrink_to_truth"),
            "by_visibility": bands, "matrix": matrix, "labels": labels}


def summarise_perturbed(results) -> dict:
    """The v2 figures: accuracy among the cases above the floor, no-effect cases called none or
    construction, two-effect cases, the median shrink against the truth, the detection curve."""
    def share(rows):
        return sum(r["correct"] for r in rows) / len(rows) if rows else None
    lib = [r for r in results if r["kind"] in ("one", "two", "paper")]
    above = [r for r in lib if r.get("above_floor")]
    none = [r for r in results if r["kind"] == "none"]
    two = [r for r in above if r["kind"] == "two"]
    shr = [r["shrink_to_truth"] for r in lib if r.get("shrink_to_truth") is not None
           and math.isfinite(r["shrink_to_truth"])]
    shs = [r["shrink"] for r in lib if r.get("shrink") is not None and math.isfinite(r["shrink"])]
    bands = []
    for lo, hi in EVIDENCE_BANDS:
        rows = [r for r in lib if r.get("truth_evidence_chi2") is not None and lo <= r["truth_evidence_chi2"] < hi]
        bands.append({"evidence_from": lo, "evidence_to": hi if math.isfinite(hi) else None,
                      "cases": len(rows), "correct": sum(r["correct"] for r in rows)})
    kinds = sorted({r["kind"] for r in results})
    wrong = [r for r in above if not r["correct"]]
    misses = {k: sum(r.get("miss") == k for r in wrong) for k in ("search", "weak", "form")}
    return {"population": "perturbed", "cases": len(results),
            "wrong_above_floor": len(wrong), "wrong_above_floor_search": misses["search"],
            "wrong_above_floor_weak": misses["weak"], "wrong_above_floor_form": misses["form"],
            "correct": sum(r["correct"] for r in results), "accuracy": share(results),
            "above_floor": len(above), "accuracy_above_floor": share(above),
            "none_cases": len(none), "none_right": share(none),
            "two_effect_above_floor": len(two), "two_effect_right": share(two),
            "outside_right": share([r for r in results if r["kind"] == "outside"]),
            "paper_right": share([r for r in results if r["kind"] == "paper"]),
            "median_shrink_to_truth_library": float(np.median(shr)) if shr else None,
            "median_shrink_library": float(np.median(shs)) if shs else None,
            "by_evidence": bands,
            "by_kind": {k: {"cases": sum(r["kind"] == k for r in results),
                            "correct": sum(r["correct"] for r in results if r["kind"] == k)} for k in kinds}}


def format_summary(s: dict) -> str:
    if s.get("population") == "perturbed":
        return format_summary_perturbed(s)
    labels = s["labels"]
    w = max(8, *(len(x) for x in labels))
    lines = ["", f"confusion matrix (rows: truth, columns: verdict; 'group' = a named group)",
             " " * 18 + "".join(f"{lab:>{w + 1}}" for lab in labels)]
    for t, row in s["matrix"].items():
        lines.append(f"{t:<18}" + "".join(f"{row[lab]:>{w + 1}}" for lab in labels))
    nn = "–" if s["none_called_none"] is None else f"{100 * s['none_called_none']:.0f} %"
    def fx(v):
        return "–" if v is None else f"{v:.1f}x"
    ms = (f"{fx(s['median_shrink_library'])} against the survey, "
          f"{fx(s.get('median_shrink_to_truth_library'))} against the noise-free truth")
    lines.append(f"correct {s['correct']}/{s['cases']} ({100 * s['accuracy']:.0f} %); none called none: "
                 f"{nn}; median shrink (library effects): {ms}")
    bands = [b for b in s.get("by_visibility", []) if b["cases"]]
    if bands:
        lines.append("library effects by their change beyond the snow fit (x noise): " + "; ".join(
            f"{b['net_noise_from']:g}-{b['net_noise_to']:g}: {b['correct']}/{b['cases']}"
            if b["net_noise_to"] is not None else f">= {b['net_noise_from']:g}: {b['correct']}/{b['cases']}"
            for b in bands))
    return "\n".join(lines)


def format_summary_perturbed(s: dict) -> str:
    def pc(v):
        return "–" if v is None else f"{100 * v:.0f} %"

    def fx(v):
        return "–" if v is None else f"{v:.1f}x"
    lines = ["", f"perturbed simulator, {s['cases']} cases: correct {s['correct']}/{s['cases']} ({pc(s['accuracy'])})",
             f"  above the floor (evidence chi^2 >= {FLOOR_CHI2:g}): {s['above_floor']} cases, {pc(s['accuracy_above_floor'])} right",
             f"  no effect (nuisance only) called none or construction: {pc(s['none_right'])} of {s['none_cases']}",
             f"  two effects above the floor, both named: {pc(s['two_effect_right'])} of {s['two_effect_above_floor']}",
             f"  outside the library right: {pc(s['outside_right'])}; the paper's case (elastic "
             f"baseline -> plastic_snow): {pc(s.get('paper_right'))}",
             f"  median shrink (library effects): {fx(s['median_shrink_to_truth_library'])} against the noise-free "
             f"truth, {fx(s['median_shrink_library'])} against the survey",
             "  by evidence chi^2: " + "; ".join(
                 f"{b['evidence_from']:g}-{b['evidence_to']:g}: {b['correct']}/{b['cases']}" if b["evidence_to"]
                 else f">= {b['evidence_from']:g}: {b['correct']}/{b['cases']}" for b in s["by_evidence"]),
             "  by kind: " + "; ".join(f"{k} {v['correct']}/{v['cases']}" for k, v in s["by_kind"].items())]
    if s.get("wrong_above_floor"):
        lines.append(f"  wrong above the floor: {s['wrong_above_floor']}; the truth refitted scores better than "
                     f"every model the diagnosis tried and explains half the excess in "
                     f"{s['wrong_above_floor_search']} (the search missed it), better but less than half in "
                     f"{s.get('wrong_above_floor_weak', 0)}, no better in {s['wrong_above_floor_form']} (the "
                     "form gap: something else explains the survey at least as well through our model)")
    return "\n".join(lines)


if __name__ == "__main__":
    run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 24, 0)
