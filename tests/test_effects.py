"""The effect library (ski_fmu.effects): each effect against the physics it claims, parsing, JSON.

Straight glides are set up like tests/test_engine.py's: the XT run with flat skis (edge angle 0)
straight down the fall line (heading 0), the centre of mass midway between the skis."""
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ski_fmu import ContactModel, Snow
from ski_fmu.contact import STEP_WIDTH
from ski_fmu.demo import carving_pose, demo_model
from ski_fmu.effects import AIR_DENSITY, EFFECTS, LIBRARY, Effects, parse_effects
from ski_fmu.engine import EngineConfig, build_models, simulate, start_state
from ski_fmu.geometry import straight_pose
from ski_fmu.runs import load_run
from ski_fmu.sledge import SledgeModel, load_sledge

G = 9.81
ALPHA = math.radians(13.0)
MU = 0.07
DATA = Path(__file__).parent / "data"


def glide(v0=2.0, effects=None, stop_time=2.0, config=None):
    run = replace(load_run("XT"), edge_angle_deg=0.0, phi_deg=0.0)
    sledge = replace(load_sledge("default"), com_lateral=0.0)
    res = simulate(run, v0=v0, stop_time=stop_time, sledge=sledge, progress=False, effects=effects,
                   config=config)
    return res, SledgeModel(run.ski, run.ski, sledge).total_mass


def ode_dv(res, rhs, t_from=0.3):
    """Speed gain from t_from to the end: simulated and from the ODE dv/dt = rhs(v) started at the
    simulated speed at t_from."""
    k = res.t > t_from
    t0, v0 = res.t[k][0], res.speed[k][0]
    sol = solve_ivp(lambda t, v: rhs(v[0]), (t0, res.t[-1]), [v0], rtol=1e-10, atol=1e-12)
    return res.speed[-1] - v0, sol.y[0, -1] - v0


def test_slope_offset_changes_the_glide_acceleration():
    """Straight glide with slope_offset delta: a = g (sin(a + d) - mu cos(a + d)) within 2 %
    (the baseline is within 0.3 % of g (sin a - mu cos a) at 2 m/s); 2 deg is +21 %."""
    delta = 2.0
    res, _ = glide(effects=Effects(slope_offset=delta))
    k = res.t > 0.3
    a = np.polyfit(res.t[k], res.speed[k], 1)[0]
    ad = ALPHA + math.radians(delta)
    assert a == pytest.approx(G * (math.sin(ad) - MU * math.cos(ad)), rel=0.02)
    assert res.extra["effects"] == {"slope_offset": 2.0}
    assert res.to_json()["effects"] == {"slope_offset": 2.0}


def test_speed_friction_follows_its_ode():
    """mu = mu0 + k v: dv/dt = g (sin a - (mu0 + k v) cos a); the speed gain over 1.7 s within
    2.5 % of the ODE's; k = 0.005 s/m takes 11 % of it away. The straight glide settles in one of
    two slightly rolled states, which glide 0.2 % faster or 1.6 % slower than the ODE (see
    test_native_engine's flat glide; measured 0.14 % and, since the kernel's near-flat load
    formulas were made exact, 1.6 % here). The explicit scheme (the accuracy reference)."""
    k_mu = 0.005
    res, _ = glide(effects=Effects(speed_friction=k_mu), config=EngineConfig(integrator="explicit"))
    sim, ode = ode_dv(res, lambda v: G * (math.sin(ALPHA) - (MU + k_mu * v) * math.cos(ALPHA)))
    assert sim == pytest.approx(ode, rel=0.025)
    _, ode0 = ode_dv(res, lambda v: G * (math.sin(ALPHA) - MU * math.cos(ALPHA)))
    assert ode0 - ode > 0.1 * ode0 * 0.9                     # the effect is large against the tolerance


