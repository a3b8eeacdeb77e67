"""``ski-fmu diagnose-benchmark``: blind virtual surveys, diagnosed without being told the truth.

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
from pathlib import Path

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects
from ski_fmu.engine import EngineConfig, simulate
from ski_fmu.runs import load_run

from .diagnose import Model, diagnose, fit_model, observations, shrink_ratio
from .fit import FIT_CONFIG
from .jobs import default_workers, worker_pool
from .metrics import compare, track_length
from .synth import sample_along, survey_from_result
from .tracks import Track

TRUTH_CONFIG = EngineConfig()          # converged: FIT_CONFIG's step, recorded every 0.01 s
OUTSIDE = ("hardness_step", "extra_mass")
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
    lib = list(LIBRARY)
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
    model = Model(run, law, obs, config=FIT_CONFIG, pool=pool)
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
                res_fit = simulate(run, law=law, effects=phys, config=FIT_CONFIG, progress=False)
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


def truth_evidence(case: dict, survey: Track, doc: dict, pool=None, max_sims: int = EVIDENCE_SIMS):
    """The survey's own evidence for the truth, to tell a miss of the diagnosis from a survey that
    cannot show the effect: the chi^2 (on the diagnosis's fit points, with its noise, fit-settings
    error and priors, at its fit settings) that the true effect removes when it is fitted, with the
    snow, from its true strength (and, for the law switch plastic_snow, from the truth's snow),
    against the diagnosis's own baseline at its fitted snow. A library effect only (else None).
    The diagnosis needs a score gain of NONE_GAIN beyond the k ln N penalty of its parameters."""
    kind = case["truth"]
    if kind not in LIBRARY or not case.get("params"):
        return None
    run = load_run(case["run"])
    obs = observations(run, survey)
    nz = doc["noise"]
    obs.set_noise(noise_pos=nz["survey_noise_m"], disc_pos=nz["fit_settings_error_m"],
                  disc_T=nz["fit_settings_time_error_s"])
    model = Model(run, case["baseline"], obs, config=FIT_CONFIG, pool=pool)
    H, p = doc["baseline_fit"]["H_N_mm3"] * 1e9, doc["baseline_fit"]["p_star_kPa"] * 1e3
    (sim0,) = model.sims([(H, p, Effects())])
    r0 = model.residual(sim0, Effects(), H, p, mask=~obs.held)
    if kind == "plastic_snow":
        snow = run.paper_snow()
        H, p = snow.H, snow.p_star
    fit = fit_model(model, kind, H0=H, p0=p, theta0=tuple(case["params"]), max_sims=max_sims, score=False)
    return float(r0 @ r0 - fit.chi2_fit)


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
    if case["truth"] in ("air_drag", "speed_friction", "slope_offset"):
        vals = [x for x in (sh.get("time_rms"), sh["run_time_error"]) if x is not None]
        return max(vals) if vals else None
    return sh["max_deviation"]


def run_benchmark(n: int, seed: int, json_path=None, out=None, quick: bool = False, progress=True,
                  log=print, cases: list | None = None, evidence_fit: bool | None = None) -> dict:
    """``n`` blind cases from ``seed`` (or the given ``cases``, dicts like make_cases'); after each
    diagnosis, unless ``evidence_fit`` is false (default: not in quick mode), the survey's own
    evidence for its truth (``truth_evidence``)."""
    evidence_fit = not quick if evidence_fit is None else evidence_fit
    wall0 = time.perf_counter()
    cases = make_cases(n, seed, quick=quick) if cases is None else [dict(c) for c in cases]
    refs = {name: simulate(name, config=TRUTH_CONFIG, progress=False)
            for name in sorted({c["run"] for c in cases})}
    # budgets: the CI-sized version XT only with small fit budgets; the full one a little
    # leaner than a single diagnosis's defaults (14 / 14) so that 24 cases take about an hour
    kw = dict(max_sims_baseline=8, max_sims_refit=6, n_refit=2) if quick \
        else dict(max_sims_baseline=10, max_sims_refit=10)
    results = []
    pool = worker_pool(default_workers()) if default_workers() > 1 else None
    for case in cases:
        t_build = time.perf_counter()
        case, survey, truth = build_case(case, refs, pool=pool)
        t0 = time.perf_counter()
        case["build_time_s"] = t0 - t_build
        doc = diagnose(case["run"], survey, baseline=case["baseline"], progress=False, **kw)
        sims = doc.pop("_sims", None) or {}
        gap_before = gap_to_truth(sims.get("before"), Effects(), truth, case["times"])
        gap_after = gap_before if sims.get("after") is None else \
            gap_to_truth(sims["after"], sims["winner_effects"], truth, case["times"])
        doc["shrink_to_truth"] = _shrinks(gap_before, gap_after)
        t_ev = time.perf_counter()
        evidence = truth_evidence(case, survey, doc, pool=pool) if evidence_fit else None
        t_ev = time.perf_counter() - t_ev
        ok = correct(case, doc)
        row = dict(case, verdict=doc["verdict"], correct=ok, shrink=case_shrink(case, doc),
                   shrink_to_truth=case_shrink(case, doc, "shrink_to_truth"),
                   gap_to_truth_before=gap_before, gap_to_truth_after=gap_after,
                   max_deviation_before_m=doc["max_deviation_before_m"],
                   max_deviation_after_m=doc["max_deviation_after_m"],
                   run_time_error_before_s=doc["run_time_error_before_s"],
                   run_time_error_after_s=doc["run_time_error_after_s"],
                   simulations=doc["simulations"], wall_time_s=time.perf_counter() - t0 - t_ev,
                   truth_evidence_chi2=evidence, noise=doc["noise"])
        results.append(row)
        v = doc["verdict"]
        log(f"case {case['case']:2d} {case['run']} truth {case['truth']:<17} "
            f"({'times' if case['times'] else 'no times'}, {case['observed_change_noise']:.0f}x noise, "
            f"{case['observed_change_net_noise']:.0f}x beyond the snow) -> "
            f"{'/'.join(v) if isinstance(v, list) else v:<30} {'ok' if ok else 'WRONG'} "
            f"[{row['wall_time_s']:.0f} s, truth {case['build_time_s']:.0f} s]"
            + ("" if evidence is None else f"; the truth's own fit gains chi^2 {evidence:.1f}"))
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f"case{case['case']:02d}.json").write_text(json.dumps(doc, default=str, indent=1))
        if json_path:                  # after every case: a long benchmark keeps what it has
            Path(json_path).write_text(json.dumps({"cases": results, "summary": summarise(results)},
                                                  default=str, indent=1))
    if pool is not None:
        pool.shutdown()
    summary = summarise(results)
    summary["wall_time_s"] = time.perf_counter() - wall0
    log(format_summary(summary))
    if json_path:
        Path(json_path).write_text(json.dumps({"cases": results, "summary": summary}, default=str, indent=1))
    return {"cases": results, "summary": summary}


def _label(v) -> str:
    return "group" if isinstance(v, list) else str(v)


def summarise(results) -> dict:
    truths = sorted({r["truth"] for r in results})
    labels = sorted({_label(r["verdict"]) for r in results})
    matrix = {t: {lab: 0 for lab in labels} for t in truths}
    for r in results:
        matrix[r["truth"]][_label(r["verdict"])] += 1
    lib = [r for r in results if r["truth"] in LIBRARY]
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


if __name__ == "__main__":
    run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 24, 0)
