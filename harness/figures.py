"""Figures of the validation report (matplotlib, Agg backend: no screen needed).

Tracks are drawn as in the paper's Fig. 3: the slope plane seen from above, the fall line is the
y axis and points down the page, hypoplastic solid, elastic dashed, survey points ``+``.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ski_fmu.plots import slope_plane_axes  # noqa: E402

from .metrics import point_to_polyline, track_length  # noqa: E402

STYLE = {"hypoplastic": "-", "elastic": "--", "elastic_refit": ":"}
COLOR = {"hypoplastic": "C0", "elastic": "C3", "elastic_refit": "C2"}


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_fig3(run: str, sims: dict, labels: dict, survey_xy, path, max_dev=None):
    """The Fig. 3 analogue: simulated tracks (``sims``: key -> SimResult), the survey points and
    the largest Eq. 8 distance of the hypoplastic track marked."""
    fig, ax = plt.subplots(figsize=(6.4, 7.2))
    for key, sim in sims.items():
        ax.plot(sim.ref[:, 0], sim.ref[:, 1], STYLE.get(key, "-"), color=COLOR.get(key),
                lw=1.6 if key == "hypoplastic" else 1.2, label=labels.get(key, key))
    ax.plot(survey_xy[:, 0], survey_xy[:, 1], "+", color="k", ms=7, label="survey")
    if max_dev is not None and "hypoplastic" in sims:
        P = np.asarray(survey_xy)
        d, s = point_to_polyline(P, sims["hypoplastic"].ref)
        i = int(np.argmax(d))
        L = sims["hypoplastic"].ref
        cum = track_length(L)
        q = np.array([np.interp(s[i], cum, L[:, 0]), np.interp(s[i], cum, L[:, 1])])
        ax.plot([P[i, 0], q[0]], [P[i, 1], q[1]], "-", color="m", lw=2)
        ax.plot(P[i, 0], P[i, 1], "o", mfc="none", mec="m", ms=12,
                label=f"max deviation {d[i]:.2f} m (hypoplastic)")
    ax.axvline(0.0, color="0.6", lw=0.8)
    slope_plane_axes(ax, f"{run}: simulated tracks and survey (cf. the paper's Fig. 3)")
    return _save(fig, path)


def plot_depth(run: str, profiles: dict, path):
    """Penetration depth along the outside ski at the fall line (``profiles``: law -> (19,) m)."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for key, d in profiles.items():
        ax.plot(np.arange(len(d)), np.asarray(d) * 1e3, STYLE.get(key, "-"), marker="o", ms=3,
                color=COLOR.get(key), label=key)
    ax.set_xlabel("segment (0 = shovel ... 18 = tail)")
    ax.set_ylabel("penetration depth [mm]")
    ax.set_title(f"{run}: outside ski at the fall line (same snow)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_speed(run: str, sims: dict, path, run_time=None):
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for key, sim in sims.items():
        ax.plot(sim.t, sim.speed, STYLE.get(key, "-"), color=COLOR.get(key), label=key)
    if run_time is not None:
        ax.axvline(run_time, color="k", lw=0.8, label=f"survey run time {run_time:.2f} s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed of the reference point [m/s]")
    ax.set_title(f"{run}: speed over time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_attack(run: str, sims: dict, path):
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for key, sim in sims.items():
        ax.plot(track_length(sim.ref), sim.attack, STYLE.get(key, "-"), color=COLOR.get(key),
                label=key)
    ax.set_xlabel("arc length along the track [m]")
    ax.set_ylabel("attack (skid) angle [deg]")
    ax.set_title(f"{run}: attack angle of the outside ski's reference segment")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_residual(run: str, loc: dict, path):
    """Cross-track residual of the baseline along the track, the located intervals shaded."""
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    s, off = np.asarray(loc["s_m"]), np.asarray(loc["offset_m"])
    ax.plot(s, off, "+", color="k", label="survey point offset (+ left of travel)")
    ax.plot(s, loc["smoothed_offset_m"], "-", color="C0", label="3-point mean")
    th = loc["threshold_m"]
    ax.axhspan(-th, th, color="0.9", label=f"±3σ = {th:.2f} m")
    for k, iv in enumerate(loc["intervals"]):
        ax.axvspan(iv["s_from_m"], max(iv["s_to_m"], iv["s_from_m"] + 0.3), color="C3", alpha=0.2,
                   label="beyond the noise" if k == 0 else None)
    ax.axvline(loc["fall_line_s_m"], color="C2", lw=1, ls="--", label="fall line")
    ax.set_xlabel("arc length along the simulated track [m]")
    ax.set_ylabel("cross-track residual [m]")
    ax.set_title(f"{run}: where the baseline departs from the survey")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def plot_ranking(run: str, rows: list, base_score: float, path):
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.5))
    names = [r["effect"] for r in rows][::-1]
    gains = [(r["score_gain"] if r["score_gain"] is not None else 0.0) for r in rows][::-1]
    colors = ["C0" if r["refitted"] else "0.7" for r in rows][::-1]
    ax.barh(names, gains, color=colors)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel(f"score gain over the baseline (baseline score {base_score:.0f}; grey: screened out)")
    ax.set_title(f"{run}: candidate effects, refitted and scored on held-out points")
    ax.set_xscale("symlog", linthresh=10)
    ax.grid(alpha=0.3, axis="x")
    return _save(fig, path)


def plot_before_after(run: str, tracks: dict, survey_xy, path):
    """``tracks``: key -> (xy, linestyle, label)."""
    fig, ax = plt.subplots(figsize=(6.4, 7.2))
    for key, (xy, ls, label) in tracks.items():
        ax.plot(xy[:, 0], xy[:, 1], ls, label=label)
    ax.plot(survey_xy[:, 0], survey_xy[:, 1], "+", color="k", ms=7, label="survey")
    slope_plane_axes(ax, f"{run}: track before and after the diagnosed effect")
    return _save(fig, path)
