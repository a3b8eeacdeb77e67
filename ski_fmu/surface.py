"""The running surface of a segmented ski (DESIGN.md 4.1; paper section 2.2).

The centre line is a piecewise cubic Hermite (Bezier) curve through the centres P_i of the
segments' base rectangles, with tangents along the segments' x_s axes: G1 smooth. Piece f runs
from P_f to P_{f+1} (front to rear). The tangent magnitude chord / cos^2(theta/4) (theta the angle
between the end tangents) makes the cubic reproduce a circular arc to O(theta^6). In front of
seg[0] and behind the last segment the surface continues straight along that segment.
Cross lines are straight, of half width w/2 to each side, along the segments' y_s axes
interpolated linearly along the piece and made orthogonal to the tangent.

A point of segment i at segment-local x (x_s, + forward) maps to piece i-1 for x >= 0 and piece i
for x < 0, with the curve parameter proportional to the distance along the segments:
t = (l_f/2 + l_{f+1}/2 - x) / span on the front half, t = -x / span on the rear half.

Per pose, ``_frames`` turns each piece f into the power-basis coefficients of its cubic, once (row
``curve[f]``, fields K_*), so that a point costs a few multiply-adds and one division
(``_surface_points``):
    C(t) = c0 + t (c1 + t (c2 + t c3)),   T ~ -dC/dt = d1 + t (d2 + t d3),   Y ~ y0 + t dy.
Two further rows describe the straight extensions as degree-1 "pieces" in t = -x: row n-1 in
front of seg[0] and row n behind the last segment (n the number of segments).

The contact model's kernel evaluates this surface in C (ski_fmu/csrc/ski_kernel.inc: frames,
edges); ``running_surface`` here is the same arithmetic in numpy, the surface of a pose as a
library function (the numba oracle's copy, tests/oracles/numba_surface.py, gives the same numbers
to the bit).
"""
from __future__ import annotations

import numpy as np

from . import _ckernel as ck
from ._ckernel import QUAT_NORM_TOL
from .ski import N_SEGMENTS

# fields of a row of ``curve`` (3 coordinates in S each): the centre-line cubic C(t) = sum c_j t^j,
# the coefficients d_j of T = -dC/dt (not normalised; the curve runs rearward, so -d/dt points
# forward) and the cross direction before orthogonalisation, y0 + t dy (linear in t)
K_C0, K_C1, K_C2, K_C3, K_D1, K_D2, K_D3, K_Y0, K_DY = 0, 3, 6, 9, 12, 15, 18, 21, 24
N_CURVE = 27


def point_layout(lengths, seg, x):
    """Row of ``curve`` (curve piece 0..n-2, or n-1 / n: the straight front / rear extension)
    and parameter t for points of segment ``seg`` at segment-local x (arrays of equal shape);
    ``lengths`` the ski's n segment lengths."""
    l = np.asarray(lengths, dtype=float)
    seg = np.asarray(seg, dtype=np.int64)
    x = np.asarray(x, dtype=float)
    n = len(l)
    row = np.where(seg == 0, n - 1, n)          # the straight extensions, parameter t = -x
    t = -x
    front = (x >= 0.0) & (seg > 0)
    rear = (x < 0.0) & (seg < n - 1)
    sf = seg[front]
    span = 0.5 * (l[sf - 1] + l[sf])
    row[front] = sf - 1
    t[front] = (span - x[front]) / span
    sr = seg[rear]
    span = 0.5 * (l[sr] + l[sr + 1])
    row[rear] = sr
    t[rear] = -x[rear] / span
    return row, t


def point_rows(ski, seg, x):
    """``point_layout`` of the points at segment-local x (m) of segments ``seg`` of ``ski``
    (broadcast against each other, flattened): their rows of ``curve`` and parameters t."""
    seg, x = np.broadcast_arrays(np.atleast_1d(np.asarray(seg, dtype=np.int64)),
                                 np.atleast_1d(np.asarray(x, dtype=float)))
    return point_layout(ski.length, seg.ravel().copy(), x.ravel().copy())


