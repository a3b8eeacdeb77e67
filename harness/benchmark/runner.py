"""The runner: each case's survey built by its population, diagnosed blind, its evidence fitted
and its verdict judged by its population's rules; the cases side by side in the pool, the
summary of their population.

A population is a module (``own``, ``perturbed``) with the same functions: ``make_cases``,
``build_case``, ``truth_terms``, ``effect_names``, ``candidates``, ``above_floor``, ``seen``,
``correct``, ``summarise``, ``format_summary``, and ``EVIDENCE_ALWAYS``.
"""
from __future__ import annotations

import json
import math
import time
from concurrent.futures import as_completed
from pathlib import Path

from ski_fmu.effects import Effects
from ski_fmu.engine import simulate

from ..diagnosis import diagnose
from ..diagnosis.report import verdict_text
from ..jobs import make_pool
from ..tracks import Track
from . import own, perturbed
from .common import EVIDENCE_SIMS, TRUTH_CONFIG, best_score_tried, evidence, gap_to_truth, miss_kind, shrinks

POPULATIONS = {"perturbed": perturbed, "own": own}


def population_of(case: dict):
    """The population module of a case (or a row): perturbed where it says so, else own."""
    return perturbed if case.get("population") == "perturbed" else own


def truth_evidence(case: dict, survey: Track, doc: dict, pool=None, max_sims: int = EVIDENCE_SIMS,
                   with_score: bool = False):
    """The survey's own evidence for the truth, to tell a miss of the diagnosis from a survey that
    cannot show the effect: the chi^2 (on the diagnosis's fit points, with its noise, fit-settings
    error and priors, at its fit settings) that the true library terms remove when they are
    fitted, with the snow, from their true strengths (and, for the law switch plastic_snow, from
    the truth's snow), against the diagnosis's own baseline at its fitted snow. None without a
    library term. The diagnosis needs a score gain of NONE_GAIN beyond the k ln N penalty of its
    parameters. ``with_score``: (evidence, the truth refit's score), see common.evidence."""
    truth = population_of(case).truth_terms(case)
    if not truth:
        return (None, None) if with_score else None
    ev = evidence(case, survey, doc, truth, pool, max_sims)
    return ev if with_score else ev[0]


def correct(case: dict, doc: dict) -> bool:
    """Whether the verdict is right by the rules of the case's population."""
    return population_of(case).correct(case, doc)


def case_shrink(case: dict, doc: dict, key: str = "shrink"):
    """The shrink of the observable the effect moves most: max deviation for path effects, the
    run-time / point-time error for speed effects (``key``: against the survey, ``shrink``, or
    against the case's noise-free truth, ``shrink_to_truth``)."""
    sh = doc[key]
    names = population_of(case).effect_names(case)
    if names and all(n in ("air_drag", "speed_friction", "slope_offset") for n in names):
        vals = [x for x in (sh.get("time_rms"), sh["run_time_error"]) if x is not None]
        return max(vals) if vals else None
    return sh["max_deviation"]


def summarise(results) -> dict:
    return population_of(results[0] if results else {}).summarise(results)


def format_summary(s: dict) -> str:
    return population_of(s).format_summary(s)


