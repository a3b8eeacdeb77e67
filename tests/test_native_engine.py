"""The native coupled step (ski_fmu/csrc/ski_engine.c): the explicit scheme against the Python
loop it replaced, the implicit scheme against the explicit reference (accuracy and convergence
order at coarse size), the exact Jacobian against the finite-difference one, determinism, no
divergence over a sweep of snow and effects, clear errors."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.metrics import max_deviation
from harness.bench import legacy_python_run
from ski_fmu.contact import Snow
from ski_fmu.effects import Effects
from ski_fmu.engine import EngineConfig, SimulationError, build_models, simulate
from ski_fmu.runs import load_run

REFERENCE = EngineConfig(integrator="explicit", dt=2.5e-5)
T_SHORT = 1.5                  # s: long enough for the turn to build up, short enough for a test


@pytest.fixture(scope="module")
def reference_wc():
    return simulate("WC", config=REFERENCE, stop_time=T_SHORT, progress=False)


def test_native_explicit_step_is_the_python_loop_it_replaced():
    """Same operations in the same order (segment state, contact, forces at the centre of mass,
    mj_step2, mj_step1): the reference point's track equals the old Python loop's to the bit."""
    old = legacy_python_run("WC", stop_time=0.5)
    new = simulate("WC", config=EngineConfig(integrator="explicit"), stop_time=0.5, progress=False)
    assert len(old["t"]) == len(new.t)
    np.testing.assert_array_equal(old["ref"], new.ref)


def test_implicit_track_is_within_2_mm_of_the_reference_at_coarse_size(reference_wc):
    """WC, 1.5 s: the default implicit step (1e-3 s, 20x the explicit one) against the explicit
    reference at 2.5e-5 s. Measured 0.7 mm (whole run: 2.1 cm, README's table)."""
    res = simulate("WC", stop_time=T_SHORT, progress=False)
    assert res.config.integrator == "implicit" and res.config.dt == 1e-3
    assert max_deviation(res.ref, reference_wc.ref) < 2e-3
    assert res.extra["implicit_fallback_steps"] == 0


def test_implicit_scheme_converges_at_first_order(reference_wc):
    """Linearly implicit Euler is first order: halving dt halves the error (ratio measured
    1.9-2.0; 1.5-2.6 accepted, the reference's own error is ~0.1 mm here)."""
    err = {}
    for dt in (2e-3, 1e-3, 5e-4):
        cfg = EngineConfig(dt=dt, check_interval=max(1e-3, dt))
        res = simulate("WC", config=cfg, stop_time=T_SHORT, progress=False)
        n = min(len(res.t), len(reference_wc.t))
        err[dt] = float(np.max(np.hypot(*(res.ref[:n] - reference_wc.ref[:n]).T)))
    r1, r2 = err[2e-3] / err[1e-3], err[1e-3] / err[5e-4]
    assert 1.5 < r1 < 2.6 and 1.5 < r2 < 2.6, err


def test_exact_jacobian_and_differences_give_the_same_run():
    """The kernel's tangent and forward differences of it (steps 1e-6 m/s, 1e-8 m, 1e-7 rad)
    agree to O(step): the tracks differ by far less than the scheme's own error."""
    a = simulate("WC", config=EngineConfig(jacobian="tangent"), stop_time=1.0, progress=False)
    b = simulate("WC", config=EngineConfig(jacobian="differences"), stop_time=1.0, progress=False)
    assert np.max(np.abs(a.ref - b.ref)) < 1e-5


def test_runs_are_deterministic():
    a = simulate("XT", stop_time=0.5, progress=False)
    b = simulate("XT", stop_time=0.5, progress=False)
    np.testing.assert_array_equal(a.ref, b.ref)
    np.testing.assert_array_equal(a.force, b.force)


def test_the_record_interval_does_not_change_the_run():
    a = simulate("WC", stop_time=0.3, progress=False)
    b = simulate("WC", config=EngineConfig(record_interval=0.002), stop_time=0.3, progress=False)
    np.testing.assert_array_equal(a.ref, b.ref[::5])


SWEEP = [
    ("H x0.5", dict(snow_scale=(0.5, 1.0))), ("H x3", dict(snow_scale=(3.0, 1.0))),
    ("p* x0.5", dict(snow_scale=(1.0, 0.5))), ("p* x2", dict(snow_scale=(1.0, 2.0))),
    ("elastic", dict(law="elastic")),
    ("edge +6 deg", dict(effects=Effects(edge_angle_offset=6.0))),
    ("extra mass +30 kg", dict(effects=Effects(extra_mass=30.0))),
    ("drag + speed friction", dict(effects=Effects(air_drag=0.6, speed_friction=0.004))),
    ("hardness step", dict(effects=Effects(hardness_step=(-0.5, 20.0)))),
]


def _outcome(run, snow, kw, cfg):
    try:
        res = simulate(run, law=kw.get("law", "hypoplastic"), snow=snow, effects=kw.get("effects"),
                       config=cfg, stop_time=3.0, progress=False)
    except SimulationError as exc:
        return str(exc)
    assert np.all(np.isfinite(res.ref)) and res.t[-1] == pytest.approx(3.0)
    return res


@pytest.mark.slow
@pytest.mark.parametrize("label,kw", SWEEP, ids=[s[0] for s in SWEEP])
def test_no_divergence_over_snow_and_effects_at_coarse_size(label, kw):
    """Coarse size: XT (the stiffer turn), 8 sub-segments, 3 s; the implicit step runs wherever
    the explicit one (5e-5 s) runs, and where the model itself stops (H x0.5: XT's shovel
    sinks deeper than the ski is thick at 0.18 s, in both) it stops the same way, not by a
    numerical failure. Full size: ``ski-fmu bench robustness``."""
    run = load_run("XT")
    snow = run.paper_snow()
    if "snow_scale" in kw:
        fh, fp = kw["snow_scale"]
        snow = Snow(H=fh * snow.H, p_star=fp * snow.p_star)
    ref = _outcome(run, snow, kw, EngineConfig(integrator="explicit", n_sub=8))
    new = _outcome(run, snow, kw, EngineConfig(n_sub=8))
    if isinstance(ref, str):
        assert isinstance(new, str) and "deep in the snow" in ref and "deep in the snow" in new
        assert new.split(":")[1].split(" is ")[0] == ref.split(":")[1].split(" is ")[0]
    else:
        assert not isinstance(new, str), new
        assert max_deviation(new.ref, ref.ref) < 0.05


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match="theta"):
        EngineConfig(theta=0.3)
    with pytest.raises(ValueError, match="pose_jacobian"):
        EngineConfig(pose_jacobian="some")
    with pytest.raises(ValueError, match="unknown integrator"):
        EngineConfig(integrator="leapfrog")
    with pytest.raises(ValueError, match="dt"):
        EngineConfig(dt=0.02)


