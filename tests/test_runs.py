"""Run files: Table 1 as data, validating loader."""
import json

import pytest

from ski_fmu.runs import RunFileError, load_run, shipped_runs


def test_shipped_runs_carry_table1():
    assert shipped_runs() == ["WC", "XT"]
    wc, xt = load_run("WC"), load_run("XT")
    assert (wc.phi_deg, wc.v0, wc.track_length, wc.run_time) == (44, 0.8, 62, 9.6)
    assert (xt.phi_deg, xt.v0, xt.track_length, xt.run_time) == (72, 2.0, 38, 8.0)
    assert wc.H_measured == pytest.approx(0.67e9) and wc.p_star_sd == pytest.approx(24e3)
    assert xt.H_paper == pytest.approx(0.06e9) and xt.p_star_paper == pytest.approx(75e3)
    assert wc.paper_deviation == {"hypoplastic": 0.31, "elastic": 5.05}
    assert xt.paper_snow().H == pytest.approx(0.06e9)
    assert wc.sidecut_radius == 32.0 and xt.edge_angle_deg == 35.0 and wc.slope_deg == 13.0


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.pop("v0_m_s"), ["missing key 'v0_m_s'"]),
    (lambda d: d.__setitem__("v0_m_s", -1.0), ["v0_m_s", ">= 0"]),
    (lambda d: d.__setitem__("edge_angle_deg", 90.0), ["edge_angle_deg", "< 90"]),
    (lambda d: d.__setitem__("edge_angle_deg", 0.0), ["edge_angle_deg", "> 0"]),
    (lambda d: d["measured_snow"].__setitem__("H_N_mm3", -0.1), ["measured_snow", "H_N_mm3"]),
    (lambda d: d.__setitem__("run_time_s", "long"), ["run_time_s", "number"]),
    (lambda d: d.pop("ski"), ["missing key 'ski'"]),
])
def test_bad_run_files_are_refused(tmp_path, mutate, words):
    d = json.loads(json.dumps(load_run("WC").raw))
    mutate(d)
    p = tmp_path / "run.json"
    p.write_text(json.dumps(d))
    with pytest.raises(RunFileError) as exc:
        load_run(p)
    for w in words:
        assert w in str(exc.value)


def test_unknown_run():
    with pytest.raises(RunFileError, match="unknown run 'ZZ'"):
        load_run("ZZ")
