"""``ski-fmu diagnose-benchmark``: blind virtual surveys, diagnosed without being told the truth.

Each case: a run (WC or XT), a truth (one library effect at a random strength, no effect, or an
effect outside the library: a step change of hardness or a heavier sledge), random survey noise
(2-5 cm) and spacing (1.5-3 m), point times in half of the cases. A library effect's strength is
drawn from its typical range and raised (x1.6, up to 4 times) until it moves what the survey
observes - positions, its run time, point times where present - by at least 3x that observable's
noise. The truth is simulated at the converged settings (finer than the diagnosis's fit
settings), the survey sampled from it, and the diagnosis runs on the survey alone.

Correct: the true effect named alone or within a group the diagnosis says it cannot separate
(<= 2 with point times, <= 3 without); ``none`` for no effect; for an effect outside the library,
``unexplained``/``none`` or an attribution whose shrink is small (< 2x).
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

from .diagnose import diagnose
from .metrics import compare
from .synth import survey_from_result

TRUTH_CONFIG = EngineConfig()          # converged: finer than the diagnosis's FIT_CONFIG
OUTSIDE = ("hardness_step", "extra_mass")
STRENGTH = {                           # typical magnitudes drawn (sign random where it has one)
    "air_drag": lambda g: (g.uniform(0.25, 0.6),),
    "speed_friction": lambda g: (g.uniform(0.003, 0.008),),
    "edge_angle_offset": lambda g: (g.choice([-1, 1]) * g.uniform(1.5, 4.0),),
    "slope_offset": lambda g: (g.choice([-1, 1]) * g.uniform(0.4, 1.0),),
    "snow_gradient": lambda g: (g.choice([-1, 1]) * g.uniform(0.05, 0.12),),
    "plastic_snow": lambda g: (g.uniform(0.86, 0.94),),
    "survey_bias": lambda g: (g.uniform(-0.4, 0.4), g.uniform(-0.4, 0.4), g.uniform(-1.5, 1.5)),
    "hardness_step": lambda g: (g.choice([-1, 1]) * g.uniform(0.25, 0.4), g.uniform(12, 30)),
    "extra_mass": lambda g: (g.uniform(12, 25),),
}
SCALABLE = {"air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
            "survey_bias"}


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


def _observed_change(res, ref, eff: Effects, case) -> float:
    """How far the effect moves what this survey observes, in units of that observable's noise
    (the largest of positions, run time, point times)."""
    xy = eff.transform_points(res.ref)
    c = compare(ref.ref, xy, sim_t=ref.t, survey_t=res.t if case["times"] else None,
                sim_run_time=ref.run_time, survey_run_time=res.run_time)
    ratios = [c.max_deviation / case["noise_m"], abs(c.run_time_error) / 0.04]
    if case["times"] and c.time_rms is not None:
        ratios.append(np.max(np.abs(c.time_residual)) / 0.02)
    return float(max(ratios))


def build_case(case: dict, refs: dict, config=TRUTH_CONFIG):
    """Simulate the case's truth (raising a weak effect's strength) and sample its survey."""
    kind, run = case["truth"], load_run(case["run"])
    law = "hypoplastic"
    baseline = "elastic" if kind == "plastic_snow" else "hypoplastic"
    params = case["params"]
    for attempt in range(5):
        eff = _truth_effects(kind, params)
        if kind == "plastic_snow":
            phys = Effects()
            res_eff = simulate(run, law="hypoplastic", snow=run.paper_snow(e1_ratio=params[0] - 0.01,
                                                                            e2_ratio=params[0]),
                               config=config, progress=False)
        elif kind == "survey_bias":
            phys = Effects()
            res_eff = refs[run.name]
        else:
            phys = eff
            res_eff = simulate(run, law=law, effects=phys, config=config, progress=False) \
                if eff.active() else refs[run.name]
        ratio = _observed_change(res_eff, refs[run.name], eff, case) if kind != "none" else 0.0
        if kind not in SCALABLE or ratio >= 3.0:
            break
        params = [p * 1.6 for p in params]
        params = [min(max(p, lo), hi) for p, (lo, hi) in zip(params, EFFECTS[kind].ranges)]
    case = dict(case, params=params, observed_change_noise=ratio, baseline=baseline)
    survey, truth = survey_from_result(res_eff, eff if kind == "survey_bias" else None,
                                       noise=case["noise_m"], spacing=case["spacing_m"],
                                       times=case["times"], seed=case["seed"])
    survey.meta.update({"run": run.name, "synthetic": "true", "noise_m": f"{case['noise_m']:.3f}",
                        "run_time_noise_s": "0.04", "source": "diagnose-benchmark (blind case)"})
    survey.path = f"case {case['case']}"
    return case, survey


def correct(case: dict, doc: dict) -> bool:
    v, kind = doc["verdict"], case["truth"]
    if kind == "none":
        return v == "none"
    if kind in OUTSIDE:
        if v in ("unexplained", "none"):
            return True
        sh = doc["shrink"]
        return all(x is None or x < 2.0 for x in (sh["max_deviation"], sh["run_time_error"], sh.get("time_rms")))
    if isinstance(v, list):
        return kind in v and len(v) <= (2 if case["times"] else 3)
    return v == kind


def case_shrink(case: dict, doc: dict):
    """The shrink of the observable the effect moves most: max deviation for path effects, the
    run-time / point-time error for speed effects."""
    sh = doc["shrink"]
    if case["truth"] in ("air_drag", "speed_friction", "slope_offset"):
        vals = [x for x in (sh.get("time_rms"), sh["run_time_error"]) if x is not None]
        return max(vals) if vals else None
    return sh["max_deviation"]


def run_benchmark(n: int, seed: int, json_path=None, out=None, quick: bool = False, progress=True,
                  log=print, cases: list | None = None) -> dict:
    """``n`` blind cases from ``seed`` (or the given ``cases``, dicts like make_cases')."""
    wall0 = time.perf_counter()
    cases = make_cases(n, seed, quick=quick) if cases is None else [dict(c) for c in cases]
    refs = {}
    for name in sorted({c["run"] for c in cases}):
        refs[name] = simulate(name, config=TRUTH_CONFIG, progress=False)
    # budgets: the CI-sized version XT only with small fit budgets; the full one a little
    # leaner than a single diagnosis's defaults (14 / 14) so that 24 cases take about an hour
    kw = dict(max_sims_baseline=8, max_sims_refit=6, n_refit=2) if quick \
        else dict(max_sims_baseline=10, max_sims_refit=10)
    results = []
    for case in cases:
        t0 = time.perf_counter()
        case, survey = build_case(case, refs)
        doc = diagnose(case["run"], survey, baseline=case["baseline"], progress=False, **kw)
        doc.pop("_sims", None)
        ok = correct(case, doc)
        row = dict(case, verdict=doc["verdict"], correct=ok, shrink=case_shrink(case, doc),
                   max_deviation_before_m=doc["max_deviation_before_m"],
                   max_deviation_after_m=doc["max_deviation_after_m"],
                   run_time_error_before_s=doc["run_time_error_before_s"],
                   run_time_error_after_s=doc["run_time_error_after_s"],
                   simulations=doc["simulations"], wall_time_s=time.perf_counter() - t0)
        results.append(row)
        v = doc["verdict"]
        log(f"case {case['case']:2d} {case['run']} truth {case['truth']:<17} "
            f"({'times' if case['times'] else 'no times'}, {case['observed_change_noise']:.0f}x noise) -> "
            f"{'/'.join(v) if isinstance(v, list) else v:<30} {'ok' if ok else 'WRONG'} "
            f"[{row['wall_time_s']:.0f} s]")
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f"case{case['case']:02d}.json").write_text(json.dumps(doc, default=str, indent=1))
        if json_path:                  # after every case: a long benchmark keeps what it has
            Path(json_path).write_text(json.dumps({"cases": results, "summary": summarise(results)},
                                                  default=str, indent=1))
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
    shr = [r["shrink"] for r in lib if r["shrink"] is not None and math.isfinite(r["shrink"])]
    none = [r for r in results if r["truth"] == "none"]
    return {"cases": len(results), "correct": sum(r["correct"] for r in results),
            "accuracy": sum(r["correct"] for r in results) / max(len(results), 1),
            "none_called_none": (sum(r["verdict"] == "none" for r in none) / len(none)) if none else None,
            "median_shrink_library": float(np.median(shr)) if shr else None,
            "matrix": matrix, "labels": labels}


def format_summary(s: dict) -> str:
    labels = s["labels"]
    w = max(8, *(len(x) for x in labels))
    lines = ["", f"confusion matrix (rows: truth, columns: verdict; 'group' = a named group)",
             " " * 18 + "".join(f"{lab:>{w + 1}}" for lab in labels)]
    for t, row in s["matrix"].items():
        lines.append(f"{t:<18}" + "".join(f"{row[lab]:>{w + 1}}" for lab in labels))
    nn = "–" if s["none_called_none"] is None else f"{100 * s['none_called_none']:.0f} %"
    ms = "–" if s["median_shrink_library"] is None else f"{s['median_shrink_library']:.1f}x"
    lines.append(f"correct {s['correct']}/{s['cases']} ({100 * s['accuracy']:.0f} %); none called none: "
                 f"{nn}; median shrink (library effects): {ms}")
    return "\n".join(lines)


if __name__ == "__main__":
    run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 24, 0)
