"""Uncertainty bands of a prediction (``simulate --uncertainty N``, ``reproduce --uncertainty N``).

Method: Monte Carlo. Table 1 gives the snow's H and p* with the standard deviations of their
measurement; N runs are simulated with H and p* drawn independently, each *log-normal* with the
relative spread sd/mean of the measurement (:func:`relative_sd`) (XT's H is 0.12 +- 0.05 N/mm^3: a normal draw would
be negative once in 120), around the snow of the prediction (the paper's fitted snow unless the
user gives another), and v0 normal around its value when the user gives its sd. Why Monte Carlo
and not a linear propagation: a run's response is not linear in the snow (a softer snow lets the
edges sink in, a harder one can lose grip, and a run that loses grip is a different track), and
on this machine N = 40 runs cost a minute on both cores.

The band of the track: at stations every STATION_SPACING m along the nominal track, each
sample's cross-track offset from it (positive to the left of travel), and the 5 and 95 %
percentiles of those offsets over the samples that reach the station. Its half-width
(p95 - p5) / 2 is reported where the nominal prediction departs most from the survey (Eq. 8's
point) and at its largest. A survey point counts as inside when it lies within the band widened
by twice its own noise (the header's ``noise_m``, else 3 cm). The run-time band is the 5-95 % of the samples' running times (runs
that do not reach the track length count as longer than every one that does: an end of the
band beyond every run that did is None).
"""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.engine import EngineConfig, SimulationError, simulate

from .jobs import make_pool
from .metrics import compare, signed_offsets, track_length

STATION_SPACING = 0.5       # m between the band's stations along the nominal track
PERCENTILES = (5.0, 95.0)
MIN_SAMPLES = 5             # a band of fewer runs is not a band
INSIDE_TOL = 1e-6           # m: a point on a band's edge is inside (rounding of the offsets)
DEFAULT_SURVEY_NOISE = 0.03  # m, a theodolite survey, when its header does not say (as the diagnosis)
PROFILE_EVERY = 5.0         # m between the half-widths listed in the JSON


def draw_snow(H: float, p_star: float, H_sd: float, p_star_sd: float, n: int, *, seed: int = 0,
              v0: float | None = None, v0_sd: float | None = None) -> list:
    """n draws of (H, p*, v0): H and p* log-normal with median H, p* and relative sd H_sd/H,
    p_star_sd/p*; v0 normal (clipped at 0) when v0_sd is given, else v0."""
    g = np.random.default_rng(seed)

    def lognormal(m, sd):
        if sd <= 0.0:
            return np.full(n, m)
        s = math.sqrt(math.log1p((sd / m) ** 2))       # the log-normal whose sd/mean is sd/m
        return m * np.exp(g.normal(0.0, s, n))
    Hs, ps = lognormal(H, H_sd), lognormal(p_star, p_star_sd)
    v0s = np.full(n, np.nan if v0 is None else v0)
    if v0 is not None and v0_sd:
        v0s = np.maximum(0.0, g.normal(v0, v0_sd, n))
    return [(float(h), float(p), None if v0 is None else float(v)) for h, p, v in zip(Hs, ps, v0s)]


def _sample_job(run, law, H, p_star, v0, config, schedule=None, stop_time=None):
    from dataclasses import replace
    from ski_fmu.runs import load_run
    run = load_run(run)
    snow = replace(run.paper_snow(), H=H, p_star=p_star)
    try:
        sim = simulate(run, law=law, snow=snow, v0=v0, config=config, progress=False,
                       on_divergence="stop", schedule=schedule, stop_time=stop_time)
    except SimulationError as exc:    # diverged before it recorded a track (a very soft draw)
        return {"ref": None, "t": None, "run_time": math.inf, "reached": False,
                "final_speed": math.nan, "diverged": str(exc)}
    return {"ref": sim.ref, "t": sim.t, "run_time": float(sim.run_time), "reached": bool(sim.reached_length),
            "final_speed": float(sim.final_speed)}


def stations(track) -> tuple:
    """(points (m, 2), unit left normals (m, 2), arc length (m,)) every STATION_SPACING m."""
    L = np.asarray(track, float)
    cum = track_length(L)
    s = np.arange(0.0, cum[-1], STATION_SPACING)
    P = np.column_stack([np.interp(s, cum, L[:, 0]), np.interp(s, cum, L[:, 1])])
    d = np.gradient(P, axis=0)
    n = np.column_stack([-d[:, 1], d[:, 0]])
    n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-12)[:, None]
    return P, n, s