def test_air_drag_follows_its_ode():
    """Drag on the sledge: dv/dt = g (sin a - mu cos a) - rho CdA v^2 / (2 m_total). At 8 m/s the
    straight glide without drag gains 2.6 % less speed than the closed form (measured: a model
    effect at that speed), so the ODE is checked on the speed gain within 5 % and on the drag's
    own part (gain without drag - gain with it) within 3 % (measured 0.8 %)."""
    cda = 1.0
    res, m = glide(v0=8.0, effects=Effects(air_drag=cda))
    base, _ = glide(v0=8.0)
    a0 = G * (math.sin(ALPHA) - MU * math.cos(ALPHA))
    sim, ode = ode_dv(res, lambda v: a0 - AIR_DENSITY * cda * v * v / (2 * m))
    sim0, ode0 = ode_dv(base, lambda v: a0)
    assert sim == pytest.approx(ode, rel=0.05)
    assert sim0 - sim == pytest.approx(ode0 - ode, rel=0.03)
    assert np.max(np.abs(res.ref[:, 0])) < 0.1                # still straight


def test_no_effects_and_survey_bias_leave_the_simulation_bit_identical():
    cfg = EngineConfig()
    a = simulate("WC", stop_time=0.1, config=cfg, progress=False)
    b = simulate("WC", stop_time=0.1, config=cfg, progress=False,
                 effects=Effects(survey_bias=(0.4, -0.3, 1.0), snow_gradient=0.0))
    for k in ("ref", "force", "speed", "energy"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert a.extra["effects"] == {}


def test_plastic_snow_is_the_hypoplastic_law_with_its_ratios():
    cfg = EngineConfig()
    run = load_run("WC")
    a = simulate(run, law="elastic", effects=Effects(plastic_snow=0.95), stop_time=0.1, config=cfg,
                 progress=False)
    snow = replace(run.paper_snow(), e1_ratio=0.94, e2_ratio=0.95)
    b = simulate(run, law="hypoplastic", snow=snow, stop_time=0.1, config=cfg, progress=False)
    assert a.law == "hypoplastic" and a.snow.e1_ratio == pytest.approx(0.94)
    np.testing.assert_array_equal(a.ref, b.ref)
    np.testing.assert_array_equal(a.force, b.force)
    el = simulate(run, law="elastic", stop_time=0.1, config=cfg, progress=False)
    assert not np.array_equal(a.force, el.force)


def test_edge_angle_offset_changes_the_edging_angle_the_kernel_sees():
    """The settled start's edging angle of the right ski's reference segment moves by the offset
    (within 0.05 deg: the settled skis twist a little under load)."""
    run = load_run("WC")
    cfg = EngineConfig(settle_time=0.1)
    beta = {}
    for off in (0.0, 3.0):
        _, _, mbs, contact, _ = build_models(run, "hypoplastic", run.paper_snow(), run.phi_deg, run.v0,
                                             cfg, effects=Effects(edge_angle_offset=off))
        assert mbs.setup.edge_angle_deg == pytest.approx(run.edge_angle_deg + off)
        start_state(mbs, contact, run.phi_deg, run.v0, cfg.settle_time)
        out = contact.evaluate(*mbs.segment_state())
        beta[off] = np.degrees(out.beta[1, 10]).mean()
    assert beta[3.0] - beta[0.0] == pytest.approx(3.0, abs=0.05)
    assert beta[0.0] == pytest.approx(run.edge_angle_deg, abs=1.0)


def test_extra_mass_is_added_to_the_sledge_and_the_start_settles_under_it():
    """The settled start carries the heavier sledge: normal force at t = 0 within 1.5 % of the
    weight (measured 0.1 %; with the default 0.3 s settling it was -5 %)."""
    run = load_run("WC")
    cfg = EngineConfig()
    base = SledgeModel(run.ski, run.ski, run.sledge).total_mass
    _, _, mbs, _, _ = build_models(run, "hypoplastic", run.paper_snow(), 0.0, 0.0, cfg,
                                   effects=Effects(extra_mass=20.0))
    assert mbs.total_mass == pytest.approx(base + 20.0, abs=1e-9)
    res = simulate(run, stop_time=0.05, config=cfg, progress=False, effects=Effects(extra_mass=20.0))
    weight = (base + 20.0) * G * math.cos(ALPHA)
    assert res.Fn[0].sum() == pytest.approx(weight, rel=0.015)         # settled: no start-up bounce


# ----------------------------------------------------------------------------- snow along the slope

SNOW = Snow(H=4.0e8, p_star=1.4e5)


def across(ski, y, e=0.004, beta=math.radians(35)):
    """Straight ski at uniform edge depth pointing across the slope (+x), seg[10] at (0, y):
    every edge point at one y. Lateral velocity 1 m/s down the slope (shear saturated)."""
    pos, quat = straight_pose(ski, e, beta, heading=math.pi / 2, origin=(0.0, y))
    vel = np.zeros_like(pos)
    vel[:, 1] = 1.0
    return pos[None], quat[None], vel[None], np.zeros_like(pos)[None]


@pytest.mark.parametrize("law", ["elastic", "hypoplastic"])
def test_snow_gradient_scales_H_and_p_star_with_y(straight_ski, law):
    g, y = 0.08, 5.0
    model = ContactModel([straight_ski], SNOW, law=law, snow_gradient=g)
    flat = ContactModel([straight_ski], SNOW, law=law)
    a, b = model.evaluate(*across(straight_ski, y)), model.evaluate(*across(straight_ski, y + 10.0))
    ey = a.edge_point[..., 1]
    assert np.ptp(ey) < 1e-12                                # one y for the whole edge
    ey = float(ey.mean())
    assert ey == pytest.approx(y, abs=0.05)                  # the lower edge, w/2 cos(beta) off seg[10]
    ratio = (1 + g * (ey + 10) / 10) / (1 + g * ey / 10)
    assert b.Fn[0] / a.Fn[0] == pytest.approx(ratio, rel=1e-12)
    assert b.Fs[0] / a.Fs[0] == pytest.approx(ratio, rel=1e-12)
    ref = flat.evaluate(*across(straight_ski, y))
    assert a.Fn[0] / ref.Fn[0] == pytest.approx(1 + g * ey / 10, rel=1e-12)
    assert a.Fs[0] / ref.Fs[0] == pytest.approx(1 + g * ey / 10, rel=1e-12)
    # the floor: H never below 10 % of H0
    far = model.evaluate(*across(straight_ski, -500.0))
    assert far.Fn[0] / flat.evaluate(*across(straight_ski, -500.0)).Fn[0] == pytest.approx(0.1, rel=1e-12)


def test_snow_gradient_acts_per_sub_segment(wc):
    """A ski along the fall line: each sub-segment's normal force scales with its own edge y."""
    g = 0.3
    pos, quat = straight_pose(wc, 0.004, math.radians(35), heading=0.0, origin=(0.0, 3.0))
    z = np.zeros_like(pos)
    a = ContactModel([wc], SNOW, snow_gradient=g, law="elastic").evaluate(pos[None], quat[None], z[None], z[None])
    b = ContactModel([wc], SNOW, law="elastic").evaluate(pos[None], quat[None], z[None], z[None])
    on = b.normal > 0
    f = 1 + g * a.edge_point[..., 1] / 10
    np.testing.assert_allclose(a.normal[on], f[on] * b.normal[on], rtol=1e-12)
    assert np.ptp(f[on]) > 0.05


def test_hardness_step(straight_ski):
    rel, ym = -0.3, 20.0
    model = ContactModel([straight_ski], SNOW, hardness_step=(rel, ym))
    flat = ContactModel([straight_ski], SNOW)
    r = lambda y: (model.evaluate(*across(straight_ski, y)).Fn[0]       # noqa: E731
                   / flat.evaluate(*across(straight_ski, y)).Fn[0])
    ey = float(flat.evaluate(*across(straight_ski, ym)).edge_point[..., 1].mean()) - ym
    assert r(ym - 1.0) == pytest.approx(1.0, abs=1e-12)
    assert r(ym + 1.0) == pytest.approx(1 + rel, rel=1e-12)
    assert r(ym - ey) == pytest.approx(1 + rel / 2, rel=1e-12)          # centred on y_m
    assert r(ym - ey + 0.24 * STEP_WIDTH) < r(ym - ey - 0.24 * STEP_WIDTH)   # monotonic, smooth


def test_snow_variation_off_is_bit_identical():
    """With the gradient and the step off the kernel gives exactly the old results: against
    results saved before the extension (demo carving pose, rtol 1e-12 to allow another CPU), and
    bit for bit against a model whose variation path is on but whose factor is exactly 1."""
    from oracles.numba_contact import oracle_par
    ref = np.load(DATA / "contact_demo_reference.npz")
    for law in ("hypoplastic", "elastic"):
        model, skis = demo_model(law=law)
        pose = carving_pose(skis)
        out = model.evaluate(*pose)
        np.testing.assert_allclose(out._seg, ref[f"{law}_seg"], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out._tot, ref[f"{law}_tot"], rtol=1e-12)
        on = ContactModel(model.skis, model.snow, law=law, hardness_step=(0.5, 1000.0))
        assert oracle_par(on.c_params)[9] != 0.0           # the variation path is taken
        other = on.evaluate(*pose)
        np.testing.assert_array_equal(other._seg, out._seg)
        np.testing.assert_array_equal(other._sub, out._sub)


def test_contact_model_rejects_bad_variation_settings(straight_ski):
    with pytest.raises(ValueError, match="snow_gradient"):
        ContactModel([straight_ski], SNOW, snow_gradient=float("nan"))
    with pytest.raises(ValueError, match="hardness_step"):
        ContactModel([straight_ski], SNOW, hardness_step=(-1.5, 3.0))
    with pytest.raises(ValueError, match="hardness_step"):
        ContactModel([straight_ski], SNOW, hardness_step=3.0)


# ----------------------------------------------------------------------------- parsing, JSON

def test_parse_effects_and_json_round_trip():
    e = parse_effects(["air_drag=0.5", "survey_bias=0.4,-0.3,1", "plastic_snow=0.9",
                       "hardness_step=-0.2,30"])
    assert e.air_drag == 0.5 and e.survey_bias == (0.4, -0.3, 1.0) and e.plastic_snow == 0.9
    assert e.active() == ["air_drag", "plastic_snow", "survey_bias", "hardness_step"]
    assert e.physics_active() == ["air_drag", "plastic_snow", "hardness_step"]
    assert Effects.from_json(e.to_json()) == e
    assert parse_effects(e.to_specs()) == e
    assert Effects().active() == [] and Effects().to_json() == {} and Effects.from_json({}) == Effects()
    assert set(LIBRARY) >= {"plastic_snow", "snow_gradient", "air_drag", "speed_friction",
                            "edge_angle_offset", "slope_offset", "survey_bias"}
    # the sledge's load is a construction term of the library since the diagnosis's v2 (the issue:
    # "sledge mass / load"); the hardness step stays outside
    assert not EFFECTS["hardness_step"].library and EFFECTS["extra_mass"].construction


@pytest.mark.parametrize("spec, match", [
    (["wind=3"], r"unknown effect 'wind': use one of air_drag, speed_friction"),
    (["air_drag"], r"must be NAME=V"),
    (["survey_bias=0.1,0.2"], r"survey_bias takes 3 value\(s\) \(dx,dy,rot_deg\), got 2"),
    (["air_drag=0.1,0.2"], r"air_drag takes 1 value"),
    (["air_drag="], r"air_drag takes 1 value"),
    (["slope_offset=abc"], r"slope_offset: deg = 'abc' is not a number"),
    (["air_drag=nan"], r"must be finite"),
    (["air_drag=-0.5"], r"air_drag: CdA = -0.5 m\^2 is outside the allowed range \[0, 2\]"),
    (["plastic_snow=1.2"], r"outside the allowed range"),
    (["edge_angle_offset=1", "edge_angle_offset=2"], r"given twice"),
])
def test_parse_effects_errors_are_one_line(spec, match):
    with pytest.raises(ValueError, match=match) as exc:
        parse_effects(spec)
    assert "\n" not in str(exc.value)


def test_effects_validate_direct_construction():
    with pytest.raises(ValueError, match="outside"):
        Effects(snow_gradient=3.0)
    with pytest.raises(ValueError, match="takes 3"):
        Effects(survey_bias=(1.0, 2.0))
    with pytest.raises(ValueError, match="unknown effect"):
        Effects.from_json({"gravity": 1.0})


def test_survey_bias_transform():
    """Rotation about the origin, counter-clockwise seen from +z (from +x towards +y), then the
    shift."""
    e = Effects(survey_bias=(0.4, -0.3, 10.0))
    c, s = math.cos(math.radians(10.0)), math.sin(math.radians(10.0))
    np.testing.assert_allclose(e.transform_points([[1.0, 0.0], [0.0, 2.0]]),
                               [[0.4 + c, -0.3 + s], [0.4 - 2 * s, -0.3 + 2 * c]], atol=1e-12)
    np.testing.assert_array_equal(Effects().transform_points([[1.0, 2.0]]), [[1.0, 2.0]])


def test_the_effect_tables_list_every_effect():
    """docs/effects.md's effect table is made from EFFECTS (the one source of truth): every effect
    with its parameters, units and typical range; every effect the README's shorter table names
    is one of EFFECTS, with its parameters."""
    root = Path(__file__).parent.parent
    text = (root / "docs" / "effects.md").read_text()
    for e in EFFECTS.values():
        row = next((l for l in text.splitlines() if l.startswith(f"| `{e.name}={','.join(e.params)}`")), None)
        assert row is not None, e.name
        assert f"| {', '.join(e.units)} | {e.typical} |" in row
    readme = (root / "README.md").read_text()
    sec = readme[readme.index("### The candidates"):]
    rows = [l for l in sec[:sec.index("\n#")].splitlines() if l.startswith("| `")]
    assert len(rows) >= 7
    for row in rows:
        for name, params in re.findall(r"`(\w+)(?:=([\w,]+))?`", row.split("|")[1]):
            assert name in EFFECTS, name
            if params and params != "on":
                assert params.split(",") == list(EFFECTS[name].params), row


def test_construction_terms_are_the_model_form_fields():
    """A construction term (ski_fmu.effects: what our ski and sledge files only estimate) is its
    ModelForm field: the run with Effects(bend_tail=1.2, camber=0.8, com_lateral=0.01) is the run
    with ModelForm(bend_scale_tail=1.2, camber_scale=0.8, com_lateral_offset=0.01), bit for bit;
    folded into a form it multiplies its factors and adds its offsets; out-of-range values are
    refused with the term's name."""
    from ski_fmu.effects import CONSTRUCTION
    from ski_fmu.modelform import ModelForm
    eff = Effects(bend_tail=1.2, camber=0.8, com_lateral=0.01)
    a = simulate("XT", effects=eff, stop_time=1.0, progress=False)
    b = simulate("XT", form=ModelForm(bend_scale_tail=1.2, camber_scale=0.8, com_lateral_offset=0.01),
                 stop_time=1.0, progress=False)
    assert np.array_equal(a.ref, b.ref) and a.extra["model_form"] == b.extra["model_form"]
    f = eff.apply_form(ModelForm(bend_scale_tail=0.5, com_lateral_offset=-0.02))
    assert (f.bend_scale_tail, f.camber_scale, f.com_lateral_offset) == (0.6, 0.8, pytest.approx(-0.01))
    assert Effects().apply_form(None) == ModelForm()
    assert set(CONSTRUCTION) == {"bend_fore", "bend_tail", "torsion", "camber", "com_height",
                                 "com_lateral", "extra_mass", "plate_binding"} and set(CONSTRUCTION) <= set(LIBRARY)
    with pytest.raises(ValueError, match="bend_fore"):
        Effects(bend_fore=0.1)
    with pytest.raises(ValueError, match="camber"):
        parse_effects(["camber=-1"])


def test_the_plate_binding_switch_is_the_model_forms_plate():
    """plate_binding=1 (the model-form study's largest choice as a construction term) is the run
    with ModelForm(binding="plate", damping_scale=5), bit for bit; folded into a form it
    multiplies that form's damping; it is a switch: 0.5 is refused, 0 is the files' block."""
    from ski_fmu.effects import PLATE_DAMPING
    from ski_fmu.modelform import ModelForm
    a = simulate("XT", effects=Effects(plate_binding=1), stop_time=1.0, progress=False)
    b = simulate("XT", form=ModelForm(binding="plate", damping_scale=PLATE_DAMPING), stop_time=1.0,
                 progress=False)
    assert np.array_equal(a.ref, b.ref) and a.extra["model_form"] == b.extra["model_form"]
    f = Effects(plate_binding=1).apply_form(ModelForm(damping_scale=0.5))
    assert (f.binding, f.damping_scale) == ("plate", 0.5 * PLATE_DAMPING)
    assert Effects(plate_binding=0).apply_form(None) == ModelForm()
    with pytest.raises(ValueError, match="plate_binding is a switch"):
        Effects(plate_binding=0.5)
