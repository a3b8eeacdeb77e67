"""Track comparison metrics (paper Eq. 8, DESIGN 7)."""
from __future__ import annotations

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
