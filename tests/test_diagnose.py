"""Issue 6: the gap diagnosis's input checks, the blind benchmark's case design and scoring rules,
a tests-sized benchmark run and the paper's case (XT, elastic baseline -> plastic_snow). The
full 24-case benchmark is the documented command (README, "Gap diagnosis")."""
import math
import subprocess
import sys

import numpy as np
import pytest

from harness.benchmark import correct, make_cases
from harness.diagnosis import DiagnosisError, diagnose
from harness.diagnosis.observations import observations
from harness.tracks import Track, shipped_track
from ski_fmu.effects import Effects
from ski_fmu.engine import simulate
from ski_fmu.runs import load_run


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True)


def test_a_track_of_another_run_is_refused():
    xt = shipped_track("XT")
    with pytest.raises(DiagnosisError, match="track of run 'XT', not of 'WC'"):
        diagnose("WC", xt, workers=1)
    unnamed = Track(xy=xt.xy, meta={"run_time_s": "8.0"})      # no header: its length gives it away
    with pytest.raises(DiagnosisError, match="does not look like a track of run WC"):
        observations(load_run("WC"), unnamed)


def test_a_survey_too_short_to_hold_out_a_part_is_refused():
    wc = shipped_track("WC")
    short = Track(xy=wc.xy[:8], meta=dict(wc.meta))
    with pytest.raises(DiagnosisError, match="at least 9"):
        diagnose("WC", short, workers=1)


def test_unknown_effect_and_cli_errors_are_one_line(tmp_path):
    with pytest.raises(DiagnosisError, match="unknown effect 'wind'"):
        diagnose("WC", shipped_track("WC"), candidates=["wind"], workers=1)
    p = _cli("diagnose", "--run", "WC", "--track", "harness/surveys/XT.csv")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "not of 'WC'" in p.stderr
    p = _cli("diagnose", "--run", "WC", "--track", "harness/surveys/WC.csv", "--candidates", "wind")
    assert p.returncode == 2 and "unknown effect 'wind'" in p.stderr and "Traceback" not in p.stderr
    p = _cli("diagnose", "--run", "WC", "--track", str(tmp_path / "missing.csv"))
    assert p.returncode == 2 and "cannot read" in p.stderr


def test_benchmark_cases_are_balanced_and_scoring_follows_the_issue():
    cases = make_cases(24, seed=0)
    kinds = [c["truth"] for c in cases]
    assert kinds.count("none") >= 3 and sum(k in ("hardness_step", "extra_mass") for k in kinds) >= 2
    assert sum(c["times"] for c in cases) == 12
    lib = {"none", "hardness_step", "extra_mass"}
    assert len(set(kinds) - lib) == 7                      # every library effect appears
    c = {"truth": "air_drag", "times": False}
    assert correct(c, {"verdict": ["air_drag", "speed_friction", "slope_offset"]})
    assert not correct(dict(c, times=True), {"verdict": ["air_drag", "speed_friction", "slope_offset"]})
    assert not correct(c, {"verdict": "edge_angle_offset"})
    out = {"truth": "extra_mass", "times": True}
    assert correct(out, {"verdict": "unexplained"})
    assert not correct(out, {"verdict": "air_drag", "shrink": {"max_deviation": 5.0, "run_time_error": 1.0}})
    assert np.all([0.02 <= c["noise_m"] <= 0.05 for c in cases])


def test_benchmark_summary_counts_verdicts_by_how_far_the_effect_shows():
    """The detection curve: library cases binned by their change beyond the snow fit (x noise),
    no-effect and outside cases left out of it."""
    from harness.benchmark import summarise
    rows = [dict(truth="air_drag", verdict="none", correct=False, observed_change_net_noise=4.0),
            dict(truth="air_drag", verdict="air_drag", correct=True, observed_change_net_noise=5.9),
            dict(truth="slope_offset", verdict="slope_offset", correct=True, observed_change_net_noise=6.0),
            dict(truth="survey_bias", verdict="survey_bias", correct=True, observed_change_net_noise=40.0),
            dict(truth="none", verdict="none", correct=True, observed_change_net_noise=0.0),
            dict(truth="extra_mass", verdict="unexplained", correct=True, observed_change_net_noise=9.0)]
    s = summarise(rows)
    assert [(b["cases"], b["correct"]) for b in s["by_visibility"]] == [(2, 1), (1, 1), (1, 1)]
    assert s["by_visibility"][-1]["net_noise_to"] is None and s["accuracy"] == 5 / 6


@pytest.mark.slow
def test_benchmark_strength_counts_only_what_the_snow_fit_cannot_absorb():
    """The benchmark's 'moves the survey by 3x its noise' is measured after the baseline's own
    snow fit on a noise-free survey (10 simulations, as in the benchmark): a survey of the plain
    model at another snow (H x1.1, p* x0.95: 70 sd raw; measured 0.56 sd left) is absorbed to
    below 1 sd; a survey shifted by 0.15 m (a survey-frame error, which no snow can mimic) keeps
    nearly all of its 5 sd (a short fit suffices: it starts at the truth's snow)."""
    from harness.benchmark import snow_absorbed_change
    from harness.benchmark.own import _observed_change
    from harness.fit import FIT_CONFIG
    import dataclasses
    run = load_run("XT")
    case = {"spacing_m": 2.5, "times": True, "noise_m": 0.03}
    base = run.paper_snow()
    ref = simulate(run, config=FIT_CONFIG, progress=False)
    other = simulate(run, snow=dataclasses.replace(base, H=base.H * 1.1, p_star=base.p_star * 0.95),
                     config=FIT_CONFIG, progress=False)
    raw = _observed_change(other, ref, Effects(), case)
    net, snow = snow_absorbed_change(run, "hypoplastic", other, Effects(), case, max_sims=10)
    assert raw > 30.0 and net < 1.0
    assert snow["p_star_kPa"] == pytest.approx(base.p_star * 0.95e-3, rel=0.05)
    shift = Effects.from_json({"survey_bias": [0.15, 0.0, 0.0]})
    raw = _observed_change(ref, ref, shift, case)
    net, _ = snow_absorbed_change(run, "hypoplastic", ref, shift, case, max_sims=4)
    assert raw == pytest.approx(5.0, rel=0.05) and net > 0.7 * raw


