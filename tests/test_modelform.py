"""Model-form choices (ski_fmu.modelform, the contact's form flags) and the study's measures
(harness.modelform) against closed forms."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ski_fmu import ContactModel, Snow
from ski_fmu.engine import EngineConfig, simulate
from ski_fmu.geometry import straight_pose
from ski_fmu.modelform import ModelForm, cell_stiffness
from ski_fmu.ski import N_JOINTS
from harness.modelform import entries, fall_line_radius, grip_budget

SNOW = Snow(H=4.0e8, p_star=1.4e5)
COARSE = EngineConfig(n_sub=8)


def one(model, pos, quat):
    z = np.zeros_like(pos)
    return model.evaluate(pos[None], quat[None], z[None], z[None])


def test_default_form_is_bit_identical():
    a = simulate("WC", config=COARSE, stop_time=0.2, progress=False)
    b = simulate("WC", config=COARSE, stop_time=0.2, progress=False, form=ModelForm())
    assert np.array_equal(a.ref, b.ref) and np.array_equal(a.force, b.force)
    assert "model_form" not in b.extra


def test_cell_stiffness_closed_forms(wc):
    # constant EI: the compliance of the cell is spacing / EI, the file's rule exactly
    EI = np.full(N_JOINTS, 700.0)
    np.testing.assert_allclose(cell_stiffness(wc, EI), EI / wc.joint_spacing, rtol=1e-12)
    # EI doubling from one joint to the next: the half-cell compliances are l/2 ln(b/a)/(b-a)
    EI = 100.0 * 2.0 ** np.arange(N_JOINTS)
    k = cell_stiffness(wc, EI)
    j = 5
    a, c, b = 0.5 * (EI[j - 1] + EI[j]), EI[j], 0.5 * (EI[j] + EI[j + 1])
    l0, l1 = 0.5 * wc.length[j], 0.5 * wc.length[j + 1]
    expect = 1.0 / (l0 * math.log(c / a) / (c - a) + l1 * math.log(b / c) / (b - c))
    assert k[j] == pytest.approx(expect, rel=1e-12)


def test_apply_ski_scales_masses_and_stiffness_apart(wc):
    m_bind = wc.extra["binding_mass_kg"]
    f = ModelForm(ski_mass_scale=1.15, binding_mass_scale=0.85).apply_ski(wc)
    assert f.mass.sum() == pytest.approx(1.15 * (wc.mass.sum() - m_bind) + 0.85 * m_bind, rel=1e-12)
    f = ModelForm(bend_scale_fore=0.7, bend_scale_tail=1.3, torsion_scale=1.3).apply_ski(wc)
    b0, b1 = wc.binding_segments[0], wc.binding_segments[-1]
    np.testing.assert_allclose(f.k_bend[:b0], 0.7 * wc.k_bend[:b0])
    np.testing.assert_allclose(f.k_bend[b0:b1], wc.k_bend[b0:b1])
    np.testing.assert_allclose(f.k_bend[b1:], 1.3 * wc.k_bend[b1:])
    np.testing.assert_allclose(f.c_bend[b1:], 1.3 * wc.c_bend[b1:])   # the damping rule kept
    np.testing.assert_allclose(f.k_torsion, 1.3 * wc.k_torsion)
    assert ModelForm().apply_ski(wc) is wc
    with pytest.raises(ValueError, match="joint_rule"):
        ModelForm(joint_rule="beam")
    with pytest.raises(ValueError, match="torsion_scale"):
        ModelForm(torsion_scale=0.0)


def test_centroid_form_moves_the_normal_force_from_a_third_to_half_the_width(straight_ski):
    """Elastic law, partly penetrated base: p = H u falls linearly from the edge, so the centre
    of pressure is a third of the penetrated width up from the edge, the area's centroid half;
    the force itself does not change."""
    beta, e = math.radians(35), 0.005
    pose = straight_pose(straight_ski, e, beta)
    a = one(ContactModel([straight_ski], SNOW, law="elastic"), *pose)
    b = one(ContactModel([straight_ski], SNOW, law="elastic", forms=("centroid",)), *pose)
    assert b.Fn[0] == pytest.approx(a.Fn[0], rel=1e-12)
    width = e / math.tan(beta) / math.cos(beta)            # penetrated width along the base
    da = np.linalg.norm(a.point - a.edge_point, axis=-1)[0, 5]
    db = np.linalg.norm(b.point - b.edge_point, axis=-1)[0, 5]
    np.testing.assert_allclose(da, width / 3, rtol=1e-9)
    np.testing.assert_allclose(db, width / 2, rtol=1e-9)


def test_shear_mid_form_moves_the_shear_by_half_the_width(straight_ski):
    """Skidding sideways at 1 m/s (beyond v*): the shear is p* e L either way; applied half the
    penetrated width up the base, its torque about the segment origin changes by r x F."""
    beta, e = math.radians(35), 0.004
    pos, quat = straight_pose(straight_ski, e, beta)
    vel = np.zeros_like(pos)
    vel[:, 0] = 1.0                                        # across the ski (its x_s is along y)
    z = np.zeros_like(pos)
    args = pos[None], quat[None], vel[None], z[None]
    a = ContactModel([straight_ski], SNOW, law="elastic").evaluate(*args)
    b = ContactModel([straight_ski], SNOW, law="elastic", forms=("shear_mid",)).evaluate(*args)
    np.testing.assert_allclose(b.shear, a.shear, rtol=1e-12, atol=1e-12)
    assert a.Fs[0] == pytest.approx(SNOW.p_star * e * straight_ski.total_length, rel=1e-9)
    up = (a.point - a.edge_point)[0, 5, 0]
    up /= np.linalg.norm(up)
    r = 0.5 * e / math.tan(beta) / math.cos(beta) * up
    dtorque = np.cross(r, a.shear[0, 5]).sum(axis=0)
    np.testing.assert_allclose(b.torque[0, 5] - a.torque[0, 5], dtorque, atol=1e-9)


def _fake_circle(R=20.0, v=8.0, m=60.0, alpha=13.0, n=801):
    """Centre of mass on a circle of radius R at speed v, turning left (centre on its left)."""
    t = np.linspace(0.0, 4.0, n)
    phi = v * t / R
    xy = np.column_stack([R * (np.cos(phi) - 1.0), R * np.sin(phi)])   # starts heading +y, turns to -x
    zeros = np.zeros((n, 2))
    return SimpleNamespace(t=t, sledge_pos=np.column_stack([xy, np.zeros(n)]), ref=xy,
                           capacity=np.full((n, 2), 200.0), Fs=zeros, Fn=zeros,
                           heading=np.degrees(-phi), extra={"total_mass_kg": m}), (R, v, m, alpha, phi)


def test_grip_budget_on_a_circle():
    sim, (R, v, m, alpha, phi) = _fake_circle()
    gb = grip_budget(sim, alpha)
    inner = slice(20, -20)                    # np.gradient is one-sided at the ends
    np.testing.assert_allclose(gb["centripetal"][inner], m * v * v / R, rtol=1e-3)
    # heading psi from +y towards +x: the path direction (-sin phi, cos phi), so sin psi = -sin phi
    g_across = -m * 9.81 * math.sin(math.radians(alpha)) * -np.sin(phi)
    np.testing.assert_allclose(gb["gravity"][inner], g_across[inner], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(gb["ratio"][inner], np.abs(gb["demand"][inner]) / 400.0)


def test_fall_line_radius_of_a_circle():
    sim, (R, v, m, alpha, phi) = _fake_circle(R=27.0)
    sim.heading = 30.0 - np.degrees(phi)           # the fall line (heading 0) inside the track
    assert fall_line_radius(sim) == pytest.approx(27.0, rel=1e-9)


def test_the_study_has_at_least_twenty_entries_with_both_kinds():
    ents = entries()
    assert len(ents) >= 20
    assert {e.kind for e in ents} == {"choice", "estimate", "reference"}
    names = {e.name for e in ents}
    for must in ("binding", "plate_cells", "joint_rule", "joint_damping", "c_n", "v_mu", "settle_time", "prebend",
                 "camber", "shovel_rise", "n_sub", "edge_roll", "normal_point", "shear_point",
                 "bending_forebody", "bending_tail", "torsion", "ski_mass", "binding_mass",
                 "sledge_inertia", "com_height", "com_lateral"):
        assert must in names


def _settled_depth(run, binding):
    from ski_fmu.engine import build_models, start_state
    from ski_fmu.runs import load_run
    r = load_run(run)
    *_, mbs, contact, _hook = build_models(r, "hypoplastic", r.paper_snow(), r.phi_deg, r.v0, EngineConfig(),
                                           form=ModelForm(binding=binding))
    start_state(mbs, contact, r.phi_deg, r.v0, 0.3)
    return contact.evaluate(*mbs.segment_state()).depth[1]         # the outside (right) ski


def test_the_rigid_binding_block_holds_the_middle_of_the_ski_off_the_snow(wc):
    """The block (4 segments, 0.39 m) is a chord of the carved arc: its sagitta (0.3-0.4 mm) is a
    third of the edge depth (1-1.5 mm), so settled on the snow the outside ski presses with its
    ends only; bending under the boot (binding="plate") it presses along its whole length."""
    block = _settled_depth("WC", "block")
    plate = _settled_depth("WC", "plate")
    held = list(wc.binding_segments)
    assert block[held].max() < 0.05 * block.max()
    body = plate[1:]
    assert body.min() > 0.5 * body.max()


def test_the_plate_exposes_a_flutter_of_the_frontal_rule():
    """The frontal rule of Eq. 4 makes the tail's force follow the front's depth at once, a
    non-reciprocal (non-conservative) coupling: on the bending plate with the ski file's 2 %
    joint damping it pumps a vibration (the normal force, m g cos(alpha) on average, swings by
    about 100 N); the elastic law on the same plate, the rigid block, or 5x the joint damping
    are quiet. 2 s of the WC run, 8 sub-segments, the explicit scheme at 1e-4 s: the flutter is at
    101 Hz (measured), which the default implicit step (1e-3 s, h omega = 0.63) damps away
    (normal force sd 0.6 N; 69 N at 1e-4 s): a physical limit cycle of the model that only a
    step well below 1 ms resolves (README, the engine's step)."""
    explicit = EngineConfig(integrator="explicit", dt=1e-4, n_sub=8)

    def sd(config=explicit, **kw):
        law = kw.pop("law", "hypoplastic")
        s = simulate("WC", law=law, form=ModelForm(**kw), config=config, stop_time=2.0, progress=False)
        return float(np.std(s.Fn[s.t > 0.5].sum(axis=1)))
    assert sd(binding="plate") > 50.0
    assert sd(binding="plate", law="elastic") < 5.0
    assert sd(binding="block") < 5.0
    assert sd(binding="plate", damping_scale=5.0) < 5.0
    assert sd(binding="plate", config=COARSE) < 5.0             # the implicit step filters it
