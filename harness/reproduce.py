"""``ski-fmu reproduce``: the paper's Table 1 / Fig. 3 results for WC and XT, with report and figures.

For each run, against its survey (the shipped virtual surveys unless others are given):

1. fit H and p* of the hypoplastic law to the track (priors: Table 1's measured snow), and refit
   the elastic law on its own (harness.fit: the default step, at most 16 simulations a fit);
2. simulate at the converged settings: hypoplastic at its fitted snow, elastic at the *same*
   (hypoplastic-fitted) snow as the paper compares, elastic at its own refit snow, and the
   predicted run (Table 1's v0, the paper's fitted snow, hypoplastic);
3. compare with the survey (Eq. 8, RMS, run time, where the largest deviation sits), write the
   JSON of DESIGN 9, ``report.md`` and the figures.

All simulations and fits are jobs on a process pool (one worker per core).
"""
from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from ski_fmu.engine import LEFT, RIGHT
from ski_fmu.runs import load_run

from .fit import FINAL_CONFIG, FIT_CONFIG, MAX_SIMS, Case, fit_snow, largest_tension, tension_sigma
from .jobs import JobRunner
from .metrics import compare, track_length
from .tracks import Track

DEFAULT_OUT = Path("results") / "reproduce"
RUNS = ("WC", "XT")
TAIL_SEGMENTS = slice(14, 19)      # the outside ski's afterbody: segments 14-18 of 19


def _sim_job(case: Case, report=None):
    sim = case.simulate()
    if report is not None:
        report(1, None)
    return sim


def _fit_job(run, survey, law, *, config, max_sims, report=None):
    return fit_snow(run, survey, law, config=config, max_sims=max_sims, report=report)


def tail_ratio(sim) -> float:
    """Mean over the carving part of the run (attack angle < 1 deg, t > 0.5 s) of the outside
    ski's tail depth (segments 14-18) over its maximum depth. The outside ski is the right one
    on the left edges (a left turn, the runs' turns) and the left one on the right edges (a
    scheduled right turn), from the sign of the skis' mean edge angle."""
    grip = (np.abs(sim.attack) < 1.0) & (sim.t > 0.5)
    if not grip.any():
        return math.nan
    edge = getattr(sim, "edge_angle", None)
    outside = np.full(int(grip.sum()), RIGHT) if edge is None else \
        np.where(np.asarray(edge)[grip].mean(axis=1) >= 0.0, RIGHT, LEFT)
    d = sim.depth[grip][np.arange(len(outside)), outside]
    dmax = np.maximum(d.max(axis=1), 1e-12)
    return float((d[:, TAIL_SEGMENTS].mean(axis=1) / dmax).mean())


def fall_line_index(sim) -> int:
    """The recorded sample where the heading is closest to the fall line (psi = 0)."""
    return int(np.argmin(np.abs(sim.heading)))


def grip_loss_time(sim, threshold_deg: float = 10.0):
    """First time after 0.5 s at which the attack angle exceeds ``threshold_deg`` (or None)."""
    k = np.nonzero((np.abs(sim.attack) > threshold_deg) & (sim.t > 0.5))[0]
    return float(sim.t[k[0]]) if len(k) else None


def summary(sim, survey: Track) -> dict:
    """One simulated run against its survey: Eq. 8, RMS, run time, the phase of the largest
    deviation, the tail ratio, the grip loss, the final speed and the largest attack angle."""
    c = compare(sim.ref, survey.xy, sim_t=sim.t, sim_run_time=sim.run_time,
                survey_run_time=survey.run_time, survey_t=survey.t)
    cum = track_length(sim.ref)
    s_fall = float(cum[fall_line_index(sim)])
    out = c.to_json()
    out["max_deviation_at"]["phase"] = "before the fall line" if c.s_at_max < s_fall else "after the fall line"
    out.update(run_time_s=sim.run_time, reached_track_length=sim.reached_length,
               fall_line_s_m=s_fall, tail_to_max_depth=tail_ratio(sim),
               grip_lost_at_s=grip_loss_time(sim), final_speed_m_s=sim.final_speed,
               max_attack_deg=float(np.max(np.abs(sim.attack))))
    return out