@pytest.mark.slow
def test_truth_evidence_of_a_frame_shift_is_the_chi2_it_explains():
    """The survey's own evidence for its truth (the chi^2 the true effect removes, refitted from
    its true strength): on a noise-free survey of the plain XT run shifted by (0.1, 0.1) m, the
    shift explains every position offset, so the evidence is the positions' whole chi^2 on the fit
    points (bounded above by that plus the snow priors' part, which a refit may trade)."""
    from harness.benchmark import truth_evidence
    from harness.benchmark.own import _survey_points
    from harness.diagnosis import Model
    from harness.diagnosis.settings import SIGMA_DISC
    from harness.fit import FIT_CONFIG
    run = load_run("XT")
    snow = run.paper_snow()
    ref = simulate(run, config=FIT_CONFIG, progress=False)
    shift = Effects.from_json({"survey_bias": [0.1, 0.1, 0.0]})
    case = {"case": 0, "truth": "survey_bias", "run": "XT", "params": [0.1, 0.1, 0.0],
            "baseline": "hypoplastic", "times": False, "spacing_m": 2.0, "noise_m": 0.03}
    pts, _ = _survey_points(ref, shift, case)
    survey = Track(xy=pts, meta={"run": "XT", "run_time_s": f"{ref.run_time:.6f}", "noise_m": "0.03"})
    doc = {"noise": {"survey_noise_m": 0.03, "fit_settings_error_m": SIGMA_DISC,
                     "fit_settings_time_error_s": 0.03},
           "baseline_fit": {"H_N_mm3": snow.H * 1e-9, "p_star_kPa": snow.p_star * 1e-3}}
    ev = truth_evidence(case, survey, doc, max_sims=6)
    obs = observations(run, survey)
    r0 = Model(run, "hypoplastic", obs, config=FIT_CONFIG).residual(ref, Effects(), snow.H, snow.p_star,
                                                                     mask=~obs.held)
    n_pos = int((~obs.held).sum())
    pos2, prior2 = float(r0[:n_pos] @ r0[:n_pos]), float(r0[-2:] @ r0[-2:])
    assert pos2 > 50.0                                  # the shift is plain to see (0.14 m over 5 cm)
    assert 0.95 * pos2 <= ev <= pos2 + float(r0[n_pos] ** 2) + prior2 + 1e-6
    # the same refit scored as the diagnosis scores a candidate: the shift leaves no held-out
    # offset, so the score is the 5 parameters' 5 ln N plus what the snow's priors and the run
    # time keep (at most their start's share; the held-out points may take up to 1 more)
    ev2, score = truth_evidence(case, survey, doc, max_sims=6, with_score=True)
    assert ev2 == ev
    k_ln_n = 5 * math.log(obs.n_obs)
    assert k_ln_n <= score <= k_ln_n + float(r0[n_pos] ** 2) + prior2 + 1.0
    assert truth_evidence(dict(case, truth="none", params=None), survey, doc) is None


@pytest.mark.slow
def test_benchmark_raises_an_invisible_outside_effect_until_the_survey_sees_it():
    """An effect outside the library is raised until the survey sees it at all (3 sd raw): a 3 %
    hardness step half-way down the XT track (drawn as a fraction of its extent down the fall
    line) moves little; raised x1.6 at a time (its size, not its place) it ends at the first size
    the survey sees."""
    from harness.benchmark import VISIBLE, build_case
    from harness.benchmark.own import _observed_change, _truth_effects
    from harness.fit import FIT_CONFIG
    refs = {"XT": simulate("XT", config=FIT_CONFIG, progress=False)}
    case = {"case": 0, "truth": "hardness_step", "run": "XT", "noise_m": 0.03, "spacing_m": 2.5,
            "times": False, "seed": 3, "params": [0.03, 0.5]}
    built, survey, _ = build_case(case, refs, config=FIT_CONFIG)
    rel, y_m = built["params"]
    assert y_m == pytest.approx(0.5 * refs["XT"].ref[:, 1].max()) and 10.0 < y_m < 13.0
    assert rel > 0.03 and built["observed_change_noise"] >= VISIBLE
    smaller = simulate("XT", effects=_truth_effects("hardness_step", [rel / 1.6, y_m]),
                       config=FIT_CONFIG, progress=False)
    assert _observed_change(smaller, refs["XT"], Effects(), case) < VISIBLE


def test_a_diverging_fit_trial_stops_with_its_partial_run():
    """A trial far out in parameter space (XT, elastic, hard p*, 6 deg more edge) digs the
    spinning ski's shovel in late in the run: the engine raises, a fit's case keeps the run up to
    there, unfinished, with the message."""
    from harness.fit import FIT_CONFIG, Case
    from ski_fmu.engine import SimulationError
    args = (load_run("XT"), "elastic", 0.1126e9, 144.5e3)
    kw = dict(effects={"edge_angle_offset": 6.15}, config=FIT_CONFIG)
    with pytest.raises(SimulationError, match="deep in the snow"):
        Case(*args, **kw).simulate()
    res = Case(*args, **kw, on_divergence="stop").simulate()
    assert not res.reached_length and "deep in the snow" in res.extra["diverged"]
    assert 5.0 < res.t[-1] < 8.0 and np.all(np.isfinite(res.ref))


@pytest.mark.slow
def test_tests_sized_blind_benchmark():
    """The CI-sized benchmark: two blind XT surveys with point times through the benchmark's
    pipeline (small fit budgets): one without an effect must be called none; one with a speed
    friction of 0.006 per m/s (about 36x the noise at the same snow, 35x beyond the snow fit;
    measured) must be found, alone (point times separate it from drag and a slope offset), with
    the point-time gap shrinking more than the issue's 3x against the survey and against the
    noise-free truth (23x and 50x measured). The full benchmark (24 cases, every effect) is the
    documented command (README); in this quick mode the small budgets misattributed an
    edge-angle offset and a frame error, see the README."""
    from harness.benchmark import run_benchmark
    cases = [dict(case=0, truth="none", run="XT", noise_m=0.03, spacing_m=2.0, times=True, seed=11,
                  params=None),
             dict(case=1, truth="speed_friction", run="XT", noise_m=0.03, spacing_m=2.0, times=True,
                  seed=11, params=[0.006])]
    res = run_benchmark(2, 0, quick=True, log=print, cases=cases)
    none, sf = res["cases"]
    assert none["verdict"] == "none" and none["correct"]
    assert sf["observed_change_net_noise"] >= 3.0 and sf["params"] == [0.006]   # not raised
    assert sf["verdict"] == "speed_friction" and sf["correct"]
    assert sf["shrink"] > 3.0 and sf["shrink_to_truth"] > 3.0
    s = res["summary"]
    assert s["matrix"]["none"]["none"] == 1 and s["matrix"]["speed_friction"]["speed_friction"] == 1
    assert s["accuracy"] == 1.0 and s["by_visibility"][-1]["correct"] == 1


@pytest.mark.slow
def test_paper_case_xt_elastic_baseline_lacks_plastic_snow(tmp_path):
    """The paper's case on the shipped XT survey: an elastic baseline (its snow refitted, with
    Table 1's priors) is diagnosed as missing plastic_snow. At the same snow the elastic law
    drifts metres where the winner stays within decimetres (> 10x, the paper's comparison); the
    refitted elastic baseline itself comes closer only with p* many sd from its measurement."""
    from harness.diagnosis.report import write
    survey = shipped_track("XT")
    doc = diagnose("XT", survey, baseline="elastic", progress=False)
    md = write(doc, survey, tmp_path).read_text()             # diagnosis.md, JSON and figures
    assert "Verdict: **plastic_snow**" in md
    for f in ("residual.png", "ranking.png", "track.png", "diagnosis.json"):
        assert (tmp_path / f).stat().st_size > 1000
    print({k: doc[k] for k in ("verdict", "max_deviation_before_m", "max_deviation_after_m",
                               "max_deviation_baseline_at_winner_snow_m", "shrink",
                               "simulations", "wall_time_s")})
    print(doc["baseline_fit"], doc["where_detail"]["growth"], doc["where"])
    assert doc["verdict"] == "plastic_snow"
    assert doc["max_deviation_after_m"] < doc["max_deviation_before_m"]
    assert doc["shrink"]["max_deviation_at_same_snow"] > 10.0
    assert doc["baseline_fit"]["tension_sigma"]["p_star"] > 3.0      # the elastic refit's price
    win = next(r for r in doc["ranking"] if r["effect"] == "plastic_snow")
    assert abs(win["tension_sigma"]["p_star"]) < doc["baseline_fit"]["tension_sigma"]["p_star"]
    assert doc["where"], "the gap is located along the track"
    # it opens after the start and grows: a steady drift, as the paper saw
    assert "drift" in doc["where_detail"]["growth"]["shape"]
    assert doc["where_detail"]["growth"]["last_third_mean_abs_m"] > 3 * doc["where_detail"]["growth"]["first_third_mean_abs_m"]


