"""The MuJoCo multibody model of the sledge on two segmented skis (ski_fmu/sledge.py): each test
states a physical fact and its tolerance."""
import json
import math
from importlib import resources

import numpy as np
import pytest
from scipy.integrate import quad

mujoco = pytest.importorskip("mujoco", reason="the sledge model needs MuJoCo (pip install mujoco)")

from ski_fmu.geometry import heading_direction, quat_to_matrix
from ski_fmu.ski import N_SEGMENTS, load_ski, ski_from_dict
from ski_fmu.sledge import (DEFAULT_DT, REFERENCE_SEGMENT, SkiBeamModel, SledgeFileError, SledgeModel,
                            load_sledge)

BETA = math.radians(35.0)


def with_joints(ski, **values):
    """The ski with every joint's fields (ski file keys) set to the given values."""
    d = ski.to_dict()
    for j in d["joints"]:
        j.update(values)
    return ski_from_dict(d, where=f"{ski.name} (modified)")


def undamped(ski):
    return with_joints(ski, bending_damping_Nms_per_rad=0.0, torsion_damping_Nms_per_rad=0.0)


# ----------------------------------------------------------------------------- sledge file

def test_default_sledge_is_a_flagged_estimate():
    s = load_sledge("default")
    assert s.estimated and "ESTIMATE" in s.source
    assert (s.mass, s.stance, s.inertia) == (55.0, 0.30, (1.6, 5.8, 5.8))
    assert (s.com_height, s.com_fore_aft) == (0.25, 0.0) and 0.06 < s.com_lateral < 0.12


@pytest.mark.parametrize("change, message", [
    ({"mass_kg": None}, "missing key 'mass_kg'"),
    ({"mass_kg": -5.0}, "mass_kg must be positive"),
    ({"inertia_pitch_kg_m2": 0.0}, "inertia_pitch_kg_m2 must be positive"),
    ({"stance_m": "wide"}, "stance_m must be a number"),
    ({"inertia_roll_kg_m2": 20.0}, "triangle inequality"),
    ({"com_height_m": None}, "missing key 'com_height_m'"),
])
def test_sledge_file_errors_name_the_field(tmp_path, change, message):
    d = json.loads((resources.files("ski_fmu.data") / "sledges" / "default.json").read_text())
    for k, v in change.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(SledgeFileError, match=message):
        load_sledge(str(path))


def test_unknown_sledge_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown sledge 'nope'.*default"):
        load_sledge("nope")


# ----------------------------------------------------------------------------- layout and I/O

@pytest.fixture(scope="module")
def sledge_wc():
    return SledgeModel("WC", "WC")


