"""Survey CSV format (DESIGN 7): round trip, Eq. 8 through the loader, malformed files."""
import numpy as np
import pytest

from harness.metrics import max_deviation
from harness.tracks import Track, TrackFileError, load_track, parse_track, write_track

GOOD = """# run: WC
# source: unit test
# synthetic: true
# run_time_s: 9.6
x_m,y_m,t_s
0.0,0.0,0.0
1.0,2.0,1.0
2.0,4.5,2.0
"""


def test_good_file_and_metadata(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text(GOOD)
    tr = load_track(p)
    assert tr.run == "WC" and tr.run_time == 9.6 and tr.synthetic and len(tr) == 3
    np.testing.assert_array_equal(tr.t, [0.0, 1.0, 2.0])
    without_times = parse_track("x_m,y_m\n0,0\n1,1\n2,3\n")
    assert without_times.t is None and without_times.run_time is None


def test_round_trip_gives_the_same_eq8(tmp_path):
    """A survey written and read back (no theodolite offset) has the same Eq. 8 distance to a
    simulated polyline as the in-memory points, to the written precision (1 mm)."""
    a = np.linspace(0, 1.2, 40)
    sim = 26.0 * np.column_stack([1 - np.cos(a), np.sin(a)])
    rng = np.random.default_rng(1)
    pts = sim[::3] + rng.normal(0, 0.03, sim[::3].shape)
    tr = Track(xy=pts, t=np.arange(len(pts)) * 0.7, meta={"run": "WC", "run_time_s": 9.6})
    back = load_track(write_track(tmp_path / "s.csv", tr, decimals=6))
    assert max_deviation(back.xy, sim) == pytest.approx(max_deviation(pts, sim), abs=1e-6)
    np.testing.assert_allclose(back.t, tr.t, atol=1e-6)


@pytest.mark.parametrize("text, words", [
    ("x,y\n0,0\n1,1\n2,2\n", ["line 1", "columns"]),
    ("# run: WC\nx_m,z_m\n0,0\n1,1\n2,2\n", ["line 2", "columns"]),
    ("x_m,y_m\n0,0\n1,abc\n2,2\n", ["line 3", "'abc'", "not a number"]),
    ("x_m,y_m\n0,0\nnan,1\n2,2\n", ["line 3", "not finite"]),
    ("x_m,y_m\n0,0\n1,1\n", ["2 points", "at least 3"]),
    ("x_m,y_m,t_s\n0,0,0\n1,1,2\n2,2,2\n", ["line 4", "does not increase"]),
    ("x_m,y_m\n0,0\n1\n2,2\n", ["line 3", "1 values"]),
    ("# run_time_s: fast\nx_m,y_m\n0,0\n1,1\n2,2\n", ["run_time_s", "not a number"]),
])
def test_malformed_files_give_a_clear_error(tmp_path, text, words):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(TrackFileError) as exc:
        load_track(p)
    for w in words:
        assert w in str(exc.value)
    assert "bad.csv" in str(exc.value)
