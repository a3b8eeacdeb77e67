"""The C kernel's forward-mode tangent (skc_evaluate_tangent / skc_evaluate_tangents, through
ContactModel.tangent / tangents) against central finite differences of the primal C kernel, on
random poses of every setup of test_ckernel (carving, skidding, flat, deep; both edges, both
laws, snow gradient and hardness step on and off, forms 0..3), one input part at a time.

Finite differences: the step is relative (FD_REL of the part's scale, STEPS), central, at h and
h/2. An output value is compared only where the finite differences say it is smooth at the
pose: the central differences at h and h/2 agree (no kink crossed, no round-off blow-up) and
the forward and backward differences at h/2 agree (the pose is not on a kink, where the tangent
is the one-sided derivative of the branch taken and a central difference averages both sides).
The fraction compared is printed and asserted; so is the largest relative difference.
"""
import ctypes

import numpy as np
import pytest

from ski_fmu import ContactModel, load_ski
from ski_fmu import _ckernel as ck
from ski_fmu.demo import carving_pose

from test_ckernel import SETUPS, SNOW, random_pose

PARTS = ("pos", "quat", "vel", "omega")
FD_REL = 1e-6
# the scale of each input part: 1 m (the ski), a unit quaternion, 0.1 m/s (ten times the
# smooth shear and friction crossings v_star, v_mu), 10 rad/s; FD_REL of it balances the
# central differences' truncation (h^2) and round-off (eps |f| / h): see
# test_central_differences_converge_to_the_tangent_as_h_squared
STEPS = {"pos": FD_REL * 1.0, "quat": FD_REL * 1.0, "vel": FD_REL * 0.1, "omega": FD_REL * 10.0}
POSES_PER_SETUP = 12                # per law
SMOOTH_RTOL = 1e-4                  # central FD at h and h/2 "agree" (they differ at O(h^2))
KINK_RTOL = 5e-2                    # forward and backward FD "agree" (O(h); a kink: O(1))
TANGENT_RTOL = 1e-4                 # tangent against the FD, relative to the quantity's scale
# depths (m) this close to the deepest are a tie for the differences: their steps (FD_REL times
# a direction of unit-normal components, up to ~4) move an edge by up to ~5e-6 m
TIE_ABS = 1e-5
# sin(beta) below which the steps may flip the lower edge to the other side (rotations of ~1e-6)
NEAR_FLAT = 1e-6
MIN_FRACTION = 0.97                 # of the output values compared, per part


def _outputs(res):
    return np.concatenate([res._seg.ravel(), res._tot.ravel()])


def _kinds(model):
    """Which quantity each entry of _outputs is (force, torque, depth, totals), for the floor
    of the relative difference: 1e-6 of the largest value of that quantity."""
    n = model.n_skis
    seg = np.zeros((n, 19, 7), int)
    seg[..., 3:6], seg[..., 6] = 1, 2
    return np.concatenate([seg.ravel(), np.full(3 * n, 3)])


def tangent_direction(rng, pose, part):
    """A random direction of one input part (the others 0); for quat tangent to |q| = 1."""
    a = pose[PARTS.index(part)]
    d = rng.normal(size=a.shape)
    if part == "quat":
        q = a / np.linalg.norm(a, axis=-1, keepdims=True)
        d -= (d * q).sum(-1, keepdims=True) * q
    return d


def fd_compare(model, pose, part, d):
    """(tangent, the central differences' Richardson extrapolate, mask of the values compared,
    differences relative to the scale of each value's quantity)."""
    k = PARTS.index(part)
    direction = [None] * 4
    direction[k] = d
    res, der = model.tangent(*pose, *direction)
    t = _outputs(der)
    h = STEPS[part]

    def at(step):
        p = [a.copy() for a in pose]
        p[k] = p[k] + step * d
        return _outputs(model.evaluate(*p))

    f0 = _outputs(res)
    fp, fm, fp2, fm2 = at(h), at(-h), at(h / 2), at(-h / 2)
    c1, c2 = (fp - fm) / (2 * h), (fp2 - fm2) / h
    fw, bw = (fp2 - f0) / (h / 2), (f0 - fm2) / (h / 2)
    # each value's scale: the largest of its quantity (force, torque, depth, totals) in this
    # direction; below 1e-6 of it a difference is FD round-off (eps |f| / h), not a derivative
    kinds = _kinds(model)
    scale = np.zeros_like(c2)
    for q in range(4):
        sel = kinds == q
        scale[sel] = max(np.abs(c2[sel]).max(), np.abs(t[sel]).max(), 1e-300)
    ref = np.abs(c2) + 1e-6 * scale
    smooth = (np.abs(c1 - c2) <= SMOOTH_RTOL * ref) & (np.abs(fw - bw) <= KINK_RTOL * ref)
    # Richardson: (4 c(h/2) - c(h)) / 3 is the derivative to O(h^4)
    rich = (4.0 * c2 - c1) / 3.0
    return t, rich, smooth, np.abs(t - rich) / scale, not_compared(model, res)