def test_perturbed_benchmark_cases_and_rules():
    """Benchmark v2's population and its rulings (the issue's): 24 cases from a fixed seed with
    nuisance-only, one-effect, two-effect, outside and paper cases, every physics effect, half
    with point times, each with its own perturbed simulator within the stated ranges; the
    scoring rules on hand-made verdicts."""
    from harness.benchmark import PHYSICS, correct_perturbed, make_perturbed_cases
    cases = make_perturbed_cases(24, seed=0)
    kinds = [c["kind"] for c in cases]
    assert {k: kinds.count(k) for k in set(kinds)} == {"none": 4, "outside": 3, "two": 5, "paper": 2, "one": 10}
    assert set(PHYSICS) <= {n for c in cases for n in c["effects"]}
    assert sum(c["times"] for c in cases) == 12
    for c in cases:
        f = c["form"]
        assert 0.85 <= f["bend_scale_fore"] <= 1.15 and 0.75 <= f["camber_scale"] <= 1.25
        assert abs(f["com_height_offset"]) <= 0.02 and f["binding"] in ("block", "plate")
        assert (c["baseline"] == "elastic") == (c["kind"] == "paper")
    one = {"kind": "one", "truth_terms": ["air_drag"], "truth_evidence_chi2": 80.0}
    assert correct_perturbed(one, {"verdict": "air_drag", "verdict_terms": ["air_drag"]})
    # construction terms may join (the perturbed ski is not ours); an extra physics term may not
    assert correct_perturbed(one, {"verdict": ["camber", "air_drag"], "verdict_terms": ["camber", "air_drag"]})
    assert not correct_perturbed(one, {"verdict": ["air_drag", "slope_offset"],
                                       "verdict_terms": ["air_drag", "slope_offset"]})
    assert correct_perturbed(one, {"verdict": ["air_drag", "speed_friction"],        # a group
                                   "verdict_terms": [["air_drag", "speed_friction"]]})
    assert not correct_perturbed(one, {"verdict": "none", "verdict_terms": []})
    assert correct_perturbed(dict(one, truth_evidence_chi2=10.0), {"verdict": "none", "verdict_terms": []})
    two = {"kind": "two", "truth_terms": ["air_drag", "edge_angle_offset"], "truth_evidence_chi2": 300.0}
    assert correct_perturbed(two, {"verdict": ["edge_angle_offset", "air_drag"],
                                   "verdict_terms": ["edge_angle_offset", "air_drag"]})
    assert not correct_perturbed(two, {"verdict": "edge_angle_offset", "verdict_terms": ["edge_angle_offset"]})
    none = {"kind": "none", "truth_terms": []}
    assert correct_perturbed(none, {"verdict": "none", "verdict_terms": []})
    assert correct_perturbed(none, {"verdict": "camber", "verdict_terms": ["camber"]})
    assert not correct_perturbed(none, {"verdict": "air_drag", "verdict_terms": ["air_drag"]})
    out = {"kind": "outside", "truth_terms": []}
    assert not correct_perturbed(out, {"verdict": "snow_gradient", "verdict_terms": ["snow_gradient"],
                                       "attribution_flags": []})
    assert correct_perturbed(out, {"verdict": "snow_gradient", "verdict_terms": ["snow_gradient"],
                                   "attribution_flags": ["the fitted snow's H is +3.5 sigma ..."]})


def test_a_wrong_case_is_a_search_miss_only_when_the_truth_outscores_every_model_tried():
    """A wrong verdict above the floor is a miss of the search when the truth's refit scores
    better than every model the diagnosis fitted (baseline, first-step refits, further steps) and
    would explain half the baseline's excess; weak when it scores better but explains less; else
    of the model form. The summary counts all three."""
    from harness.benchmark import best_score_tried, miss_kind, summarise_perturbed
    doc = {"waterfall": [{"score": 90.0}, {"score": 80.0}],
           "ranking": [{"score": 97.0}, {"score": None}, {"score": 60.0}],
           "further_steps": [{"refitted": {"air_drag": {"score": 75.0}}}]}
    assert best_score_tried(doc) == 60.0         # a first-step refit that was not kept counts too
    assert best_score_tried({"waterfall": [], "ranking": []}) == math.inf
    # 10 points with point times and a run time: 21 observations, so the baseline's excess is 69
    doc.update(survey={"points": 10, "has_point_times": True, "run_time_s": 8.0, "observations": 21},
               baseline_fit={"score": 90.0})
    assert miss_kind(doc, 60.0) == "form" and miss_kind(doc, 75.0) == "form"
    assert miss_kind(doc, 59.0) == "weak"          # removes 31 of the 69: less than half
    assert miss_kind(doc, 55.0) == "search"        # removes 35: half or more
    assert miss_kind(doc, None) is None
    rows = [dict(kind="one", above_floor=True, correct=False, miss="form", shrink_to_truth=1.0, shrink=1.0),
            dict(kind="one", above_floor=True, correct=False, miss="search", shrink_to_truth=1.0, shrink=1.0),
            dict(kind="one", above_floor=True, correct=False, miss="weak", shrink_to_truth=1.0, shrink=1.0),
            dict(kind="two", above_floor=True, correct=True, miss=None, shrink_to_truth=5.0, shrink=4.0),
            dict(kind="one", above_floor=False, correct=False, miss="form", shrink_to_truth=1.0, shrink=1.0)]
    s = summarise_perturbed(rows)
    assert (s["wrong_above_floor"], s["wrong_above_floor_search"], s["wrong_above_floor_weak"],
            s["wrong_above_floor_form"]) == (3, 1, 1, 1)


