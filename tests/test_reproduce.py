"""Issue 5 acceptance: ``ski-fmu reproduce`` with no arguments, on the shipped virtual surveys.

One full reproduction per session (about 3-4 min on 2 cores: 4 fits and 8 converged runs); the
tests read its JSON and files. Tolerances are the issue's acceptance figures.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("reproduce")
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "reproduce", "--quiet", "--json",
                           str(cwd / "r.json"), "--uncertainty", "6"], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=1200)
    print(proc.stdout[-4000:], proc.stderr[-2000:])
    assert proc.returncode == 0, proc.stderr
    return cwd, json.loads((cwd / "r.json").read_text()), proc.stdout


@pytest.mark.slow
def test_default_folder_json_keys_and_files(reproduced):
    cwd, doc, stdout = reproduced
    out = cwd / "results" / "reproduce"
    assert (out / "report.md").is_file() and (out / "reproduce.json").is_file()
    assert str(out.relative_to(cwd)) in stdout                # it names the folder
    for name in ("WC", "XT"):
        rd = doc["runs"][name]
        for k in ("hypoplastic", "elastic", "elastic_refit"):
            assert np.isfinite(rd["max_deviation_m"][k])
        for k in ("elastic_refit_tension_sigma", "v0_m_s", "predicted_run_time_s"):
            assert np.isfinite(rd[k])
        assert rd["fitted"]["H_N_mm3"] > 0 and rd["fitted"]["p_star_kPa"] > 0
        for fig in ("track", "depth", "speed", "attack"):
            assert (out / f"{name}_{fig}.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "virtual surveys" in report and "WC_track.png" in report


@pytest.mark.slow
def test_the_prediction_carries_its_uncertainty_band(reproduced):
    """reproduce --uncertainty 6 (issue 17): per run the 5-95 % run-time band beside Table 1's T,
    the track band (zero width at the common start, open further on), the share of the survey
    inside it, the band figure and the report's line."""
    cwd, doc, stdout = reproduced
    out = cwd / "results" / "reproduce"
    report = (out / "report.md").read_text()
    for name in ("WC", "XT"):
        u = doc["runs"][name]["uncertainty"]
        assert u["n"] == 6 and u["run_time_s"][0] <= u["run_time_s"][1]
        assert isinstance(u["run_time_within"], bool) and 0.0 <= u["survey_share_within"] <= 1.0
        prof = u["half_width_profile_m"]
        assert prof[0][1] < 0.02 and u["max_half_width_m"] > prof[0][1]
        assert (out / f"{name}_band.png").stat().st_size > 10_000
        assert f"{name}_band.png" in report
    assert report.count("Uncertainty of the prediction") == 2
    assert "uncertainty (6 runs)" in stdout


@pytest.mark.slow
def test_hypoplastic_within_035_m_and_elastic_at_least_10x(reproduced):
    _, doc, _ = reproduced
    for name in ("WC", "XT"):
        md = doc["runs"][name]["max_deviation_m"]
        print(name, md)
        assert md["hypoplastic"] <= 0.35
        assert md["elastic"] >= 10 * md["hypoplastic"]


@pytest.mark.slow
def test_elastic_refit_needs_snow_far_from_its_measurement(reproduced):
    """The paper's argument: refitted alone the elastic law can come close, but only with p* (or
    H) several standard deviations from Table 1's measurement."""
    _, doc, _ = reproduced
    for name in ("WC", "XT"):
        rd = doc["runs"][name]
        print(name, rd["max_deviation_m"]["elastic_refit"], rd["elastic_refit"]["tension_sigma"])
        assert abs(rd["elastic_refit_tension_sigma"]) > 2.0
        assert abs(rd["elastic_refit_tension_sigma"]) > abs(max(rd["fitted"]["tension_sigma"].values(), key=abs))


