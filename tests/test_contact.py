"""Contact forces (DESIGN 4.2-4.9, paper Eq. 1-7) against closed forms and symmetries."""
import math

import numpy as np
import pytest

from ski_fmu import ContactModel, Snow
from ski_fmu.geometry import arc_pose, matrix_to_quat, quat_to_matrix, straight_pose

H, PSTAR = 4.0e8, 1.4e5
SNOW = Snow(H=H, p_star=PSTAR, mu=0.07, v_star=0.03)


def one(model, pos, quat, vel=None, omega=None):
    z = np.zeros_like(pos)
    return model.evaluate(pos[None], quat[None], (z if vel is None else vel)[None],
                          (z if omega is None else omega)[None])


def pitched(ski, e_front, e_tail, beta):
    """Straight rigid ski on its left edge whose edge depth falls linearly from e_front at the
    shovel's front end to e_tail at the tail (pitch about the horizontal cross axis)."""
    pos, quat = straight_pose(ski, 0.0, beta)
    L = ski.total_length
    theta = math.atan2(e_front - e_tail, L)
    # rotate about the horizontal axis through the front end; positive theta lowers the front
    R0 = quat_to_matrix(quat[0])
    x0 = R0[:, 0]
    front = pos[0] + x0 * ski.length[0] / 2
    axis = np.cross([0, 0, 1.0], x0)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Rot = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
    pos = front + (pos - front) @ Rot.T
    quat = matrix_to_quat(Rot @ quat_to_matrix(quat))
    # shift down so that the front edge point is at depth e_front
    half = 0.5 * ski.width_front[0]
    R = Rot @ R0
    edge_front = front + half * R[:, 1]
    pos[:, 2] -= edge_front[2] + e_front
    return pos, quat


@pytest.mark.parametrize("beta_deg", [10, 35, 60])
@pytest.mark.parametrize("law", ["elastic", "hypoplastic"])
def test_uniform_depth_matches_eq1(straight_ski, beta_deg, law):
    e = 0.01
    beta = math.radians(beta_deg)
    out = one(ContactModel([straight_ski], SNOW, law=law), *straight_pose(straight_ski, e, beta))
    closed = H * straight_ski.total_length * e**2 / (2 * math.tan(beta))     # H V, Eq. 1 and 3
    assert out.Fn[0] == pytest.approx(closed, rel=5e-3)
    assert out.Fn[0] == pytest.approx(closed, rel=1e-9)                       # in fact exact
    np.testing.assert_allclose(out.edge_depth, e, atol=1e-12)
    np.testing.assert_allclose(out.depth, e, atol=1e-12)
    np.testing.assert_allclose(out.beta, beta, atol=1e-9)
    assert not out.unloading.any()


@pytest.mark.parametrize("beta_deg", [10, 35])
def test_trapezoid_when_the_whole_base_is_in_the_snow(straight_ski, beta_deg):
    # the base (width w, dipping at beta) is fully in the snow once e > w sin(beta), i.e. once
    # the horizontal penetrated width e / tan(beta) exceeds the projected width w cos(beta)
    beta, w = math.radians(beta_deg), 0.07
    e = 1.5 * w * math.sin(beta)
    out = one(ContactModel([straight_ski], SNOW, law="elastic"), *straight_pose(straight_ski, e, beta))
    area = w * math.cos(beta) * (e - 0.5 * w * math.sin(beta))      # trapezoidal cross-section
    assert out.Fn[0] == pytest.approx(H * straight_ski.total_length * area, rel=1e-9)
    assert out.Fn[0] < H * straight_ski.total_length * e**2 / (2 * math.tan(beta))


def test_flat_ski_has_no_division_by_tan_beta(straight_ski):
    e = 0.003
    out = one(ContactModel([straight_ski], SNOW, law="elastic"), *straight_pose(straight_ski, e, 0.0))
    assert out.Fn[0] == pytest.approx(H * straight_ski.total_length * 0.07 * e, rel=1e-9)