def test_a_residual_at_the_noise_is_none_only_with_the_snow_near_its_measurement():
    """The noise test behind `none`: chi^2 per observation below NONE_CHI2, no whitened residual
    beyond NONE_MAX, and the fitted snow within NONE_TENSION sd of its measurement. The first
    benchmark's seed-1 case 9 (a WC edge-angle offset of -3.1 deg) fitted the noise with H at
    -8.0 sd and p* at -4.8 sd (0.0284 N/mm^3, 33.9 kPa) and was called none."""
    from harness.diagnosis import Fit
    from harness.diagnosis.selection import noise_test as _noise_test
    from harness.diagnosis.settings import NONE_TENSION
    from harness.fit import tension_sigma
    run = load_run("WC")
    r = np.full(20, 0.9)                               # chi^2 per observation 0.81, max 0.9

    class Stub:
        def __init__(self):
            self.run = run
            self.obs = type("Obs", (), {"n_obs": 20})()

        def residual(self, sim, eff, H, p, mask=None, prior=True):
            return r

    def fit(H, p):
        return Fit(terms=(), values={}, H=H, p_star=p, chi2_fit=0.0, chi2_held=0.0, score=0.0, n_params=2, sims=0)
    chi2_per, calm = _noise_test(Stub(), fit(run.H_measured, run.p_star_measured))
    assert chi2_per == pytest.approx(0.81) and calm
    far = tension_sigma(run, 0.0284e9, 33.9e3)
    assert max(abs(far["H"]), abs(far["p_star"])) > NONE_TENSION
    assert not _noise_test(Stub(), fit(0.0284e9, 33.9e3))[1]


@pytest.mark.slow
def test_forward_selection_names_two_effects_with_their_waterfall():
    """Several effects at once: an XT survey of our own model with a survey-frame error (0.3 m,
    -0.2 m, 1 deg) and air drag CdA 0.5 (point times, 3 cm noise) is diagnosed (a short
    candidate list and small budgets to keep it cheap) as the ordered list of both, the score
    falling at each step of the waterfall and the gap shrinking, each fitted strength with a
    finite standard deviation and within 3 of them (or 30 %) of the truth (the rotation: see
    below)."""
    from harness.synth import survey_from_result
    truth = Effects(survey_bias=(0.3, -0.2, 1.0), air_drag=0.5)
    res = simulate("XT", effects=truth, progress=False)
    survey, _ = survey_from_result(res, truth, noise=0.03, spacing=2.0, times=True, seed=5)
    survey.meta.update({"run": "XT", "noise_m": "0.03"})
    doc = diagnose("XT", survey, candidates=["survey_bias", "air_drag", "slope_offset"],
                   progress=False, max_sims_baseline=6, max_sims_refit=7, n_refit=2, log=print)
    print(doc["verdict"], [(w["added"], w["max_deviation_m"], w["params"], w["params_sd"]) for w in doc["waterfall"]])
    assert doc["verdict_kind"] == "terms" and set(doc["verdict"]) == {"survey_bias", "air_drag"}
    assert doc["survey"]["observations"] == 2 * len(survey) + 1    # positions, point times, run time
    wf = doc["waterfall"]
    assert [w["added"] for w in wf] == [None, *doc["verdict"]]
    assert wf[0]["score"] > wf[1]["score"] > wf[2]["score"]
    assert wf[-1]["max_deviation_m"] < wf[0]["max_deviation_m"]
    fitted, sd = wf[-1]["params"], wf[-1]["params_sd"]
    for name, param, true in (("survey_bias", "dx", 0.3), ("survey_bias", "dy", -0.2),
                              ("air_drag", "CdA", 0.5)):
        v, s = fitted[name][param], sd[name][param]
        assert math.isfinite(s) and s > 0 and abs(v - true) < max(3 * s, 0.3 * abs(true))
    # the rotation lies in a flat valley with the shift and the snow: fitted from near the
    # truth this survey gives 0.96 +- 0.25 deg (chi^2 14.2), but from where the selection's
    # budget-limited fits end (0.24-0.35, after -0.49 with the frame alone) a 40-simulation fit
    # creeps only to 0.43 (chi^2 18.2). So here the sign and the side are asserted, not 3 sd
    v, s = fitted["survey_bias"]["rot_deg"], sd["survey_bias"]["rot_deg"]
    assert math.isfinite(s) and s > 0 and 0.0 < v < 1.0 + 3 * s


def _fit(term, value, score):
    from harness.diagnosis import Fit
    return Fit(terms=(term,), values={term: (value,)}, H=1e9, p_star=2e5, chi2_fit=score,
               chi2_held=score, score=score, n_params=3, sims=0)


def test_the_screenings_step_is_the_bounded_least_squares_optimum():
    """Two nearly collinear columns (a frame rotation against its shift) whose free solution
    lies far outside the box: the bounded step stays in the box and is the box's optimum (no
    point of a fine grid of the box does better), while clipping the free step afterwards
    lands on a point several times worse; inside the box it is the free solution."""
    from harness.diagnosis.screening import _bounded_step
    g = np.random.default_rng(3)
    snow = g.normal(size=(40, 2))
    a = g.normal(size=40)
    J = np.column_stack([snow, a, a + 0.05 * g.normal(size=40)])
    r0 = -(J @ np.array([0.3, -0.2, 4.0, -3.0]) + 0.01 * g.normal(size=40))
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    step = _bounded_step(J, r0, lo, hi)
    assert np.all(step[2:] >= lo - 1e-12) and np.all(step[2:] <= hi + 1e-12)
    cost = float(np.sum((r0 + J @ step) ** 2))
    free = np.linalg.lstsq(J, -r0, rcond=None)[0]
    clipped = np.concatenate([free[:2], np.clip(free[2:], lo, hi)])
    assert float(np.sum((r0 + J @ clipped) ** 2)) > 3 * cost
    S = J[:, :2]
    for u in np.linspace(-1, 1, 41):
        for v in np.linspace(-1, 1, 41):
            rr = r0 + J[:, 2] * u + J[:, 3] * v
            rs = rr - S @ np.linalg.lstsq(S, rr, rcond=None)[0]
            assert float(rs @ rs) >= cost - 1e-9
    r_in = -(J @ np.array([0.3, -0.2, 0.4, -0.3]))
    assert np.allclose(_bounded_step(J, r_in, lo, hi), [0.3, -0.2, 0.4, -0.3], atol=1e-9)


def test_a_survey_frame_error_is_recovered_exactly_on_a_curved_track():
    """Survey points on a turn of growing curvature (y = x^2/60 + x^3/3000 over 30 m; not a
    circle, on which a rotation is a shift), moved by a frame error of (0.4 m, 0.2 m, 1.5 deg)
    about the origin: the exact frame fit of the screening recovers it to 1 mm and 0.01 deg."""
    from harness.diagnosis.screening import _frame_fit
    from harness.diagnosis.settings import PARAM
    from harness.metrics import compare
    x = np.linspace(0, 30, 600)
    track = np.column_stack([x, x ** 2 / 60 + x ** 3 / 3000])
    truth = (0.4, 0.2, 1.5)
    survey = Effects(survey_bias=truth).transform_points(track[40:560:20])

    def residual(th):
        return compare(Effects(survey_bias=tuple(th)).transform_points(track), survey).offset / 0.03
    th = _frame_fit(residual, PARAM["survey_bias"])
    assert abs(th[0] - 0.4) < 1e-3 and abs(th[1] - 0.2) < 1e-3 and abs(th[2] - 1.5) < 0.01


