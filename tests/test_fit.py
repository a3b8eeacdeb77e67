"""The harness's metrics and fitting (issue 5): closed forms and a fit on an analytic model."""
import math
from dataclasses import dataclass

import numpy as np
import pytest

from harness import fit as fitmod
from harness.metrics import compare
from harness.tracks import Track
from ski_fmu.runs import load_run


def _arc(R, n=400, turn=math.pi / 2):
    """A counter-clockwise arc of radius R from the origin heading +x, centre (0, R)."""
    a = np.linspace(0, turn, n)
    return np.column_stack([R * np.sin(a), R - R * np.cos(a)])


def test_compare_on_a_circle_gives_radial_offsets_and_where_the_max_sits():
    R = 20.0
    sim = _arc(R, n=2000)
    ang = np.linspace(0.05, 1.5, 12)
    dr = np.linspace(-0.3, 0.2, 12)          # survey radius R + dr: outward for dr > 0
    pts = np.column_stack([(R + dr) * np.sin(ang), R - (R + dr) * np.cos(ang)])
    c = compare(sim, pts)
    # the polyline's chords lie inside the circle by at most R (1 - cos(h / 2R)) ~ 6e-5 m
    assert np.allclose(c.dist, np.abs(dr), atol=1e-4)
    # + to the left of travel = towards the centre of this counter-clockwise turn = -dr
    assert np.allclose(c.offset, -dr, atol=1e-4)
    assert c.i_max == 0 and c.max_deviation == pytest.approx(0.3, abs=1e-4)
    assert c.s_at_max == pytest.approx(R * ang[0], abs=1e-3)
    assert c.rms == pytest.approx(np.sqrt(np.mean(dr ** 2)), abs=1e-4)


def test_compare_time_residuals_and_run_time_error():
    sim = np.column_stack([np.zeros(101), np.linspace(0, 10, 101)])      # 1 m/s along +y
    t = np.linspace(0, 10, 101)
    pts = np.array([[0.1, 2.0], [0.0, 5.0], [-0.2, 8.0]])
    c = compare(sim, pts, sim_t=t, survey_t=[2.2, 5.0, 7.7], sim_run_time=10.0, survey_run_time=9.6)
    assert np.allclose(c.time_residual, [-0.2, 0.0, 0.3])
    assert c.time_rms == pytest.approx(math.sqrt((0.04 + 0.09) / 3))
    assert c.run_time_error == pytest.approx(0.4)
    assert np.allclose(c.offset, [-0.1, 0.0, 0.2])       # facing +y, +x is to the right


def test_tension_in_standard_deviations():
    run = load_run("WC")
    t = fitmod.tension_sigma(run, 0.40e9, 140e3)          # the paper's own fit of WC
    assert t["H"] == pytest.approx((0.40 - 0.67) / 0.08)
    assert t["p_star"] == pytest.approx((140 - 150) / 24)
    assert fitmod.largest_tension(t) == pytest.approx(-3.375)


@dataclass
class _FakeSim:
    ref: np.ndarray
    run_time: float


def _analytic_case(self, progress=False):
    """Stand-in for a simulation: an arc whose radius depends smoothly on H and p* (so the fit's
    optimiser, priors, bounds and budget are tested without seconds per evaluation)."""
    R = 20.0 * (self.H / 0.4e9) ** 0.3 * (self.p_star / 140e3) ** -0.2
    return _FakeSim(ref=_arc(R), run_time=9.6)


