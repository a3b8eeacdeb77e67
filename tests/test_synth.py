"""Virtual surveys (harness.synth, ``ski-fmu synth``): reproducible files, noise statistics, survey
bias, the CSV round trip, one-line CLI errors.

Most tests sample one coarse WC simulation (dt 1e-4 s, n_sub 8: a fixture) with
``survey_from_result``; the shipped surveys are regenerated once at the synth fidelity."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.metrics import max_deviation
from harness.synth import (RUN_TIME_SIGMA, SHIPPED, SPACING_JITTER, SURVEYS_DIR, TIME_SIGMA,
                           regenerate_shipped, shipped_command, survey_from_result, write_survey)
from harness.tracks import load_track, shipped_track
from ski_fmu.effects import Effects
from ski_fmu.engine import EngineConfig, simulate


@pytest.fixture(scope="module")
def coarse_wc():
    return simulate("WC", config=EngineConfig(n_sub=8), progress=False)


@pytest.mark.slow
def test_regenerating_the_shipped_surveys_gives_the_same_bytes(tmp_path):
    """Both shipped surveys, remade by their documented command (2 processes, ~30 s)."""
    paths = regenerate_shipped(tmp_path)
    for name in SHIPPED:
        new, old = Path(paths[name]).read_bytes(), (SURVEYS_DIR / f"{name}.csv").read_bytes()
        assert new == old, f"{name}: the regenerated survey differs from harness/surveys/{name}.csv"
        tr = shipped_track(name)
        assert tr.synthetic and tr.run == name and tr.t is None and tr.run_time > 0
        assert tr.meta["regenerate"] == shipped_command(name)
        assert "virtual survey" in tr.meta["source"] and "NOT measured" in tr.meta["source"]
        assert tr.meta["effects"] == "snow_gradient=0.05" and tr.meta["law"] == "hypoplastic"
        assert tr.meta["noise_m"] == "0.03" and tr.meta["spacing_m"] == "2"
        assert tr.meta["reached_track_length"] == "true"


def test_same_seed_same_file_other_seed_other_noise(coarse_wc, tmp_path):
    a, _ = survey_from_result(coarse_wc, seed=5)
    b, _ = survey_from_result(coarse_wc, seed=5)
    c, _ = survey_from_result(coarse_wc, seed=6)
    pa, pb, pc = (write_survey(tmp_path / f"{k}.csv", t) for k, t in (("a", a), ("b", b), ("c", c)))
    assert pa.read_bytes() == pb.read_bytes()
    assert pa.read_bytes() != pc.read_bytes()
    n = min(len(a), len(c))
    assert np.all(np.abs(a.xy[:n] - c.xy[:n]).max(axis=1) > 0)
    # the positions do not depend on whether times are drawn (one generator per purpose)
    d, _ = survey_from_result(coarse_wc, seed=5, times=True)
    np.testing.assert_array_equal(d.xy, a.xy)


def test_noise_statistics(coarse_wc):
    """sigma 0.03 m on ~40 points (80 coordinates): the residual against the noise-free points has
    an RMS within +-25 % of 0.03 (3 standard errors; a sigma wrong by 2x is 100 % off); point
    times' noise within +-35 % of 0.02 s (40 values); spacing within U(0.75, 1.25) x spacing."""
    tr, truth = survey_from_result(coarse_wc, noise=0.03, spacing=1.5, times=True, seed=3)
    assert 35 <= len(tr) <= 50
    true = np.array(truth["points"])
    res = tr.xy - true[:, 1:]
    rms = math.sqrt(np.mean(res**2))
    assert rms == pytest.approx(0.03, rel=0.25)
    print(f"xy residual RMS {rms:.4f} m over {len(tr)} points")
    t_rms = math.sqrt(np.mean((tr.t - true[:, 0]) ** 2))
    assert t_rms == pytest.approx(TIME_SIGMA, rel=0.35)
    ds = np.diff(truth["points_s_m"])
    assert ds.min() >= SPACING_JITTER[0] * 1.5 and ds.max() <= SPACING_JITTER[1] * 1.5
    assert abs(float(tr.meta["run_time_s"]) - coarse_wc.run_time) < 4 * RUN_TIME_SIGMA + 0.005
    assert truth["points"][0][1:] == [0.0, 0.0] or np.hypot(*truth["points"][0][1:]) < 1e-9
    zero, _ = survey_from_result(coarse_wc, noise=0.0, spacing=1.5, seed=3)
    np.testing.assert_array_equal(zero.xy, true[:, 1:])
    json.dumps(truth)                                        # JSON-able


