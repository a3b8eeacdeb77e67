"""Frames, quaternions and ready-made ski poses in the slope frame S (DESIGN.md section 2).

Quaternions are (w, x, y, z), segment-to-S. Segment frame: x_s forward along the ski, y_s to
the ski's left, z_s up out of the base; origin at the centre of the base rectangle.
"""
from __future__ import annotations

import math

import numpy as np

from .ski import Ski


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) (w, x, y, z); normalises."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z, w >= 0) from rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for n, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
        else:
            s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
        q = np.array(q)
        out[n] = q if q[0] >= 0 else -q
    return (out / np.linalg.norm(out, axis=1, keepdims=True)).reshape(R.shape[:-2] + (4,))


def heading_direction(psi) -> np.ndarray:
    """Unit direction (sin psi, cos psi, 0) of heading psi (rad) from +y towards +x."""
    return np.array([math.sin(psi), math.cos(psi), 0.0])


def edged_frame(tangent, edge_angle) -> np.ndarray:
    """Segment frame (columns x_s, y_s, z_s) with x_s along the horizontal ``tangent`` and the
    ski rolled by ``edge_angle`` (rad) onto its left (+y_s) edge, the edge that cuts when the
    turn centre is on the ski's left."""
    x = np.asarray(tangent, dtype=float)
    x = x / np.linalg.norm(x)
    y0 = np.cross([0.0, 0.0, 1.0], x)
    y0 /= np.linalg.norm(y0)
    y = math.cos(edge_angle) * y0 - math.sin(edge_angle) * np.array([0.0, 0.0, 1.0])
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def straight_pose(ski: Ski, edge_depth: float, edge_angle: float, heading: float = 0.0,
                  origin=(0.0, 0.0)):
    """A straight, rigid ski on its left edge at uniform edge depth.

    ``origin`` is the plan position of seg[10] (the reference segment); the shovel is in front
    along heading ``heading`` (rad). The shovel lies in the base plane here (no rise).
    Returns pos (19, 3), quat (19, 4)."""
    d = heading_direction(heading)
    R = edged_frame(d, edge_angle)
    centres = ski.segment_front_x + 0.5 * ski.length
    along = centres[10] - centres                     # + towards the shovel
    pos = np.zeros((len(centres), 3))
    pos[:, :2] = np.asarray(origin, dtype=float)[None, :] + along[:, None] * d[None, :2]
    half_w = 0.25 * (ski.width_front + ski.width_rear)
    # the lower (left) edge at depth e: centre height = (w/2) sin(beta) - e
    pos[:, 2] = half_w * math.sin(edge_angle) - edge_depth
    quat = np.repeat(matrix_to_quat(R)[None, :], len(centres), axis=0)
    return pos, quat


def arc_pose(ski: Ski, radius: float, edge_angle: float = 0.0, z: float = 0.0, centre=(0.0, 0.0),
             phase: float = 0.0):
    """Segment centres on a horizontal circle of ``radius`` about ``centre`` (turning left),
    each segment tangent to it, rolled by ``edge_angle``; ``phase`` places seg[10]."""
    centres = ski.segment_front_x + 0.5 * ski.length
    ang = phase + (centres[10] - centres) / radius     # forward = counter-clockwise
    pos = np.empty((len(centres), 3))
    pos[:, 0] = centre[0] + radius * np.cos(ang)
    pos[:, 1] = centre[1] + radius * np.sin(ang)
    pos[:, 2] = z
    quat = np.empty((len(centres), 4))
    for i, a in enumerate(ang):
        quat[i] = matrix_to_quat(edged_frame((-math.sin(a), math.cos(a), 0.0), edge_angle))
    return pos, quat
