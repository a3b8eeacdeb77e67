"""harness/diagnosis/signatures.py against engine runs with one speed effect on: each effect's
speed change follows its first-order law early in the run, and the shape of the arrival-time
residual (point times) names the effect and its strength (issue 36 item 3)."""
import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from harness.diagnosis.signatures import SPEED_EFFECTS, best_single, signatures

STRENGTH = {"air_drag": 0.5, "speed_friction": 0.005, "slope_offset": 0.5}    # typical
OTHER = {"air_drag": 0.3, "speed_friction": 0.008, "slope_offset": -0.6}       # the surveys'


@pytest.fixture(scope="module")
def wc():
    from ski_fmu.engine import simulate
    from ski_fmu.runs import load_run
    from ski_fmu.sledge import RunSetup, SledgeModel
    run = load_run("WC")
    base = simulate("WC", progress=False)
    mass = SledgeModel(run.ski, run.ski, run.sledge, RunSetup(edge_angle_deg=run.edge_angle_deg)).total_mass
    return run, base, signatures(base, mass, run.slope_deg, run.paper_snow().mu)


def _run(effect: str, strength: float):
    from ski_fmu.effects import Effects
    from ski_fmu.engine import simulate
    return simulate("WC", progress=False, effects=Effects(**{effect: strength}))


@pytest.mark.slow
@pytest.mark.parametrize("effect", SPEED_EFFECTS)
def test_each_speed_effect_changes_the_speed_by_its_first_order_law(wc, effect):
    """Over the first 2 s (10 m) the engine's speed change is the signature's to 2 % for drag and
    speed friction (their force is the whole change: the feedback of the speed on the other
    forces is second order) and to 7 % for the slope offset (measured 3-6 %: the tilted
    gravity also moves the load between and along the skis, which the first order leaves out)."""
    run, base, sig = wc
    r = _run(effect, STRENGTH[effect])
    n = min(len(base.t), len(r.t))
    k = (base.t[:n] > 0.2) & (base.t[:n] <= 2.0)
    dv = (r.speed[:n] - base.speed[:n])[k]
    want = STRENGTH[effect] * sig.dv[effect][:n][k]
    rel = np.max(np.abs(dv / want - 1.0))
    print(f"{effect}: speed change vs first order over 0.2-2 s: {100 * rel:.1f} % at most")
    assert rel < (0.07 if effect == "slope_offset" else 0.02)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [5, 6])
def test_point_times_name_the_speed_effect_and_its_strength(wc, seed):
    """Surveys made with one speed effect at another strength (drag 0.3 m^2, speed friction
    0.008 s/m, slope offset -0.6 deg), point times every metre over the run's 60 m with one
    video frame of noise (POINT_T_SD, 0.02 s, a different draw per seed): the signature of the
    effect that made the survey fits its arrival-time residual best, at the strength within
    20 % (noise-free: 4 %, 10 %, 10 %: the first order's error grows along the run). Without
    noise the others leave chi^2 31 (drag's runner-up), 1600, 190 worse; early in the run
    drag is too weak to tell (the first 25 m: 1.2), which is why the whole run is used."""
    from harness.diagnosis.settings import POINT_T_SD
    run, base, sig = wc
    rng = np.random.default_rng(seed)
    s_pts = np.arange(2.0, 60.0, 1.0)
    t_base = np.interp(s_pts, sig.s, sig.t)
    for effect, strength in OTHER.items():
        r = _run(effect, strength)
        s_eff = cumulative_trapezoid(r.speed, r.t, initial=0.0)
        dt_obs = np.interp(s_pts, s_eff, r.t) - t_base + POINT_T_SD * rng.normal(size=s_pts.size)
        ranked = best_single(sig, s_pts, dt_obs, POINT_T_SD)
        print(effect, [(n, round(c, 4), round(x, 1)) for n, c, x in ranked])
        assert ranked[0][0] == effect
        assert ranked[0][1] == pytest.approx(strength, rel=0.2)


def test_the_signatures_closed_forms_on_a_synthetic_record():
    """A record at constant speed v, heading psi and normal force N: drag's speed change is
    -rho/2 v^2 t / M, speed friction's -v N t / M, the slope offset's g (cos a + mu sin a)
    cos(psi) t per degree (in rad), and the arrival-time change -dv(t) t / (2 v) (dv linear)."""
    from types import SimpleNamespace

    from ski_fmu.effects import AIR_DENSITY
    from ski_fmu.sledge import G
    t = np.linspace(0.0, 4.0, 401)
    v, psi, N, M, a, mu = 10.0, 30.0, 600.0, 60.0, 13.0, 0.07
    res = SimpleNamespace(t=t, speed=np.full_like(t, v), heading=np.full_like(t, psi),
                          Fn=np.full((t.size, 2), N / 2))
    sig = signatures(res, M, a, mu)
    rate = {"air_drag": -0.5 * AIR_DENSITY * v ** 2 / M, "speed_friction": -v * N / M,
            "slope_offset": G * (math.cos(math.radians(a)) + mu * math.sin(math.radians(a)))
            * math.radians(1.0) * math.cos(math.radians(psi))}
    for name, r in rate.items():
        assert sig.dv[name] == pytest.approx(r * t, rel=1e-12, abs=1e-15)
        assert sig.dt[name] == pytest.approx(-r * t ** 2 / (2 * v), rel=1e-9, abs=1e-15)
    assert sig.s == pytest.approx(v * t)


@pytest.mark.slow
def test_the_speed_posterior_names_the_effect_and_says_when_it_cannot(wc):
    """speed_posterior on the surveys of the test above (one effect each, the whole run): the
    effect that made the survey takes >= 99 % (the signatures differ in shape over 60 m); a
    survey of the baseline itself (no effect, noise only) gives "none" the most; and the
    first 12 m of the weak-drag survey cannot tell drag from none: neither reaches 90 %."""
    from harness.diagnosis.settings import POINT_T_SD
    from harness.diagnosis.signatures import speed_posterior
    run, base, sig = wc
    rng = np.random.default_rng(9)
    for s_max, cases in ((60.0, {**OTHER, None: 0.0}), (12.0, {"air_drag": 0.3})):
        s_pts = np.arange(2.0, s_max, 1.0)
        t_base = np.interp(s_pts, sig.s, sig.t)
        for effect, strength in cases.items():
            if effect is None:
                dt_obs = np.zeros_like(s_pts)
            else:
                r = _run(effect, strength)
                s_eff = cumulative_trapezoid(r.speed, r.t, initial=0.0)
                dt_obs = np.interp(s_pts, s_eff, r.t) - t_base
            dt_obs = dt_obs + POINT_T_SD * rng.normal(size=s_pts.size)
            post = speed_posterior(sig, s_pts, dt_obs, POINT_T_SD)
            print(s_max, effect, {k: round(v[0], 3) for k, v in post.items()})
            top = max(post, key=lambda k: post[k][0])
            if s_max == 60.0:
                assert top == (effect or "none")
                if effect is not None:
                    assert post[effect][0] >= 0.99
            else:
                assert post["air_drag"][0] < 0.9 and post["none"][0] < 0.9