def test_hypoplastic_equals_elastic_when_depth_does_not_decrease(straight_ski):
    for e_front, e_tail in [(0.006, 0.012), (0.008, 0.008)]:
        pose = pitched(straight_ski, e_front, e_tail, math.radians(35))
        el = one(ContactModel([straight_ski], SNOW, law="elastic"), *pose)
        hy = one(ContactModel([straight_ski], SNOW, law="hypoplastic"), *pose)
        np.testing.assert_allclose(hy.force, el.force, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(hy.torque, el.torque, rtol=1e-12, atol=1e-9)
        assert not hy.unloading.any()


def pointwise_oracle(e_bar, e_max_frontal, sin_b, w, L, r1=0.89, r2=0.90, n=4000):
    """Eq. 4 (continuous reading) integrated numerically across the base, per sub-segment."""
    cos_b = math.sqrt(1 - sin_b**2)
    sig_max = min(w, e_bar / sin_b)
    sig = (np.arange(n) + 0.5) / n * sig_max
    e = e_bar - sig * sin_b                                   # local depth
    D = max(0.0, e_max_frontal - e_bar)
    emax = e + D                                              # local depth of the frontal groove
    e1, e2 = r1 * emax, r2 * emax
    p = np.where(e > e2, H * e, np.where(e > e1, H * e2 * (e - e1) / (e2 - e1), 0.0))
    return cos_b * L * p.sum() * sig_max / n


def design_closed_form(e_bar, e_max_frontal, sin_b, L, r1=0.89, r2=0.90):
    """DESIGN 4.5's closed form per unit length (base not fully in the snow)."""
    D = max(0.0, e_max_frontal - e_bar)
    u1, u2 = r1 * D / (1 - r1), r2 * D / (1 - r2)
    b = min(e_bar, u2)
    f = 0.0
    if e_bar > u2:
        f += 0.5 * (e_bar**2 - u2**2)
    if e_bar > u1:
        f += r2 / (r2 - r1) * ((1 - r1) / 2 * (b**2 - u1**2) - r1 * D * (b - u1))
    tan_b = sin_b / math.sqrt(1 - sin_b**2)
    return H * f * L / tan_b


def test_hypoplastic_linear_decrease_matches_pointwise_law(straight_ski):
    ski, beta = straight_ski, math.radians(35)
    pose = pitched(ski, 0.012, 0.004, beta)
    out = one(ContactModel([ski], SNOW, law="hypoplastic"), *pose)
    el = one(ContactModel([ski], SNOW, law="elastic"), *pose)
    ed = out.edge_depth[0].ravel()                            # front to tail
    emax = np.concatenate([[0.0], np.maximum.accumulate(ed)[:-1]])
    np.testing.assert_allclose(out.e_max[0].ravel(), emax, atol=1e-15)
    assert np.all(np.diff(ed) < 0)                            # depth falls towards the tail
    sin_b = np.sin(out.beta[0].ravel())
    L = ski.length[0] / 16
    oracle = np.array([pointwise_oracle(e, m, s, 0.07, L) for e, m, s in zip(ed, emax, sin_b)])
    closed = np.array([design_closed_form(e, m, s, L) for e, m, s in zip(ed, emax, sin_b)])
    np.testing.assert_allclose(closed, oracle, rtol=1e-3, atol=1e-6 * oracle.max())
    Fn = out.normal[0].ravel()
    assert Fn.sum() == pytest.approx(oracle.sum(), rel=0.01)
    np.testing.assert_allclose(Fn, closed, rtol=1e-9, atol=1e-9)
    # sub-segments shallower than e1 = 0.89 of the frontal maximum carry no normal force
    shallow = ed <= 0.89 * emax
    assert shallow.sum() > 200 and np.all(Fn[shallow] == 0.0)
    assert np.all(Fn[~shallow] > 0.0)
    # the elastic law loads the whole ski: the hypoplastic total is far smaller here
    assert out.Fn[0] < 0.3 * el.Fn[0]


@pytest.mark.parametrize("beta_deg", [20, 35, 50])
def test_shear_is_pstar_e_L_beyond_vstar_and_opposes_lateral_velocity(straight_ski, beta_deg):
    e = 0.008
    pos, quat = straight_pose(straight_ski, e, math.radians(beta_deg))   # ski along +y
    model = ContactModel([straight_ski], SNOW, law="elastic")
    L = straight_ski.length[:, None] / 16
    for vx in (0.03, 0.05, 1.0, -0.03, -2.0):
        vel = np.tile([vx, 0.0, 0.0], (19, 1))
        out = one(model, pos, quat, vel)
        sh = out.shear[0]
        np.testing.assert_allclose(np.linalg.norm(sh, axis=-1), PSTAR * e * L * np.ones((19, 16)),
                                   rtol=1e-12)
        assert np.all(sh[..., 0] * vx < 0) and np.allclose(sh[..., 1:], 0.0)   # opposes v_lat
    out = one(model, pos, quat, np.zeros((19, 3)))
    assert np.all(out.shear == 0.0)


def test_shear_crossing_is_odd_and_c1(straight_ski):
    pos, quat = straight_pose(straight_ski, 0.008, math.radians(35))
    model = ContactModel([straight_ski], SNOW, law="elastic")
    vs = SNOW.v_star

    def Fx(v):
        return one(model, pos, quat, np.tile([v, 0.0, 0.0], (19, 1))).force[0, :, 0].sum()

    full = -Fx(2.0)
    v = np.linspace(-1.5 * vs, 1.5 * vs, 301)
    F = np.array([Fx(x) for x in v])
    np.testing.assert_allclose(F, -F[::-1], atol=1e-9 * full)               # odd
    assert Fx(0.0) == 0.0
    h = 1e-5 * vs
    for x0 in (vs, -vs, 0.0):                                              # C1 at the joints
        left = (Fx(x0) - Fx(x0 - h)) / h
        right = (Fx(x0 + h) - Fx(x0)) / h
        assert abs(left - right) < 1e-3 * full / vs
    assert abs((Fx(vs) - Fx(vs - h)) / h) < 1e-3 * full / vs                # slope 0 at v*
    assert np.all(np.diff(F) <= 1e-9 * full)                               # monotone (opposing)


def test_friction_is_mu_Fp_opposing_longitudinal_velocity(straight_ski, wc):
    for ski in (straight_ski, wc):
        pos, quat = straight_pose(ski, 0.01, math.radians(35), heading=math.radians(30))
        d = np.array([math.sin(math.radians(30)), math.cos(math.radians(30)), 0.0])
        model = ContactModel([ski], SNOW, law="hypoplastic")
        out = one(model, pos, quat, np.tile(3.0 * d, (19, 1)))
        fr = out.friction[0]
        np.testing.assert_allclose(np.linalg.norm(fr, axis=-1), SNOW.mu * out.normal[0], rtol=1e-12)
        loaded = out.normal[0] > 0
        cosang = np.einsum("ijk,k->ij", fr, d)[loaded] / np.linalg.norm(fr, axis=-1)[loaded]
        # opposite to the motion; on the sidecut ski the edge tangent deviates by the sidecut slope
        assert np.all(cosang < -0.995)
        if ski is straight_ski:
            np.testing.assert_allclose(cosang, -1.0, atol=1e-12)


def carving_pose(ski, seed=0):
    """WC-like carving state: bent on an arc on edge, 1 cm deep, with random velocities."""
    rng = np.random.default_rng(seed)
    pos, quat = arc_pose(ski, 10.0, edge_angle=math.radians(35), centre=(-10.0, 0.0))
    half = 0.25 * (ski.width_front + ski.width_rear)
    pos[:, 2] = half * math.sin(math.radians(35)) - 0.01 + rng.normal(0, 0.002, 19)
    vel = rng.normal(0, 0.5, (19, 3)) + [0.0, 8.0, 0.0]
    omega = rng.normal(0, 0.3, (19, 3))
    return pos, quat, vel, omega


def test_segment_forces_and_torques_equal_the_subsegment_resultant(wc):
    pos, quat, vel, omega = carving_pose(wc)
    out = one(ContactModel([wc], SNOW), pos, quat, vel, omega)
    assert out.Fn[0] > 100.0 and out.unloading.any()
    Q = np.array([0.3, -1.2, 0.4])
    ez = np.array([0.0, 0.0, 1.0])
    Fsub = out.normal[0][..., None] * ez + out.friction[0] + out.shear[0]
    Msub = (np.cross(out.point[0] - Q, out.normal[0][..., None] * ez + out.friction[0])
            + np.cross(out.edge_point[0] - Q, out.shear[0]))
    F_res, M_res = Fsub.sum(axis=(0, 1)), Msub.sum(axis=(0, 1))
    F_seg = out.force[0]
    M_seg = out.torque[0] + np.cross(pos - Q, F_seg)
    scale = np.abs(F_res).max()
    np.testing.assert_allclose(F_seg.sum(0), F_res, atol=1e-9 * scale)
    np.testing.assert_allclose(M_seg.sum(0), M_res, atol=1e-9 * scale)
    # and per segment, about its own origin
    np.testing.assert_allclose(out.torque[0], (np.cross(out.point[0] - pos[:, None], out.normal[0][..., None] * ez + out.friction[0]) + np.cross(out.edge_point[0] - pos[:, None], out.shear[0])).sum(1), atol=1e-9 * scale)


def rotz(g):
    c, s = math.cos(g), math.sin(g)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_translation_rotation_mirror_invariance(wc):
    pos, quat, vel, omega = carving_pose(wc, seed=3)
    model = ContactModel([wc, wc], SNOW)
    pos2 = np.stack([pos, pos + [0.3, 0.0, 0.001]])
    quat2, vel2, om2 = np.stack([quat, quat]), np.stack([vel, vel]), np.stack([omega, omega])
    ref = model.evaluate(pos2, quat2, vel2, om2)
    # translate along the snow surface
    moved = model.evaluate(pos2 + [12.0, -7.5, 0.0], quat2, vel2, om2)
    np.testing.assert_allclose(moved.force, ref.force, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(moved.torque, ref.torque, rtol=1e-9, atol=1e-6)
    # rotate the whole configuration about z
    Rz = rotz(0.7)
    q_rot = matrix_to_quat(Rz @ quat_to_matrix(quat2))
    rot = model.evaluate(pos2 @ Rz.T, q_rot, vel2 @ Rz.T, om2 @ Rz.T)
    np.testing.assert_allclose(rot.force, ref.force @ Rz.T, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(rot.torque, ref.torque @ Rz.T, rtol=1e-9, atol=1e-6)
    # mirror left/right (x -> -x): the right edge cuts, forces mirror, torques (axial) mirror
    M = np.diag([-1.0, 1.0, 1.0])
    q_mir = matrix_to_quat(M @ quat_to_matrix(quat2) @ np.diag([1.0, -1.0, 1.0]))
    mir = model.evaluate(pos2 @ M, q_mir, vel2 @ M, -(om2 @ M))
    np.testing.assert_allclose(mir.force, ref.force @ M, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(mir.torque, -(ref.torque @ M), rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(mir.depth, ref.depth, atol=1e-12)


def test_above_the_snow_is_exactly_zero(wc):
    pos, quat = straight_pose(wc, -0.02, math.radians(35))
    out = one(ContactModel([wc], SNOW), pos, quat, np.ones((19, 3)), np.ones((19, 3)))
    assert np.all(out.force == 0.0) and np.all(out.torque == 0.0) and np.all(out.depth == 0.0)
    assert out.Fn[0] == 0.0 and out.Fs[0] == 0.0 and out.Ff[0] == 0.0


def test_normal_damping_adds_cn_times_penetration_rate(straight_ski):
    e, beta, rate = 0.01, math.radians(35), 0.02
    pose = straight_pose(straight_ski, e, beta)
    model = ContactModel([straight_ski], SNOW, law="elastic")
    still = one(model, *pose)
    sinking = one(model, *pose, np.tile([0.0, 0.0, -rate], (19, 1)))
    area = straight_ski.total_length * e / math.tan(beta)      # horizontal penetrated area
    assert sinking.Fn[0] - still.Fn[0] == pytest.approx(SNOW.c_n * rate * area, rel=1e-9)
    rising = one(model, *pose, np.tile([0.0, 0.0, 10.0], (19, 1)))
    assert rising.Fn[0] == 0.0                                 # snow cannot pull


@pytest.mark.parametrize("what, idx, words", [
    ("pos", (1, 7, 2), ["ski[2]", "seg[7]", "position", "NaN"]),
    ("vel", (0, 3, 0), ["ski[1]", "seg[3]", "velocity"]),
    ("omega", (1, 18, 1), ["ski[2]", "seg[18]", "angular velocity"]),
    ("quat", (0, 0, 1), ["ski[1]", "seg[0]", "quaternion"]),
])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_inputs_raise_naming_ski_segment_quantity(wc, what, idx, words, bad):
    pos, quat, vel, omega = carving_pose(wc)
    arrays = {k: np.stack([v, v]) for k, v in dict(pos=pos, quat=quat, vel=vel, omega=omega).items()}
    arrays[what][idx] = bad
    with pytest.raises(ValueError) as exc:
        ContactModel([wc, wc], SNOW).evaluate(**arrays)
    for w in words:
        assert w in str(exc.value)


def test_quaternion_length(wc):
    pos, quat, vel, omega = carving_pose(wc)
    model = ContactModel([wc], SNOW)
    ref = one(model, pos, quat, vel, omega)
    q = quat.copy()
    q[4] *= 1.003                                             # slightly off: normalised
    np.testing.assert_allclose(one(model, pos, q, vel, omega).force, ref.force, rtol=1e-12, atol=1e-9)
    for scale in (0.0, 1.5):
        q = quat.copy()
        q[4] *= scale
        with pytest.raises(ValueError, match=r"ski\[1\] \(WC\)\.seg\[4\]: quaternion .* length"):
            one(model, pos, q, vel, omega)


def test_bad_parameters():
    with pytest.raises(ValueError, match="Snow.H"):
        Snow(H=-1.0, p_star=1e5)
    with pytest.raises(ValueError, match="e1_ratio"):
        Snow(H=1e8, p_star=1e5, e1_ratio=0.95, e2_ratio=0.9)
    with pytest.raises(ValueError, match="law"):
        ContactModel(["WC"], SNOW, law="plastic")
    with pytest.raises(ValueError, match="n_sub"):
        ContactModel(["WC"], SNOW, n_sub=0)
    with pytest.raises(ValueError, match="shape"):
        ContactModel(["WC"], SNOW).evaluate(np.zeros((19, 3)), np.zeros((19, 4)), np.zeros((19, 3)),
                                            np.zeros((19, 3)))
    assert Snow.paper_units(0.40, 140).H == pytest.approx(4.0e8)