def reproduce(runs=RUNS, out=DEFAULT_OUT, json_path=None, surveys: dict | None = None,
              workers: int | None = None, fit_config=FIT_CONFIG, final_config=FINAL_CONFIG,
              max_sims: int = MAX_SIMS, via: str = "engine", fmu=None, progress=None,
              log=print, uncertainty: int | None = None, seed: int = 0) -> dict:
    """Run the reproduction; returns the JSON document (also written to ``json_path`` and
    ``out/reproduce.json``). ``surveys``: run name -> Track (default: the shipped surveys).
    ``uncertainty``: N Monte Carlo runs per run around the prediction's snow (the paper's fit)
    with Table 1's relative sd (:mod:`harness.uncertainty`): the band in ``{run}_band.png``, the
    report and ``runs.{run}.uncertainty``."""
    wall0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [load_run(r) for r in runs]
    surveys = dict(surveys or {})
    for r in runs:
        if r.name not in surveys:
            from .tracks import shipped_track
            surveys[r.name] = shipped_track(r.name)
    for r in runs:
        sv = surveys[r.name]
        if sv.run is not None and sv.run != r.name:
            raise ValueError(f"the survey {sv.path or ''} is of run {sv.run!r}, not {r.name!r}")
    laws = ("hypoplastic", "elastic")
    n_total = len(runs) * (2 * max_sims + 4)
    log(f"reproduce: fitting {', '.join(r.name for r in runs)} (hypoplastic and elastic), "
        f"then {4 * len(runs)} converged runs; about {n_total} simulations")
    with JobRunner(workers, total=n_total, desc="reproduce", progress=progress) as jobs:
        fits = {(r.name, law): jobs.submit(_fit_job, r, surveys[r.name], law, config=fit_config,
                                           max_sims=max_sims, label=f"{r.name} {law} fit")
                for r in runs for law in laws}
        sims = {}
        for r in runs:
            sims[(r.name, "predicted")] = jobs.submit(
                _sim_job, Case(r, "hypoplastic", *_paper(r), config=final_config),
                label=f"{r.name} predicted")
        fitted = {}
        for r in runs:
            for law in laws:
                f = fitted[(r.name, law)] = fits[(r.name, law)].result()
                log(f"  {r.name} {law}: H = {f.H / 1e9:.3f} N/mm^3, p* = {f.p_star / 1e3:.1f} kPa "
                    f"({f.n_sims} simulations, Eq. 8 {f.max_deviation:.3f} m at fit settings)")
                if law == "hypoplastic":
                    for lw in laws:
                        sims[(r.name, lw)] = jobs.submit(
                            _sim_job, Case(r, lw, f.H, f.p_star, config=final_config),
                            label=f"{r.name} {lw}")
                else:
                    sims[(r.name, "elastic_refit")] = jobs.submit(
                        _sim_job, Case(r, "elastic", f.H, f.p_star, config=final_config),
                        label=f"{r.name} elastic refit")
        sims = {k: v.result() for k, v in sims.items()}

    doc = {"runs": {}, "settings": {
        "fit": {"dt_s": fit_config.dt, "n_sub": fit_config.n_sub, "max_simulations": max_sims},
        "final": {"dt_s": final_config.dt, "n_sub": final_config.n_sub},
        "workers": jobs.workers, "machine": platform.platform()}}
    for r in runs:
        doc["runs"][r.name] = _run_doc(r, surveys[r.name], fitted, sims)
    if via == "fmu":
        doc["via_fmu"] = _via_fmu(runs, fitted, sims, fmu, log)
    bands = {}
    if uncertainty:
        from .uncertainty import band, relative_sd, summary
        for r in runs:
            pred = sims[(r.name, "predicted")]
            rh, rp = relative_sd(r)
            log(f"  {r.name} uncertainty: {uncertainty} runs, H +- {100 * rh:.0f} %, p* +- {100 * rp:.0f} % "
                "around the paper's snow ...")
            bands[r.name] = band(r, "hypoplastic", pred.snow.H, pred.snow.p_star, uncertainty,
                                 H_sd=rh * pred.snow.H, p_star_sd=rp * pred.snow.p_star, seed=seed,
                                 config=final_config, nominal=pred, workers=workers)
            doc["runs"][r.name]["uncertainty"] = summary(bands[r.name], surveys[r.name],
                                                         measured_run_time=r.run_time)
    doc["wall_time_s"] = time.perf_counter() - wall0

    figs = {}
    for r in runs:
        figs[r.name] = _figures(r, surveys[r.name], sims, doc["runs"][r.name], out)
        if r.name in bands:
            from .uncertainty import plot_band_figure
            figs[r.name]["band"] = plot_band_figure(
                r.name, bands[r.name], out / f"{r.name}_band.png", survey=surveys[r.name],
                nominal_label="hypoplastic, the paper's snow (predicted)")
    from .report import write_report
    report = write_report(doc, figs, out / "report.md")
    doc["report"] = str(report)
    doc["wall_time_s"] = time.perf_counter() - wall0
    text = json.dumps(doc, indent=1, default=_json_default)
    (out / "reproduce.json").write_text(text)
    if json_path:
        Path(json_path).write_text(text)
    return doc


