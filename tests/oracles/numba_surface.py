"""The running surface in numba (DESIGN.md 4.1): the oracle's copy of ski_fmu.surface.

``frames`` (rotations, input check, curve rows), ``curve_piece`` and ``surface_point`` are the
surface functions the contact kernel ran before its C port (ski_fmu/csrc/ski_kernel.inc is a
line-by-line port of them); numba_contact builds on them. ``running_surface`` is
ski_fmu.surface.running_surface through these kernels (tests/test_surface.py checks that the two
agree to the bit). Same names, fields (K_*) and units as ski_fmu/surface.py.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from ski_fmu._ckernel import (ERR_OMEGA, ERR_POS, ERR_QUANTITY, ERR_QUAT, ERR_QUAT_NORM, ERR_VEL,
                              QUAT_NORM_TOL)
from ski_fmu.ski import N_SEGMENTS
from ski_fmu.surface import (K_C0, K_C1, K_C2, K_C3, K_D1, K_D2, K_D3, K_DY, K_Y0, N_CURVE,
                             point_rows)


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
    """ski_fmu.surface.running_surface (the same arguments and results) through the kernels."""
    row, t = point_rows(ski, seg, x)
    out = np.empty((len(row), 9))
    err = np.zeros(3, dtype=np.int64)
    p = np.ascontiguousarray(np.asarray(pos, dtype=float).reshape(1, N_SEGMENTS, 3))
    q = np.ascontiguousarray(np.asarray(quat, dtype=float).reshape(1, N_SEGMENTS, 4))
    _surface_kernel(p, q, row, t, out, err)
    if err[0]:
        raise ValueError(f"{ski.name}.seg[{err[2]}]: {ERR_QUANTITY[int(err[0])]} is not valid")
    return out[:, 0:3], out[:, 3:6], out[:, 6:9]