def test_survey_bias_moves_the_points_by_exactly_its_transform(coarse_wc, tmp_path):
    bias = Effects(survey_bias=(0.4, -0.3, 1.0))
    plain, _ = survey_from_result(coarse_wc, seed=4)
    biased, truth = survey_from_result(coarse_wc, bias, seed=4)
    c, s = math.cos(math.radians(1.0)), math.sin(math.radians(1.0))
    x, y = plain.xy.T
    np.testing.assert_allclose(biased.xy, np.column_stack([c * x - s * y + 0.4, s * x + c * y - 0.3]),
                               atol=1e-12)
    assert truth["effects"] == {"survey_bias": [0.4, -0.3, 1.0]}
    back = load_track(write_survey(tmp_path / "b.csv", biased))
    np.testing.assert_allclose(back.xy, biased.xy, atol=0.5e-3 + 1e-12)


def test_csv_round_trip_keeps_eq8(coarse_wc, tmp_path):
    """A noise-0 survey in memory and written/read back: the same Eq. 8 distance to the simulated
    polyline within the 1 mm rounding (at most 0.5 mm per coordinate)."""
    tr, _ = survey_from_result(coarse_wc, noise=0.0, seed=0, times=True)
    back = load_track(write_survey(tmp_path / "r.csv", tr))
    d_mem, d_file = max_deviation(tr.xy, coarse_wc.ref), max_deviation(back.xy, coarse_wc.ref)
    assert d_mem < 1e-9
    assert abs(d_file - d_mem) <= 0.5e-3 * math.sqrt(2) + 1e-12
    assert back.run_time == float(tr.meta["run_time_s"])
    np.testing.assert_allclose(back.t, tr.t, atol=0.005 + 1e-12)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "harness.cli", "synth", *args], capture_output=True,
                          text=True)


@pytest.mark.slow
def test_cli_writes_a_survey_and_its_truth(tmp_path):
    """Coarse fidelity to keep it short; the header's command gives it back."""
    out, truth = tmp_path / "s.csv", tmp_path / "t.json"
    r = cli("XT", "--effect", "air_drag=0.4", "--times", "--seed", "7", "--dt", "1e-4", "--n-sub", "8",
            "--out", str(out), "--truth", str(truth), "--quiet")
    assert r.returncode == 0, r.stderr
    tr = load_track(out)
    assert tr.t is not None and tr.synthetic and tr.meta["effects"] == "air_drag=0.4"
    assert tr.meta["regenerate"] == (f"ski-fmu synth XT --effect air_drag=0.4 --noise 0.03 --spacing 2 "
                                     f"--times --seed 7 --dt 0.0001 --n-sub 8 --out {out}")
    t = json.loads(truth.read_text())
    assert t["effects"] == {"air_drag": 0.4} and t["law"] == "hypoplastic" and t["noise_m"] == 0.03
    assert len(t["track"]) > 100 and len(t["track"][0]) == 3


@pytest.mark.parametrize("args, words", [
    (["NOPE", "--out", "{tmp}/a.csv"], "unknown run 'NOPE'"),
    (["WC", "--effect", "wind=3", "--out", "{tmp}/a.csv"], "unknown effect 'wind'"),
    (["WC", "--effect", "survey_bias=1,2", "--out", "{tmp}/a.csv"], "takes 3 value(s)"),
    (["WC", "--effect", "air_drag=x", "--out", "{tmp}/a.csv"], "is not a number"),
    (["WC", "--effect", "slope_offset=30", "--out", "{tmp}/a.csv"], "outside the allowed range"),
    (["WC", "--noise", "-0.1", "--out", "{tmp}/a.csv"], "--noise"),
    (["WC", "--spacing", "0", "--out", "{tmp}/a.csv"], "--spacing"),
    (["WC", "--out", "{tmp}/missing/a.csv"], "does not exist"),
    (["WC", "--out", "{tmp}"], "is a folder"),
])
def test_cli_bad_input_is_one_line(tmp_path, args, words):
    r = cli(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and words in r.stderr
    assert r.stderr.strip().count("\n") == 0