def _row(case: dict, doc: dict, gaps: tuple, evidence_chi2, truth_score, times: tuple, pool) -> dict:
    """A case's row of the benchmark JSON."""
    pop, (gap_before, gap_after), (t0, t_ev) = population_of(case), gaps, times
    ok = correct(case, doc)
    best = best_score_tried(doc)
    return dict(case, verdict=doc["verdict"], verdict_terms=doc.get("verdict_terms"),
                truth_score=truth_score, best_score_tried=best if math.isfinite(best) else None,
                miss=None if ok else miss_kind(doc, truth_score),
                attribution_flags=doc.get("attribution_flags"), correct=ok,
                above_floor=pop.above_floor(evidence_chi2),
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


def _case_job(case: dict, spec: dict, pool, scheduler) -> tuple:
    """One benchmark case: its survey, its diagnosis, its evidence and its row. Run in a worker
    (``pool`` None, ``scheduler`` "": the diagnosis in that process) or here with the pool.
    Returns (row, diagnosis document, log line)."""
    pop = population_of(case)
    workers = 1 if pool is None else None
    t_build = time.perf_counter()
    case, survey, truth = pop.build_case(case, spec["refs"], pool=pool)
    t0 = time.perf_counter()
    case["build_time_s"] = t0 - t_build
    doc = diagnose(case["run"], survey, baseline=case["baseline"], progress=False,
                   candidates=pop.candidates(case, spec["quick"]), workers=workers,
                   scheduler=scheduler, **spec["kw"])
    sims = doc.pop("_sims", None) or {}
    gap_before = gap_to_truth(sims.get("before"), Effects(), truth, case["times"])
    gap_after = gap_before if sims.get("after") is None else \
        gap_to_truth(sims["after"], sims["winner_effects"], truth, case["times"])
    doc["shrink_to_truth"] = shrinks(gap_before, gap_after)
    t_ev = time.perf_counter()
    evidence_chi2 = truth_score = None
    if spec["evidence_fit"]:
        evidence_chi2, truth_score = truth_evidence(case, survey, doc, pool=pool, with_score=True)
    case["truth_evidence_chi2"] = evidence_chi2
    t_ev = time.perf_counter() - t_ev
    row = _row(case, doc, (gap_before, gap_after), evidence_chi2, truth_score, (t0, t_ev), pool)
    line = (f"case {case['case']:2d} {case['run']} truth {case['truth']:<28} "
            f"({'times' if case['times'] else 'no times'}, {pop.seen(case, evidence_chi2)}) -> "
            f"{verdict_text(doc):<34} {'ok' if row['correct'] else 'WRONG'}"
            f"{'' if row['miss'] is None else ' (' + row['miss'] + ')'} "
            f"[{row['wall_time_s']:.0f} s, truth {case['build_time_s']:.0f} s, evidence {t_ev:.0f} s]")
    return row, doc, line


def _recorder(results: list, json_path, out, log):
    """What is done with each finished case: its row kept, its line logged, its diagnosis written
    to ``out``, and the JSON so far to ``json_path`` (after every case: a long benchmark keeps
    what it has)."""
    def record(row, doc, line):
        results.append(row)
        log(line)
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f"case{row['case']:02d}.json").write_text(json.dumps(doc, default=str, indent=1))
        if json_path:
            rows = sorted(results, key=lambda r: r["case"])
            Path(json_path).write_text(json.dumps({"cases": rows, "summary": summarise(rows)},
                                                  default=str, indent=1))
    return record


def run_benchmark(n: int, seed: int, json_path=None, out=None, quick: bool = False, progress=True,
                  log=print, cases: list | None = None, evidence_fit: bool | None = None,
                  population: str = "perturbed", scheduler: str | None = None,
                  parallel_cases: bool = True) -> dict:
    """``n`` blind cases from ``seed`` (or the given ``cases``, dicts like the populations'
    make_cases'), each diagnosed; then the survey's own evidence for its truth (the perturbed
    population always: its floor needs it; the own one unless ``evidence_fit`` is false,
    default: not in quick mode). The cases run side by side, one per worker of the pool (local
    processes, or the Dask cluster of ``scheduler`` / $SKI_FMU_SCHEDULER), unless
    ``parallel_cases`` is false: then one after the other, each diagnosis using the pool."""
    if population not in POPULATIONS:
        raise ValueError(f"population must be 'perturbed' or 'own', got {population!r}")
    wall0 = time.perf_counter()
    if cases is None:
        cases = POPULATIONS[population].make_cases(n, seed, quick=quick)
    cases = [dict(c) for c in cases]
    pop = population_of(cases[0]) if cases else own
    evidence_fit = (pop.EVIDENCE_ALWAYS or not quick) if evidence_fit is None \
        else (evidence_fit or pop.EVIDENCE_ALWAYS)
    refs = {name: simulate(name, config=TRUTH_CONFIG, progress=False)
            for name in sorted({c["run"] for c in cases})}
    # budgets: the CI-sized version XT only with small fit budgets; the full one a single
    # diagnosis's defaults (12 / 10), so that it measures what `ski-fmu diagnose` does
    kw = dict(max_sims_baseline=8, max_sims_refit=6, n_refit=2) if quick else {}
    spec = dict(refs=refs, quick=quick, kw=kw, evidence_fit=evidence_fit)
    results = []
    record = _recorder(results, json_path, out, log)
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