def _paper(r):
    sn = r.paper_snow()
    return sn.H, sn.p_star


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _run_doc(r, survey, fitted, sims) -> dict:
    name = r.name
    hf, ef = fitted[(name, "hypoplastic")], fitted[(name, "elastic")]
    summ = {k: summary(sims[(name, k)], survey) for k in ("hypoplastic", "elastic", "elastic_refit")}
    pred = sims[(name, "predicted")]
    et = tension_sigma(r, ef.H, ef.p_star)
    k_fall = {k: fall_line_index(sims[(name, k)]) for k in ("hypoplastic", "elastic")}
    return {
        "survey": {"path": survey.path, "points": len(survey), "synthetic": survey.synthetic,
                   "run_time_s": survey.run_time, "has_point_times": survey.t is not None},
        "max_deviation_m": {k: summ[k]["max_deviation_m"] for k in summ},
        "rms_m": {k: summ[k]["rms_m"] for k in summ},
        "run_time_s": {"survey": survey.run_time, **{k: summ[k]["run_time_s"] for k in summ}},
        "run_time_error_s": {k: summ[k]["run_time_error_s"] for k in summ},
        "max_deviation_at": {k: summ[k]["max_deviation_at"] for k in summ},
        "fitted": {"H_N_mm3": hf.H / 1e9, "p_star_kPa": hf.p_star / 1e3,
                   "tension_sigma": tension_sigma(r, hf.H, hf.p_star), "simulations": hf.n_sims,
                   "fit_max_deviation_m": hf.max_deviation, "message": hf.message},
        "elastic_refit": {"H_N_mm3": ef.H / 1e9, "p_star_kPa": ef.p_star / 1e3,
                          "tension_sigma": et, "simulations": ef.n_sims, "message": ef.message},
        "elastic_refit_tension_sigma": largest_tension(et),
        "measured_snow": {"H_N_mm3": r.H_measured / 1e9, "H_sd_N_mm3": r.H_sd / 1e9,
                          "p_star_kPa": r.p_star_measured / 1e3, "p_star_sd_kPa": r.p_star_sd / 1e3},
        "v0_m_s": r.v0,
        "predicted_run_time_s": pred.run_time,
        "predicted_reached_track_length": pred.reached_length,
        "table1_run_time_s": r.run_time,
        "predicted_run_time_error_rel": (pred.run_time - r.run_time) / r.run_time,
        "tail_to_max_depth": {k: summ[k]["tail_to_max_depth"] for k in ("hypoplastic", "elastic")},
        "fall_line_depth_mm": {k: (sims[(name, k)].depth[k_fall[k], RIGHT] * 1e3).tolist()
                               for k in ("hypoplastic", "elastic")},
        "grip_lost_at_s": {k: summ[k]["grip_lost_at_s"] for k in summ},
        "paper": {"fitted_snow": {"H_N_mm3": (r.H_paper or math.nan) / 1e9,
                                  "p_star_kPa": (r.p_star_paper or math.nan) / 1e3},
                  "max_deviation_m": dict(r.paper_deviation), "run_time_s": r.run_time},
        "fit_history": {"hypoplastic": hf.history, "elastic": ef.history},
    }


