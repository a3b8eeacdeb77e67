"""A demonstration pose for the contact model: two WC skis carving on edge.

Used by ``ski-fmu demo`` and by ``ski-fmu bench contact`` (the benchmark's pose is this one).
"""
from __future__ import annotations

import math

import numpy as np

from .contact import ContactModel, Snow
from .geometry import arc_pose
from .ski import Ski, load_ski

EDGE_ANGLE = math.radians(35.0)


def carving_pose(skis: list[Ski], depths=(0.0006, 0.0012), edge_angle=EDGE_ANGLE, speed=10.0,
                 stance=0.30):
    """Both skis bent to Howe's turn radius R = r_s cos(beta) about a centre on the -x side,
    rolled onto their left edges; the right (outside) ski deeper. The shovel follows its own
    rise above the snow. Returns pos, quat, vel, omega, shape (n_skis, 19, .)."""
    n = len(skis)
    pos, quat, vel, omega = (np.zeros((n, 19, k)) for k in (3, 4, 3, 3))
    for s, ski in enumerate(skis):
        r_s = ski.sidecut_radius if math.isfinite(ski.sidecut_radius) else 20.0
        R_turn = r_s * math.cos(edge_angle)
        # left ski inside: smaller radius by the stance
        radius = R_turn - (stance if (n == 2 and s == 0) else 0.0)
        p, q = arc_pose(ski, radius, edge_angle=edge_angle, centre=(-R_turn, 0.0))
        half = 0.25 * (ski.width_front + ski.width_rear)
        p[:, 2] = half * math.sin(edge_angle) - depths[min(s, len(depths) - 1)]
        p[0, 2] += ski.shovel_rise / 2                      # the shovel rides up
        pos[s], quat[s] = p, q
        # rigid rotation about the turn centre at the given speed of the reference point
        w = speed / R_turn
        rel = p[:, :2] - np.array([-R_turn, 0.0])
        vel[s, :, 0] = -w * rel[:, 1]
        vel[s, :, 1] = w * rel[:, 0]
        omega[s, :, 2] = w
    return pos, quat, vel, omega


def demo_model(law="hypoplastic", n_sub=16, ski="WC"):
    skis = [load_ski(ski), load_ski(ski)]
    return ContactModel(skis, Snow.paper_units(0.40, 140.0), law=law, n_sub=n_sub), skis