def not_compared(model, res):
    """Outputs at a tie of a maximum, where they are not differentiable (the tangent takes one
    side, a central difference whose steps cross the tie something else): the depth of a
    segment whose deepest edge is reached by more than one sub-segment to within TIE_ABS (a
    flat, straight segment: all of them), and, for the hypoplastic law, every output of a
    segment with a sub-segment in the snow as deep as the deepest edge in front of it to
    within TIE_ABS (the frontal maximum of Eq. 4: loading on one side, unloading on the
    other). And every output of a segment with a sub-segment in the snow on a base flatter than
    NEAR_FLAT: there the steps may move the lower edge to the other side, and the edge depth
    (which the shear of Eq. 6 takes, and the segment's depth) has a kink at sin(beta) = 0.
    (The load formulas themselves no longer cancel on a nearly flat base: tests/test_accuracy.py
    checks those derivatives against a high-precision reference.)"""
    eb, e_max = res._sub[..., 0], res._sub[..., 1]
    top = eb.max(-1, keepdims=True)
    tie = ((eb >= top - TIE_ABS).sum(-1) > 1) & (top[..., 0] > 0)     # (n_skis, 19)
    front = ((eb > 0) & (np.abs(e_max - eb) <= TIE_ABS)).any(-1)
    if model.law != "hypoplastic":
        front[:] = False
    front |= ((eb > 0) & (res._sub[..., 3] < NEAR_FLAT)).any(-1)
    seg = np.repeat(front[..., None], 7, -1)
    seg[..., 6] |= tie
    return np.concatenate([seg.ravel(), np.repeat(front.any(-1), 3)])


@pytest.fixture(scope="module")
def survey():
    """Per part: values compared / all, largest relative difference, where."""
    rng = np.random.default_rng(20261218)
    out = {p: {"compared": 0, "all": 0, "nonzero_compared": 0, "nonzero": 0, "worst": 0.0,
               "where": None, "ties": 0} for p in PARTS}
    for si, (ski_names, n_sub, options, kinds) in enumerate(SETUPS):
        skis = [load_ski(s) for s in ski_names]
        for law in ("elastic", "hypoplastic"):
            model = ContactModel(skis, SNOW, law=law, n_sub=n_sub, **options)
            for p in range(POSES_PER_SETUP):
                kind = kinds[p % len(kinds)]
                pose = [np.array(a) for a in random_pose(rng, skis, kind)]
                for part in PARTS:
                    d = tangent_direction(rng, pose, part)
                    t, fd, smooth, rel, flat = fd_compare(model, pose, part, d)
                    o = out[part]
                    o["ties"] += int(flat.sum())
                    t, fd, smooth, rel = t[~flat], fd[~flat], smooth[~flat], rel[~flat]
                    nz = (t != 0) | (fd != 0)
                    o["compared"] += int(smooth.sum())
                    o["all"] += smooth.size
                    o["nonzero_compared"] += int((smooth & nz).sum())
                    o["nonzero"] += int(nz.sum())
                    if smooth.any():
                        i = int(np.argmax(np.where(smooth, rel, 0.0)))
                        if rel[i] > o["worst"]:
                            o["worst"] = float(rel[i])
                            o["where"] = (si, law, kind, i, float(t[i]), float(fd[i]))
    return out


@pytest.mark.parametrize("part", PARTS)
def test_tangent_matches_central_differences(survey, part):
    o = survey[part]
    frac, frac_nz = o["compared"] / o["all"], o["nonzero_compared"] / o["nonzero"]
    print(f"\n{part}: compared {o['compared']} of {o['all']} values ({frac:.4f}; of the "
          f"nonzero ones {frac_nz:.4f}; {o['ties']} at a tie of a maximum or on a nearly flat base not), largest "
          f"relative difference {o['worst']:.3g} (setup, law, kind, index, tangent, FD: "
          f"{o['where']})")
    assert frac >= MIN_FRACTION and frac_nz >= MIN_FRACTION - 0.02
    assert o["worst"] <= TANGENT_RTOL, o


