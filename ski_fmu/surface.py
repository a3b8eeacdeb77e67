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

Per pose, ``frames`` turns each piece f into the power-basis coefficients of its cubic, once (row
``curve[f]``, fields K_*), so that a point costs a few multiply-adds and one division
(``curve_piece``, then ``surface_point`` for each point on the piece):
    C(t) = c0 + t (c1 + t (c2 + t c3)),   T ~ -dC/dt = d1 + t (d2 + t d3),   Y ~ y0 + t dy.
Two further rows describe the straight extensions as degree-1 "pieces" in t = -x: row n-1 in
front of seg[0] and row n behind the last segment (n the number of segments).

The contact model's kernel has its own C copy of this surface (ski_fmu/csrc/ski_kernel.inc:
frames, edges); the numba functions here serve ``running_surface`` and the numba oracle
(ski_fmu/_numba_oracle.py) the C kernel is tested against.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .ski import N_SEGMENTS

QUAT_NORM_TOL = 1e-2     # |q| may differ from 1 by this much and is normalised; more is an error

# error codes of the kernels' input checks
ERR_POS, ERR_QUAT, ERR_QUAT_NORM, ERR_VEL, ERR_OMEGA = 1, 2, 3, 4, 5
ERR_QUANTITY = {ERR_POS: "position (pos)", ERR_QUAT: "quaternion (quat)",
                ERR_QUAT_NORM: "quaternion (quat)", ERR_VEL: "velocity (vel)",
                ERR_OMEGA: "angular velocity (omega)"}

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


@numba.njit(cache=True, error_model="numpy")
def frames(pos, quat, vel, omega, s, R, curve, err):
    """Rotation matrices R[i] (columns x_s, y_s, z_s in S) of ski s and its running-surface rows
    curve[f] (fields K_*, see the module docstring); checks the inputs, sets err = (code, ski,
    segment) and returns False on a non-finite value or a quaternion far from unit length
    (slightly off ones are normalised)."""
    n_seg = pos.shape[1]
    for i in range(n_seg):
        for c in range(3):
            if not math.isfinite(pos[s, i, c]):
                err[0], err[1], err[2] = ERR_POS, s, i
                return False
            if not math.isfinite(vel[s, i, c]):
                err[0], err[1], err[2] = ERR_VEL, s, i
                return False
            if not math.isfinite(omega[s, i, c]):
                err[0], err[1], err[2] = ERR_OMEGA, s, i
                return False
        qw, qx, qy, qz = quat[s, i, 0], quat[s, i, 1], quat[s, i, 2], quat[s, i, 3]
        if not (math.isfinite(qw) and math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz)):
            err[0], err[1], err[2] = ERR_QUAT, s, i
            return False
        nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if abs(nq - 1.0) > QUAT_NORM_TOL:
            err[0], err[1], err[2] = ERR_QUAT_NORM, s, i
            return False
        qw /= nq
        qx /= nq
        qy /= nq
        qz /= nq
        R[i, 0, 0] = 1 - 2 * (qy * qy + qz * qz)
        R[i, 1, 0] = 2 * (qx * qy + qw * qz)
        R[i, 2, 0] = 2 * (qx * qz - qw * qy)
        R[i, 0, 1] = 2 * (qx * qy - qw * qz)
        R[i, 1, 1] = 1 - 2 * (qx * qx + qz * qz)
        R[i, 2, 1] = 2 * (qy * qz + qw * qx)
        R[i, 0, 2] = 2 * (qx * qz + qw * qy)
        R[i, 1, 2] = 2 * (qy * qz - qw * qx)
        R[i, 2, 2] = 1 - 2 * (qx * qx + qy * qy)
    for f in range(n_seg - 1):
        dx = pos[s, f + 1, 0] - pos[s, f, 0]
        dy = pos[s, f + 1, 1] - pos[s, f, 1]
        dz = pos[s, f + 1, 2] - pos[s, f, 2]
        chord = math.sqrt(dx * dx + dy * dy + dz * dz)
        cth = R[f, 0, 0] * R[f + 1, 0, 0] + R[f, 1, 0] * R[f + 1, 1, 0] + R[f, 2, 0] * R[f + 1, 2, 0]
        cth = min(1.0, max(-1.0, cth))
        m = chord / (0.5 * (1.0 + math.sqrt(0.5 * (1.0 + cth))))     # chord / cos^2(theta/4)
        for c in range(3):
            # Hermite data: P0 = P_f, P1 = P_f+1, end tangents M0 = -m x_s[f], M1 = -m x_s[f+1]
            # (the curve runs rearward); power basis: c0 = P0, c1 = M0,
            # c2 = 3 (P1 - P0) - 2 M0 - M1, c3 = -2 (P1 - P0) + M0 + M1
            d = pos[s, f + 1, c] - pos[s, f, c]
            m0 = -m * R[f, c, 0]
            m1 = -m * R[f + 1, c, 0]
            c2 = 3.0 * d - 2.0 * m0 - m1
            c3 = -2.0 * d + m0 + m1
            curve[f, K_C0 + c] = pos[s, f, c]
            curve[f, K_C1 + c] = m0
            curve[f, K_C2 + c] = c2
            curve[f, K_C3 + c] = c3
            curve[f, K_D1 + c] = -m0
            curve[f, K_D2 + c] = -2.0 * c2
            curve[f, K_D3 + c] = -3.0 * c3
            curve[f, K_Y0 + c] = R[f, c, 1]
            curve[f, K_DY + c] = R[f + 1, c, 1] - R[f, c, 1]
    for row, i in ((n_seg - 1, 0), (n_seg, n_seg - 1)):     # straight: C = P_i - t x_s, t = -x
        for c in range(3):
            curve[row, K_C0 + c] = pos[s, i, c]
            curve[row, K_C1 + c] = -R[i, c, 0]
            curve[row, K_D1 + c] = R[i, c, 0]
            curve[row, K_Y0 + c] = R[i, c, 1]
            for j in (K_C2, K_C3, K_D2, K_D3, K_DY):
                curve[row, j + c] = 0.0
    return True


