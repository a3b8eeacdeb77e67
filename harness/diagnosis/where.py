"""Step 2, *where*: the cross-track residual of the baseline along the track, smoothed over 3
points; the intervals where it exceeds 3 sigma_pos / sqrt(3) (3 sd of a 3-point mean), their
onset, direction (inward/outward of the turn), phase (before/after the fall line) and the
model's state there (speed, skid angle, whether the shear is saturated, i.e. |skid| >
atan(v*/v): demand at capacity, tail depth ratio); and how the residual grows along the track.
"""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.engine import RIGHT

from ..metrics import compare, track_length
from .model import Fit, Model


def _shape(absoff, thr) -> str:
    """How the smoothed |residual| runs along the track, against the noise threshold ``thr``."""
    n = len(absoff)
    if absoff.max() < thr:
        return "at noise level"
    d = np.diff(absoff)
    jump = d.max() if len(d) else 0.0
    if jump > 0.5 * absoff.max() and absoff.max() > 3.3 * thr:
        return "a jump (threshold, e.g. a grip loss)"
    if absoff[: n // 3].max() > thr and abs(absoff[-n // 3:].mean() - absoff[: n // 3].mean()) < 0.67 * thr:
        return "present from the start, roughly constant (an offset of the frame or of the start)"
    return "a steady drift growing along the track"


def _interval(sim, c, off, sm, k, j, cum, s_fall, inward_sign) -> dict:
    """The interval of survey points k..j beyond the noise: where, which way, and the model's
    state at its onset."""
    s0, s1 = float(c.s_sim[k]), float(c.s_sim[j])
    i_t = int(np.argmin(np.abs(cum - s0)))
    v = float(sim.speed[i_t])
    skid = float(sim.attack[i_t])
    d = sim.depth[i_t, RIGHT]
    mean_off = float(np.mean(sm[k:j + 1]))
    return {
        "s_from_m": s0, "s_to_m": s1, "onset_s_m": s0, "onset_t_s": float(sim.t[i_t]),
        "peak_offset_m": float(off[k:j + 1][np.argmax(np.abs(off[k:j + 1]))]),
        "direction": "inward" if mean_off * inward_sign > 0 else "outward",
        "phase": "before the fall line" if s0 < s_fall else "after the fall line",
        "model_there": {"speed_m_s": v, "skid_angle_deg": skid,
                        "shear_saturated": bool(abs(math.radians(skid)) > math.atan2(0.03, max(v, 1e-3))),
                        "tail_to_max_depth": float(d[14:19].mean() / max(d.max(), 1e-12))}}


def where(model: Model, fit: Fit) -> dict:
    """The residual along the track and the intervals beyond what survey noise explains."""
    sim, sv, o = fit.sim, model.obs.survey, model.obs
    if sim is None:
        return {"intervals": [], "s_m": [], "offset_m": []}
    c = compare(sim.ref, sv.xy, sim_t=sim.t, survey_t=sv.t)
    off = c.offset
    sm = np.convolve(np.pad(off, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    thr = 3.0 * o.sigma_pos / math.sqrt(3.0)      # 3 sd of a 3-point mean of the noise
    over = np.abs(sm) > thr
    cum = track_length(sim.ref)
    k_fall = int(np.argmin(np.abs(sim.heading)))
    s_fall = float(cum[k_fall])
    turn = np.sign(np.nanmean(np.diff(np.unwrap(np.radians(sim.heading))))) or -1.0
    # heading decreasing = counter-clockwise seen from +z = turn centre on the left (+ offsets)
    inward_sign = 1.0 if turn < 0 else -1.0
    intervals = []
    k = 0
    n = len(off)
    while k < n:
        if not over[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and over[j + 1]:
            j += 1
        intervals.append(_interval(sim, c, off, sm, k, j, cum, s_fall, inward_sign))
        k = j + 1
    # growth: a steady drift grows along the track, a threshold jumps
    absoff = np.abs(sm)
    first, last = absoff[: max(1, n // 3)].mean(), absoff[-max(1, n // 3):].mean()
    return {"s_m": c.s_sim.tolist(), "offset_m": off.tolist(), "smoothed_offset_m": sm.tolist(),
            "time_residual_s": None if c.time_residual is None else c.time_residual.tolist(),
            "threshold_m": thr, "intervals": intervals, "fall_line_s_m": s_fall,
            "growth": {"first_third_mean_abs_m": float(first), "last_third_mean_abs_m": float(last),
                       "shape": _shape(absoff, thr)}}