def test_a_term_at_its_range_limit_cannot_win_and_an_effect_must_beat_construction_by_the_burden():
    """The selection's two rules of preference: a snow gradient fitted at 0.50 per 10 m (its
    range's end) is not ranked at all; an effect scoring 5 better than a construction term is
    ranked behind it, one scoring EFFECT_BURDEN + 1 better ahead of it."""
    from harness.diagnosis.selection import _ranked, at_limit
    from harness.diagnosis.settings import EFFECT_BURDEN
    assert at_limit(_fit("snow_gradient", 0.5, 100.0)) == [("g", 0.5, 0.5)]
    assert at_limit(_fit("snow_gradient", 0.2, 100.0)) == []
    assert _ranked({"snow_gradient": _fit("snow_gradient", 0.5, 10.0)}) == []
    tors = _fit("torsion", 1.1, 100.0)
    near = _fit("edge_angle_offset", 2.0, 95.0)
    far = _fit("edge_angle_offset", 2.0, 100.0 - EFFECT_BURDEN - 1)
    assert [f.effect for f in _ranked({"t": tors, "e": near})] == ["torsion", "edge_angle_offset"]
    assert [f.effect for f in _ranked({"t": tors, "e": far})] == ["edge_angle_offset", "torsion"]


def test_a_construction_value_far_from_its_estimate_loses_its_advantage_over_an_effect():
    """The ranking adds a construction term's squared distance from its estimate (the Gaussian
    prior's -2 ln density): benchmark v2 case 4's torsion x2.07 (10.7 sd, score 258) is ranked
    behind the true edge-angle offset (score 310); the same score at x1.2 (2 sd) still wins, and
    the key of an effect is its score plus EFFECT_BURDEN."""
    from harness.diagnosis.selection import _ranked, rank_key
    from harness.diagnosis.settings import EFFECT_BURDEN, PARAM
    z = (2.0713 - 1.0) / PARAM["torsion"]["estimate_sd"]
    far_tors = _fit("torsion", 2.0713, 258.0)
    assert rank_key(far_tors) == pytest.approx(258.0 + z * z)
    edge = _fit("edge_angle_offset", 5.02, 310.4)
    assert rank_key(edge) == pytest.approx(310.4 + EFFECT_BURDEN)
    assert [f.effect for f in _ranked({"t": far_tors, "e": edge})] == ["edge_angle_offset", "torsion"]
    near_tors = _fit("torsion", 1.2, 258.0)
    assert [f.effect for f in _ranked({"t": near_tors, "e": edge})] == ["torsion", "edge_angle_offset"]
    # the data separate them (torsion fits better by 52, beyond GROUP_DELTA either way): the
    # winner is named alone, not grouped with the better-fitting term ranked behind it
    from types import SimpleNamespace as NS
    from harness.diagnosis.selection import _term
    ranked = _ranked({"t": far_tors, "e": edge})
    assert _term(ranked[0], ranked, 600.0, NS(sigma_t=0.03)) == ("edge_angle_offset", "")
    close = _fit("torsion", 2.0713, 306.0)
    ranked = _ranked({"t": close, "e": edge})
    assert _term(ranked[0], ranked, 600.0, NS(sigma_t=0.03))[0] == ["edge_angle_offset", "torsion"]
    # the report says why the better-fitting torsion is not named
    from harness.diagnosis.selection import attribution_flags
    flags = attribution_flags("XT", [dict(fit=edge, term="edge_angle_offset",
                                          fits={"edge_angle_offset": edge, "torsion": far_tors})], None)
    assert flags == ["edge_angle_offset: torsion fits better (score -52.4) but is not named: an effect "
                     "must beat a construction term by 10, and a construction value pays its squared "
                     "distance from its estimate"]


def test_the_nuisance_refitted_beside_the_effects_is_the_best_by_the_ranking_key():
    """The construction alternative an effect must beat is chosen as rank_key will judge it:
    its screened gain less its screened value's squared distance from the estimate. Benchmark v2
    case 22 (no effect) screened edge_angle_offset 104, torsion 96 at x1.45 (4.5 sd, 20.6) and
    bend_tail 92 at x0.89 (1.1 sd): torsion alone was refitted beside the edge angle; now
    bend_tail is refitted too. A construction term among the top screened that is also the best
    by the key adds nothing; at a further step the nuisance takes the last effect's place only
    when no construction term is refitted (the step keeps its cost) and the key ranks it above
    that effect."""
    from types import SimpleNamespace as NS
    from harness.diagnosis.selection import _refit_names, screened_tension2
    assert screened_tension2("torsion", {"theta": (1.45,)}) == pytest.approx(4.5 ** 2)
    assert screened_tension2("edge_angle_offset", {"theta": (2.4,)}) == 0.0
    screen = {"edge_angle_offset": dict(theta=(2.4,), predicted_gain=104.0),
              "torsion": dict(theta=(1.45,), predicted_gain=96.5),
              "bend_tail": dict(theta=(0.894,), predicted_gain=92.4),
              "camber": dict(theta=(0.879,), predicted_gain=89.5),
              "snow_gradient": dict(theta=(0.05,), predicted_gain=73.7)}
    timed = NS(sigma_t=0.03)
    assert _refit_names(screen, list(screen), 2, timed, True) == ["edge_angle_offset", "torsion", "bend_tail"]
    near = dict(screen, torsion=dict(theta=(1.1,), predicted_gain=96.5))
    assert _refit_names(near, list(near), 2, timed, True) == ["edge_angle_offset", "torsion"]
    # two effects screened best: the best construction term by the key joins them
    effects = dict(screen, slope_offset=dict(theta=(0.5,), predicted_gain=100.0))
    assert _refit_names(effects, list(effects), 2, timed, True) == ["edge_angle_offset", "slope_offset",
                                                                     "bend_tail"]
    # a further step: in place of the second effect when the screening ranks it above that
    # effect by the key (bend_tail 92.4 - 1.1 against slope_offset 100 - 10), not beside a
    # construction term
    assert _refit_names(effects, list(effects), 2, timed, False) == ["edge_angle_offset", "bend_tail"]
    assert _refit_names(screen, list(screen), 2, timed, False) == ["edge_angle_offset", "torsion"]
    # case 4's second step: air drag (162) keeps its place beside the slope offset (165); the
    # best construction term, com_lateral 112 at 1.9 sd, ranks behind it by the key
    step2 = {"slope_offset": dict(theta=(-0.4,), predicted_gain=164.9),
             "air_drag": dict(theta=(0.3,), predicted_gain=162.4),
             "com_lateral": dict(theta=(0.019,), predicted_gain=111.5),
             "com_height": dict(theta=(0.01,), predicted_gain=77.6)}
    assert _refit_names(step2, list(step2), 2, timed, False) == ["slope_offset", "air_drag"]


def _stub_tracks(monkeypatch, fake_sim, misfit, H0, p0):
    """Stubbed simulations and residuals for the fit-loop tests: ``fake_sim(case)`` stands in for
    a simulation, ``misfit(sim, n)`` gives its n whitened track residuals, and the snow's priors
    are ln(H / H0), ln(p* / p0) in sd of 0.1. Returns the observations: 12 points, every third
    held out, no times."""
    import harness.diagnosis.model as model_step
    from types import SimpleNamespace as NS

    def residual(self, sim, eff, H, p, mask=None, prior=True):
        r = misfit(sim, 12 if mask is None else int(np.sum(mask)))
        snow = [math.log(H / H0) / 0.1, math.log(p / p0) / 0.1] if prior else []
        return np.concatenate([r, snow])

    monkeypatch.setattr(model_step, "safe_sim", fake_sim)
    monkeypatch.setattr(model_step.Model, "residual", residual)
    return NS(held=np.arange(12) % 3 == 2, survey=[None] * 12, sigma_T=None, sigma_t=None, n_obs=12)


