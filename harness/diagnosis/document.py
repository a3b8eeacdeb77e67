"""Step 7, the *document*: the JSON of DESIGN 9 from what the steps found (a ``Diagnosis``):
the verdict and its note, the waterfall (the gap after each term: baseline -> +A -> +A+B), where,
the ranking of the first step's candidates, the further steps, the figures before and after
(Eq. 8, RMS, held-out RMS, run-time and point-time errors) and their shrink.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ski_fmu.effects import EFFECTS, Effects

from ..fit import tension_sigma
from ..metrics import compare
from ..tracks import Track
from .model import Fit, Model
from .selection import at_limit, attribution_flags, noise_test
from .settings import PARAM


@dataclass
class Diagnosis:
    """What the method found, for its document."""
    run: object                        # the Run
    survey: Track
    baseline: str                      # the baseline law
    model: Model                       # its observations and simulation counts
    base: Fit                          # step 1: the baseline's snow fit
    where: dict                        # step 2: where its residual exceeds the noise
    steps: list                        # steps 3-6 (selection.select_terms)
    final: Fit | None                  # the model with every term found (None: none)
    same_snow: float | None            # m: Eq. 8 of the baseline law at the first term's snow
    config: object                     # the fit settings (EngineConfig)
    final_config: object               # the converged settings scored at (None: the fits')
    cands: list                        # the candidate terms
    wall: float                        # s: the diagnosis's wall time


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


def _params(fit: Fit, name: str) -> dict:
    return dict(zip(EFFECTS[name].params, [float(v) for v in fit.values[name]]))


def _params_sd(fit: Fit, name: str) -> dict:
    return dict(zip(EFFECTS[name].params, [float(v) for v in fit.sd.get(name, ())]))


def _ranking(d: Diagnosis, first: dict) -> list:
    """The first step's candidates, refitted ones by score, then the screened ones by their
    predicted gain."""
    ranking = []
    for n in d.cands:
        f = first["fits"].get(n)
        sc = first["screen"].get(n, {"predicted_gain": None, "theta": PARAM[n]["start"]})
        row = {"effect": n, "construction": EFFECTS[n].construction,
               "screened_gain": sc["predicted_gain"], "refitted": f is not None}
        if f is not None:
            m = _metrics(f, d.survey)
            row.update(params=_params(f, n), params_sd=_params_sd(f, n),
                       score=f.score, score_gain=d.base.score - f.score,
                       at_range_limit=[p for p, _, _ in at_limit(f)],
                       max_deviation_after_m=m["max_deviation_m"],
                       heldout_rms_after_m=_heldout_rms(f, d.model),
                       run_time_error_after_s=m["run_time_error_s"], time_rms_after_s=m["time_rms_s"],
                       tension_sigma=tension_sigma(d.run, f.H, f.p_star),
                       fitted_snow={"H_N_mm3": f.H / 1e9, "p_star_kPa": f.p_star / 1e3})
        else:
            row.update(params=dict(zip(EFFECTS[n].params, [float(v) for v in sc["theta"]])),
                       score=None, score_gain=None, max_deviation_after_m=None,
                       heldout_rms_after_m=None)
        ranking.append(row)
    ranking.sort(key=lambda r: (r["score"] is None, r["score"] if r["score"] is not None
                                else -(r["screened_gain"] or 0.0)))
    return ranking


def _waterfall(d: Diagnosis, before: dict, tried: list, unexplained: bool) -> list:
    """The gap after each term tried: the baseline, then each step's fit."""
    base = d.base
    waterfall = [{"terms": [], "added": None, "score": base.score,
                  "max_deviation_m": before["max_deviation_m"], "rms_m": before["rms_m"],
                  "heldout_rms_m": _heldout_rms(base, d.model), "run_time_error_s": before["run_time_error_s"],
                  "time_rms_s": before["time_rms_s"], "shrink_max_deviation": 1.0,
                  "fitted_snow": {"H_N_mm3": base.H / 1e9, "p_star_kPa": base.p_star / 1e3,
                                  "H_rel_sd": base.snow_sd[0], "p_star_rel_sd": base.snow_sd[1]},
                  "params": {}, "params_sd": {}}]
    for st in tried:
        f = st["fit"]
        m = _metrics(f, d.survey)
        waterfall.append({
            "terms": list(f.terms), "added": st["term"], "kept": not unexplained, "score": f.score,
            "score_before_continuation": st.get("continued_from_score"),
            "max_deviation_m": m["max_deviation_m"], "rms_m": m["rms_m"],
            "heldout_rms_m": _heldout_rms(f, d.model), "run_time_error_s": m["run_time_error_s"],
            "time_rms_s": m["time_rms_s"],
            "shrink_max_deviation": shrink_ratio(before["max_deviation_m"], m["max_deviation_m"]),
            "fitted_snow": {"H_N_mm3": f.H / 1e9, "p_star_kPa": f.p_star / 1e3,
                            "H_rel_sd": f.snow_sd[0], "p_star_rel_sd": f.snow_sd[1]},
            "params": {n: _params(f, n) for n in f.terms},
            "params_sd": {n: _params_sd(f, n) for n in f.terms}})
    return waterfall


