"""Running surface (DESIGN 4.1): G1 continuity, straight lines, circular arcs."""
import math
import re

import numpy as np
import pytest

from ski_fmu.geometry import arc_pose, edged_frame, matrix_to_quat, quat_to_matrix, straight_pose
from ski_fmu.surface import running_surface


def bent_pose(ski, seed=0):
    """A generally bent and twisted ski: random joint angles of a few degrees."""
    rng = np.random.default_rng(seed)
    n = len(ski.length)
    pos = np.zeros((n, 3))
    quat = np.zeros((n, 4))
    R = edged_frame((0.3, 1.0, 0.0), math.radians(30))
    p = np.array([0.1, -0.2, 0.01])
    for i in range(n):
        if i:
            # move to the joint (rear end of seg i-1), rotate, move on to the centre of seg i
            p = p - R[:, 0] * ski.length[i - 1] / 2
            a, b = rng.normal(0, math.radians(3), 2)
            Ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
            Rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
            R = R @ Ry @ Rx
            p = p - R[:, 0] * ski.length[i] / 2
        pos[i] = p
        quat[i] = matrix_to_quat(R)
    return pos, quat


def test_position_and_tangent_continuous_at_segment_centres(wc):
    pos, quat = bent_pose(wc)
    eps = 1e-9
    segs = np.arange(19)
    C0, T0, _ = running_surface(wc, pos, quat, segs, np.full(19, eps))
    C1, T1, _ = running_surface(wc, pos, quat, segs, np.full(19, -eps))
    np.testing.assert_allclose(C0, pos, atol=1e-8)           # passes through the centres
    np.testing.assert_allclose(C1, pos, atol=1e-8)
    X = quat_to_matrix(quat)[:, :, 0]
    np.testing.assert_allclose(T0, X, atol=1e-7)             # tangent = segment x_s (G1)
    np.testing.assert_allclose(T1, X, atol=1e-7)
    # across a joint the rear end of seg i and the front end of seg i+1 are one point
    Ca, Ta, _ = running_surface(wc, pos, quat, segs[:-1], -wc.length[:-1] / 2)
    Cb, Tb, _ = running_surface(wc, pos, quat, segs[1:], wc.length[1:] / 2)
    np.testing.assert_allclose(Ca, Cb, atol=1e-12)
    np.testing.assert_allclose(Ta, Tb, atol=1e-12)


def test_straight_for_collinear_segments(straight_ski):
    ski = straight_ski
    pos, quat = straight_pose(ski, 0.005, math.radians(35), heading=math.radians(40))
    segs = np.repeat(np.arange(19), 7)
    x = np.tile(np.linspace(-0.5, 0.5, 7), 19) * np.repeat(ski.length, 7)
    C, T, Y = running_surface(ski, pos, quat, segs, x)
    d = np.array([math.sin(math.radians(40)), math.cos(math.radians(40)), 0.0])
    # the points are the segment centres moved along the common axis by exactly x
    np.testing.assert_allclose(C, pos[segs] + x[:, None] * d, atol=1e-12)
    np.testing.assert_allclose(T, np.broadcast_to(d, T.shape), atol=1e-12)
    assert np.allclose(Y @ d, 0.0, atol=1e-12)


@pytest.mark.parametrize("radius", [0.8, 3.0, 12.5 * math.cos(math.radians(35)), 32.0])
def test_arc_segments_give_points_on_the_arc(wc, radius):
    pos, quat = arc_pose(wc, radius, edge_angle=math.radians(35), z=-0.01, centre=(-radius, 0.0))
    segs = np.repeat(np.arange(19), 11)
    x = np.tile(np.linspace(-0.5, 0.5, 11), 19) * np.repeat(wc.length, 11)
    inner = (segs > 0) & (segs < 18) | ((segs == 0) & (x < 0)) | ((segs == 18) & (x > 0))
    C, T, _ = running_surface(wc, pos, quat, segs[inner], x[inner])
    r = np.hypot(C[:, 0] + radius, C[:, 1])
    assert np.max(np.abs(r - radius)) < 1e-4                 # within 0.1 mm (DESIGN acceptance)
    np.testing.assert_allclose(C[:, 2], -0.01, atol=1e-12)
    # tangents are perpendicular to the radius
    radial = np.column_stack([C[:, 0] + radius, C[:, 1]]) / r[:, None]
    assert np.max(np.abs(np.sum(radial * T[:, :2], axis=1))) < 1e-4


def test_running_surface_is_the_numba_oracles_to_the_bit(wc):
    """The numpy running surface gives the numbers of the numba surface kernels it replaced
    (tests/oracles/numba_surface.py, the contact oracle's) to the bit, and the same errors."""
    from oracles import numba_surface
    pos, quat = bent_pose(wc, seed=3)
    quat[4] *= 1.004                                         # slightly off unit length: normalised
    segs = np.repeat(np.arange(19), 9)
    x = np.tile(np.linspace(-0.6, 0.6, 9), 19) * np.repeat(wc.length, 9)
    for got, ref in zip(running_surface(wc, pos, quat, segs, x),
                        numba_surface.running_surface(wc, pos, quat, segs, x)):
        assert np.array_equal(got, ref) and got.tobytes() == ref.tobytes()
    for bad in ("pos", "quat", "norm"):
        p, q = pos.copy(), quat.copy()
        if bad == "pos":
            p[7, 1] = np.nan
            q[9, 0] = np.inf                                 # the first bad segment is named
        elif bad == "quat":
            q[5, 2] = np.inf
        else:
            q[11] *= 1.02
        with pytest.raises(ValueError) as ref:
            numba_surface.running_surface(wc, p, q, segs, x)
        with pytest.raises(ValueError, match=f"^{re.escape(str(ref.value))}$"):
            running_surface(wc, p, q, segs, x)
