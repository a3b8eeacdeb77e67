"""Figures (matplotlib, Agg backend: no screen needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save_figure(fig, path) -> Path:
    """Lay out ``fig``, write it to ``path`` (folders made) at 110 dpi and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_contact_detail(results: dict, path, ski_index: int = 1):
    """Edge depth and normal load along one ski, per law (sub-segment resolution)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for law, out in results.items():
        ed = out.edge_depth[ski_index].ravel() * 1e3
        fn = out.normal[ski_index].ravel()
        n_sub = out.edge_depth.shape[-1]
        x = (np.arange(ed.size) + 0.5) / n_sub
        style = "-" if law == "hypoplastic" else "--"
        a1.plot(x, ed, style, label=law)
        a2.plot(x, fn * n_sub, style, label=law)     # N per segment length unit
    a1.set_ylabel("edge depth [mm]")
    a2.set_ylabel("normal load [N per segment]")
    a2.set_xlabel("segment index (0 = shovel, front to tail)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    fig.suptitle("Contact detail along the outside ski")
    return save_figure(fig, path)


def plot_track(results, path, title: str = "", survey=None):
    """Track of the reference point (outside ski seg[10]) in the slope plane, fall line = y axis
    pointing down the page (as in the paper's Fig. 3). ``results``: list of SimResult."""
    fig, ax = plt.subplots(figsize=(6, 7))
    for r in results:
        style = "-" if r.law == "hypoplastic" else "--"
        ax.plot(r.ref[:, 0], r.ref[:, 1], style, label=f"{r.law} ({r.run_time:.2f} s to "
                f"{r.track_length:.0f} m)")
        ax.plot(r.ref[-1, 0], r.ref[-1, 1], "o", ms=4, color=ax.lines[-1].get_color())
    if survey is not None:
        ax.plot(survey[:, 0], survey[:, 1], "+", color="k", label="survey")
    slope_plane_axes(ax, title)
    return save_figure(fig, path)


def slope_plane_axes(ax, title: str = ""):
    """The slope plane seen from above as in the paper's Fig. 3: start marked, fall line (y)
    pointing down the page, equal scales."""
    ax.plot([0], [0], "k^", ms=6)
    ax.set_xlabel("x across the slope [m]")
    ax.set_ylabel("y down the fall line [m]")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)


def plot_actions(res, schedule, path, title: str = ""):
    """A run with a schedule (ski_fmu.schedule): the track (edge changes marked), the speed and
    the edge angle (the schedule's target and the skis' own) and lean over time."""
    fig = plt.figure(figsize=(12, 6.5))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(res.ref[:, 0], res.ref[:, 1], "-", label=f"{res.law} ({res.run_time:.2f} s)")
    for tc in schedule.edge_changes:
        k = min(int(np.searchsorted(res.t, tc)), len(res.t) - 1)
        ax.plot(res.ref[k, 0], res.ref[k, 1], "o", mfc="none", mec="C3", ms=9)
    ax.plot([], [], "o", mfc="none", mec="C3", label="edge change (flat skis)")
    slope_plane_axes(ax, title or f"{res.run}: track")
    a2 = fig.add_subplot(2, 2, 2)
    a2.plot(res.t, res.speed)
    a2.set_ylabel("speed [m/s]")
    a2.grid(alpha=0.3)
    a3 = fig.add_subplot(2, 2, 4, sharex=a2)
    tt = np.linspace(0.0, res.t[-1], 400)
    a3.plot(tt, [schedule.at(t)[0] for t in tt], "k--", lw=1, label="schedule")
    if res.edge_angle is not None:
        a3.plot(res.t, res.edge_angle[:, 0], label="left ski")
        a3.plot(res.t, res.edge_angle[:, 1], ":", label="right ski")
    a3.set_ylabel("edge angle [deg] (+ left edges)")
    a3.set_xlabel("t [s]")
    a3.grid(alpha=0.3)
    if res.lean is not None and np.any(schedule.lean_m != 0.0):
        b = a3.twinx()
        b.plot(res.t, res.lean, color="C4", lw=1, label="lean")
        b.set_ylabel("lean [m]")
    a3.legend(fontsize=8, loc="best")
    return save_figure(fig, path)