def test_a_refit_starts_from_the_nested_model_when_the_screenings_estimate_is_worse(monkeypatch):
    """A refit is checked against its nested point (the current model, the term neutral) and
    starts from the better, so a larger model cannot end worse than the one it holds; the
    current model's simulation goes with the refit, so that check costs none. Stubbed track:
    the misfit grows as exp(u^2) - 1 with u = (torsion - 1.02) / 0.05, a valley a linear
    screening misjudges; from its estimate x1.25 (u = 4.6, within one span, where the old rule
    did not check) a 6-simulation fit ends at a chi^2 of ~1e20, from the nested point (u = -0.4)
    it ends below the nested chi^2, and the nested point is never simulated."""
    from types import SimpleNamespace as NS
    from harness.diagnosis.model import Model
    from harness.diagnosis.screening import _refit_job
    from harness.fit import FIT_CONFIG
    from ski_fmu.runs import load_run
    run = load_run("XT")
    H0, p0 = run.H_measured, run.p_star_measured
    calls = []

    def fake_sim(case):
        calls.append((getattr(case, "H", None), getattr(case, "p_star", None), case.effects))
        return NS(torsion=(case.effects or {}).get("torsion", 1.0))

    def misfit(sim, n):
        u = (sim.torsion - 1.02) / 0.05
        return np.full(n, math.expm1(min(u * u, 600.0))) * np.linspace(0.5, 1.5, n)

    obs = _stub_tracks(monkeypatch, fake_sim, misfit, H0, p0)
    nested = Model(run, "hypoplastic", obs).residual(NS(torsion=1.0), None, H0, p0, mask=~obs.held)
    nested_chi2 = float(nested @ nested)
    seed = (H0, p0, Effects(), fake_sim(NS(effects=None)))
    calls.clear()
    args = (run, "hypoplastic", obs, FIT_CONFIG, ("torsion",), H0, p0, {"torsion": (1.25,)}, 6)
    blind, _ = _refit_job(*args)
    assert blind.chi2_fit > 1e15
    calls.clear()
    f, n = _refit_job(*args, {"torsion": (1.0,)}, seed)
    assert f.chi2_fit <= nested_chi2 and n <= 6
    assert calls and (H0, p0, None) not in calls        # the nested point came with the refit


def test_the_baseline_is_continued_along_a_curved_snow_valley_until_it_stops_gaining(monkeypatch):
    """The baseline's snow fit is continued (a fresh trust region with a candidate's budget)
    while a continuation stopped at its budget still gained BASELINE_TOL. Stubbed track whose
    chi^2 is a curved valley in ln H, ln p* (a Rosenbrock-like banana) with its minimum, 0, at
    H x e^-1.4, p* x e^-0.5, far out of the start grid (as benchmark v2 case 21's snow was:
    H 0.154 -> 0.059 N/mm^3): one continuation of 10 simulations leaves a chi^2 of ~16, the
    rounds reach the minimum; on a linear residual (a bowl) the first continuation converges
    and nothing more is spent."""
    from types import SimpleNamespace as NS
    import harness.diagnosis.model as model_step
    from harness.diagnosis.model import Model, fit_baseline
    from harness.diagnosis.settings import BASELINE_ROUNDS, BASELINE_TOL
    from ski_fmu.runs import load_run
    run = load_run("XT")
    H0, p0 = run.H_measured, run.p_star_measured
    curved = {"on": True}

    def residual(self, sim, eff, H, p, mask=None, prior=True):
        u, w = math.log(sim.H / H0), math.log(sim.p / p0)
        d = u + 1.4
        n = 12 if mask is None else int(np.sum(mask))
        r1 = 30.0 * (w + 0.5 - 0.9 * d + (0.3 * d * d if curved["on"] else 0.0))
        r = 10.0 * np.concatenate([np.full(n // 2, r1), np.full(n - n // 2, d)]) / math.sqrt(n / 2)
        return np.concatenate([r, [0.0, 0.0]]) if prior else r

    monkeypatch.setattr(model_step, "safe_sim", lambda case: NS(H=case.H, p=case.p_star))
    monkeypatch.setattr(model_step.Model, "residual", residual)

    def fit(rounds):
        obs = NS(held=np.arange(12) % 3 == 2, survey=[None] * 12, sigma_T=None, sigma_t=None,
                 n_obs=12, noise_source="given")
        m = Model(run, "hypoplastic", obs)
        f = fit_baseline(m, max_sims=10, max_sims_continue=10, rounds=rounds)
        return f, m.n_sims

    once, n_once = fit(1)
    full, n_full = fit(BASELINE_ROUNDS)
    assert once.chi2_fit > 2 * BASELINE_TOL
    assert full.chi2_fit < 0.01 and n_full <= 9 + 10 * (1 + BASELINE_ROUNDS)
    assert math.log(full.H / H0) == pytest.approx(-1.4, abs=0.01)
    assert math.log(full.p_star / p0) == pytest.approx(-0.5, abs=0.01)
    curved["on"] = False
    (bowl_once, n1), (bowl, n4) = fit(1), fit(BASELINE_ROUNDS)
    assert bowl.chi2_fit < 1e-6 and n4 == n1


def test_a_further_term_must_pay_for_the_misfit_it_leaves():
    """The further-term rule is an F-test's scaling: a fit that leaves chi^2 at the noise (per
    degree of freedom 0.8) needs NONE_GAIN; one that leaves a structured misfit of 2.5 times the
    noise needs 2.5 NONE_GAIN (benchmark v2, case 8: com_lateral +17 with 2.5 left is refused)."""
    from dataclasses import replace
    from harness.diagnosis.selection import further_gain_needed
    from harness.diagnosis.settings import NONE_GAIN
    quiet = replace(_fit("com_lateral", 0.01, 0.0), chi2_fit=0.8 * 25, n_fit=28)
    loud = replace(quiet, chi2_fit=2.5 * 25)
    assert quiet.dispersion == pytest.approx(0.8) and loud.dispersion == pytest.approx(2.5)
    # with point times the dispersion is the positions' alone: times fitted to the noise by the
    # snow do not dilute a misfit of the track (case 8: 2.5 in the positions, 1.7 with the times)
    timed = replace(loud, chi2_fit=2.5 * 13 + 1.0 * 28, n_fit=56, chi2_pos=2.5 * 13, n_pos=16)
    assert timed.dispersion == pytest.approx(2.5)
    assert further_gain_needed(quiet) == NONE_GAIN
    assert further_gain_needed(loud) == pytest.approx(2.5 * NONE_GAIN) and further_gain_needed(loud) > 17


def test_a_frame_error_is_a_candidate_only_where_the_tracks_start_shows_it():
    """Every simulation starts at the survey's start point with its initial velocity, so a gap
    of physics grows from nothing (~ s^2 near the start) while a frame shift is a constant offset
    there and a rotation about the origin a linear one. On a turn of growing curvature, points
    every 1.5 m with 4 cm noise: a physics-like gap (a curvature difference, 2 m at the end) gives
    the start test a chi^2 below FRAME_START_CHI2 on every one of 20 noise draws, the same survey
    rotated by 1 deg about the origin above it, shifted by 0.15 m across the start far above it."""
    from types import SimpleNamespace
    from harness.diagnosis import Model, Observations
    from harness.diagnosis.screening import frame_at_start
    from harness.diagnosis.settings import FRAME_START_CHI2
    x = np.linspace(0, 45, 900)
    track = np.column_stack([x, x ** 2 / 80 + x ** 3 / 4000])
    sim = SimpleNamespace(ref=track)
    d = np.gradient(track, axis=0)
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    s = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(track, axis=0).T))])
    physics = track + normal * (2.0 * (s / s[-1]) ** 2)[:, None]     # a curvature difference
    idx = np.arange(10, 900, 30)
    g = np.random.default_rng(1)

    def start_chi2(points):
        xy = points[idx] + g.normal(scale=0.04, size=(len(idx), 2))
        obs = Observations(survey=Track(xy=xy), sigma_pos=0.04, sigma_T=None, sigma_t=None,
                           held=np.zeros(len(idx), bool))
        return frame_at_start(Model("WC", "hypoplastic", obs), sim)
    quiet = [start_chi2(physics) for _ in range(20)]
    assert max(quiet) < FRAME_START_CHI2
    # (1 deg: 26 here; a rotation of half that would not be seen, and is not told from physics)
    assert start_chi2(Effects(survey_bias=(0.0, 0.0, 1.0)).transform_points(physics)) > FRAME_START_CHI2
    assert start_chi2(physics + np.array([0.0, 0.15])) > 3 * FRAME_START_CHI2


