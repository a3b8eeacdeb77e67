"""Figures (matplotlib, Agg backend: no screen needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_contact_detail(results: dict, path, ski_index: int = 1):
    """Edge depth and normal load along one ski, per law (sub-segment resolution)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_track(results, path, title: str = "", survey=None):
    """Track of the reference point (outside ski seg[10]) in the slope plane, fall line = y axis
    pointing down the page (as in the paper's Fig. 3). ``results``: list of SimResult."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 7))
    for r in results:
        style = "-" if r.law == "hypoplastic" else "--"
        ax.plot(r.ref[:, 0], r.ref[:, 1], style, label=f"{r.law} ({r.run_time:.2f} s to "
                f"{r.track_length:.0f} m)")
        ax.plot(r.ref[-1, 0], r.ref[-1, 1], "o", ms=4, color=ax.lines[-1].get_color())
    if survey is not None:
        ax.plot(survey[:, 0], survey[:, 1], "+", color="k", label="survey")
    slope_plane_axes(ax, title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
