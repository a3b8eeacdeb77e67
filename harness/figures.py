"""Figures of the validation report (matplotlib, Agg backend: no screen needed).

Tracks are drawn as in the paper's Fig. 3: the slope plane seen from above, the fall line is the
y axis and points down the page, hypoplastic solid, elastic dashed, survey points ``+``.
"""
from __future__ import annotations


import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ski_fmu.plots import save_figure as _save  # noqa: E402
from ski_fmu.plots import slope_plane_axes  # noqa: E402

from .metrics import point_to_polyline, track_length  # noqa: E402

STYLE = {"hypoplastic": "-", "elastic": "--", "elastic_refit": ":"}
COLOR = {"hypoplastic": "C0", "elastic": "C3", "elastic_refit": "C2"}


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


def plot_tornado(run: str, rows: list, path, top: int = 20):
    """Eq. 8 deviation from the default track per model-form entry (largest first), coloured by
    kind (a modelling choice or a construction estimate), the run-time change written beside."""
    rows = sorted(rows, key=lambda r: r["max_deviation_m"], reverse=True)[:top][::-1]
    fig, ax = plt.subplots(figsize=(8.4, 0.32 * len(rows) + 1.4))
    y = np.arange(len(rows))
    col = [{"choice": "C0", "estimate": "C1"}.get(r["kind"], "0.6") for r in rows]
    ax.barh(y, [r["max_deviation_m"] for r in rows], color=col)
    ax.plot([max(r["max_deviation_gripping_m"], 1e-3) for r in rows], y, "k|", ms=9,
            label="while both grip")
    ax.legend(fontsize=7, loc="lower right")
    for k, r in enumerate(rows):
        g = r["grip_lost_t_s"]
        note = f"  dT {r['run_time_change_s']:+.2f} s, grip {'lost %.1f s' % g if g is not None else 'kept'}"
        ax.text(r["max_deviation_m"], k, note, va="center", fontsize=7)
    ax.set_yticks(y, [f"{r['name']}: {r['value'][:34]}" for r in rows], fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("Eq. 8 distance of the default track from the entry's track [m]")
    ax.set_title(f"{run}: model-form study (blue: modelling choice, orange: construction estimate, "
                 f"grey: an effect for scale)", fontsize=9)
    ax.set_xlim(left=max(1e-3, 0.5 * min(r["max_deviation_m"] for r in rows if r["max_deviation_m"] > 0)),
                right=max(r["max_deviation_m"] for r in rows) * 8)
    return _save(fig, path)


def plot_grip_budget(run: str, cases: dict, path):
    """The grip budget along runs (``cases``: label -> a model-form job result): the lateral
    demand (centripetal, gravity's part) against the edges' shear capacity, the ratio and the
    attack angle over time, and the outside ski's depth along its segments near the end."""
    fig, axs = plt.subplots(2, 2, figsize=(11, 7.2))
    ls = ["-", "--", ":"]
    for k, (label, res) in enumerate(cases.items()):
        b, t = res["budget"], res["t"]
        st = ls[k % 3]
        axs[0, 0].plot(t, b["demand"], st, color="C3", label=f"demand ({label})")
        axs[0, 0].plot(t, b["capacity"], st, color="C0", label=f"capacity ({label})")
        if k == 0:
            axs[0, 0].plot(t, b["centripetal"], st, color="C1", lw=0.8, label="centripetal m v²/R")
            axs[0, 0].plot(t, b["gravity"], st, color="C2", lw=0.8, label="gravity across the path")
            axs[0, 0].plot(t, b["capacity_ski"][:, 1], st, color="C9", lw=0.8, label="capacity, outside ski")
            axs[0, 0].plot(t, b["capacity_ski"][:, 0], st, color="C4", lw=0.8, label="capacity, inside ski")
        axs[0, 1].plot(t, b["ratio"], st, color="k", label=f"demand / capacity ({label})")
        axs[0, 1].plot(t, b["utilisation"], st, color="C7", lw=0.8, label=f"shear used / capacity ({label})")
        axs[1, 0].plot(t, res["attack"], st, color="C5", label=label)
        n = len(t)
        for frac, c in ((0.55, "C0"), (0.9, "C3")):
            i = int(frac * (n - 1))
            axs[1, 1].plot(np.arange(res["depth"].shape[2]), res["depth"][i, 1] * 1e3, st, marker="o",
                           ms=3, color=c, label=f"t = {t[i]:.1f} s ({label})")
    axs[0, 0].set_ylabel("lateral force [N]")
    top = max(float(np.max(res["budget"]["capacity"])) for res in cases.values())
    axs[0, 0].set_ylim(top=1.55 * top)                        # room for the legend above the curves
    axs[0, 0].legend(fontsize=6, ncol=2, loc="upper left")
    axs[0, 1].axhline(1.0, color="0.6", lw=0.8)
    axs[0, 1].set_ylabel("ratio")
    axs[0, 1].legend(fontsize=7)
    axs[1, 0].set_ylabel("attack (skid) angle [deg]")
    axs[1, 0].axhline(10, color="0.6", lw=0.8)
    axs[1, 0].axhline(-10, color="0.6", lw=0.8)
    axs[1, 0].legend(fontsize=7)
    axs[1, 1].set_xlabel("segment of the outside ski (0 shovel .. 18 tail; 9-12 under the binding)")
    axs[1, 1].set_ylabel("deepest edge penetration [mm]")
    axs[1, 1].axvspan(8.5, 12.5, color="0.9")
    axs[1, 1].legend(fontsize=7)
    for ax in axs.flat[:3]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{run}: grip budget along the run", fontsize=10)
    return _save(fig, path)
