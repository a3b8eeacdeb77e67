"""Issue 17, uncertainty bands: the draws, the offsets a band is made of, a band without spread
(every run the nominal one, bit for bit: width 0) and with Table 1's (zero at the common start,
growing along the track), and ``simulate --uncertainty``'s JSON."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from harness.uncertainty import band, draw_snow, relative_sd, sample_offsets, summary
from harness.tracks import Track
from ski_fmu.runs import load_run


def test_the_snow_draws_are_log_normal_with_the_measurements_relative_sd():
    """20000 draws around H = 0.06 N/mm^3 with XT's relative sd (0.05 / 0.12 = 42 %): the median
    is H (within 3 standard errors of the log-mean) and sd/mean is 42 % (within 3 %); none is
    negative, as a normal draw of that spread would be once in about 120."""
    rh, rp = relative_sd(load_run("XT"))
    assert rh == pytest.approx(0.05 / 0.12) and rp == pytest.approx(8 / 57)
    d = draw_snow(0.06e9, 75e3, rh * 0.06e9, rp * 75e3, 20000, seed=2)
    H = np.array([x[0] for x in d])
    s = math.sqrt(math.log1p(rh ** 2))
    assert abs(np.mean(np.log(H)) - math.log(0.06e9)) < 3 * s / math.sqrt(len(H))
    assert np.std(H) / np.mean(H) == pytest.approx(rh, rel=0.03)
    assert H.min() > 0 and all(x[2] is None for x in d[:5])
    v = np.array([x[2] for x in draw_snow(1e9, 1e5, 0, 0, 4000, seed=1, v0=2.0, v0_sd=0.1)])
    assert np.mean(v) == pytest.approx(2.0, abs=0.01) and np.std(v) == pytest.approx(0.1, rel=0.05)


def test_a_band_is_made_of_the_samples_cross_track_offsets():
    """A curved nominal track and a copy moved 0.3 m to its left: +0.3 m at every station; a
    copy that stops halfway: nan beyond its end."""
    a = np.linspace(0, 1.2, 800)
    nominal = np.column_stack([30 * (1 - np.cos(a)), 30 * np.sin(a)])
    d = np.gradient(nominal, axis=0)
    left = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    off = sample_offsets(nominal, nominal + 0.3 * left)
    assert np.nanmax(np.abs(off[1:-1] - 0.3)) < 1e-3
    half = sample_offsets(nominal, nominal[:400])
    assert np.isnan(half[-5:]).all() and np.nanmax(np.abs(half[:-5])) < 1e-9


@pytest.mark.slow
def test_a_band_without_spread_has_no_width_and_with_table1s_it_opens_from_the_start():
    """XT, 5 runs at sd 0: every run is the nominal one bit for bit, so the band has width 0
    and holds the nominal's own track; with Table 1's sd (via simulate --uncertainty 5) the
    band is narrow at the common start (< 2 cm) and ten times wider further on than at 5 m,
    and the JSON carries the 5-95 % run time."""
    run = load_run("XT")
    b = band(run, "hypoplastic", run.H_paper, run.p_star_paper, 5, H_sd=0.0, p_star_sd=0.0, workers=1)
    assert np.nanmax(b["hi"] - b["lo"]) == 0.0 and len(set(b["run_times"])) == 1
    pts = b["nominal_ref"][::40]
    u = summary(b, Track(xy=pts), measured_run_time=run.run_time)
    assert u["survey_share_within"] == 1.0 and u["survey_within_band"]
    r = subprocess.run([sys.executable, "-m", "harness.cli", "simulate", "XT", "--uncertainty", "5",
                        "--quiet", "--out", "", "--json", "/dev/stdout"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout[r.stdout.index("{"):r.stdout.rindex("}") + 1])
    u = doc["uncertainty"]
    assert u["n"] == 5 and u["run_time_s"][0] <= u["run_time_s"][1]
    assert u["max_half_width_m"] > 0.5 and u["max_half_width_at_s_m"] > 20.0
    prof = u["half_width_profile_m"]
    assert prof[0][0] == 0.0 and prof[0][1] < 0.02 and prof[1][0] == 5.0
    assert max(h for _, h in prof if h is not None) > 10 * prof[1][1]


def test_too_few_runs_is_one_clear_error():
    r = subprocess.run([sys.executable, "-m", "harness.cli", "simulate", "XT", "--uncertainty", "2"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "at least 5" in r.stderr