def test_a_diverging_run_is_a_simulation_error():
    """Snow far too soft for the step: a segment through its thickness is reported, not a crash."""
    run = load_run("WC")
    snow = Snow(H=run.paper_snow().H * 1e-3, p_star=run.paper_snow().p_star)
    with pytest.raises(SimulationError, match="diverged"):
        simulate(run, snow=snow, stop_time=2.0, progress=False)


def test_stop_time_past_the_track_length_says_when_it_passed():
    run = load_run("XT")
    res = simulate(run, stop_time=run.run_time + 0.3, progress=False)
    assert not res.reached_length and res.track_length > run.track_length
    full = simulate(run, progress=False)
    assert res.extra["passed_track_length_t_s"] == pytest.approx(full.run_time, abs=0.01)
    assert math.isclose(res.run_time, run.run_time + 0.3, abs_tol=1e-9)


def test_flat_ski_glide_bias_of_the_implicit_step():
    """Straight glide on flat skis down the fall line: a = g (sin a - mu cos a), which neglects
    the skidding of the sledge's small yaw oscillation (attack angle up to ~1.9 deg here). The
    glide settles rolled slightly to one side or the other (mean roll +-4.4e-4 rad), and the two
    states glide differently: 0.2 % faster or 1.6 % slower than the formula (measured with both
    integrators; which state a run reaches depends on round-off, e.g. the explicit reference
    reached the faster one before the kernel's near-flat load formulas were made exact, the
    slower one since, and the implicit step the other way round). Both integrators within
    2.5 %: the carving runs are not affected (README's table)."""
    from dataclasses import replace

    from ski_fmu.sledge import G, load_sledge
    run = replace(load_run("XT"), edge_angle_deg=0.0, phi_deg=0.0)
    sledge = replace(load_sledge("default"), com_lateral=0.0)
    expected = G * (math.sin(math.radians(13.0)) - 0.07 * math.cos(math.radians(13.0)))
    acc = {}
    for name, cfg in (("explicit", EngineConfig(integrator="explicit")), ("implicit", EngineConfig())):
        res = simulate(run, v0=2.0, stop_time=2.0, sledge=sledge, config=cfg, progress=False)
        k = res.t > 0.3
        acc[name] = np.polyfit(res.t[k], res.speed[k], 1)[0] / expected
    assert acc["explicit"] == pytest.approx(1.0, abs=0.025)
    assert acc["implicit"] == pytest.approx(1.0, abs=0.025)