def test_a_further_terms_strength_must_be_three_of_its_sds_from_neutral():
    """The Wald test of a further term: a snow gradient of 0.078 +- 0.037 (benchmark v2 case 12,
    no effect in the survey) is 2.1 sd from 0 and refused; 0.078 +- 0.02 (3.9 sd) passes, at a
    dispersion of 1 and of 2.5 alike: the sd is the Jacobian's at the survey's noise (the score
    gain a further term needs grows with the dispersion instead; scaling both refused true
    terms in benchmark v2 at fb61bc4); a switch (plate_binding) has no sd and is never
    refused."""
    from dataclasses import replace
    from harness.diagnosis.selection import strength_z
    from harness.diagnosis.settings import FURTHER_Z
    weak = replace(_fit("snow_gradient", 0.078, 50.0), sd={"snow_gradient": (0.037,)})
    assert strength_z(weak) == pytest.approx(2.11, abs=0.01) and strength_z(weak) < FURTHER_Z
    strong = replace(weak, sd={"snow_gradient": (0.02,)}, chi2_pos=16.0, n_pos=19)
    assert strong.dispersion == pytest.approx(1.0) and strength_z(strong) == pytest.approx(3.9)
    loud = replace(strong, chi2_pos=40.0)
    assert loud.dispersion == pytest.approx(2.5) and strength_z(loud) == strength_z(strong) > FURTHER_Z
    assert strength_z(_fit("plate_binding", 1.0, 50.0)) == math.inf


def test_a_frame_errors_strength_is_tested_jointly():
    """A frame error (dx, dy, rotation) whose parameters are correlated: each marginal sd large
    (5 m, 5 m, 5 deg: each alone 0.1 sd from 0), the combination the survey sees well determined
    (its sd a fifth of the fitted shift): the joint Wald test, W = d' C^-1 d = 25 with 3 degrees
    of freedom (p = 1.6e-5, z = 4.3), keeps it where the largest marginal z refused it
    (benchmark v2 case 23); a frame of the same size along a poorly determined direction is
    refused (W = 0.014)."""
    from dataclasses import replace
    from scipy.stats import chi2, norm

    from harness.diagnosis import Fit
    from harness.diagnosis.selection import strength_z
    from harness.diagnosis.settings import FURTHER_Z
    d = np.array([0.3, 0.1, -0.5])
    u = d / np.linalg.norm(d)
    big, small = 5.0, np.linalg.norm(d) / 5.0
    C = big ** 2 * (np.eye(3) - np.outer(u, u)) + small ** 2 * np.outer(u, u)
    sd = tuple(float(v) for v in np.sqrt(np.diag(C)))
    assert max(abs(d) / sd) < 0.2
    frame = Fit(terms=("survey_bias",), values={"survey_bias": tuple(d)}, H=1e9, p_star=2e5,
                chi2_fit=50.0, chi2_held=50.0, score=50.0, n_params=5, sims=0,
                sd={"survey_bias": sd}, cov={"survey_bias": tuple(map(tuple, C))})
    z = strength_z(frame)
    assert z == pytest.approx(norm.isf(0.5 * chi2.sf(25.0, 3)), rel=1e-6) and z > FURTHER_Z
    # the same size along a direction the survey does not determine
    v = np.cross(u, [0.0, 0.0, 1.0])
    v *= np.linalg.norm(d) / np.linalg.norm(v)
    loose = replace(frame, values={"survey_bias": tuple(v)})
    assert strength_z(loose) < 1.0


def test_a_construction_term_far_from_its_estimate_is_flagged():
    """A construction term is an estimate with an sd (half the library's typical range, taken as
    a 2-sigma interval): torsion x1.2 is 2 sd from its estimate, 15 kg of load 1.5 sd, a torsion
    x2.07 (benchmark v2 case 4, in place of a 5 deg edge-angle offset) 10.7 sd; every term off is
    0; a final fit with a term beyond TENSION_FLAG sd is flagged, one within is not."""
    from harness.diagnosis.selection import attribution_flags
    from harness.diagnosis.settings import ESTIMATED_TERMS, PARAM, TENSION_FLAG, construction_tension
    from ski_fmu.effects import EFFECTS
    assert set(ESTIMATED_TERMS) == {n for n in EFFECTS if EFFECTS[n].construction} - {"plate_binding"}
    assert np.all(construction_tension(Effects()) == 0.0)
    ct = dict(zip(ESTIMATED_TERMS, construction_tension(Effects(torsion=1.2, extra_mass=15.0))))
    assert ct["torsion"] == pytest.approx(2.0) and ct["extra_mass"] == pytest.approx(1.5)
    assert sum(v != 0.0 for v in ct.values()) == 2
    assert dict(zip(ESTIMATED_TERMS, construction_tension(Effects(torsion=2.07))))["torsion"] == pytest.approx(10.7)
    f = _fit("torsion", 1.0 + (TENSION_FLAG + 0.5) * PARAM["torsion"]["estimate_sd"], 50.0)
    assert any(fl.startswith("torsion is fitted +3.5 sigma") for fl in attribution_flags(load_run("XT"), [], f))
    assert not any("torsion" in fl for fl in attribution_flags(load_run("XT"), [], _fit("torsion", 1.2, 50.0)))


