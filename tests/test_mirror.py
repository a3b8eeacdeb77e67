"""The contact is mirror-symmetric: a pose mirrored in the plane x = 0 of S (across the slope)
gets the mirrored loads. Positions and velocities mirror as vectors (p -> M p), angular
velocities and torques as pseudovectors (w -> -M w), a segment's frame R -> M R N (forward and
up mirrored, the left axis y_s of the mirrored ski the mirror of the right one), M = diag(-1, 1,
1), N = diag(1, -1, 1); the ski is symmetric in y_s. Found to hold to 1e-14 of the loads on
edged poses. The one exception is a base exactly flat (sin beta = 0): there the lower edge is a
tie that the kernel breaks towards +y_s in both poses, and the shear of Eq. 6 takes that edge's
tangent, sidecut slope included (measured: up to 2 % of the segment loads apart, the y force of
one segment 683 against 1792 N, where the lateral velocity falls inside the shear's crossing).
So flat poses are not compared."""
from __future__ import annotations

import numpy as np
import pytest

from ski_fmu import ContactModel, load_ski
from ski_fmu.geometry import matrix_to_quat, quat_to_matrix

from test_ckernel import SNOW, random_pose

M = np.diag([-1.0, 1.0, 1.0])
N = np.diag([1.0, -1.0, 1.0])


def mirrored(pose):
    pos, quat, vel, omega = (np.array(a, dtype=float) for a in pose)
    q = np.empty_like(quat)
    for s in range(quat.shape[0]):
        for i in range(quat.shape[1]):
            R = quat_to_matrix(quat[s, i] / np.linalg.norm(quat[s, i]))
            q[s, i] = matrix_to_quat(M @ R @ N)
    return pos @ M, q, vel @ M, -(omega @ M)


@pytest.mark.parametrize("law", ["elastic", "hypoplastic"])
def test_a_mirrored_pose_gets_the_mirrored_loads(law):
    skis = [load_ski("XT"), load_ski("WC")]
    model = ContactModel(skis, SNOW, law=law, n_sub=8)
    rng = np.random.default_rng(11)
    for p in range(24):
        pose = random_pose(rng, skis, ("carve", "skid", "deep")[p % 3])
        a, b = model.evaluate(*pose), model.evaluate(*mirrored(pose))
        load = np.abs(a.force).max()
        np.testing.assert_allclose(b.force, a.force @ M, rtol=0, atol=1e-12 * load)
        lever = load * max(load_ski("XT").total_length, load_ski("WC").total_length)
        np.testing.assert_allclose(b.torque, -(a.torque @ M), rtol=0, atol=1e-12 * lever)
        np.testing.assert_allclose(b.depth, a.depth, rtol=0, atol=1e-15)
        np.testing.assert_allclose(b.Fn, a.Fn, rtol=1e-12)