def test_initial_layout(sledge_wc):
    """Both skis on their left edges at 35 deg, parallel, 0.30 m apart horizontally; the
    reference point at the origin; the carved (Howe) edge on the snow; the centre of mass where
    the sledge file says; everything moving at v0 along the heading."""
    m, psi, v0 = sledge_wc, math.radians(44.0), 3.0
    m.reset(heading_deg=44.0, v0=v0, bend="howe")
    pos, quat, vel, omega = m.segment_state()
    R = quat_to_matrix(quat)
    d = heading_direction(psi)
    left = np.array([-math.cos(psi), math.sin(psi), 0.0])
    for s in range(2):                                      # (levelled: pitched by < 0.1 deg)
        for i in m.skis[s].binding_segments:
            assert R[s, i, :, 0] @ d > math.cos(math.radians(0.1))                          # x_s forward
            assert math.asin(-R[s, i, 2, 1]) == pytest.approx(BETA, abs=1e-6)              # left edge down
            assert R[s, i, :, 1] @ left == pytest.approx(math.cos(BETA), abs=1e-6)
    np.testing.assert_allclose(pos[1, REFERENCE_SEGMENT, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(pos[0, REFERENCE_SEGMENT] - pos[1, REFERENCE_SEGMENT], 0.30 * left, atol=1e-12)
    # Howe's shape lays the lower edge of every flexible body segment on the snow (50 um); the
    # straight binding block is a chord of that arc: above the snow by less than its sagitta
    ski = m.skis[1]
    kappa = math.tan(BETA) / ski.sidecut_radius
    L_block = ski.length[list(ski.binding_segments)].sum()
    for s in range(2):
        z = m.corners(s)[1:, :, 0, 2]                       # left (lower) edge, seg[1..18]
        held = np.isin(np.arange(1, N_SEGMENTS), ski.binding_segments)
        assert np.abs(z[~held]).max() < 5e-5
        assert 0.0 < z[held].max() < math.cos(BETA) * kappa * L_block ** 2 / 8 * 1.05
    assert abs(m.lowest_edge()) < 1e-12
    np.testing.assert_allclose(vel, np.broadcast_to(v0 * d, vel.shape), atol=1e-12)
    np.testing.assert_allclose(omega, 0.0, atol=1e-12)
    # sledge centre of mass: 0.25 m above the snow, 0.09 m left of the midpoint of the centre lines
    com = m.data.xipos[m.sledge_body]
    mid = 0.5 * (pos[0, REFERENCE_SEGMENT] + pos[1, REFERENCE_SEGMENT])
    assert com[2] == pytest.approx(0.25, abs=2e-3)
    assert (com - mid) @ left == pytest.approx(0.09, abs=1e-12)
    assert (com - mid) @ d == pytest.approx(0.0, abs=0.25 * math.radians(0.1))     # the levelling pitch
    assert m.total_mass == pytest.approx(55.0 + 2 * ski.mass.sum(), rel=1e-12)
    m.reset(heading_deg=10.0, depth=0.002)
    assert m.lowest_edge() == pytest.approx(-0.002, abs=1e-12)


def test_segment_velocities_are_time_derivatives_of_the_poses(sledge_wc):
    """vel (of the base centre) and omega from the export equal central differences of the
    exported poses along a random motion (1e-6 relative)."""
    m = sledge_wc
    m.reset(heading_deg=30.0, v0=4.0, bend="howe", yaw_rate=0.7)
    md, mm = m.data, m.model
    md.qvel[:] += np.random.default_rng(1).normal(0.0, 1.0, mm.nv)
    mujoco.mj_forward(mm, md)
    _, _, vel, omega = (a.copy() for a in m.segment_state())
    q0, eps, poses = md.qpos.copy(), 1e-6, []
    for sign in (1.0, -1.0):
        md.qpos[:] = q0
        mujoco.mj_integratePos(mm, md.qpos, md.qvel, sign * eps)
        mujoco.mj_kinematics(mm, md)
        mujoco.mj_comPos(mm, md)
        p, q, _, _ = m.segment_state()
        poses.append((p.copy(), quat_to_matrix(q)))
    (p1, R1), (p0, R0) = poses
    np.testing.assert_allclose((p1 - p0) / (2 * eps), vel, rtol=1e-6, atol=1e-6)
    W = (R1 - R0) / (2 * eps) @ np.swapaxes(0.5 * (R1 + R0), -1, -2)       # dR/dt R^T = [omega]x
    np.testing.assert_allclose(np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], -1), omega,
                               rtol=1e-6, atol=1e-6)
    md.qpos[:] = q0
    mujoco.mj_forward(mm, md)


