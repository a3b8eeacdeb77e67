"""Issue 17, parameter studies (``ski-fmu sweep``): the study's points, the turn radius's circle,
the construction transforms of the ski, a sweep stopped in the middle that continues without
computing anything twice, and Howe's trend on WC. The Dask cluster's sweep with a worker killed
in the middle is in tests/dask_checks.py."""
import math

import numpy as np
import pytest

from harness.sweep import (PARAMS, SweepError, grid_points, lhs_points, parse_param, read_csv,
                           run_sweep, turn_radius)
from ski_fmu.ski import load_ski
from ski_fmu.sledge import howe_radius


def test_parameters_parse_with_their_ranges_and_bad_ones_are_one_line():
    assert parse_param("edge_angle_deg=25:45:5") == ("edge_angle_deg", 25.0, 45.0, 5)
    assert parse_param("p_star=800") == ("p_star", 800.0, 800.0, 1)
    for bad, words in (("foo=1:2:3", "unknown parameter"), ("H=1:2", "LO:HI:N"),
                       ("H=-1:2:3", "must lie in"), ("H=2:1:3", "below LO"), ("H=1:2:1", "N must be"),
                       ("H", "NAME=LO:HI:N")):
        with pytest.raises(SweepError, match=words):
            parse_param(bad)
    assert set(PARAMS) == {"H", "p_star", "mu", "edge_angle_deg", "lean_m", "bending_scale",
                           "torsion_scale", "sidecut_radius_m", "width_scale", "sledge_mass_kg"}


def test_a_grid_is_every_combination_and_a_latin_hypercube_one_point_per_stratum():
    pts = grid_points([("edge_angle_deg", 20, 40, 3), ("H", 0.5, 1.0, 2)])
    assert len(pts) == 6 and pts[1] == {"edge_angle_deg": 20.0, "H": 1.0}
    assert len({tuple(p.values()) for p in pts}) == 6
    lhs = lhs_points([("edge_angle_deg", 20, 40, 0), ("H", 0.5, 1.0, 0)], 10, seed=3)
    for name, lo, hi in (("edge_angle_deg", 20, 40), ("H", 0.5, 1.0)):
        strata = sorted(int((p[name] - lo) / (hi - lo) * 10) for p in lhs)
        assert strata == list(range(10))          # each tenth of the range holds one sample


def test_the_turn_radius_is_the_circle_where_the_track_crosses_the_fall_line():
    """A track on a circle of 26 m whose direction passes the fall line (+y): 26 m to 1e-9; a
    straight track across the slope never meets the fall line: nan."""
    from types import SimpleNamespace
    a = np.linspace(-0.6, 0.6, 1200)               # direction from the fall line: -34 .. +34 deg
    R = 26.0
    xy = np.column_stack([R * (1 - np.cos(a)), R * np.sin(a)])
    assert turn_radius(SimpleNamespace(ref=xy)) == pytest.approx(R, rel=1e-9)
    across = np.column_stack([np.linspace(0, 30, 300), np.zeros(300)])
    assert math.isnan(turn_radius(SimpleNamespace(ref=across)))


def test_the_sidecut_and_width_transforms_keep_the_waist_and_set_the_radius():
    """The ski's end widths follow w_waist + (x - x_w)^2 / R (WC: R 32 m, to 0.1 %); with a new
    sidecut radius the parabola through the new widths has that radius and the same waist; a
    width factor scales the widths and the radius by its inverse; Howe's radius follows."""
    ski = load_ski("WC")

    def fitted_radius(s):
        x = np.concatenate([s.segment_front_x[1:], [s.total_length]])
        w = np.concatenate([s.width_front[1:], [s.width_rear[-1]]])
        return 1.0 / np.polyfit(x, w, 2)[0]
    assert fitted_radius(ski) == pytest.approx(ski.sidecut_radius, rel=1e-3)
    new = ski.with_sidecut_radius(20.0)
    assert new.sidecut_radius == 20.0 and fitted_radius(new) == pytest.approx(20.0, rel=1e-3)
    assert new.sidecut_waist() == pytest.approx(ski.sidecut_waist(), abs=1e-6)
    assert min(new.width_rear) == pytest.approx(min(ski.width_rear), abs=2e-4)
    assert np.array_equal(new.mass, ski.mass) and np.array_equal(new.k_bend, ski.k_bend)
    wide = ski.with_width_scale(1.2)
    assert np.allclose(wide.width_front, 1.2 * ski.width_front)
    assert fitted_radius(wide) == pytest.approx(ski.sidecut_radius / 1.2, rel=1e-3)
    assert howe_radius(new, math.radians(35)) == pytest.approx(20.0 * math.cos(math.radians(35)))
    with pytest.raises(ValueError, match="positive"):
        ski.with_sidecut_radius(-3.0)


