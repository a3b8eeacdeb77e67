"""The sledge model's segment I/O in numba: the oracle of ski_fmu.sledge's numpy versions.

``export_kernel`` and ``apply_kernel`` are the helpers ``SledgeModel.segment_state`` and
``apply_forces`` ran before they became numpy (vectorised over the bodies, the same operations
in the same order); tests/test_sledge_mbs.py checks that the two give the same numbers to the bit
on engine states.
"""
from __future__ import annotations

import numba


@numba.njit(cache=True)
def export_kernel(xpos, xquat, cvel, subtree_com, body, root, pos, quat, vel, omega):
    """Segment poses and velocities in S: cvel is (angular, linear) at the root's subtree CoM."""
    for k in range(body.shape[0]):
        b = body[k]
        r = root[k]
        wx, wy, wz = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        rx = xpos[b, 0] - subtree_com[r, 0]
        ry = xpos[b, 1] - subtree_com[r, 1]
        rz = xpos[b, 2] - subtree_com[r, 2]
        for c in range(3):
            pos[k, c] = xpos[b, c]
        for c in range(4):
            quat[k, c] = xquat[b, c]
        vel[k, 0] = cvel[b, 3] + wy * rz - wz * ry
        vel[k, 1] = cvel[b, 4] + wz * rx - wx * rz
        vel[k, 2] = cvel[b, 5] + wx * ry - wy * rx
        omega[k, 0] = wx
        omega[k, 1] = wy
        omega[k, 2] = wz


@numba.njit(cache=True)
def apply_kernel(force, torque, body, xpos, xipos, xfrc):
    """xfrc_applied acts at the body CoM: tau_com = tau_o + (o - com) x F."""
    for k in range(body.shape[0]):
        b = body[k]
        fx, fy, fz = force[k, 0], force[k, 1], force[k, 2]
        dx = xpos[b, 0] - xipos[b, 0]
        dy = xpos[b, 1] - xipos[b, 1]
        dz = xpos[b, 2] - xipos[b, 2]
        xfrc[b, 0] = fx
        xfrc[b, 1] = fy
        xfrc[b, 2] = fz
        xfrc[b, 3] = torque[k, 0] + dy * fz - dz * fy
        xfrc[b, 4] = torque[k, 1] + dz * fx - dx * fz
        xfrc[b, 5] = torque[k, 2] + dx * fy - dy * fx