def _frames(pos, quat):
    """Rotation matrices R (n, 3, 3; columns x_s, y_s, z_s in S) of one ski's segments and its
    running-surface rows ``curve`` (n + 1, N_CURVE; fields K_*, see the module docstring), or
    the input check's (code, segment) of the first invalid segment: a non-finite value or a
    quaternion far from unit length (slightly off ones are normalised). The operations of the C
    kernel's ``frames``, in its order (the same numbers)."""
    n = pos.shape[0]
    qw, qx, qy, qz = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    bad = np.column_stack([~np.isfinite(pos).all(axis=1), ~np.isfinite(quat).all(axis=1),
                           ~(np.abs(nq - 1.0) <= QUAT_NORM_TOL)])
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        return None, (ck.ERR_POS, ck.ERR_QUAT, ck.ERR_QUAT_NORM)[int(np.argmax(bad[i]))], i
    qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[:, 1, 0] = 2 * (qx * qy + qw * qz)
    R[:, 2, 0] = 2 * (qx * qz - qw * qy)
    R[:, 0, 1] = 2 * (qx * qy - qw * qz)
    R[:, 1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[:, 2, 1] = 2 * (qy * qz + qw * qx)
    R[:, 0, 2] = 2 * (qx * qz + qw * qy)
    R[:, 1, 2] = 2 * (qy * qz - qw * qx)
    R[:, 2, 2] = 1 - 2 * (qx * qx + qy * qy)
    x, y = R[:, :, 0], R[:, :, 1]
    d = pos[1:] - pos[:-1]
    chord = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    cth = x[:-1, 0] * x[1:, 0] + x[:-1, 1] * x[1:, 1] + x[:-1, 2] * x[1:, 2]
    cth = np.minimum(1.0, np.maximum(-1.0, cth))
    m = (chord / (0.5 * (1.0 + np.sqrt(0.5 * (1.0 + cth)))))[:, None]    # chord / cos^2(theta/4)
    # Hermite data: P0 = P_f, P1 = P_f+1, end tangents M0 = -m x_s[f], M1 = -m x_s[f+1] (the
    # curve runs rearward); power basis: c0 = P0, c1 = M0, c2 = 3 (P1 - P0) - 2 M0 - M1,
    # c3 = -2 (P1 - P0) + M0 + M1
    m0 = -m * x[:-1]
    m1 = -m * x[1:]
    c2 = 3.0 * d - 2.0 * m0 - m1
    c3 = -2.0 * d + m0 + m1
    curve = np.zeros((n + 1, N_CURVE))
    for k, v in ((K_C0, pos[:-1]), (K_C1, m0), (K_C2, c2), (K_C3, c3), (K_D1, -m0),
                 (K_D2, -2.0 * c2), (K_D3, -3.0 * c3), (K_Y0, y[:-1]), (K_DY, y[1:] - y[:-1])):
        curve[:n - 1, k:k + 3] = v
    for row, i in ((n - 1, 0), (n, n - 1)):             # straight: C = P_i - t x_s, t = -x
        curve[row, K_C0:K_C0 + 3] = pos[i]
        curve[row, K_C1:K_C1 + 3] = -x[i]
        curve[row, K_D1:K_D1 + 3] = x[i]
        curve[row, K_Y0:K_Y0 + 3] = y[i]
    return curve, 0, 0


def _surface_points(curve, row, t):
    """Centre-line points C, unit forward tangents T and unit cross directions Y (orthogonal to
    T, towards the segments' +y_s), (n, 9), at parameters t of rows ``row`` of ``curve``."""
    t = t[:, None]
    c = curve[row]
    f = lambda k: c[:, k:k + 3]                          # noqa: E731  (x, y, z of field k)
    C = f(K_C0) + t * (f(K_C1) + t * (f(K_C2) + t * f(K_C3)))
    T = f(K_D1) + t * (f(K_D2) + t * f(K_D3))
    Y = f(K_Y0) + t * f(K_DY)
    # orthonormalise with one division: |T|^2 Y - (Y.T) T is orthogonal to T (Gram-Schmidt
    # without normalising T first, so that both square roots can be taken side by side)
    Tx, Ty, Tz = T[:, 0:1], T[:, 1:2], T[:, 2:3]
    a = Tx * Tx + Ty * Ty + Tz * Tz
    yt = Y[:, 0:1] * Tx + Y[:, 1:2] * Ty + Y[:, 2:3] * Tz
    Y = a * Y - yt * T
    sa = np.sqrt(a)
    sy = np.sqrt(Y[:, 0:1] * Y[:, 0:1] + Y[:, 1:2] * Y[:, 1:2] + Y[:, 2:3] * Y[:, 2:3])
    r = 1.0 / (sa * sy)
    return np.hstack([C, T * (sy * r), Y * (sa * r)])


def running_surface(ski, pos, quat, seg, x):
    """Evaluate the running surface of one ski (pose ``pos`` (19, 3), ``quat`` (19, 4)) at
    segment-local positions ``x`` (m) of segments ``seg``.

    Returns (C, T, Y), each (n, 3): centre-line points, unit forward tangents and unit cross
    directions (towards the ski's left) in S."""
    row, t = point_rows(ski, seg, x)
    p = np.asarray(pos, dtype=float).reshape(N_SEGMENTS, 3)
    q = np.asarray(quat, dtype=float).reshape(N_SEGMENTS, 4)
    curve, code, i = _frames(p, q)
    if curve is None:
        raise ValueError(f"{ski.name}.seg[{i}]: {ck.ERR_QUANTITY[code]} is not valid")
    out = _surface_points(curve, row, t)
    return out[:, 0:3], out[:, 3:6], out[:, 6:9]