def _figures(r, survey, sims, rd, out: Path) -> dict:
    from . import figures                  # matplotlib: loaded where a figure is drawn
    name = r.name
    hf, ef = rd["fitted"], rd["elastic_refit"]
    tracks = {"hypoplastic": sims[(name, "hypoplastic")], "elastic": sims[(name, "elastic")],
              "elastic_refit": sims[(name, "elastic_refit")]}
    md = rd["max_deviation_m"]
    labels = {
        "hypoplastic": f"hypoplastic, H {hf['H_N_mm3']:.2f}, p* {hf['p_star_kPa']:.0f} ({md['hypoplastic']:.2f} m)",
        "elastic": f"elastic, same snow ({md['elastic']:.2f} m)",
        "elastic_refit": f"elastic refit, H {ef['H_N_mm3']:.2f}, p* {ef['p_star_kPa']:.0f} ({md['elastic_refit']:.2f} m)"}
    two = {k: tracks[k] for k in ("hypoplastic", "elastic")}
    return {
        "track": figures.plot_fig3(name, tracks, labels, survey.xy, out / f"{name}_track.png",
                                   max_dev=md["hypoplastic"]),
        "depth": figures.plot_depth(name, {k: np.array(v) * 1e-3 for k, v in rd["fall_line_depth_mm"].items()},
                                    out / f"{name}_depth.png"),
        "speed": figures.plot_speed(name, tracks, out / f"{name}_speed.png", run_time=survey.run_time),
        "attack": figures.plot_attack(name, two, out / f"{name}_attack.png"),
    }


def _via_fmu(runs, fitted, sims, fmu, log) -> dict:
    """The final fitted simulations through the container FMU (FMPy master, explicit coupling at
    5e-5 s) against the engine at the same scheme and step (``max_track_difference_m``: the
    plumbing, expected round-off) and against the engine's default run of the report
    (``..._default_m``: the implicit scheme's own error included)."""
    from fmu_src.run import max_track_difference, simulate_via_fmu
    from ski_fmu.engine import EngineConfig, simulate
    res = {}
    for r in runs:
        for key, law in (("hypoplastic", "hypoplastic"), ("elastic_refit", "elastic")):
            f = fitted[(r.name, law)]
            log(f"  {r.name} {key} through the container FMU ...")
            fr = simulate_via_fmu(r, law=law, snow=f.snow, fmu=fmu)
            eng = simulate(r, law=law, snow=f.snow, config=EngineConfig(integrator="explicit"),
                           progress=False)
            default = sims[(r.name, key)]
            res[f"{r.name}.{key}"] = {
                "max_track_difference_m": max_track_difference(fr.t, fr.ref, eng.t, eng.ref),
                "max_track_difference_default_m": max_track_difference(fr.t, fr.ref, default.t,
                                                                       default.ref),
                "run_time_fmu_s": fr.run_time, "run_time_engine_s": eng.run_time,
                "wall_time_fmu_s": fr.wall_time, "wall_time_engine_s": eng.wall_time,
                "wall_time_engine_default_s": default.wall_time}
    return res
