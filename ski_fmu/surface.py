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


def point_layout(lengths, seg, x):
    """Curve piece (-1: straight extension) and parameter t for points of segment ``seg`` at
    segment-local x (arrays of equal shape); ``lengths`` the ski's segment lengths."""
    l = np.asarray(lengths, dtype=float)
    seg = np.asarray(seg, dtype=np.int64)
    x = np.asarray(x, dtype=float)
    n = len(l)
    piece = np.full(seg.shape, -1, dtype=np.int64)
    t = np.zeros(seg.shape)
    front = (x >= 0.0) & (seg > 0)
    rear = (x < 0.0) & (seg < n - 1)
    sf = seg[front]
    span = 0.5 * (l[sf - 1] + l[sf])
    piece[front] = sf - 1
    t[front] = (span - x[front]) / span
    sr = seg[rear]
    span = 0.5 * (l[sr] + l[sr + 1])
    piece[rear] = sr
    t[rear] = -x[rear] / span
    return piece, t


@numba.njit(cache=True, error_model="numpy")
def frames(pos, quat, vel, omega, s, R, mag, err):
    """Rotation matrices R[i] (columns x_s, y_s, z_s in S) of ski s and the Hermite tangent
    magnitudes mag[f]; checks the inputs, sets err = (code, ski, segment) and returns False
    on a non-finite value or a quaternion far from unit length (slightly off ones are normalised)."""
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
        mag[f] = chord / (0.5 * (1.0 + math.sqrt(0.5 * (1.0 + cth))))   # chord / cos^2(theta/4)
    return True


@numba.njit(cache=True, inline="always", error_model="numpy")
def surface_point(pos, R, mag, s, i, f, t, x):
    """Centre-line point C, unit forward tangent T and unit cross direction Y (orthogonal to T,
    towards the segment's +y_s) of segment i's point at local x (piece f, parameter t)."""
    if f < 0:
        cx = pos[s, i, 0] + x * R[i, 0, 0]
        cy = pos[s, i, 1] + x * R[i, 1, 0]
        cz = pos[s, i, 2] + x * R[i, 2, 0]
        Tx, Ty, Tz = R[i, 0, 0], R[i, 1, 0], R[i, 2, 0]
        Yx, Yy, Yz = R[i, 0, 1], R[i, 1, 1], R[i, 2, 1]
    else:
        t2 = t * t
        t3 = t2 * t
        m = mag[f]
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = -(t3 - 2 * t2 + t) * m          # the curve runs rearward: end tangents are -x_s
        h01 = -2 * t3 + 3 * t2
        h11 = -(t3 - t2) * m
        d00 = 6 * t2 - 6 * t
        d10 = -(3 * t2 - 4 * t + 1) * m
        d01 = -6 * t2 + 6 * t
        d11 = -(3 * t2 - 2 * t) * m
        cx = h00 * pos[s, f, 0] + h10 * R[f, 0, 0] + h01 * pos[s, f + 1, 0] + h11 * R[f + 1, 0, 0]
        cy = h00 * pos[s, f, 1] + h10 * R[f, 1, 0] + h01 * pos[s, f + 1, 1] + h11 * R[f + 1, 1, 0]
        cz = h00 * pos[s, f, 2] + h10 * R[f, 2, 0] + h01 * pos[s, f + 1, 2] + h11 * R[f + 1, 2, 0]
        Tx = -(d00 * pos[s, f, 0] + d10 * R[f, 0, 0] + d01 * pos[s, f + 1, 0] + d11 * R[f + 1, 0, 0])
        Ty = -(d00 * pos[s, f, 1] + d10 * R[f, 1, 0] + d01 * pos[s, f + 1, 1] + d11 * R[f + 1, 1, 0])
        Tz = -(d00 * pos[s, f, 2] + d10 * R[f, 2, 0] + d01 * pos[s, f + 1, 2] + d11 * R[f + 1, 2, 0])
        inv = 1.0 / math.sqrt(Tx * Tx + Ty * Ty + Tz * Tz)
        Tx *= inv
        Ty *= inv
        Tz *= inv
        Yx = (1.0 - t) * R[f, 0, 1] + t * R[f + 1, 0, 1]
        Yy = (1.0 - t) * R[f, 1, 1] + t * R[f + 1, 1, 1]
        Yz = (1.0 - t) * R[f, 2, 1] + t * R[f + 1, 2, 1]
    yt = Yx * Tx + Yy * Ty + Yz * Tz
    Yx -= yt * Tx
    Yy -= yt * Ty
    Yz -= yt * Tz
    inv = 1.0 / math.sqrt(Yx * Yx + Yy * Yy + Yz * Yz)
    return cx, cy, cz, Tx, Ty, Tz, Yx * inv, Yy * inv, Yz * inv


@numba.njit(cache=True, error_model="numpy")
def _surface_kernel(pos, quat, seg, piece, t, x, out, err):
    n_seg = pos.shape[1]
    R = np.empty((n_seg, 3, 3))
    mag = np.empty(n_seg)
    zero = np.zeros_like(pos)
    if not frames(pos, quat, zero, zero, 0, R, mag, err):
        return
    for j in range(seg.shape[0]):
        r = surface_point(pos, R, mag, 0, seg[j], piece[j], t[j], x[j])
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
    piece, t = point_layout(ski.length, seg, x)
    out = np.empty((len(seg), 9))
    err = np.zeros(3, dtype=np.int64)
    p = np.ascontiguousarray(np.asarray(pos, dtype=float).reshape(1, N_SEGMENTS, 3))
    q = np.ascontiguousarray(np.asarray(quat, dtype=float).reshape(1, N_SEGMENTS, 4))
    _surface_kernel(p, q, seg, piece, t, x, out, err)
    if err[0]:
        raise ValueError(f"{ski.name}.seg[{err[2]}]: {ERR_QUANTITY[int(err[0])]} is not valid")
    return out[:, 0:3], out[:, 3:6], out[:, 6:9]
