"""The in-process engine: closed-form glide, Howe's radius, the paper's two runs, errors.

The paper's runs are simulated once per test session at the converged step (dt = 5e-5 s), the
four runs two at a time in a process pool."""
import math
from dataclasses import replace

import numpy as np
import pytest

from harness.metrics import max_deviation
from ski_fmu import Snow
from ski_fmu.engine import EngineConfig, SimulationError, simulate
from ski_fmu.runs import load_run
from ski_fmu.sledge import load_sledge

G = 9.81


def test_straight_glide_accelerates_at_g_sin_minus_mu_cos():
    """Flat skis straight down the fall line: a = g (sin a - mu cos a) (Eq. 7 friction only).
    The centre of mass is put midway between the skis: the shipped sledge's sideways shift loads
    the left ski more, and its larger friction turns a flat-ski sledge to the left."""
    run = replace(load_run("XT"), edge_angle_deg=0.0, phi_deg=0.0)
    sledge = replace(load_sledge("default"), com_lateral=0.0)
    res = simulate(run, v0=2.0, stop_time=2.0, sledge=sledge, progress=False)
    k = res.t > 0.3
    a = np.polyfit(res.t[k], res.speed[k], 1)[0]
    alpha = math.radians(13.0)
    expected = G * (math.sin(alpha) - 0.07 * math.cos(alpha))
    assert a == pytest.approx(expected, rel=0.02)
    assert np.max(np.abs(res.ref[:, 0])) < 0.05                 # straight: < 5 cm over 7 m


@pytest.mark.parametrize("name", ["WC", "XT"])
def test_hard_snow_carving_radius_approaches_howe(name):
    """Constant edging, very hard snow (100x the paper's H and p*): the steady turn radius of the
    reference point tends to Howe's R = r_s cos(beta). (Measured: at 10x the ends still
    penetrate ~2 mm and the ski bends less: XT 11.4 m; at 100x 10.7 m, Howe 10.24 m.)"""
    run = load_run(name)
    snow = Snow(H=100 * run.paper_snow().H, p_star=100 * run.paper_snow().p_star)
    res = simulate(run, snow=snow, stop_time={"WC": 6.5, "XT": 5.0}[name], progress=False)
    k = (res.heading < 20.0) & (res.heading > -20.0)
    assert k.sum() > 20
    x, y = res.ref[k, 0], res.ref[k, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    c = np.linalg.lstsq(A, x**2 + y**2, rcond=None)[0]
    R = math.sqrt(c[2] + (c[0] / 2) ** 2 + (c[1] / 2) ** 2)
    howe = run.sidecut_radius * math.cos(math.radians(run.edge_angle_deg))
    assert R == pytest.approx(howe, rel=0.10)
    print(f"{name}: fitted radius {R:.2f} m, Howe {howe:.2f} m, max |attack| {np.abs(res.attack[k]).max():.2f} deg")
    assert np.max(np.abs(res.attack[k])) < 1.0                  # carving: hardly any skid


def test_settled_start_has_no_bounce():
    res = simulate("WC", stop_time=0.3, progress=False)
    weight = 0.0
    from ski_fmu.sledge import SledgeModel
    weight = SledgeModel("WC", "WC").total_mass * G * math.cos(math.radians(13.0))
    Fn = res.Fn.sum(axis=1)
    assert Fn[0] == pytest.approx(weight, rel=0.03)              # static penetration at t = 0
    assert np.max(np.abs(Fn / weight - 1.0)) < 0.10               # no start-up bounce
    assert res.depth[0, 1].max() > 1e-4


def test_paper_runs_travel_s_in_about_T(paper_runs):
    for name in ("WC", "XT"):
        run, res = load_run(name), paper_runs[(name, "hypoplastic")]
        assert res.reached_length
        assert res.run_time == pytest.approx(run.run_time, rel=0.10)


def test_elastic_track_ends_metres_away(paper_runs):
    for name in ("WC", "XT"):
        hy, el = paper_runs[(name, "hypoplastic")], paper_runs[(name, "elastic")]
        d = max_deviation(el.ref, hy.ref)
        print(f"{name}: elastic vs hypoplastic Eq. 8 distance {d:.2f} m")
        assert d > 2.0


def test_tail_penetrates_deeper_with_the_hypoplastic_law(paper_runs):
    for name in ("WC", "XT"):
        tails = {}
        for law in ("hypoplastic", "elastic"):
            r = paper_runs[(name, law)]
            grip = (np.abs(r.attack) < 1.0) & (r.t > 0.5)       # while both carve
            d = r.depth[grip, 1]                                 # outside (right) ski
            tails[law] = (d[:, 14:19].mean(axis=1) / d.max(axis=1)).mean()
        print(name, tails)
        assert tails["hypoplastic"] > tails["elastic"] + 0.05


def test_sledge_does_not_tip(paper_runs):
    for name in ("WC", "XT"):
        r = paper_runs[(name, "hypoplastic")]
        assert np.max(np.abs(r.roll)) < 5.0
        assert r.Fn[10:, 0].min() > 10.0 and r.Fn[10:, 1].min() > 10.0   # both skis stay loaded


def test_bad_parameters_and_divergence():
    with pytest.raises(ValueError, match="v0"):
        simulate("WC", v0=-1.0, stop_time=0.01, progress=False)
    with pytest.raises(SimulationError, match="deep in the snow"):
        simulate("WC", snow=Snow(H=1e4, p_star=1e5), stop_time=1.0, progress=False)
