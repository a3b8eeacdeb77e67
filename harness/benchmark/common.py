"""What both populations share: the truth's settings, the strengths drawn, a survey's labels,
the survey's own evidence for its truth, why a wrong case is wrong, the gap to the noise-free
truth and the summaries' number formats."""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.effects import Effects
from ski_fmu.engine import EngineConfig
from ski_fmu.runs import load_run

from ..diagnosis import DIAGNOSIS_CONFIG, EXPLAINED_MIN, Model, fit_model, shrink_ratio
from ..diagnosis.observations import observations
from ..metrics import compare
from ..tracks import Track

TRUTH_CONFIG = EngineConfig()          # converged: the default step, recorded every 0.01 s
EVIDENCE_SIMS = 10                     # budget of the truth-evidence fit (evidence)
STRENGTH = {                           # typical magnitudes drawn (sign random where it has one)
    "air_drag": lambda g: (g.uniform(0.25, 0.6),),
    "speed_friction": lambda g: (g.uniform(0.003, 0.008),),
    "edge_angle_offset": lambda g: (g.choice([-1, 1]) * g.uniform(1.5, 4.0),),
    "slope_offset": lambda g: (g.choice([-1, 1]) * g.uniform(0.4, 1.0),),
    "snow_gradient": lambda g: (g.choice([-1, 1]) * g.uniform(0.05, 0.12),),
    "plastic_snow": lambda g: (g.uniform(0.86, 0.94),),
    "survey_bias": lambda g: (g.uniform(-0.4, 0.4), g.uniform(-0.4, 0.4), g.uniform(-1.5, 1.5)),
    # the step's place: a fraction of the track's extent down the fall line (step_place makes it m)
    "hardness_step": lambda g: (g.choice([-1, 1]) * g.uniform(0.25, 0.4), g.uniform(0.3, 0.8)),
    "extra_mass": lambda g: (g.uniform(12, 25),),
}


def step_place(params, ref) -> list:
    """A hardness step's [rel, y_m] from its drawn [rel, fraction of the plain run ``ref``'s
    extent down the fall line]."""
    return [params[0], params[1] * float(np.max(ref.ref[:, 1]))]


def label_survey(survey: Track, case: dict, run, source: str) -> None:
    """The header of a blind case's survey: its run, its noise, that it is synthetic, ``source``."""
    survey.meta.update({"run": run.name, "synthetic": "true", "noise_m": f"{case['noise_m']:.3f}",
                        "run_time_noise_s": "0.04", "source": source})
    survey.path = f"case {case['case']}"


def evidence(case: dict, survey: Track, doc: dict, truth: dict, pool, max_sims: int) -> tuple:
    """(evidence, score): the chi^2 that the terms ``truth`` ({name: values}) remove when they are
    fitted with the snow from those values (a law switch from the truth's snow), on the
    diagnosis's fit points with its noise, fit-settings error and priors, against its baseline at
    its fitted snow; and that refit's score as the diagnosis scores its candidates (held-out
    points, run time, the snow's tension, k ln N: diagnosis.model.score_of, from the same
    simulation), to compare with the best model the diagnosis tried (best_score_tried)."""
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
    """Why a wrong verdict is wrong (the package docstring): ``form`` when the truth's refit
    scores no better than the best model the diagnosis tried; ``weak`` when it scores better but
    removes less than EXPLAINED_MIN of the baseline's excess chi^2 (what the rules call
    `unexplained`: the form gap dominates the residual); ``search`` when it scores better and
    would explain enough (a better search could have named it). None when unknown."""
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


def shrinks(before: dict, after: dict) -> dict:
    """The shrink of each observable from the gap ``before`` to the gap ``after``."""
    return {"max_deviation": shrink_ratio(before["max_deviation_m"], after["max_deviation_m"]),
            "run_time_error": shrink_ratio(before["run_time_error_s"], after["run_time_error_s"]),
            "time_rms": shrink_ratio(before.get("time_rms_s"), after.get("time_rms_s"))}


def times_x(v) -> str:
    """A shrink factor in a summary ('–' unknown)."""
    return "–" if v is None else f"{v:.1f}x"


def percent(v) -> str:
    """A share in a summary ('–' unknown)."""
    return "–" if v is None else f"{100 * v:.0f} %"
