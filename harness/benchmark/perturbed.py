"""The ``perturbed`` population (the default, benchmark v2): every survey is made by a
*perturbed* simulator, a different but honest implementation of the same design.

Per case, its modelling choices (binding, joint rule, plate cells, damping, pre-bend, edge roll,
contact forms) and its construction values (bending and torsion scales, camber, masses, inertia,
centre of mass) are drawn within their uncertainty (draw_form) and not told to the diagnosis. A
case holds no effect (nuisance only), one or two library effects (physics or the survey frame,
at a strength drawn from the effect's typical range), or one effect outside the library (a
hardness step); half have point times. Rules fixed before the run (DESIGN 8, the issue's
rulings): a case counts towards the accuracy figure when the survey's own evidence for its truth
(the true effects refitted from their true strengths with the snow, on the diagnosis's points,
noise and priors) removes chi^2 >= FLOOR_CHI2; below it a verdict is right when it is ``none``,
``unexplained``, the truth or a group that holds it. Right: no effect -> ``none`` or
construction terms only; library effects -> every true effect named (alone or in a group, order
free), no other physics term (construction terms may join: the perturbed ski is not ours); an
outside effect -> ``none``/``unexplained``, construction terms only, or a verdict whose report
flags its attribution (a close alternative, a mixed group, the snow's tension beyond 3 sigma),
never a confident single name. Shrink against the noise-free truth (the sim-to-real gap), and
against the survey beside it.
"""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.effects import EFFECTS, LIBRARY, Effects
from ski_fmu.engine import simulate
from ski_fmu.runs import load_run

from ..diagnosis import PARAM
from ..synth import survey_from_result
from .common import STRENGTH, TRUTH_CONFIG, label_survey, percent, step_place, times_x

PHYSICS = ("air_drag", "speed_friction", "edge_angle_offset", "slope_offset", "snow_gradient",
           "survey_bias")        # the library effects a perturbed case may hold (hypoplastic truth)
FLOOR_CHI2 = 25.0                # the evidence a case needs to count towards the accuracy
EVIDENCE_BANDS = ((0.0, FLOOR_CHI2), (FLOOR_CHI2, 100.0), (100.0, 400.0), (400.0, math.inf))
EVIDENCE_ALWAYS = True           # the floor needs the evidence fit of every case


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


def _draw_effects(kind: str, g, lib: list, k1: int) -> dict:
    """The case's effects {name: values} by its kind (``lib[k1]``: a one-effect case's turn)."""
    if kind in ("none", "paper"):
        return {}
    if kind == "outside":
        return {"hardness_step": [float(g.choice([-1, 1]) * g.uniform(0.25, 0.4)), float(g.uniform(0.3, 0.8))]}
    if kind == "one":
        name = lib[k1 % len(lib)]
        return {name: [float(v) for v in STRENGTH[name](g)]}
    a, b = (str(x) for x in g.choice(lib, size=2, replace=False))
    return {a: [float(v) for v in STRENGTH[a](g)], b: [float(v) for v in STRENGTH[b](g)]}


def make_cases(n: int, seed: int, quick: bool = False) -> list[dict]:
    """The v2 cases: about 1/6 nuisance only, 1/8 an outside effect, 1/5 two library effects,
    1/12 the paper's case (an elastic baseline on the hypoplastic survey: plastic_snow is
    missing), the rest one effect (every PHYSICS effect in turn); half with point times; each
    with its own perturbed simulator (draw_form). ``quick`` changes nothing here."""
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
        effects = _draw_effects(kind, g, lib, k1)
        k1 += kind == "one"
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


def build_case(case: dict, refs: dict, config=TRUTH_CONFIG, pool=None):
    """The case's truth by its perturbed simulator, and its survey: ``(case, survey, truth)``
    (``pool`` unused: the truth is drawn, not raised)."""
    from ski_fmu.modelform import ModelForm
    run = load_run(case["run"])
    effects = {n: list(v) for n, v in case["effects"].items()}
    if "hardness_step" in effects:     # drawn as a fraction of the track's extent down the slope
        effects["hardness_step"] = step_place(effects["hardness_step"], refs[run.name])
    eff = Effects.from_json(_effects_json(effects))
    form = ModelForm(**dict(case["form"], contact_forms=tuple(case["form"]["contact_forms"])))
    res = simulate(run, effects=eff, form=form, config=config, progress=False, on_divergence="stop")
    case = dict(case, effects=effects, truth_reached_length=bool(res.reached_length))
    survey, truth = survey_from_result(res, eff, noise=case["noise_m"], spacing=case["spacing_m"],
                                       times=case["times"], seed=case["seed"])
    label_survey(survey, case, run, "diagnose-benchmark (blind case, perturbed simulator)")
    truth["effects"] = eff.to_json()
    return case, survey, truth


def truth_terms(case: dict) -> dict:
    """The true library terms with their true strengths (the paper's case: plastic_snow at its
    start value; {} without a library effect)."""
    return {n: tuple(case["effects"][n] if n in case["effects"] else PARAM[n]["start"])
            for n in case.get("truth_terms", [])}


def effect_names(case: dict) -> list:
    """The effects of the truth (for the observable its shrink is measured in)."""
    return list(case["effects"])


def candidates(case: dict, quick: bool):
    return None                        # the whole library, quick or not


def above_floor(evidence) -> bool:
    return evidence is not None and evidence >= FLOOR_CHI2


def seen(case: dict, evidence) -> str:
    """How visible the case's truth is, for its log line."""
    return f"evidence chi^2 {evidence:.0f}" if evidence is not None else "no library effect"


def _verdict_terms(doc: dict) -> list:
    """The verdict's terms, each a list of names (a group or a single name)."""
    return [t if isinstance(t, list) else [t] for t in doc.get("verdict_terms", [])]


def correct(case: dict, doc: dict) -> bool:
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


def _share(rows):
    return sum(r["correct"] for r in rows) / len(rows) if rows else None


def summarise(results) -> dict:
    """The v2 figures: accuracy among the cases above the floor, no-effect cases called none or
    construction, two-effect cases, the median shrink against the truth, the detection curve."""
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
            "correct": sum(r["correct"] for r in results), "accuracy": _share(results),
            "above_floor": len(above), "accuracy_above_floor": _share(above),
            "none_cases": len(none), "none_right": _share(none),
            "two_effect_above_floor": len(two), "two_effect_right": _share(two),
            "outside_right": _share([r for r in results if r["kind"] == "outside"]),
            "paper_right": _share([r for r in results if r["kind"] == "paper"]),
            "median_shrink_to_truth_library": float(np.median(shr)) if shr else None,
            "median_shrink_library": float(np.median(shs)) if shs else None,
            "by_evidence": bands,
            "by_kind": {k: {"cases": sum(r["kind"] == k for r in results),
                            "correct": sum(r["correct"] for r in results if r["kind"] == k)} for k in kinds}}


def format_summary(s: dict) -> str:
    pc, fx = percent, times_x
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