def test_fit_recovers_an_analytic_radius_and_the_prior_pulls_towards_the_measurement(monkeypatch):
    monkeypatch.setattr(fitmod.Case, "simulate", _analytic_case)
    run = load_run("WC")
    H_true, p_true = 0.40e9, 140e3
    R = 20.0 * 1.0
    survey = Track(xy=_arc(R, n=25)[1:])
    # without priors only R is identifiable: the fit must reach R (Eq. 8 ~ 0) ...
    f = fitmod.fit_snow(run, survey, "hypoplastic", prior=False, max_sims=40)
    R_fit = 20.0 * (f.H / H_true) ** 0.3 * (f.p_star / p_true) ** -0.2
    assert R_fit == pytest.approx(R, rel=2e-3)
    assert f.max_deviation < 0.02
    # ... with priors, the MAP point: R still matched (40 points at sigma 5 cm dominate) and
    # the remaining freedom along R = const resolved by the measurements (0.67 +- 0.08, 150 +- 24)
    g = fitmod.fit_snow(run, survey, "hypoplastic", prior=True, max_sims=40)
    R_g = 20.0 * (g.H / H_true) ** 0.3 * (g.p_star / p_true) ** -0.2
    assert R_g == pytest.approx(R, rel=5e-3)
    # on R = const, ln p = 1.5 ln H + c: the prior moves H towards 0.67 and so p* up from 140
    assert g.H > 0.45e9 and g.p_star > 150e3
    assert g.tension["H"] < 0 < g.tension["p_star"]
    assert len(g.history) == g.n_sims <= 40


def test_fit_stops_at_its_budget_with_the_best_point(monkeypatch):
    monkeypatch.setattr(fitmod.Case, "simulate", _analytic_case)
    survey = Track(xy=_arc(20.0, n=25)[1:])
    f = fitmod.fit_snow("WC", survey, "hypoplastic", max_sims=5)
    assert f.n_sims == 5 and "budget" in f.message
    costs = [h["cost"] for h in f.history]
    best = f.history[int(np.argmin(costs))]
    assert f.H / 1e9 == pytest.approx(best["H_N_mm3"]) and f.max_deviation == best["max_deviation_m"]


def test_fit_v0_matches_a_running_time():
    """Secant on T(v0) with real (coarse) XT runs: the v0 that gave a running time is found back."""
    run = load_run("XT")
    target = fitmod.Case(run, "hypoplastic", *_paper(run), v0=2.6, config=fitmod.FIT_CONFIG).simulate()
    v0, T, n = fitmod.fit_v0(run, "hypoplastic", run.paper_snow(), target.run_time, tol=0.005)
    print(f"v0 {v0:.3f} m/s (true 2.6) T {T:.3f} s target {target.run_time:.3f} s in {n} runs")
    assert abs(T - target.run_time) <= 0.005
    assert v0 == pytest.approx(2.6, abs=0.05)


def _paper(run):
    s = run.paper_snow()
    return s.H, s.p_star


def test_the_fits_one_least_squares_loop_on_a_linear_model():
    """harness.fit.least_squares_fit (the loop of the snow fits and of the diagnosis's fits) on a
    whitened linear residual r = A x - b: the least-squares solution, and (A^T A)^-1 as the
    covariance of x (forward differences are exact on a linear model, so to round-off); a budget
    that runs out returns the best point seen, flagged."""
    g = np.random.default_rng(1)
    A, b = g.normal(size=(30, 3)), g.normal(size=30)
    seen = []

    def evaluate(xs):
        seen.extend(xs)
        return [(A @ x - b, len(seen)) for x in xs]
    res = fitmod.least_squares_fit(evaluate, np.zeros(3), [-10.0] * 3, [10.0] * 3, [1e-3] * 3,
                                   ftol=1e-12, xtol=1e-12, gtol=1e-12)
    x_ls = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.allclose(res.x, x_ls, atol=1e-9) and not res.budget_spent
    assert res.cost == pytest.approx(float((A @ x_ls - b) @ (A @ x_ls - b)), rel=1e-12)
    assert np.allclose(res.covariance(), np.linalg.inv(A.T @ A), rtol=1e-6)
    costs = []

    def short(xs):
        if len(costs) + len(xs) > 5:
            raise fitmod.Budget("five evaluations")
        out = [(A @ x - b, None) for x in xs]
        costs.extend(float(r @ r) for r, _ in out)
        return out
    res = fitmod.least_squares_fit(short, np.zeros(3), [-10.0] * 3, [10.0] * 3, [1e-3] * 3)
    assert res.budget_spent and res.message == "five evaluations" and res.cost == min(costs)
