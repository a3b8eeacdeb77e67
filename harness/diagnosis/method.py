"""The method, its steps in order: the entry point ``diagnose`` (see the package docstring)."""
from __future__ import annotations

import sys
import time

from ski_fmu.runs import load_run

from ..fit import FINAL_CONFIG, Case
from ..jobs import make_pool
from ..metrics import compare
from ..tracks import Track
from .document import Diagnosis, document
from .model import Model, fit_baseline, rescore_converged, safe_sim, scores_stand, start_grid
from .observations import observations
from .screening import screen_candidates
from .selection import noise_test, select_terms
from .settings import DIAGNOSIS_CONFIG, MAX_TERMS, PARAM, check_candidates, effects_of
from .where import where


def _progress_bar(model: Model, run, total: int):
    """A tqdm bar on stderr that every simulation of ``model`` moves (its total grows when the
    estimate ``total`` is passed)."""
    from tqdm import tqdm
    bar = tqdm(total=total, unit="sim", desc=f"diagnose {run.name}", file=sys.stderr, leave=False)

    def tick():
        if bar.n >= bar.total:
            bar.total += 10
        bar.update(1)
    model.report = tick
    return bar


def _found(steps: list) -> list:
    """The steps that kept a term, in order (none where the verdict is unexplained)."""
    if steps and steps[0].get("unexplained"):
        return []
    return [st for st in steps if st["fit"] is not None]


def _same_snow(run, baseline: str, survey: Track, first, final_config):
    """The paper's comparison: Eq. 8 of the baseline law at the first term's (fitted) snow (None
    without a first term, without converged settings, or where that run diverged)."""
    if first is None or final_config is None:
        return None
    sim = safe_sim(Case(run, baseline, first.H, first.p_star, config=final_config, on_divergence="stop"))
    return None if sim is None else compare(sim.ref, survey.xy).max_deviation


def diagnose(run, survey: Track, baseline: str = "hypoplastic", *, candidates=None, workers=None,
             config=DIAGNOSIS_CONFIG, progress=None, log=None, max_sims_baseline=12, max_sims_refit=10,
             n_refit: int = 2, final_config=FINAL_CONFIG, max_terms: int = MAX_TERMS,
             scheduler: str | None = None) -> dict:
    """The diagnosis (see the package docstring); returns the JSON document of DESIGN 9.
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
    try:
        model = Model(run, baseline, obs, config=config, pool=pool)
        if progress:
            bar = _progress_bar(model, run, max_sims_baseline + len(cands) + n_refit * max_sims_refit)
        # a law switch's refit starts from the best of the start grid with the switch on, which
        # does not depend on the baseline: those simulations fill the cores the baseline fit's
        # lone trial steps leave idle
        model.spare = [(h, q, effects_of({n: PARAM[n]["probe"]})) for n in cands
                       if PARAM[n].get("from_measured") for h, q in start_grid(run)]
        log(f"baseline {baseline}: fitting H and p* ...")
        base = fit_baseline(model, max_sims=max_sims_baseline, max_sims_continue=max_sims_refit)
        chi2_per, at_noise = noise_test(model, base)
        log(f"baseline: chi2/obs {chi2_per:.1f} (fit settings)")
        screen0 = screen_candidates(model, base, cands)
        # the fits' own settings may be the converged ones but for what is recorded and the pose
        # block's renewal (DIAGNOSIS_CONFIG): then their scores stand and nothing is simulated again
        rescore = None if final_config is None or scores_stand(config, final_config) else final_config
        if rescore is not None:
            rescore_converged(model, [base], config=rescore)
        chi2_per, at_noise = noise_test(model, base)
        loc = where(model, base)              # step 2, on the baseline as it will be scored
        steps = select_terms(model, base, cands, screen0, n_refit=n_refit, max_sims=max_sims_refit,
                             max_terms=max_terms, final_config=rescore, at_noise=at_noise,
                             chi2_per=chi2_per, log=log)
        found = _found(steps)
        final = found[-1]["fit"] if found else None
        same_snow = _same_snow(run, baseline, survey, found[0]["fit"] if found else None, final_config)
    finally:
        if pool is not None:
            pool.shutdown()
        if bar is not None:
            bar.close()
    return document(Diagnosis(run=run, survey=survey, baseline=baseline, model=model, base=base,
                              where=loc, steps=steps, final=final, same_snow=same_snow, config=config,
                              final_config=final_config, cands=cands, wall=time.perf_counter() - wall0))