def test_a_further_terms_gain_is_taken_against_the_current_models_continuation(monkeypatch):
    """Forward selection with stubbed refits: a further term scoring 195 beside a current model
    at 300 gains 105, but when that model's own continuation (same budget, no new term) reaches
    200 the gain is 5, short of NONE_GAIN: the term is refused and the continuation replaces the
    current model in the waterfall. With a continuation at 290 the term gains 95 and is kept."""
    from types import SimpleNamespace
    import harness.diagnosis.selection as selection
    from harness.diagnosis import PARAM, Fit
    from harness.diagnosis.settings import CONTINUED

    def fit(terms, score):
        return Fit(terms=tuple(terms), values={t: tuple(PARAM[t]["start"][:1]) if t != "air_drag" else (0.3,)
                                                  for t in terms},
                      H=1e8, p_star=1e5, chi2_fit=score, chi2_held=score, score=score, n_params=2 + len(terms), sims=0)

    def run(cont_score):
        def refits(model, cur, names, screen, *, max_sims, continuation=False):
            if not cur.terms:
                return {"air_drag": fit(["air_drag"], 300.0)}
            out = {"slope_offset": fit(["air_drag", "slope_offset"], 195.0)}
            if continuation:
                out[CONTINUED] = fit(["air_drag"], cont_score)
            return out
        monkeypatch.setattr(selection, "refit_candidates", refits)
        monkeypatch.setattr(selection, "screen_candidates", lambda model, cur, cands: {
            "slope_offset": {"predicted_gain": 100.0, "theta": (0.5,)}})
        model = SimpleNamespace(obs=SimpleNamespace(n_obs=40, sigma_t=0.036))
        base = fit([], 1000.0)
        screen0 = {"air_drag": {"predicted_gain": 500.0, "theta": (0.3,)}}
        return selection.select_terms(model, base, ["air_drag", "slope_offset"], screen0, n_refit=2, max_sims=10,
                               max_terms=2, final_config=None, at_noise=False, chi2_per=25.0, log=print)

    steps = run(200.0)
    assert steps[0]["term"] == "air_drag" and steps[0]["fit"].score == 200.0
    assert steps[0]["continued_from_score"] == 300.0
    assert steps[1]["term"] is None and "+5.0" in steps[1]["note"]
    steps = run(290.0)
    assert [st["term"] for st in steps] == ["air_drag", "slope_offset"] and steps[0]["fit"].score == 290.0
    steps = run(350.0)                                   # a worse continuation changes nothing
    assert steps[0]["fit"].score == 300.0 and "continued_from_score" not in steps[0]


def test_refits_side_by_side_in_threads_give_the_serial_refits_and_use_the_pool(monkeypatch):
    """The refits of a step run in threads of the diagnosing process, every simulation sent to the
    shared pool (so that their Jacobian columns fill the cores): stubbed tracks whose misfit is a
    quadratic valley in two construction factors give, refitted with a pool, exactly the serial
    refits (values, chi^2, simulations counted) -- the pool changes where a simulation runs, never
    a number -- every simulation of the threaded refits goes through the pool, and the progress
    display is told each one once."""
    from concurrent.futures import ThreadPoolExecutor
    from types import SimpleNamespace as NS
    from harness.diagnosis import Fit, Model
    from harness.diagnosis.screening import refit_candidates
    from ski_fmu.runs import load_run
    run = load_run("XT")
    H0, p0 = run.H_measured, run.p_star_measured

    def fake_sim(case):
        e = case.effects or {}
        return NS(torsion=e.get("torsion", 1.0), bend_tail=e.get("bend_tail", 1.0),
                  H=getattr(case, "H", H0))

    def misfit(sim, n):
        w = np.linspace(-1.0, 1.0, n)
        return 40 * (sim.torsion - 1.1) * (1 + w) + 30 * (sim.bend_tail - 0.9) * (1 - w) \
            + 5 * math.log(sim.H / H0 / 1.2) * w ** 2

    obs = _stub_tracks(monkeypatch, fake_sim, misfit, H0, p0)
    cur = Fit(terms=(), values={}, H=H0, p_star=p0, chi2_fit=1e3, chi2_held=1e3, score=1e3,
                 n_params=2, sims=0, sim=fake_sim(NS(effects=None)))
    screen = {"torsion": {"theta": (1.05,)}, "bend_tail": {"theta": (0.95,)}}

    class CountingPool(ThreadPoolExecutor):
        sent = 0

        def map(self, fn, *its, **kw):
            items = list(its[0])
            CountingPool.sent += len(items)
            return super().map(fn, items, **kw)

    def refits(pool):
        model = Model(run, "hypoplastic", obs, pool=pool)
        ticks = []
        model.report = lambda: ticks.append(1)
        fits = refit_candidates(model, cur, ["torsion", "bend_tail"], screen, max_sims=8)
        return fits, model.n_sims, len(ticks)

    serial, n_serial, ticks_serial = refits(None)
    with CountingPool(max_workers=2) as pool:
        threaded, n_threaded, ticks_threaded = refits(pool)
    assert n_serial == n_threaded == ticks_serial == ticks_threaded == CountingPool.sent > 0
    for name in ("torsion", "bend_tail"):
        a, b = serial[name], threaded[name]
        assert a.values == b.values and a.chi2_fit == b.chi2_fit and a.sims == b.sims
    # the fits moved: the factors head for their valley (torsion 1.1, bend_tail 0.9)
    assert serial["torsion"].values["torsion"][0] > 1.05 and serial["bend_tail"].values["bend_tail"][0] < 0.95


@pytest.mark.slow
def test_the_diagnosis_fit_settings_lie_within_their_error_of_the_default_step():
    """DIAGNOSIS_CONFIG renews the step's pose block every second step (pose_every=2, 0.76x the
    cost). Its track must stay within the fit settings' own error (SIGMA_DISC, 2 cm, in every
    weight of the diagnosis) of the default step, which makes the benchmark's surveys and every
    reported figure: measured 0.84 cm on WC and 0.01 cm on XT (hypoplastic, paper snow); on the
    24 benchmark truths at most 1.70 cm. Then the diagnosis scores its fits without simulating
    them again; it does simulate again for a step that renews its pose block less often or has
    fewer sub-segments."""
    from dataclasses import replace
    from harness.diagnosis.model import scores_stand
    from harness.diagnosis.settings import DIAGNOSIS_CONFIG, SIGMA_DISC
    from harness.fit import FINAL_CONFIG, FIT_CONFIG
    assert DIAGNOSIS_CONFIG == replace(FIT_CONFIG, pose_every=2)
    assert scores_stand(DIAGNOSIS_CONFIG, FINAL_CONFIG) and scores_stand(FIT_CONFIG, FINAL_CONFIG)
    assert not scores_stand(replace(DIAGNOSIS_CONFIG, pose_every=3), FINAL_CONFIG)
    assert not scores_stand(replace(DIAGNOSIS_CONFIG, n_sub=8), FINAL_CONFIG)
    for run in ("WC", "XT"):
        a = simulate(run, config=DIAGNOSIS_CONFIG, progress=False)
        b = simulate(run, config=FINAL_CONFIG, progress=False)
        assert a.reached_length and b.reached_length
        # recorded every 0.02 s against every 0.01 s: every second sample
        n = min(len(a.t), len(b.t[::2]))
        assert np.array_equal(a.t[:n], b.t[::2][:n])
        d = np.hypot(*(a.ref[:n] - b.ref[::2][:n]).T).max()
        assert d < 0.5 * SIGMA_DISC, (run, d)
        assert abs(a.run_time - b.run_time) < 0.005