@pytest.mark.slow
def test_predicted_running_time_within_10_percent(reproduced):
    _, doc, _ = reproduced
    for name in ("WC", "XT"):
        rd = doc["runs"][name]
        assert rd["predicted_reached_track_length"]
        assert abs(rd["predicted_run_time_s"] - rd["table1_run_time_s"]) <= 0.10 * rd["table1_run_time_s"]


@pytest.mark.slow
def test_outside_ski_tail_deeper_with_the_hypoplastic_law(reproduced):
    """The numbers behind the depth figure: at the same snow the hypoplastic tail runs deeper
    relative to the ski's deepest point, while carving and at the fall line."""
    _, doc, _ = reproduced
    for name in ("WC", "XT"):
        rd = doc["runs"][name]
        t = rd["tail_to_max_depth"]
        assert t["hypoplastic"] > t["elastic"] + 0.05
        hy = np.array(rd["fall_line_depth_mm"]["hypoplastic"])
        el = np.array(rd["fall_line_depth_mm"]["elastic"])
        assert hy[14:19].mean() > el[14:19].mean()


@pytest.mark.slow
def test_via_fmu_reports_the_container_against_the_engine(built, paper_runs):
    """``reproduce --via fmu``'s step on XT (the paper's snow as the 'fitted' one, to reuse the
    session's engine runs): the container's tracks equal the engine's (same step, same model)."""
    from harness.fit import SnowFit
    from harness.reproduce import _via_fmu
    from ski_fmu.runs import load_run
    run = load_run("XT")
    sn = run.paper_snow()
    fitted = {("XT", law): SnowFit(run="XT", law=law, H=sn.H, p_star=sn.p_star, v0=run.v0,
                                   tension={}, max_deviation=0.0, rms=0.0, run_time=0.0,
                                   n_sims=0, message="")
              for law in ("hypoplastic", "elastic")}
    sims = {("XT", "hypoplastic"): paper_runs[("XT", "hypoplastic")],
            ("XT", "elastic_refit"): paper_runs[("XT", "elastic")]}
    res = _via_fmu([run], fitted, sims, built["SledgeOnSnow"], log=print)
    print(res)
    for key in ("XT.hypoplastic", "XT.elastic_refit"):
        assert res[key]["max_track_difference_m"] < 1e-3
        assert abs(res[key]["run_time_fmu_s"] - res[key]["run_time_engine_s"]) < 0.01


def test_the_summary_of_the_paper_run_against_its_survey_in_the_fast_tier():
    """reproduce's per-run summary without the fits (the fast tier's cover of harness.reproduce):
    WC at the paper's snow and Table 1's v0 against the shipped virtual survey (made at that snow,
    5 % harder per 10 m downhill): within reproduce's 0.35 m, the running time within 3 % of the
    paper's 9.6 s, grip kept (the attack angle below 10 deg) but for the last 0.5 s (the rigid
    binding block's known end-of-run grip loss: 9.29 s of 9.57 measured), the largest deviation placed
    before or after the fall line; the elastic law at the same snow leaves the tail shallower
    (the paper's Fig. 3 point: the hypoplastic tail reaches the front's groove)."""
    from harness.reproduce import fall_line_index, grip_loss_time, summary, tail_ratio
    from harness.tracks import shipped_track
    from ski_fmu.engine import simulate

    survey = shipped_track("WC")
    hypo = simulate("WC", law="hypoplastic", progress=False)
    doc = summary(hypo, survey)
    assert doc["max_deviation_m"] < 0.35
    assert abs(doc["run_time_s"] - 9.6) < 0.03 * 9.6
    lost = grip_loss_time(hypo)
    assert (lost is None or lost > hypo.run_time - 0.5) and doc["grip_lost_at_s"] == lost
    assert doc["max_deviation_at"]["phase"] in ("before the fall line", "after the fall line")
    assert 0 < fall_line_index(hypo) < len(hypo.t) - 1          # the turn passes the fall line
    elastic = simulate("WC", law="elastic", stop_time=5.0, progress=False)
    assert tail_ratio(elastic) < tail_ratio(hypo)