def test_central_differences_converge_to_the_tangent_as_h_squared():
    """Halving h divides the FD's error (against the tangent) by 4 where it is truncation, not
    round-off: the tangent is the limit the central differences converge to at O(h^2)."""
    rng = np.random.default_rng(7)
    skis = [load_ski("WC"), load_ski("XT")]
    model = ContactModel(skis, SNOW, law="hypoplastic")
    ratios = []
    for kind in ("carve", "skid") * 6:
        pose = [np.array(a) for a in random_pose(rng, skis, kind)]
        for part, h in (("quat", 1e-3), ("vel", 2e-2), ("omega", 5e-2)):
            k = PARTS.index(part)
            d = tangent_direction(rng, pose, part)
            direction = [None] * 4
            direction[k] = d
            t = _outputs(model.tangent(*pose, *direction)[1])

            def central(step):
                p, m = [a.copy() for a in pose], [a.copy() for a in pose]
                p[k] += step * d
                m[k] -= step * d
                return (_outputs(model.evaluate(*p)) - _outputs(model.evaluate(*m))) / (2 * step)

            e1, e2, e4 = (np.abs(central(h / s) - t) for s in (1, 2, 4))
            # where the FD error is truncation (well above round-off) at all three steps
            big = (e4 > 1e-7 * np.abs(t).max()) & (e2 > 0)
            ratios.extend((e1[big] / e2[big]))
    ratios = np.array(ratios)
    print(f"\nerror ratio per halving of h: median {np.median(ratios):.3f} over {ratios.size} "
          "values")
    # (kinks crossed at the larger steps pull the median a little below 4)
    assert ratios.size > 500 and abs(np.median(ratios) - 4.0) < 0.3


def test_radial_quaternion_direction_changes_nothing(wc, xt):
    """The kernel normalises q: a direction along q itself has derivative 0 (to round-off)."""
    model = ContactModel([wc, xt], SNOW)
    pose = [np.array(a) for a in random_pose(np.random.default_rng(2), [wc, xt], "carve")]
    tangential = tangent_direction(np.random.default_rng(3), pose, "quat")
    _, along = model.tangent(*pose, dquat=pose[1])
    _, across = model.tangent(*pose, dquat=tangential)
    assert np.abs(_outputs(along)).max() <= 1e-9 * np.abs(_outputs(across)).max()


def test_tangent_is_linear_in_the_direction(wc):
    model = ContactModel([wc, wc], SNOW, law="hypoplastic")
    rng = np.random.default_rng(4)
    pose = [np.array(a) for a in random_pose(rng, [wc, wc], "skid")]
    d1 = [rng.normal(size=a.shape) for a in pose]
    d2 = [rng.normal(size=a.shape) for a in pose]
    _, (t1, t2, t12) = model.tangents(*pose, [d1, d2, [2 * a - 3 * b for a, b in zip(d1, d2)]])
    a, b = _outputs(t12), 2 * _outputs(t1) - 3 * _outputs(t2)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


@pytest.mark.parametrize("law, options", [("hypoplastic", {}),
                                          ("elastic", {"forms": ("centroid", "shear_mid"),
                                                       "snow_gradient": 0.5})])
def test_several_directions_at_once_equal_one_at_a_time(law, options):
    """skc_evaluate_tangents (blocks of 4 directions, a last single one alone) gives the numbers
    of skc_evaluate_tangent for every direction, bit for bit, and the primal of skc_evaluate."""
    skis = [load_ski("XT"), load_ski("WC")]
    model = ContactModel(skis, SNOW, law=law, **options)
    rng = np.random.default_rng(11)
    for kind, n_dir in (("carve", 1), ("skid", 3), ("deep", 4), ("flat", 6), ("carve", 9)):
        pose = [np.array(a) for a in random_pose(rng, skis, kind)]
        dirs = [[rng.normal(size=a.shape) for a in pose] for _ in range(n_dir)]
        res, many = model.tangents(*pose, dirs)
        ref = model.evaluate(*pose)
        for name in ("_seg", "_tot", "_sub"):
            np.testing.assert_array_equal(getattr(res, name), getattr(ref, name))
        for d, t in zip(dirs, many):
            _, one = model.tangent(*pose, *d)
            np.testing.assert_array_equal(t._seg, one._seg)
            np.testing.assert_array_equal(t._tot, one._tot)