@numba.njit(cache=True, inline="always", error_model="numpy")
def _xyz(curve, f, k):
    """Fields k, k+1, k+2 (x, y, z) of row f."""
    return curve[f, k], curve[f, k + 1], curve[f, k + 2]


@numba.njit(cache=True, inline="always", error_model="numpy")
def curve_piece(curve, f):
    """Row f of ``curve`` as values, (c0, c1, c2, c3, d1, d2, d3, y0, dy), each an (x, y, z) tuple:
    loaded once for all points on the piece (the loop over them then reads no curve memory,
    which lets LLVM vectorise it)."""
    return (_xyz(curve, f, K_C0), _xyz(curve, f, K_C1), _xyz(curve, f, K_C2), _xyz(curve, f, K_C3),
            _xyz(curve, f, K_D1), _xyz(curve, f, K_D2), _xyz(curve, f, K_D3),
            _xyz(curve, f, K_Y0), _xyz(curve, f, K_DY))


@numba.njit(cache=True, inline="always", error_model="numpy")
def surface_point(piece, t):
    """Centre-line point C, unit forward tangent T and unit cross direction Y (orthogonal to T,
    towards the segment's +y_s) at parameter t of a ``curve_piece``."""
    c0, c1, c2, c3, d1, d2, d3, y0, dy = piece
    cx = c0[0] + t * (c1[0] + t * (c2[0] + t * c3[0]))
    cy = c0[1] + t * (c1[1] + t * (c2[1] + t * c3[1]))
    cz = c0[2] + t * (c1[2] + t * (c2[2] + t * c3[2]))
    Tx = d1[0] + t * (d2[0] + t * d3[0])
    Ty = d1[1] + t * (d2[1] + t * d3[1])
    Tz = d1[2] + t * (d2[2] + t * d3[2])
    Yx = y0[0] + t * dy[0]
    Yy = y0[1] + t * dy[1]
    Yz = y0[2] + t * dy[2]
    # orthonormalise with one division: |T|^2 Y - (Y.T) T is orthogonal to T (Gram-Schmidt
    # without normalising T first, so that both square roots can be taken side by side)
    a = Tx * Tx + Ty * Ty + Tz * Tz
    yt = Yx * Tx + Yy * Ty + Yz * Tz
    Yx = a * Yx - yt * Tx
    Yy = a * Yy - yt * Ty
    Yz = a * Yz - yt * Tz
    sa = math.sqrt(a)
    sy = math.sqrt(Yx * Yx + Yy * Yy + Yz * Yz)
    r = 1.0 / (sa * sy)
    inv_T = sy * r
    inv_Y = sa * r
    return cx, cy, cz, Tx * inv_T, Ty * inv_T, Tz * inv_T, Yx * inv_Y, Yy * inv_Y, Yz * inv_Y


@numba.njit(cache=True, error_model="numpy")
def _surface_kernel(pos, quat, row, t, out, err):
    n_seg = pos.shape[1]
    R = np.empty((n_seg, 3, 3))
    curve = np.empty((n_seg + 1, N_CURVE))
    zero = np.zeros_like(pos)
    if not frames(pos, quat, zero, zero, 0, R, curve, err):
        return
    for j in range(row.shape[0]):
        r = surface_point(curve_piece(curve, row[j]), t[j])
        for c in range(9):
            out[j, c] = r[c]


def running_surface(ski, pos, quat, seg, x):
    """Evaluate the running surface of one ski (pose ``pos`` (19, 3), ``quat`` (19, 4)) at
    segment-local positions ``x`` (m) of segments ``seg``.

    Returns (C, T, Y), each (n, 3): centre-line points, unit forward tangents and unit cross
    directions (towards the ski's left) in S."""
    seg = np.atleast_1d(np.asarray(seg, dtype=np.int64))
    x = np.atleast_1d(np.asarray(x, dtype=float))
    seg, x = np.broadcast_arrays(seg, x)
    seg, x = seg.ravel().copy(), x.ravel().copy()
    row, t = point_layout(ski.length, seg, x)
    out = np.empty((len(seg), 9))
    err = np.zeros(3, dtype=np.int64)
    p = np.ascontiguousarray(np.asarray(pos, dtype=float).reshape(1, N_SEGMENTS, 3))
    q = np.ascontiguousarray(np.asarray(quat, dtype=float).reshape(1, N_SEGMENTS, 4))
    _surface_kernel(p, q, row, t, out, err)
    if err[0]:
        raise ValueError(f"{ski.name}.seg[{err[2]}]: {ERR_QUANTITY[int(err[0])]} is not valid")
    return out[:, 0:3], out[:, 3:6], out[:, 6:9]
