"""The ``own`` population (the first benchmark, kept for comparison): surveys of our own model.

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

import math

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects
from ski_fmu.engine import simulate
from ski_fmu.runs import load_run

from ..diagnosis import DIAGNOSIS_CONFIG, Model, fit_model
from ..diagnosis.observations import observations
from ..metrics import compare, track_length
from ..synth import sample_along, survey_from_result
from ..tracks import Track
from .common import STRENGTH, TRUTH_CONFIG, label_survey, percent, step_place, times_x

OUTSIDE = ("hardness_step", "extra_mass")   # the own population's outside effects (extra_mass
                                            # is a construction term of the library since v2)
# the own population's library: the physics and measurement effects of the first benchmark
OWN_LIBRARY = ("air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
               "plastic_snow", "survey_bias")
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
SNOW_FIT_SIMS = 10                     # budget of the benchmark's snow-absorption fit
EVIDENCE_ALWAYS = False                # the evidence fit only where asked (not in quick mode)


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


def _truth_run(run, kind: str, params, eff: Effects, refs: dict, config):
    """The truth's run: the law switch as the hypoplastic law with the drawn e2 ratio, a
    survey-frame error as the plain run, any other effect simulated."""
    if kind == "plastic_snow":
        return simulate(run, law="hypoplastic", snow=run.paper_snow(e1_ratio=params[0] - 0.01,
                                                                     e2_ratio=params[0]),
                        config=config, progress=False)
    if kind == "survey_bias":
        return refs[run.name]
    return simulate(run, law="hypoplastic", effects=eff, config=config, progress=False) \
        if eff.active() else refs[run.name]


def _raised_truth(case: dict, run, params, refs: dict, config, pool) -> tuple:
    """The truth, its strength raised x1.6 at a time until the survey sees it (VISIBLE) beyond
    what the baseline's own snow fit absorbs (an outside effect: raw): (params, Effects, its run,
    raw change, net change, the absorbing snow or None)."""
    kind, law = case["truth"], "hypoplastic"
    raw = net = 0.0
    absorbed_snow = res_fit = None
    for _ in range(MAX_RAISES + 1):
        eff = _truth_effects(kind, params)
        res_eff = _truth_run(run, kind, params, eff, refs, config)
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
    return params, eff, res_eff, raw, net, absorbed_snow


def build_case(case: dict, refs: dict, config=TRUTH_CONFIG, pool=None):
    """Simulate the case's truth (raising a weak effect's strength until the survey sees it beyond
    what the baseline's own snow fit absorbs) and sample its survey: ``(case, survey, truth)``."""
    kind, run = case["truth"], load_run(case["run"])
    baseline = "elastic" if kind == "plastic_snow" else "hypoplastic"
    params = case["params"]
    if kind == "hardness_step":        # drawn as a fraction of the track's extent down the slope
        params = step_place(params, refs[run.name])
    params, eff, res_eff, raw, net, absorbed_snow = _raised_truth(case, run, params, refs, config, pool)
    case = dict(case, params=params, observed_change_noise=raw, observed_change_net_noise=net,
                baseline=baseline)
    if absorbed_snow:
        case["absorbing_snow"] = absorbed_snow
    survey, truth = survey_from_result(res_eff, eff if kind == "survey_bias" else None,
                                       noise=case["noise_m"], spacing=case["spacing_m"],
                                       times=case["times"], seed=case["seed"])
    label_survey(survey, case, run, "diagnose-benchmark (blind case)")
    return case, survey, truth


def truth_terms(case: dict) -> dict:
    """The library terms of the case's truth with their true strengths ({} outside the library)."""
    kind = case["truth"]
    if kind not in LIBRARY or not case.get("params"):
        return {}
    return {kind: tuple(case["params"])}


def effect_names(case: dict) -> list:
    """The effects of the truth (for the observable its shrink is measured in)."""
    return [case["truth"]]


def candidates(case: dict, quick: bool):
    """The candidate list: in quick mode the first benchmark's library (its surveys hold nothing
    of the construction terms), which keeps it at its old size; else the whole library."""
    if not quick:
        return None
    return [n for n in OWN_LIBRARY if n != "plastic_snow" or case["baseline"] == "elastic"]


def above_floor(evidence) -> bool | None:
    return None                        # the own population has no floor


def seen(case: dict, evidence) -> str:
    """How visible the case's truth is, for its log line."""
    return f"{case['observed_change_noise']:.0f}x noise, {case['observed_change_net_noise']:.0f}x beyond the snow"


def correct(case: dict, doc: dict) -> bool:
    """The own population's rule (the first benchmark): see the module docstring."""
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


def _label(v) -> str:
    return "group" if isinstance(v, list) else str(v)


def summarise(results) -> dict:
    """The confusion matrix (truth by verdict), accuracy, none called none, median shrinks of
    the library cases and the detection curve (by_visibility)."""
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


def format_summary(s: dict) -> str:
    labels = s["labels"]
    w = max(8, *(len(x) for x in labels))
    lines = ["", f"confusion matrix (rows: truth, columns: verdict; 'group' = a named group)",
             " " * 18 + "".join(f"{lab:>{w + 1}}" for lab in labels)]
    for t, row in s["matrix"].items():
        lines.append(f"{t:<18}" + "".join(f"{row[lab]:>{w + 1}}" for lab in labels))
    nn = percent(s["none_called_none"])
    ms = (f"{times_x(s['median_shrink_library'])} against the survey, "
          f"{times_x(s.get('median_shrink_to_truth_library'))} against the noise-free truth")
    lines.append(f"correct {s['correct']}/{s['cases']} ({100 * s['accuracy']:.0f} %); none called none: "
                 f"{nn}; median shrink (library effects): {ms}")
    bands = [b for b in s.get("by_visibility", []) if b["cases"]]
    if bands:
        lines.append("library effects by their change beyond the snow fit (x noise): " + "; ".join(
            f"{b['net_noise_from']:g}-{b['net_noise_to']:g}: {b['correct']}/{b['cases']}"
            if b["net_noise_to"] is not None else f">= {b['net_noise_from']:g}: {b['correct']}/{b['cases']}"
            for b in bands))
    return "\n".join(lines)