def sample_offsets(nominal, sample) -> np.ndarray:
    """The cross-track offset (m, + to the left of the nominal's travel) of the ``sample`` track
    at each station of the ``nominal`` track; nan beyond the sample's ends."""
    P, _, _ = stations(nominal)
    S = np.asarray(sample, float)
    off, s_near, _ = signed_offsets(P, S)
    cum = track_length(S)
    out = -off                          # a station left of the sample: the sample right of it
    out[(s_near <= 1e-9) & (np.arange(len(P)) > 0)] = np.nan
    out[s_near >= cum[-1] - 1e-9] = np.nan
    return out


def relative_sd(run) -> tuple:
    """Table 1's precision of the snow's measurement as relative sds (sd / measured mean) of H
    and p*: applied around another snow (the paper's fit, a user's), the spread keeps the
    measurement's relative precision (XT: H 0.12 +- 0.05 is 42 %; as an absolute 0.05 around the
    fit's 0.06 it would be 83 %)."""
    if not (run.H_measured > 0.0 and run.p_star_measured > 0.0):
        raise ValueError(f"run {run.name}: an uncertainty band needs a measured H and p* above 0 "
                         "(their sds are taken relative to them)")
    return run.H_sd / run.H_measured, run.p_star_sd / run.p_star_measured


def band(run, law: str, H: float, p_star: float, n: int, *, H_sd: float, p_star_sd: float,
         v0: float | None = None, v0_sd: float | None = None, seed: int = 0,
         config: EngineConfig | None = None, nominal=None, workers=None, scheduler=None,
         pool=None, schedule=None, stop_time=None) -> dict:
    """The Monte Carlo band (module docstring) of ``n`` runs around the snow (H, p_star) [SI],
    each with the nominal run's ``schedule`` and ``stop_time``. ``nominal``: the nominal
    SimResult if simulated already (else simulated here). Returns a dict with the stations, the
    percentiles of the offsets, the samples' run times and speeds."""
    if n < MIN_SAMPLES:
        raise ValueError(f"an uncertainty band needs at least {MIN_SAMPLES} runs, got {n}")
    config = config or EngineConfig()
    draws = draw_snow(H, p_star, H_sd, p_star_sd, n, seed=seed, v0=v0, v0_sd=v0_sd)
    if nominal is None:
        nominal = _sample_job(run, law, H, p_star, v0, config, schedule, stop_time)
    nom_ref = nominal["ref"] if isinstance(nominal, dict) else nominal.ref
    own = pool is None
    pool = make_pool(workers, scheduler) if own else pool
    try:
        if pool is None:
            samples = [_sample_job(run, law, h, p, v, config, schedule, stop_time) for h, p, v in draws]
        else:
            samples = list(pool.map(_sample_job, *zip(*[(run, law, h, p, v, config, schedule, stop_time)
                                                         for h, p, v in draws])))
    finally:
        if own and pool is not None:
            pool.shutdown()
    P, normal, s_st = stations(nom_ref)
    offs = np.array([sample_offsets(nom_ref, s["ref"]) if s["ref"] is not None and len(s["ref"]) > 1
                     else np.full(len(P), np.nan) for s in samples])
    count = np.sum(np.isfinite(offs), axis=0)
    ok = count >= MIN_SAMPLES
    lo = np.full(len(P), np.nan)
    hi = np.full(len(P), np.nan)
    if ok.any():
        lo[ok], hi[ok] = np.nanpercentile(offs[:, ok], PERCENTILES, axis=0)
    times = np.array([s["run_time"] if s["reached"] else math.inf for s in samples])
    speeds = np.array([s["final_speed"] for s in samples])
    diverged = sum(1 for s in samples if s.get("diverged"))
    return {"n": n, "draws": draws, "stations": P, "normal": normal, "s": s_st, "lo": lo, "hi": hi,
            "run_times": times, "final_speeds": speeds, "reached": int(sum(s["reached"] for s in samples)),
            "diverged": diverged,
            "nominal_ref": nom_ref, "H": H, "p_star": p_star, "H_sd": H_sd, "p_star_sd": p_star_sd,
            "v0": v0, "v0_sd": v0_sd, "seed": seed}


def _pct(a) -> list:
    """The percentiles as sample values (inverted CDF: no interpolation, so that a run that did
    not reach s, counted as inf, gives an unbounded end (None) instead of a nan); None if none."""
    a = np.asarray(a, float)
    out = [float(v) for v in np.percentile(a, PERCENTILES, method="inverted_cdf")]
    return [v if math.isfinite(v) else None for v in out]


def band_text(values, fmt: str = ".2f", open_end: str = "not reached") -> str:
    """A [p5, p95] pair of the JSON as text ("9.56-9.99"; an unbounded end as ``open_end``)."""
    return "-".join(format(v, fmt) if v is not None else open_end for v in values)