@pytest.mark.slow
def test_a_stopped_sweep_continues_where_it_stopped_and_computes_nothing_twice(tmp_path):
    """XT, 2 x 2 points in this process: stopped (an exception, as a kill between two points)
    after the second point was stored, then run again: 2 computed and 2 from the cache, and its
    sweep.csv is byte for byte that of an uninterrupted sweep (the simulations are
    deterministic); a third run computes nothing."""
    params = ["sledge_mass_kg=70:90:2", "mu=0.05:0.09:2"]

    class Stop(Exception):
        pass

    def stop_after_two(done, total):
        if done == 2:
            raise Stop
    out = tmp_path / "stopped"
    with pytest.raises(Stop):
        run_sweep("XT", params, out=out, workers=1, progress=False, figures=False, on_point=stop_after_two)
    assert len(list((out / "points").glob("*.json"))) == 2
    again = run_sweep("XT", params, out=out, workers=1, progress=False, figures=False)
    assert (again["computed"], again["cached"]) == (2, 2)
    whole = run_sweep("XT", params, out=tmp_path / "whole", workers=1, progress=False)
    assert (whole["computed"], whole["cached"]) == (4, 0)
    assert (out / "sweep.csv").read_bytes() == (tmp_path / "whole" / "sweep.csv").read_bytes()
    assert (tmp_path / "whole" / "sweep.png").stat().st_size > 10_000      # the heat maps
    third = run_sweep("XT", params, out=out, workers=1, progress=False, figures=False)
    assert third["computed"] == 0
    import json
    doc = json.loads((out / "sweep.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in sweep.json"))
    assert doc["points"] == 4 and len(doc["rows"]) == 4
    rows = read_csv(out / "sweep.csv")
    assert list(rows[0])[:2] == ["sledge_mass_kg", "mu"] and "turn_radius_m" in rows[0]
    # the points differ (more friction: a slower run; the outputs are not one run four times)
    assert rows[0]["run_time_s"] < rows[1]["run_time_s"]


@pytest.mark.slow
def test_a_sweep_of_edge_angle_and_hardness_reproduces_howes_trend(tmp_path):
    """WC, edge angle 25/35/45 deg x H 0.1 and 5 N/mm^3 (p* 800 kPa: the edges hold on the hard
    snow). On the hard snow the radius at the fall line falls with the edge angle as
    r_s cos(b), 3-9 % above it (measured; asserted within 10 %: the load does not bend the ski
    all the way to Howe's shape, less so at larger edge angles). The snow's softness widens the
    turn at 45 deg (28.4 m at 0.1 N/mm^3 against 24.8 m, the edges 4 mm deep), but NOT at 25 and
    35 deg, where the radius moves by less than 1 % over H 0.3-5 N/mm^3 and is 1-3 % smaller at
    0.1 N/mm^3 (measured in this model; the issue expected it to rise: a finding, not tuned)."""
    doc = run_sweep("WC", ["edge_angle_deg=25:45:3", "H=0.1:5:2", "p_star=800"], out=tmp_path,
                    workers=2, progress=False, figures=False)
    r = {(p["edge_angle_deg"], p["H"]): p["turn_radius_m"] for p in doc["rows"]}
    ski = load_ski("WC")
    hard = [r[(b, 5.0)] for b in (25.0, 35.0, 45.0)]
    soft = [r[(b, 0.1)] for b in (25.0, 35.0, 45.0)]
    print("hard", hard, "soft", soft)
    assert hard[0] > hard[1] > hard[2]
    for b, rh in zip((25.0, 35.0, 45.0), hard):
        howe = howe_radius(ski, math.radians(b))
        assert 1.0 <= rh / howe < 1.10
    assert soft[2] > 1.05 * hard[2]
    assert all(0.95 < s / h < 1.0 for s, h in zip(soft[:2], hard[:2]))   # smaller, by 1-3 %