def test_applied_forces_act_at_the_segment_origins(sledge_wc):
    """apply_forces (force, torque about the base centre, in S) gives the same accelerations as
    the same loads applied at the base centres through mj_applyFT."""
    m = sledge_wc
    m.reset(heading_deg=20.0, v0=2.0, bend="howe")
    rng = np.random.default_rng(2)
    F = rng.normal(0.0, 50.0, (2, N_SEGMENTS, 3))
    T = rng.normal(0.0, 5.0, (2, N_SEGMENTS, 3))
    m.apply_forces(F, T)
    mujoco.mj_forward(m.model, m.data)
    qacc = m.data.qacc.copy()
    m.clear_forces()
    qfrc = np.zeros(m.model.nv)
    for s in range(2):
        for i in range(N_SEGMENTS):
            b = int(m.seg_body[s, i])
            mujoco.mj_applyFT(m.model, m.data, F[s, i], T[s, i], m.data.xpos[b], b, qfrc)
    m.data.qfrc_applied[:] = qfrc
    mujoco.mj_forward(m.model, m.data)
    np.testing.assert_allclose(m.data.qacc, qacc, rtol=1e-9, atol=1e-9 * np.abs(qacc).max())
    m.data.qfrc_applied[:] = 0.0


def test_segment_io_is_the_numba_helpers_to_the_bit():
    """segment_state and apply_forces (numpy, vectorised over the bodies) give the numbers of the
    numba helpers they replaced (tests/oracles/numba_sledge.py) to the bit, on the engine's
    states of the WC run: after the start and every 0.5 s for 2.5 s, with the contact's loads
    of each state applied."""
    from oracles.numba_sledge import apply_kernel, export_kernel

    from ski_fmu.engine import EngineConfig, build_models, start_state
    from ski_fmu.runs import load_run
    run, cfg = load_run("WC"), EngineConfig()
    _, _, mbs, contact, _ = build_models(run, "hypoplastic", run.paper_snow(), run.phi_deg, run.v0,
                                         cfg)
    start_state(mbs, contact, run.phi_deg, run.v0, cfg.settle_time, config=cfg)
    stepper = cfg.stepper(mbs, contact)
    mbs.step1()
    d, n = mbs.data, 2 * N_SEGMENTS
    body = np.ascontiguousarray(mbs.seg_body.reshape(-1))
    root = np.ascontiguousarray(mbs.model.body_rootid[body].astype(np.int64))
    same = lambda a, b: np.array_equal(a, b) and a.tobytes() == b.tobytes()     # noqa: E731
    for k in range(6):
        if k:
            assert stepper.step(500)[0] == 0
        ref = [np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))]
        export_kernel(d.xpos, d.xquat, d.cvel, d.subtree_com, body, root, *ref)
        state = mbs.segment_state()
        assert all(same(np.ascontiguousarray(a.reshape(n, -1)), r) for a, r in zip(state, ref))
        out = contact.evaluate(*state)
        assert np.abs(out.force).max() > 10.0                # loaded: the skis are in the snow
        saved = d.xfrc_applied.copy()
        xfrc = saved.copy()
        apply_kernel(out.force.reshape(n, 3), out.torque.reshape(n, 3), body, d.xpos, d.xipos, xfrc)
        mbs.apply_forces(out.force, out.torque)
        assert same(d.xfrc_applied.copy(), xfrc)
        d.xfrc_applied[:] = saved
    assert d.time > 2.4


def test_rest_shape_has_the_camber_and_shovel_rise_of_the_ski_file():
    """Unloaded, the MuJoCo ski's base line rises camber_m above the chord through the contact
    ends and the shovel tip shovel_rise_m above it, with no spring torque (1 um)."""
    for name in ("WC", "XT"):
        ski = load_ski(name)
        b = SkiBeamModel(ski, "clamped")
        assert np.abs(b.data.qfrc_passive).max() < 1e-9
        L = ski.length
        front = [b.point(i, [0.5 * L[i], 0.0, 0.0])[[0, 2]] for i in range(N_SEGMENTS)]
        pts = np.array(front + [b.point(N_SEGMENTS - 1, [-0.5 * L[-1], 0.0, 0.0])[[0, 2]]])
        a, e = pts[N_SEGMENTS], pts[1]                    # contact ends: tail, front of seg[1]
        c = (e - a) / np.linalg.norm(e - a)
        height = c[0] * (pts[:, 1] - a[1]) - c[1] * (pts[:, 0] - a[0])
        assert height[1:N_SEGMENTS].max() == pytest.approx(ski.camber, abs=1e-6)
        assert height[0] == pytest.approx(ski.shovel_rise, abs=1e-6)