def test_tangent_errors_are_statuses(wc):
    model = ContactModel([wc], SNOW)
    pose = [np.array(a) for a in carving_pose([wc])]
    bad = [a.copy() for a in pose]
    bad[2][0, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"seg\[3\].*velocity"):
        model.tangent(*bad, dpos=np.ones_like(pose[0]))
    # a tangent has no sub-segment detail; a negative n_dir; NULL directions
    res, der = model.new_result(), model.new_result()
    arrays = [np.ascontiguousarray(a) for a in pose]
    inp = ck.Inputs(*(a.ctypes.data for a in arrays))
    out = ck.Outputs(res._seg.ctypes.data, res._tot.ctypes.data, None)
    dout = ck.Outputs(der._seg.ctypes.data, der._tot.ctypes.data, der._sub.ctypes.data)
    err = ck.Error()
    args = (model._mem.ctypes.data, ctypes.byref(model._cpar), ctypes.byref(inp))
    assert ck.lib.skc_evaluate_tangent(*args, ctypes.byref(inp), ctypes.byref(out),
                                       ctypes.byref(dout), ctypes.byref(err)) == 10
    dout.sub = None
    assert ck.lib.skc_evaluate_tangent(*args, ctypes.byref(inp), ctypes.byref(out),
                                       ctypes.byref(dout), ctypes.byref(err)) == 0
    assert ck.lib.skc_evaluate_tangents(*args[:3], -1, None, ctypes.byref(out), None,
                                        ctypes.byref(err)) == 10
    assert ck.lib.skc_evaluate_tangent(*args, None, ctypes.byref(out), ctypes.byref(dout),
                                       ctypes.byref(err)) == 10
    assert ck.lib.skc_evaluate_tangents(*args, 0, None, ctypes.byref(out), None,
                                        ctypes.byref(err)) == 0     # the primal alone


# ------------------------------------------------------------- the velocity Jacobian (fast path)

# velocity Jacobian against the forward-mode statements, relative to the quantity's scale:
# round-off only, but of sums that cancel (along a segment the lever arms of omega change sign,
# and the friction's slope, ~ Fn / v_mu, is large: the sub-segments' terms are up to ~1e3 times
# their sum, ~1e4 with the shear at the penetrated width's centre), formed in another order by
# each: measured up to 1e-11 (omega_z, carving, the forms centroid + shear_mid), 1e-12 with the
# default forms; an error of the Jacobian would show at ~1e-3 or more
FAST_RTOL = 5e-11


@pytest.fixture(scope="module")
def forward_lib(tmp_path_factory):
    """The kernel built with SKC_TANGENT_VELOCITY: every direction, its velocity part too, goes
    whole through the forward-mode tangent statements (the reference of the velocity Jacobian,
    which the package's build takes for a direction's velocity part)."""
    import shutil
    import subprocess
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    lib = tmp_path_factory.mktemp("forward") / "libskc_forward.so"
    from fmu_src.native.build import KERNEL_FLAGS      # the package's flags (gcc_flags.txt)
    subprocess.run(["gcc", *KERNEL_FLAGS, "-DSKC_TANGENT_VELOCITY", "-shared", "-fPIC",
                    str(ck.CSRC / "ski_contact.c"), "-o", str(lib), "-lm"], check=True)
    return ck.load(lib)