def _further_steps(steps: list, unexplained: bool) -> list:
    return [{"screened": {n: v["predicted_gain"] for n, v in st["screen"].items()},
             "refitted": {n: {"score": f.score, "params": _params(f, n), "params_sd": _params_sd(f, n)}
                          for n, f in st["fits"].items()},
             "term": st["term"], "note": st.get("note", "")}
            for st in steps[(2 if unexplained else 1):]]


def _verdict(found: list, first: dict) -> tuple:
    """(verdict, verdict_kind, terms, note) of the terms found."""
    terms = [st["term"] for st in found]
    if not found:
        verdict = first["term"]
    elif len(found) == 1:
        verdict = terms[0]
    else:
        verdict = terms
    note = "; ".join(st["note"] for st in found if st.get("note")) if found else first.get("note", "")
    kind = ("terms" if len(found) > 1 else "group" if found and isinstance(terms[0], list)
            else "effect" if found else verdict)
    return verdict, kind, terms, note


def _noise(obs) -> dict:
    return {"sigma_pos_m": obs.sigma_pos, "source": obs.noise_source, "sigma_run_time_s": obs.sigma_T,
            "sigma_point_time_s": obs.sigma_t, "survey_noise_m": obs.noise_pos,
            "fit_settings_error_m": obs.disc_pos, "fit_settings_time_error_s": obs.disc_T,
            "fit_settings_error_source": obs.disc_source}


def document(d: Diagnosis) -> dict:
    """Step 7: the JSON document (DESIGN 9) from the steps."""
    run, survey, model, base, steps, final = d.run, d.survey, d.model, d.base, d.steps, d.final
    obs = model.obs
    chi2_per, _ = noise_test(model, base)
    loc = d.where
    before = _metrics(base, survey)
    first = steps[0] if steps else {"screen": {}, "fits": {}, "term": "unexplained", "note": ""}
    unexplained = bool(steps) and steps[0].get("unexplained", False)
    tried = [st for st in steps if st["fit"] is not None]
    found = [] if unexplained else tried
    verdict, kind, terms, note = _verdict(found, first)
    after = _metrics(final, survey) if final is not None else before
    named = [n for t in terms for n in (t if isinstance(t, list) else [t])]
    doc = {
        "run": run.name, "baseline": d.baseline, "verdict": verdict, "verdict_kind": kind,
        "verdict_terms": terms, "verdict_note": note,
        "construction_only": bool(named) and all(EFFECTS[n].construction for n in named),
        "attribution_flags": attribution_flags(run, found, final),
        "waterfall": _waterfall(d, before, tried, unexplained),
        "where": [{"s_from_m": iv["s_from_m"], "s_to_m": iv["s_to_m"]} for iv in loc["intervals"]],
        "where_detail": loc,
        "ranking": _ranking(d, first),
        "further_steps": _further_steps(steps, unexplained),
        "baseline_fit": {"H_N_mm3": base.H / 1e9, "p_star_kPa": base.p_star / 1e3,
                         "tension_sigma": tension_sigma(run, base.H, base.p_star), "score": base.score,
                         "chi2_per_observation": chi2_per},
        "max_deviation_before_m": before["max_deviation_m"], "max_deviation_after_m": after["max_deviation_m"],
        "rms_before_m": before["rms_m"], "rms_after_m": after["rms_m"],
        "heldout_rms_before_m": _heldout_rms(base, model),
        "heldout_rms_after_m": _heldout_rms(final, model) if final is not None else _heldout_rms(base, model),
        "run_time_error_before_s": before["run_time_error_s"], "run_time_error_after_s": after["run_time_error_s"],
        "max_deviation_baseline_at_winner_snow_m": d.same_snow,
        "noise": _noise(obs),
        "survey": {"path": survey.path, "points": len(survey), "held_out_points": int(obs.held.sum()),
                   "observations": obs.n_obs,
                   "has_point_times": survey.t is not None, "run_time_s": survey.run_time},
        "simulations": model.n_sims + model.n_spare + (0 if d.final_config is None or final is None else 1),
        "settings": {"dt_s": d.config.dt, "n_sub": d.config.n_sub,
                     "scored_at": None if d.final_config is None else {"dt_s": d.final_config.dt,
                                                                        "n_sub": d.final_config.n_sub}},
        "wall_time_s": d.wall,
    }
    if survey.t is not None:
        doc["time_rms_before_s"] = before["time_rms_s"]
        doc["time_rms_after_s"] = after["time_rms_s"]
    doc["shrink"] = _shrink(doc)
    doc["_sims"] = {"before": base.sim, "after": final.sim if final is not None else None,
                    "winner_effects": final.effects if final is not None else Effects()}
    return doc