# ----------------------------------------------------------------------------- beam statics

def beam_deflection(x_load, x_eval, x_joint, EI_joint, P):
    """Euler-Bernoulli cantilever clamped at x = 0 with EI(x) interpolated linearly between the
    joints (constant beyond): w(x_e) = int_0^x_e M(x) (x_e - x) / EI(x) dx, M = P (x_load - x)."""
    o = np.argsort(x_joint)
    EI = lambda x: np.interp(x, x_joint[o], EI_joint[o])  # noqa: E731
    return np.array([quad(lambda x: P * (x_load - x) * (xe - x) / EI(x), 0.0, xe, limit=200,
                          points=[v for v in x_joint if 0.0 < v < xe])[0] if xe > 0 else 0.0
                     for xe in x_eval])


@pytest.mark.parametrize("name, end, tol_load_point", [("WC", "shovel", 0.05), ("XT", "shovel", 0.07),
                                                       ("WC", "tail", 0.05), ("XT", "tail", 0.05)])
def test_clamped_ski_deflects_like_an_euler_bernoulli_beam(name, end, tol_load_point):
    """Held at the binding, a 10 N point load at the shovel end (or the tail) bends the ski like a
    cantilever from the binding's end with the ski's EI(x) = k_bend * spacing: the deflection
    line along the flexible body within 5 %, at the load point within 5 % (XT: 7 %, its rigid
    0.20 m shovel segment carries no curvature), gravity off."""
    ski = load_ski(name)
    b = SkiBeamModel(ski, "clamped")
    L, P = ski.length, 10.0
    b0, b1 = ski.binding_segments[0], ski.binding_segments[-1]
    if end == "shovel":      # load at the tip; points: tip, then joint j = rear end of seg[j]
        load = (0, [0.5 * L[0], 0.0, 0.0])
        pts = [load] + [(j, [-0.5 * L[j], 0.0, 0.0]) for j in range(b0)]
        EI, sign = ski.EI[:b0], 1.0
    else:                    # load at the tail; joint j-1 = front end of seg[j]
        load = (N_SEGMENTS - 1, [-0.5 * L[-1], 0.0, 0.0])
        pts = [load] + [(j, [0.5 * L[j], 0.0, 0.0]) for j in range(N_SEGMENTS - 1, b1, -1)]
        EI, sign = ski.EI[b1:][::-1], -1.0
    x0 = np.array([b.point(s, p) for s, p in pts])
    b.solve_static(*load, [0.0, 0.0, -P])
    w_model = x0[:, 2] - np.array([b.point(s, p) for s, p in pts])[:, 2]
    x = sign * (x0[:, 0] - x0[-1, 0])                       # distance from the clamp (last point)
    w_beam = beam_deflection(x[0], x, x[1:], EI, P)
    err = w_model[:-1] / w_beam[:-1] - 1.0
    assert abs(err[0]) < tol_load_point, err
    assert np.abs(err[1:]).max() < 0.05, err
    assert abs(w_model[-1]) < 1e-12                          # the clamp does not move


# ----------------------------------------------------------------------------- beam dynamics

