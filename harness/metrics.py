"""Track comparison metrics (paper Eq. 8, DESIGN 7)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def point_to_polyline(points, polyline) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each point (n, 2) to the polyline (m, 2) through the simulated samples, and the
    arc length along the polyline of the nearest point. Vectorised over segments."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    L = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(L) < 2:
        raise ValueError("a polyline needs at least 2 points")
    A, B = L[:-1], L[1:]
    AB = B - A
    seg_len2 = np.einsum("ij,ij->i", AB, AB)
    seg_len2 = np.where(seg_len2 > 0, seg_len2, 1.0)
    cum = np.concatenate([[0.0], np.cumsum(np.sqrt(np.einsum("ij,ij->i", AB, AB)))])
    dist = np.empty(len(P))
    s_near = np.empty(len(P))
    for k, p in enumerate(P):            # O(n m) memory-light: one point at a time
        t = np.clip(np.einsum("ij,ij->i", p - A, AB) / seg_len2, 0.0, 1.0)
        Q = A + t[:, None] * AB
        d2 = np.einsum("ij,ij->i", p - Q, p - Q)
        j = int(np.argmin(d2))
        dist[k] = np.sqrt(d2[j])
        s_near[k] = cum[j] + t[j] * np.sqrt(np.dot(AB[j], AB[j]))
    return dist, s_near


def max_deviation(points, polyline) -> float:
    """Eq. 8: d = max_i min_t |X(t) - x_i|, with the simulated track taken as its polyline."""
    return float(point_to_polyline(points, polyline)[0].max())


def rms_deviation(points, polyline) -> float:
    d = point_to_polyline(points, polyline)[0]
    return float(np.sqrt(np.mean(d * d)))


def track_length(polyline) -> np.ndarray:
    """Cumulative arc length (m,) along a polyline (m, 2)."""
    L = np.asarray(polyline, dtype=float)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(L, axis=0).T))])


def circle_radius(points) -> float:
    """Radius (m) of the least-squares circle through ``points`` (n, 2) (Kasa's algebraic fit,
    exact for points on a circle): nan for fewer than 5 points, inf for points on a line."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(P) < 5:
        return float("nan")
    A = np.column_stack([2 * P[:, 0], 2 * P[:, 1], np.ones(len(P))])
    (cx, cy, c), *_ = np.linalg.lstsq(A, (P ** 2).sum(axis=1), rcond=None)
    r2 = c + cx * cx + cy * cy
    return float(np.sqrt(r2)) if r2 > 0 else float("inf")


def signed_offsets(points, polyline) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cross-track offset of each point from the polyline, signed positive to the left of the
    direction of travel (counter-clockwise side seen from +z: the inside of both paper runs'
    turns), the arc length of the nearest polyline point, and the nearest segment index."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    L = np.asarray(polyline, dtype=float).reshape(-1, 2)
    dist, s_near = point_to_polyline(P, L)
    cum = track_length(L)
    seg = np.clip(np.searchsorted(cum, s_near, side="right") - 1, 0, len(L) - 2)
    tang = L[seg + 1] - L[seg]
    rel = P - L[seg]
    cross = tang[:, 0] * rel[:, 1] - tang[:, 1] * rel[:, 0]
    return np.where(cross < 0, -dist, dist), s_near, seg


@dataclass
class Comparison:
    """A simulated track against a survey (DESIGN 7): per survey point its distance to the
    simulated polyline (Eq. 8 is their maximum), signed cross-track offset, the arc length of the
    nearest simulated point; the run-time error; point-time residuals where the survey has times."""

    dist: np.ndarray                 # (n,) m
    offset: np.ndarray               # (n,) m, + to the left of travel
    s_sim: np.ndarray                # (n,) m along the simulated track
    max_deviation: float             # Eq. 8, m
    rms: float                       # m
    i_max: int                       # index of the survey point with the largest distance
    s_at_max: float                  # m along the simulated track
    xy_at_max: tuple
    run_time_error: float | None     # simulated minus measured running time, s
    time_residual: np.ndarray | None  # (n,) s, simulated time at the nearest point minus t_s
    time_rms: float | None

    def to_json(self) -> dict:
        return {"max_deviation_m": self.max_deviation, "rms_m": self.rms,
                "max_deviation_at": {"point_index": self.i_max, "s_m": self.s_at_max,
                                     "x_m": self.xy_at_max[0], "y_m": self.xy_at_max[1]},
                "run_time_error_s": self.run_time_error, "time_rms_s": self.time_rms}


def compare(sim_xy, survey_xy, *, sim_t=None, sim_run_time=None, survey_run_time=None,
            survey_t=None) -> Comparison:
    """Compare a simulated track (polyline ``sim_xy`` (m, 2), sample times ``sim_t``) with survey
    points ``survey_xy`` (n, 2) (and their times ``survey_t``)."""
    sim_xy = np.asarray(sim_xy, dtype=float)
    P = np.asarray(survey_xy, dtype=float).reshape(-1, 2)
    offset, s_near, _ = signed_offsets(P, sim_xy)
    dist = np.abs(offset)
    i = int(np.argmax(dist))
    rte = None
    if sim_run_time is not None and survey_run_time is not None:
        rte = float(sim_run_time) - float(survey_run_time)
    tres = trms = None
    if survey_t is not None and sim_t is not None:
        cum = track_length(sim_xy)
        t_near = np.interp(s_near, cum, np.asarray(sim_t, dtype=float))
        tres = t_near - np.asarray(survey_t, dtype=float)
        trms = float(np.sqrt(np.mean(tres ** 2)))
    return Comparison(dist=dist, offset=offset, s_sim=s_near, max_deviation=float(dist[i]),
                      rms=float(np.sqrt(np.mean(dist ** 2))), i_max=i, s_at_max=float(s_near[i]),
                      xy_at_max=(float(P[i, 0]), float(P[i, 1])), run_time_error=rte,
                      time_residual=tres, time_rms=trms)