def tangents_with(lib, model, pose, dirs):
    """``model.tangents`` through another build ``lib`` of the kernel: (result, [derivative])."""
    err = ck.Error()
    size = lib.skc_model_size(model.n_skis, model.n_sub)
    mem = np.zeros(-(-size // 8))
    skis = (ck.SkiGeometry * model.n_skis)(*(ck.ski_geometry(s) for s in model.skis))
    assert lib.skc_model_init(mem.ctypes.data, size, model.n_skis, model.n_sub, skis, None,
                              ctypes.byref(err)) == 0
    arrays = [np.ascontiguousarray(a, dtype=float) for a in pose]
    dirs = [[np.zeros_like(a) if d is None else np.ascontiguousarray(d, dtype=float)
             for a, d in zip(arrays, direction)] for direction in dirs]
    res = model.new_result()
    derivs = [model.new_result(detail=False) for _ in dirs]
    inp = ck.Inputs(*(a.ctypes.data for a in arrays))
    out = ck.Outputs(res._seg.ctypes.data, res._tot.ctypes.data, res._sub.ctypes.data)
    in_dot = (ck.Inputs * len(dirs))(*(ck.Inputs(*(a.ctypes.data for a in d)) for d in dirs))
    out_dot = (ck.Outputs * len(dirs))(*(ck.Outputs(r._seg.ctypes.data, r._tot.ctypes.data, None)
                                         for r in derivs))
    assert lib.skc_evaluate_tangents(mem.ctypes.data, ctypes.byref(model._cpar),
                                     ctypes.byref(inp), len(dirs), in_dot, ctypes.byref(out),
                                     out_dot, ctypes.byref(err)) == 0
    return res, derivs


def engine_directions(pose):
    """The engine's directions: unit v_x, v_y, v_z, omega_x, omega_y, omega_z of every segment
    at once, then unit p_z and the rotations about the S axes x, y, z of every segment
    (dquat = 0.5 (0, e_a) * q)."""
    pos, quat = pose[0], pose[1]
    dirs = []
    for part in (2, 3):
        for c in range(3):
            d = np.zeros_like(pos)
            d[..., c] = 1.0
            dirs.append([None, None, d, None] if part == 2 else [None, None, None, d])
    dz = np.zeros_like(pos)
    dz[..., 2] = 1.0
    dirs.append([dz, None, None, None])
    w, v = quat[..., :1], quat[..., 1:]
    for c in range(3):
        e = np.zeros(3)
        e[c] = 1.0
        dq = 0.5 * np.concatenate([-(v @ e)[..., None], w * e + np.cross(e, v)], axis=-1)
        dirs.append([None, dq, None, None])
    return dirs


@pytest.mark.slow
@pytest.mark.parametrize("law", ["elastic", "hypoplastic"])
@pytest.mark.parametrize("options", [{}, {"forms": ("centroid", "shear_mid")},
                                     {"snow_gradient": 0.5, "hardness_step": (-0.4, 30.0)},
                                     {"forms": ("shear_mid",), "snow_gradient": -0.9}],
                         ids=["defaults", "forms", "snow varying", "shear_mid, gradient"])
def test_velocity_jacobian_equals_the_forward_mode(forward_lib, law, options):
    """A direction's velocity part (vel, omega) is taken by the velocity Jacobian, computed once
    per ski from the primal's pass 2 (a direction without a pose part costs no tangent pass);
    the build with SKC_TANGENT_VELOCITY takes it through the forward-mode statements instead.
    Both give the same derivatives to round-off: the engine's directions (velocity-only ones,
    pose-only ones), random velocity-only ones and random mixed ones, one segment's, on every
    kind of pose; the primal outputs are those of skc_evaluate, bit for bit."""
    skis = [load_ski("WC"), load_ski("XT")]
    model = ContactModel(skis, SNOW, law=law, **options)
    rng = np.random.default_rng(31)
    worst = 0.0
    for kind in ("carve", "skid", "flat", "deep") * 3:
        pose = [np.array(a) for a in random_pose(rng, skis, kind)]
        dirs = engine_directions(pose)
        dirs += [[None, None, rng.normal(size=pose[2].shape), rng.normal(size=pose[3].shape)],
                 [tangent_direction(rng, pose, p) for p in PARTS]]
        one = [None, None, np.zeros_like(pose[2]), np.zeros_like(pose[3])]
        one[2][1, 4] = rng.normal(size=3)           # one segment's velocity part only
        dirs.append(one)
        res, fast = model.tangents(*pose, dirs)
        _, ref = tangents_with(forward_lib, model, pose, dirs)
        primal = model.evaluate(*pose)
        for name in ("_seg", "_tot", "_sub"):
            np.testing.assert_array_equal(getattr(res, name), getattr(primal, name))
        kinds = _kinds(model)
        for f, r in zip(fast, ref):
            a, b = _outputs(f), _outputs(r)
            for q in range(4):
                sel = kinds == q
                scale = max(np.abs(b[sel]).max(), 1e-300)
                worst = max(worst, float(np.abs(a[sel] - b[sel]).max() / scale))
    print(f"\nlargest difference, relative to the quantity's scale: {worst:.3g}")
    assert worst <= FAST_RTOL