def summary(b: dict, survey=None, measured_run_time: float | None = None) -> dict:
    """The JSON ``uncertainty`` object of a band (and, with a survey, whether it lies inside)."""
    half = (b["hi"] - b["lo"]) / 2.0
    out = {"n": b["n"], "method": "Monte Carlo: H and p* log-normal with Table 1's relative sd"
                                  + (", v0 normal" if b["v0_sd"] else "") + f", seed {b['seed']}",
           "center": {"H_N_mm3": b["H"] / 1e9, "p_star_kPa": b["p_star"] / 1e3, "v0_m_s": b["v0"]},
           "sd": {"H_N_mm3": b["H_sd"] / 1e9, "p_star_kPa": b["p_star_sd"] / 1e3, "v0_m_s": b["v0_sd"]},
           "percentiles": list(PERCENTILES),
           "run_time_s": _pct(b["run_times"]),
           "final_speed_m_s": _pct(b["final_speeds"][np.isfinite(b["final_speeds"])])
           if np.isfinite(b["final_speeds"]).any() else [None, None],
           "reached_track_length": b["reached"], "diverged": b.get("diverged", 0),
           "max_half_width_m": float(np.nanmax(half)) if np.isfinite(half).any() else math.nan,
           "half_width_profile_m": [[float(s), None if not math.isfinite(h) else float(h)]
                                    for s, h in zip(b["s"], half)
                                    if abs(s / PROFILE_EVERY - round(s / PROFILE_EVERY)) < 1e-9]}
    if measured_run_time is not None:
        lo_t, hi_t = out["run_time_s"]
        out["measured_run_time_s"] = measured_run_time
        out["run_time_within"] = bool(lo_t is not None and lo_t <= measured_run_time
                                      and (hi_t is None or measured_run_time <= hi_t))
    if survey is not None:
        c = compare(b["nominal_ref"], survey.xy)
        s_pts = np.clip(c.s_sim, b["s"][0], b["s"][-1])
        lo_p = np.interp(s_pts, b["s"], b["lo"])
        hi_p = np.interp(s_pts, b["s"], b["hi"])
        # a survey point has its own noise: it is consistent with the band within 2 of its sd
        # (where the snow hardly moves the track the band is thinner than a theodolite's scatter)
        try:
            noise = float(survey.meta.get("noise_m", DEFAULT_SURVEY_NOISE))
        except (TypeError, ValueError):
            noise = DEFAULT_SURVEY_NOISE
        tol = 2.0 * noise + INSIDE_TOL
        out["survey_noise_m"] = noise
        inside = (c.offset >= lo_p - tol) & (c.offset <= hi_p + tol)
        valid = np.isfinite(lo_p) & np.isfinite(hi_p)
        i = c.i_max
        out.update({
            "half_width_at_max_deviation_m": float((hi_p[i] - lo_p[i]) / 2.0),
            "max_deviation_m": c.max_deviation,
            "max_deviation_point_within": bool(inside[i]),
            "survey_share_within": float(inside[valid].mean()) if valid.any() else math.nan,
            "survey_within_band": bool(valid.any() and inside[valid].mean() >= 0.9),
        })
    else:
        k = int(np.nanargmax(half)) if np.isfinite(half).any() else 0
        out["max_half_width_at_s_m"] = float(b["s"][k])
    return out


def draw_band(ax, b: dict, color="C0", label=None) -> None:
    """The band as a shaded strip around the nominal track on a slope-plane axes."""
    P, n = b["stations"], b["normal"]
    ok = np.isfinite(b["lo"]) & np.isfinite(b["hi"])
    left = P[ok] + n[ok] * b["hi"][ok][:, None]
    right = P[ok] + n[ok] * b["lo"][ok][:, None]
    poly = np.vstack([left, right[::-1]])
    ax.fill(poly[:, 0], poly[:, 1], color=color, alpha=0.25, lw=0,
            label=label or f"{PERCENTILES[0]:.0f}-{PERCENTILES[1]:.0f} % band ({b['n']} runs)")


def plot_band_figure(run_name: str, b: dict, path, survey=None, title: str | None = None,
                     nominal_label: str = "prediction"):
    """The nominal track, its band and (if given) the survey on the slope plane; returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ski_fmu.plots import save_figure, slope_plane_axes
    fig, ax = plt.subplots(figsize=(6.4, 7.2))
    draw_band(ax, b)
    ax.plot(b["nominal_ref"][:, 0], b["nominal_ref"][:, 1], "-", color="C0", lw=1.4, label=nominal_label)
    if survey is not None:
        ax.plot(survey.xy[:, 0], survey.xy[:, 1], "+", color="k", ms=7, label="survey")
    slope_plane_axes(ax, title or f"{run_name}: prediction and its {PERCENTILES[0]:.0f}-"
                                  f"{PERCENTILES[1]:.0f} % band (snow's measurement sd)")
    return save_figure(fig, path)