def test_uniform_free_free_ski_first_bending_frequency():
    """A uniform segmented ski (19 x 0.1 m, 0.2 kg each, EI = 500 N m^2), free-free, no damping,
    no gravity: the first two bending frequencies from the linearised MuJoCo transition
    (mjd_transitionFD) within 5 % of beam theory, omega_n = c_n sqrt(EI / (m' L^4)),
    c_1 = 22.373, c_2 = 61.673."""
    from pathlib import Path
    EI = 500.0
    ski = load_ski(Path(__file__).parent / "data" / "straight_ski.json")
    assert np.ptp(ski.length) == 0 and np.ptp(ski.mass) == 0 and np.ptp(ski.width_front) == 0
    ski = with_joints(undamped(ski), bending_stiffness_Nm_per_rad=EI / 0.1, torsion_stiffness_Nm_per_rad=2000.0)
    b = SkiBeamModel(ski, "free", rigid_binding=False, dt=1e-4)
    m, d = b.model, b.data
    nv = m.nv
    A = np.zeros((2 * nv, 2 * nv))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, None, None, None)
    lam, V = np.linalg.eig(A)
    s = np.log(lam.astype(complex)) / m.opt.timestep
    tors = b.tors_dof[0][b.tors_dof[0] >= 0]
    twist = np.linalg.norm(V[tors], axis=0) / np.linalg.norm(V[:nv], axis=0)   # torsion modes: ~1
    w = np.sort(np.unique(np.round(np.abs(s.imag[(twist < 0.1) & (np.abs(s.imag) > 1.0)]), 6)))
    Ltot, mpl = ski.total_length, ski.mass.sum() / ski.total_length
    beam = np.array([22.373, 61.673]) * math.sqrt(EI / (mpl * Ltot ** 4))
    np.testing.assert_allclose(w[:2], beam, rtol=0.05)
    assert abs(w[0] / beam[0] - 1.0) < 0.01                 # in fact within 1 %


# ----------------------------------------------------------------------------- integration

@pytest.mark.parametrize("name", ["WC", "XT"])
def test_default_step_is_inside_the_explicit_stability_limit(name):
    """Euler treats the joint stiffness explicitly: stable for dt < 2 / omega_max, omega_max the
    highest joint frequency of the linearised model; the default step keeps a margin of 1.5."""
    m = SledgeModel(name, name)
    assert DEFAULT_DT * m.joint_omega_max() < 2.0 / 1.5


def test_energy_is_conserved_without_damping_and_snow():
    """Undamped skis, gravity on, no contact forces, vibrating skis on a spinning, falling sledge,
    1 s at the default step: the total energy (kinetic + gravity + joint springs, MuJoCo's
    mjENBL_ENERGY) stays within 0.1 % of the energy exchanged (the kinetic energy at 1 s; measured
    8e-5); the internal (vibration) energy, total minus the centre-of-mass part, loses less than
    5 % (measured 2 %, numerical damping of the stiff high modes, far below the skis' 2 % modal
    damping); the centre of mass falls with g_S."""
    ski = undamped(load_ski("WC"))
    m = SledgeModel(ski, ski, energy=True)
    m.reset(heading_deg=44.0, v0=5.0, bend="howe", yaw_rate=0.5)
    mm, md = m.model, m.data
    md.qvel[6:] = np.random.default_rng(0).normal(0.0, 2.0, mm.nv - 6)     # excite the springs
    M, g = m.total_mass, mm.opt.gravity.copy()
    np.testing.assert_allclose(g, 9.81 * np.array([0.0, math.sin(math.radians(13)), -math.cos(math.radians(13))]))

    def energies():
        mujoco.mj_forward(mm, md)
        mujoco.mj_subtreeVel(mm, md)
        U, T = m.energy()
        vc, xc = md.subtree_linvel[m.sledge_body].copy(), md.subtree_com[m.sledge_body].copy()
        return U + T, U + T - (0.5 * M * vc @ vc - M * g @ xc), T, vc

    E0, I0, _, vc0 = energies()
    per = 10
    E, I = np.empty((2, int(round(1.0 / DEFAULT_DT)) // per))
    for k in range(len(E)):
        m.step(per)
        E[k], I[k], T, vc = energies()
    assert I0 > 1.0                                          # the skis really vibrate (J)
    assert np.abs(E - E0).max() / T < 1e-3
    tenth = len(I) // 10                                     # mean over the last vs the first 0.1 s
    assert abs(I[-tenth:].mean() - I[:tenth].mean()) / I0 < 0.05
    assert np.linalg.norm(vc - vc0 - g * m.time) < 1e-5 * np.linalg.norm(g * m.time)
