"""The ``ski-fmu`` command line (its contract: docs/contracts.md).

Errors from bad input are one line on stderr and exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import sys
from pathlib import Path


class UserError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


def _cmd_demo(args) -> int:
    import numpy as np

    from ski_fmu.demo import carving_pose, demo_model

    results = {}
    for law in ("elastic", "hypoplastic"):
        model, skis = demo_model(law=law, ski=args.ski)
        out = model.evaluate(*carving_pose(skis))
        results[law] = out
    hy, el = results["hypoplastic"], results["elastic"]
    print(f"Contact forces of a demo pose: two {args.ski} skis bent to Howe's radius on a 35 deg edge,")
    print("right (outside) ski 1.2 mm deep, left 0.6 mm (about the sledge weight); paper's fitted WC snow H = 0.40 N/mm^3, "
          "p* = 140 kPa; slope frame S.")
    print(f"{'seg':>4} {'depth mm':>9} | {'Fz hypo N':>10} {'Fx hypo N':>10} | {'Fz elast N':>10} {'Fx elast N':>10}")
    for i in range(19):
        print(f"{i:>4} {1e3 * hy.depth[1, i]:9.2f} | {hy.force[1, i, 2]:10.1f} {hy.force[1, i, 0]:10.1f} |"
              f" {el.force[1, i, 2]:10.1f} {el.force[1, i, 0]:10.1f}")
    for name, out in results.items():
        print(f"{name:>12}: Fn = {out.Fn[1]:8.1f} N (right), {out.Fn[0]:8.1f} N (left); "
              f"shear {out.Fs[1]:8.1f} N; friction {out.Ff[1]:6.1f} N")
    if args.json:
        Path(args.json).write_text(json.dumps({
            law: {"Fn_N": out.Fn.tolist(), "Fs_N": out.Fs.tolist(), "Ff_N": out.Ff.tolist(),
                  "force_N": out.force.tolist(), "torque_Nm": out.torque.tolist(),
                  "depth_m": out.depth.tolist()} for law, out in results.items()}, indent=1))
    if args.out:
        from ski_fmu.plots import plot_contact_detail
        path = plot_contact_detail(results, Path(args.out) / "demo_contact.png", ski_index=1)
        print(f"plot: {path}")
    return 0 if np.isfinite(hy.Fn).all() else 1


def _snow_from_args(run, args):
    """The run's paper snow, with --H (N/mm^3) and --p-star (kPa) overriding."""
    base = run.paper_snow()
    H = base.H if args.H is None else args.H * 1e9
    p_star = base.p_star if args.p_star is None else args.p_star * 1e3
    if not (H > 0):
        raise UserError(f"--H must be a positive snow hardness in N/mm^3, got {args.H}")
    if not (p_star >= 0):
        raise UserError(f"--p-star must be >= 0 kPa, got {args.p_star}")
    from dataclasses import replace
    return replace(base, H=H, p_star=p_star)


def _check_uncertainty(n: int) -> None:
    """--uncertainty N before any simulation runs (band() refuses it too, but after the fits)."""
    from harness.uncertainty import MIN_SAMPLES
    if n < MIN_SAMPLES:
        raise UserError(f"--uncertainty needs at least {MIN_SAMPLES} runs, got {n}")


def _form_from_args(args):
    """The ModelForm of --binding and --memory (None: the default)."""
    if getattr(args, "binding", None) is None and not getattr(args, "memory", False):
        return None
    from ski_fmu.modelform import ModelForm
    kw = {"memory": True} if args.memory else {}
    if args.binding is not None:
        kw["binding"] = args.binding
    return ModelForm(**kw)


def _cmd_simulate(args) -> int:
    from ski_fmu.engine import EngineConfig, simulate
    from ski_fmu.runs import load_run

    run = load_run(args.run)
    if args.v0 is not None and not args.v0 >= 0:
        raise UserError(f"--v0 must be >= 0 m/s, got {args.v0}")
    snow = _snow_from_args(run, args)
    if args.dt is not None and not 0 < args.dt < 0.01:
        raise UserError(f"--dt must be in (0, 0.01) s, got {args.dt}")
    if args.stop_time is not None and not args.stop_time > 0:
        raise UserError(f"--stop-time must be a positive time in s, got {args.stop_time}")
    cfg = EngineConfig(dt=args.dt, integrator=args.integrator)
    if args.uncertainty is not None:
        _check_uncertainty(args.uncertainty)
        if args.via == "fmu":
            raise UserError("--uncertainty runs on the engine (--via engine)")
    if args.v0_sd is not None and not (args.v0_sd >= 0 and args.uncertainty is not None):
        raise UserError("--v0-sd must be >= 0 m/s and goes with --uncertainty N")
    schedule = None
    if args.via == "fmu" and (args.binding is not None or args.memory):
        raise UserError("--binding and --memory choose the engine's model (--via engine); the "
                        "container FMU holds the shipped model")
    if args.via == "fmu":
        from fmu_src.run import simulate_via_fmu
        if args.dt is not None:
            raise UserError("--dt is fixed in the container FMU (its communication step); "
                            "rebuild to change it")
        res = simulate_via_fmu(run, law=args.law, snow=snow, v0=args.v0, fmu=args.fmu,
                               stop_time=args.stop_time, schedule=args.schedule)
    else:
        if args.schedule:
            from ski_fmu.schedule import load_schedule
            schedule = load_schedule(args.schedule)
        res = simulate(run, law=args.law, snow=snow, v0=args.v0, config=cfg, stop_time=args.stop_time,
                       progress=not args.quiet and None, schedule=schedule, form=_form_from_args(args))
    out = res.to_json()
    scheme = f"{res.config.integrator}, dt = {res.config.dt:g} s" if args.via == "engine" \
        else "container FMU"
    print(f"{run.name} {args.law}: H = {snow.H / 1e9:.3g} N/mm^3, p* = {snow.p_star / 1e3:.4g} kPa, "
          f"v0 = {res.v0:.3g} m/s, heading {res.heading_deg:.0f} deg ({scheme})")
    passed = getattr(res, "extra", {}).get("passed_track_length_t_s")    # the engine's only
    if res.reached_length:
        print(f"  track length {res.track_length:.2f} m (reached: the run's s = {run.track_length:g} m) "
              f"in {res.run_time:.3f} s (run's T = {run.run_time:g} s, "
              f"{100 * (res.run_time / run.run_time - 1):+.1f} %)")
    elif passed is not None:
        print(f"  stopped by --stop-time at t = {res.run_time:.3f} s after {res.track_length:.2f} m; "
              f"it passed the run's s = {run.track_length:g} m at t = {passed:.3f} s (run's T = "
              f"{run.run_time:g} s, {100 * (passed / run.run_time - 1):+.1f} %)")
    else:
        why = "stopped by --stop-time" if args.stop_time is not None else "time limit reached"
        print(f"  track length {res.track_length:.2f} m in {res.run_time:.3f} s: {why} before the "
              f"run's s = {run.track_length:g} m (run's T = {run.run_time:g} s)")
    attack = (f"max |attack angle| {out['max_attack_angle_deg']:.2f} deg; "
              if "max_attack_angle_deg" in out else "")
    print(f"  final speed {res.final_speed:.2f} m/s; {attack}end point ({res.ref[-1, 0]:.2f}, "
          f"{res.ref[-1, 1]:.2f}) m; wall time {res.wall_time:.1f} s (via {args.via})")
    band = None
    if args.uncertainty is not None:
        from harness.uncertainty import band as mc_band
        from harness.uncertainty import band_text, relative_sd
        from harness.uncertainty import summary as band_summary
        rh, rp = relative_sd(run)
        print(f"  uncertainty: {args.uncertainty} runs, H +- {100 * rh:.0f} %, p* +- {100 * rp:.0f} % "
              f"(Table 1's relative sd)" + (f", v0 +- {args.v0_sd:g} m/s" if args.v0_sd else "")
              + " ...", file=sys.stderr)
        band = mc_band(run, args.law, snow.H, snow.p_star, args.uncertainty, H_sd=rh * snow.H,
                       p_star_sd=rp * snow.p_star, v0=res.v0, v0_sd=args.v0_sd, seed=args.seed,
                       config=cfg, nominal=res, schedule=schedule, stop_time=args.stop_time)
        u = out["uncertainty"] = band_summary(band, measured_run_time=run.run_time)
        print(f"  {u['percentiles'][0]:.0f}-{u['percentiles'][1]:.0f} %: run time "
              f"{band_text(u['run_time_s'])} s (T = {run.run_time:g} s "
              f"{'inside' if u['run_time_within'] else 'OUTSIDE'}), final speed "
              f"{band_text(u['final_speed_m_s'], open_end='?')} m/s, track band half-width "
              f"up to {u['max_half_width_m']:.2f} m (at {u['max_half_width_at_s_m']:.0f} m); "
              f"{u['reached_track_length']} of {u['n']} runs reached s")
    if args.json:
        from harness.sweep import strict_json
        Path(args.json).write_text(json.dumps(strict_json(out)))
    if args.out:
        from ski_fmu.plots import plot_track       # matplotlib: only where a plot is written
        png = plot_track([res], Path(args.out) / f"track_{run.name}_{args.law}.png",
                         title=f"{run.name}, {args.law} (slope frame)")
        print(f"  track plot: {png}")
        if args.schedule and args.via == "engine":
            from ski_fmu.plots import plot_actions
            png = plot_actions(res, schedule, Path(args.out) / f"actions_{run.name}_{args.law}.png",
                               title=f"{run.name}, {args.law}, schedule {Path(args.schedule).name}")
            changes = schedule.edge_changes
            print(f"  track, speed and edge angle: {png} ("
                  + ("edge changes at " + ", ".join(f"{t:.2f}" for t in changes) + " s)"
                     if changes else "no edge change)"))
        if band is not None:
            from harness.uncertainty import plot_band_figure
            png = plot_band_figure(run.name, band, Path(args.out) / f"band_{run.name}_{args.law}.png",
                                   nominal_label=f"{args.law}, H {snow.H / 1e9:.3g}, p* {snow.p_star / 1e3:.3g}")
            print(f"  band plot: {png}")
    return 0


def _cmd_animate(args) -> int:
    from ski_fmu.runs import load_run

    run = load_run(args.run)
    if not args.fps > 0:
        raise UserError(f"--fps must be a positive number of frames per simulated second, got {args.fps}")
    if args.stop_time is not None and not args.stop_time > 0:
        raise UserError(f"--stop-time must be a positive time in s, got {args.stop_time}")
    if args.still is not None and not args.still >= 0:
        raise UserError(f"--still must be a time >= 0 s, got {args.still}")
    still = args.still is not None
    out = args.out or (f"out/still_{run.name}_{args.law}_{args.still:.2f}s.png" if still
                       else f"out/animate_{run.name}_{args.law}.gif")
    from ski_fmu.animation import check_output, record_run, write_animation, write_still
    out = check_output(out, still=still)                  # a bad suffix before any work
    title = f"{run.name}, {args.law}" + (f", schedule {Path(args.schedule).name}" if args.schedule else "")
    form = _form_from_args(args)
    if form is not None:
        title += ", " + ", ".join(f"{k} {v}" for k, v in form.changes().items())
    rec = record_run(run, args.law, fps=args.fps, schedule=args.schedule, stop_time=args.stop_time,
                     progress=not args.quiet and None, form=form)
    res = rec.result
    if still:
        if args.still > res.t[-1] + 0.5 / args.fps:
            raise UserError(f"--still {args.still:g}: the run's last frame is at t = {res.t[-1]:.2f} s")
        k = rec.frame_at(args.still)
        path = write_still(rec, args.still, out, title=title)
        print(f"{run.name} {res.law}: the frame at t = {res.t[k]:.2f} s (speed {res.speed[k]:.2f} "
              f"m/s, attack angle {res.attack[k]:+.2f} deg): {path}")
        return 0
    path = write_animation(rec, out, title=title, progress=not args.quiet and None)
    print(f"{run.name} {res.law}: {rec.n_frames} frames, t = 0-{res.t[-1]:.2f} s at {args.fps:g} "
          f"frames per simulated second, played in real time: {path} "
          f"({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_reproduce(args) -> int:
    from harness.reproduce import DEFAULT_OUT, reproduce
    from harness.tracks import load_track

    surveys = {}
    for spec in args.survey or []:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise UserError(f"--survey must be RUN=FILE.csv, got {spec!r}")
        surveys[name] = load_track(path)
    runs = args.runs or ["WC", "XT"]
    for name in surveys:
        if name not in runs:
            raise UserError(f"--survey {name}=...: {name} is not among the runs ({', '.join(runs)})")
    if args.uncertainty is not None:
        _check_uncertainty(args.uncertainty)
    if args.max_sims < 3:
        raise UserError(f"--max-sims must be at least 3 (a fit needs a point and its two "
                        f"differences), got {args.max_sims}")
    if args.via == "fmu":
        from fmu_src.run import DEFAULT_FMU
        fmu = Path(args.fmu or DEFAULT_FMU)
        if not fmu.is_file():
            raise UserError(f"{fmu} not found: run 'ski-fmu build' first (needed by --via fmu)")
    out = Path(args.out or DEFAULT_OUT)
    doc = reproduce(runs=runs, out=out, json_path=args.json, surveys=surveys, workers=args.workers,
                    max_sims=args.max_sims, via=args.via, fmu=args.fmu,
                    progress=False if args.quiet else None, uncertainty=args.uncertainty,
                    seed=args.seed)
    from harness.report import table
    print()
    print(table(doc))
    print()
    for name, rd in doc["runs"].items():
        u = rd.get("uncertainty")
        if u:
            from harness.uncertainty import band_text
            print(f"{name} uncertainty ({u['n']} runs): run time {band_text(u['run_time_s'])} s "
                  f"(T = {rd['table1_run_time_s']:g} s {'inside' if u['run_time_within'] else 'outside'}); "
                  f"band half-width {u['half_width_at_max_deviation_m']:.2f} m at the largest deviation; "
                  f"{100 * u['survey_share_within']:.0f} % of the survey inside")
    print(f"report: {doc['report']}  (figures and reproduce.json in {out}/; "
          f"{doc['wall_time_s']:.0f} s wall)")
    return 0


def _cmd_diagnose(args) -> int:
    from harness.diagnosis import diagnose
    from harness.diagnosis.report import fmt, verdict_text, write
    from harness.tracks import load_track
    from ski_fmu.runs import load_run

    run = load_run(args.run)
    survey = load_track(args.track)
    cands = None
    if args.candidates:
        cands = [c.strip() for c in args.candidates.split(",") if c.strip()]
    doc = diagnose(run, survey, baseline=args.baseline, candidates=cands, workers=args.workers,
                   progress=False if args.quiet else None,
                   log=(lambda m: None) if args.quiet else (lambda m: print("  " + m, file=sys.stderr)))
    out = Path(args.out or Path("results") / f"diagnose_{run.name}")
    report = write(doc, survey, out)
    print(f"{run.name} against {survey.path} (baseline {args.baseline}): verdict "
          f"{verdict_text(doc)}")
    if doc.get("verdict_note"):
        print(f"  {doc['verdict_note']}")
    for w in doc.get("waterfall", [])[1:]:
        print(f"  + {verdict_text(w['added'])}: Eq. 8 {w['max_deviation_m']:.3f} m "
              f"({fmt(w['shrink_max_deviation'], '.1f')}x), " + "; ".join(
                  f"{n} " + ", ".join(f"{v:.3g} +- {w['params_sd'][n].get(q, float('nan')):.2g}"
                                      for q, v in pv.items()) for n, pv in w["params"].items()))
    for flag in doc.get("attribution_flags", []):
        print(f"  note: {flag}")
    for iv in doc["where_detail"]["intervals"]:
        print(f"  beyond the noise from {iv['s_from_m']:.1f} to {iv['s_to_m']:.1f} m ({iv['direction']}, "
              f"{iv['phase']}, peak {iv['peak_offset_m']:+.2f} m)")
    print(f"  Eq. 8 {doc['max_deviation_before_m']:.3f} -> {doc['max_deviation_after_m']:.3f} m; "
          f"run-time error {fmt(doc['run_time_error_before_s'], '+.3f')} -> "
          f"{fmt(doc['run_time_error_after_s'], '+.3f')} s")
    print(f"  report: {report} ({doc['simulations']} simulations, {doc['wall_time_s']:.0f} s)")
    if args.json:
        Path(args.json).write_text((out / "diagnosis.json").read_text())
    return 0


def _cmd_diagnose_benchmark(args) -> int:
    from harness.benchmark import run_benchmark
    if args.cases < 1:
        raise UserError(f"--cases must be at least 1, got {args.cases}")
    run_benchmark(args.cases, args.seed, json_path=args.json, out=args.out, quick=args.quick,
                  progress=not args.quiet, evidence_fit=False if args.no_evidence else None,
                  population=args.population)
    return 0


def _cmd_sweep(args) -> int:
    from harness.sweep import SweepError, run_sweep
    try:
        doc = run_sweep(args.run, args.param or [], samples=args.samples, seed=args.seed, law=args.law,
                        out=args.out, workers=args.workers, scheduler=args.scheduler,
                        progress=False if args.quiet else None, schedule=args.schedule)
    except SweepError as exc:
        raise UserError(str(exc)) from None
    print(f"sweep of {doc['run']} ({doc['law']}): {doc['points']} points ({doc['design']}), "
          f"{doc['computed']} computed, {doc['cached']} from the cache, {doc['not_reached']} did not "
          f"reach the track length; {doc['wall_time_s']:.0f} s")
    print(f"  wrote {Path(args.out) / 'sweep.csv'}, " + ", ".join(
        ["sweep.json"] + [Path(f).name for f in doc.get("figures", [])]))
    for point, err in doc.get("errors", {}).items():
        print(f"  {point}: {err}")
    return 0


def _cmd_build(args) -> int:
    from fmu_src.build import build_all
    from fmu_src.native.sledge_data import SledgeConfig
    configs = [SledgeConfig.parse(c) for c in args.sledge_config]
    paths = build_all(args.out, progress=print, sledge_configs=configs)
    for name, p in paths.items():
        print(f"  {p}")
    return 0


def _cmd_check(args) -> int:
    from fmu_src.check import check
    failed = 0
    for f in args.fmu:
        print(f"{f}:")
        problems = check(f)
        for p in problems:
            print(f"    {p}")
        failed += bool(problems)
    print(f"{len(args.fmu) - failed} of {len(args.fmu)} FMUs passed")
    return 1 if failed else 0


def _cmd_bench(args) -> int:
    from fmu_src import bench as fmu_bench
    from ski_fmu import bench as contact_bench

    from . import bench
    if args.runs and args.what != "model-form":
        raise UserError(f"bench {args.what} takes --run, not positional runs ({' '.join(args.runs)})")
    baseline = None
    if args.what in ("contact", "run") and not args.no_baseline:
        if args.repeats < 1:
            raise UserError(f"--repeats must be at least 1, got {args.repeats}")
        from harness.baseline import build
        baseline = build()                       # first, so that a missing commit stops at once
    if args.what == "contact":
        figures = contact_bench.bench_contact(n_sub=args.n_sub, repeat=args.repeat)
        if baseline is not None:
            from harness.baseline import contact_side_by_side
            figures["side_by_side"] = contact_side_by_side(baseline, n_sub=args.n_sub,
                                                           repeat=args.repeat)
        if args.json:
            bench.write_json(figures, args.json)
    elif args.what == "run":
        bench.bench_run(args.run, json_path=args.json, rounds=args.rounds, baseline=baseline,
                        repeats=args.repeats)
    elif args.what == "convergence":
        bench.bench_convergence(args.run, json_path=args.json, plot=args.plot, out=args.out)
    elif args.what == "robustness":
        bench.bench_robustness(json_path=args.json)
    elif args.what == "fmu":
        fmu_bench.bench_fmu(args.run, args.fmu, json_path=args.json)
    elif args.what == "s-turn":
        try:
            fmu_bench.bench_s_turn(str(Path(args.fmu).parent), json_path=args.json)
        except FileNotFoundError as exc:
            raise UserError(str(exc)) from None
    elif args.what == "model-form":
        from harness.modelform import DEFAULT_OUT, RUNS, study
        from ski_fmu.runs import load_run
        runs = args.runs or list(RUNS)
        for r in runs:
            load_run(r)                      # a bad name or file: one clear line before any work
        study(runs, out=args.out or DEFAULT_OUT, json_path=args.json, workers=args.workers,
              refit=args.refit)
    return 0


def _cmd_synth(args) -> int:
    from harness.synth import SYNTH_CONFIG, check_writable, synthesize, write_survey

    from ski_fmu.effects import parse_effects
    from ski_fmu.runs import load_run

    run = load_run(args.run)
    effects = parse_effects(args.effect or [])
    if not args.noise >= 0:
        raise UserError(f"--noise must be a standard deviation >= 0 m, got {args.noise}")
    if not args.spacing > 0:
        raise UserError(f"--spacing must be a positive distance in m, got {args.spacing}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    snow = _snow_from_args(run, args) if (args.H is not None or args.p_star is not None) else None
    from dataclasses import replace
    cfg = SYNTH_CONFIG
    if args.dt is not None:
        if not 0 < args.dt < 0.01:
            raise UserError(f"--dt must be in (0, 0.01) s, got {args.dt}")
        cfg = replace(cfg, dt=args.dt, record_interval=max(cfg.record_interval, args.dt))
    if args.n_sub is not None:
        if args.n_sub < 1:
            raise UserError(f"--n-sub must be a positive integer, got {args.n_sub}")
        cfg = replace(cfg, n_sub=args.n_sub)
    check_writable(args.out)
    if args.truth:
        check_writable(args.truth)
    track, truth = synthesize(args.run, law=args.law, effects=effects, snow=snow, noise=args.noise,
                              spacing=args.spacing, times=args.times, seed=args.seed,
                              progress=not args.quiet and None, config=cfg, out=args.out)
    write_survey(args.out, track)
    if args.truth:
        Path(args.truth).write_text(json.dumps(truth))
    reached = "" if truth["reached_track_length"] else " (track length NOT reached)"
    print(f"{run.name} {truth['law']}, effects: {track.meta['effects']}: {len(track)} points"
          f"{' with times' if args.times else ''}, run_time_s {track.meta['run_time_s']} "
          f"(simulated {truth['run_time_s']:.3f} s{reached}), wall {truth['wall_time_s']:.0f} s")
    print(f"  wrote {args.out}" + (f" and {args.truth}" if args.truth else ""))
    return 0


def _scheduler_option(parser) -> None:
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="Dask scheduler (tls://HOST:PORT, or tcp:// on a loopback or private "
                             "address) to run the simulations on (default: $SKI_FMU_SCHEDULER, "
                             "else the local processes; docs/cluster.md)")
    parser.add_argument("--insecure", action="store_true",
                        help="accept a tcp:// scheduler that is not on a loopback or private "
                             "address (it runs any code its clients send)")


class _LazyEpilogFormatter(argparse.RawDescriptionHelpFormatter):
    """RawDescriptionHelpFormatter whose texts may be functions, called when the help is
    formatted: a subcommand's epilog built from its module's tables costs that module's import
    only when its ``--help`` is printed (the parser itself loads no subcommand module)."""

    def add_text(self, text):
        super().add_text(text() if callable(text) else text)


def _sweep_epilog() -> str:
    from harness.sweep import OUTPUT_HELP, PARAMS
    return ("parameters (--param NAME=LO:HI:N):\n" + "\n".join(
                f"  {p.name:<17} {p.unit:<7} {p.help}" for p in PARAMS.values())
            + "\n\nsweep.csv columns after the parameters:\n" + "\n".join(
                f"  {k:<17} {v}" for k, v in OUTPUT_HELP.items())
            + "\n\nPoints are cached in OUT/points: run the same command again to continue "
              "a stopped sweep.")


def _synth_epilog() -> str:
    from ski_fmu.effects import effects_help
    return "effects (--effect NAME=V[,V...]):\n  " + effects_help().replace("\n", "\n  ")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ski-fmu", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="contact forces of a demo carving pose (both laws)")
    d.add_argument("--ski", default="WC", help="shipped ski name or ski JSON path (default WC)")
    d.add_argument("--json", help="write the forces as JSON to this file")
    d.add_argument("--out", default="out", help="folder for the plot (default: out)")
    d.set_defaults(func=_cmd_demo)
    s = sub.add_parser("simulate", help="simulate a run with the in-process engine")
    s.add_argument("run", help="shipped run name (WC, XT) or run JSON path")
    s.add_argument("--law", choices=["elastic", "hypoplastic"], default="hypoplastic")
    s.add_argument("--H", type=float, help="snow hardness, N/mm^3 (default: the paper's fit)")
    s.add_argument("--p-star", type=float, help="ultimate shear pressure, kPa (default: the paper's fit)")
    s.add_argument("--v0", type=float, help="start speed, m/s (default: Table 1)")
    s.add_argument("--via", choices=["engine", "fmu"], default="engine")
    s.add_argument("--integrator", choices=["implicit", "explicit", "implicitfast", "discrete"],
                   default="implicit",
                   help="implicit (default: the snow contact's Jacobian inside a linearly implicit "
                        "step) or explicit (the accuracy reference: --integrator explicit --dt 2.5e-5); "
                        "implicitfast, discrete: MuJoCo's, the contact explicit")
    s.add_argument("--dt", type=float, help="step, s (default 1e-3 implicit, 5e-5 otherwise: the "
                                            "converged ones)")
    s.add_argument("--stop-time", type=float, help="stop at this time instead of at the track length s")
    s.add_argument("--json", help="write the result JSON (docs/contracts.md) to this file")
    s.add_argument("--out", default="out", help="folder for the track plot (default: out)")
    s.add_argument("--quiet", action="store_true", help="no progress display")
    s.add_argument("--fmu", help="container FMU for --via fmu (default build/SledgeOnSnow.fmu; "
                                 "with --schedule build/SledgeOnSnowSchedule.fmu)")
    s.add_argument("--schedule", metavar="F.csv",
                   help="the skier's actions over time: CSV t_s,edge_angle_deg,lean_m (docs/contracts.md), "
                        "linear between rows, held after the last (e.g. examples/s-turn.csv)")
    s.add_argument("--uncertainty", type=int, metavar="N",
                   help="also N Monte Carlo runs over Table 1's H +- sd and p* +- sd (log-normal, "
                        "around the simulated snow): the 5-95 %% band of the track and run time")
    s.add_argument("--v0-sd", type=float, help="with --uncertainty: sd of v0, m/s (default: v0 exact)")
    s.add_argument("--seed", type=int, default=0, help="with --uncertainty: random seed (default 0)")
    s.add_argument("--binding", choices=["block", "plate", "toe", "paper"],
                   help="how the boots hold the skis (default block; paper: toe pivot, plate, "
                        "sliding heel: docs/model-form.md)")
    s.add_argument("--memory", action="store_true",
                   help="the snow's memory gives e_max of the hypoplastic law instead of the "
                        "paper's frontal rule (docs/snow-memory.md)")
    s.set_defaults(func=_cmd_simulate)
    an = sub.add_parser("animate", help="a run you can watch: the skis from above and each ski's "
                                        "edge depth, e_max and normal load, frame by frame")
    an.add_argument("run", help="shipped run name (WC, XT) or run JSON path")
    an.add_argument("--law", choices=["elastic", "hypoplastic"], default="hypoplastic")
    an.add_argument("--schedule", metavar="F.csv", help="the skier's actions over time (as for simulate)")
    an.add_argument("--out", metavar="F.gif|F.mp4",
                    help="the animation: .gif (Pillow) or .mp4 (needs ffmpeg); with --still a .png "
                         "(default out/animate_RUN_LAW.gif, out/still_RUN_LAW_Ts.png)")
    an.add_argument("--fps", type=float, default=25.0,
                    help="frames per simulated second, played in real time (default 25)")
    an.add_argument("--stop-time", type=float, help="end the run at this time, s (default: at the "
                                                    "track length s)")
    an.add_argument("--still", type=float, metavar="T", help="write only the frame at time T, s, as a PNG")
    an.add_argument("--quiet", action="store_true", help="no progress display")
    an.add_argument("--binding", choices=["block", "plate", "toe", "paper"],
                    help="how the boots hold the skis (as for simulate)")
    an.add_argument("--memory", action="store_true", help="the snow's memory (as for simulate)")
    an.set_defaults(func=_cmd_animate)
    r = sub.add_parser("reproduce", help="the paper's results for WC and XT: fits, report, figures")
    r.add_argument("--json", help="also write the result JSON (docs/contracts.md) to this file")
    r.add_argument("--out", help="folder for report.md, figures and reproduce.json "
                                 "(default: results/reproduce)")
    r.add_argument("--via", choices=["engine", "fmu"], default="engine",
                   help="fmu: also run the final fitted simulations through the container FMU")
    r.add_argument("--fmu", help="container FMU for --via fmu (default build/SledgeOnSnow.fmu)")
    r.add_argument("--runs", nargs="+", metavar="RUN", help="runs to reproduce (default: WC XT)")
    r.add_argument("--survey", action="append", metavar="RUN=FILE.csv",
                   help="use this survey for RUN instead of the shipped one (repeatable)")
    r.add_argument("--workers", type=int, help="processes (default: one per core)")
    r.add_argument("--max-sims", type=int, default=16, help="simulations per fit (default 16)")
    r.add_argument("--uncertainty", type=int, metavar="N",
                   help="N Monte Carlo runs per run over Table 1's H and p* sd around the predicted "
                        "run: the 5-95 %% band in the track figure, report and JSON")
    r.add_argument("--seed", type=int, default=0, help="with --uncertainty: random seed (default 0)")
    _scheduler_option(r)
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.set_defaults(func=_cmd_reproduce)
    dg = sub.add_parser("diagnose", help="where a run departs from a survey, which effect, how far it shrinks")
    dg.add_argument("--run", required=True, help="shipped run name (WC, XT) or run JSON path")
    dg.add_argument("--track", required=True, help="survey CSV: x_m,y_m[,t_s] in the slope frame (docs/contracts.md)")
    dg.add_argument("--baseline", choices=["elastic", "hypoplastic"], default="hypoplastic")
    dg.add_argument("--candidates", help="comma-separated effects to consider (default: the library)")
    dg.add_argument("--json", help="also write the diagnosis JSON (docs/contracts.md) to this file")
    dg.add_argument("--out", help="folder for diagnosis.md and figures (default: results/diagnose_RUN)")
    dg.add_argument("--workers", type=int, help="processes (default: one per core)")
    _scheduler_option(dg)
    dg.add_argument("--quiet", action="store_true", help="no progress display")
    dg.set_defaults(func=_cmd_diagnose)
    db = sub.add_parser("diagnose-benchmark", help="blind virtual surveys diagnosed: confusion matrix")
    db.add_argument("--cases", type=int, default=24)
    db.add_argument("--seed", type=int, default=0)
    db.add_argument("--json", help="write the cases, verdicts and matrix as JSON")
    db.add_argument("--out", help="folder for the cases' surveys and diagnoses")
    db.add_argument("--quick", action="store_true", help="coarse settings (the CI-sized version)")
    db.add_argument("--population", choices=("perturbed", "own"), default="perturbed",
                    help="perturbed: surveys of a perturbed simulator (modelling choices and "
                         "construction values drawn per case; benchmark v2, the default); own: "
                         "surveys of our own model (the first benchmark)")
    db.add_argument("--no-evidence", action="store_true",
                    help="own population: skip the truth-evidence fit after each library case "
                         "(about 10 simulations; the perturbed population always runs it: its "
                         "floor needs it)")
    _scheduler_option(db)
    db.add_argument("--quiet", action="store_true")
    db.set_defaults(func=_cmd_diagnose_benchmark)
    sw = sub.add_parser("sweep", help="parameter study of a run: a grid or Latin hypercube over snow, "
                                      "construction and set-up parameters",
                        formatter_class=_LazyEpilogFormatter, epilog=_sweep_epilog)
    sw.add_argument("run", help="shipped run name (WC, XT) or run JSON path")
    sw.add_argument("--param", action="append", metavar="NAME=LO:HI:N",
                    help="a parameter and its range (repeatable; NAME=V for a single value)")
    sw.add_argument("--samples", type=int, help="a Latin hypercube of this many points over the "
                                                "ranges instead of the grid (N ignored)")
    sw.add_argument("--seed", type=int, default=0, help="the Latin hypercube's seed (default 0)")
    sw.add_argument("--law", choices=["elastic", "hypoplastic"], default="hypoplastic")
    sw.add_argument("--schedule", metavar="F.csv", help="the skier's actions of every point (as for "
                                                         "simulate; then edge_angle_deg and lean_m are not swept)")
    sw.add_argument("--out", default="results/sweep", help="folder for sweep.csv, sweep.json, figures "
                                                          "and the point cache (default results/sweep)")
    sw.add_argument("--workers", type=int, help="processes (default: one per core)")
    _scheduler_option(sw)
    sw.add_argument("--quiet", action="store_true", help="no progress display")
    sw.set_defaults(func=_cmd_sweep)
    bu = sub.add_parser("build", help="build SkiSnowContact.fmu, SkiSnowContact3.fmu, Sledge.fmu, "
                                      "Sledge3.fmu, SledgeOnSnow.fmu and .ssp, SkierSchedule.fmu, "
                                      "SkierSchedule3.fmu, "
                                      "SledgeOnSnowSchedule.ssp and .fmu (the S-turn)")
    bu.add_argument("--out", default="build", help="output folder (default: build)")
    bu.add_argument("--sledge-config", action="append", default=[],
                    metavar="LEFT,RIGHT,SLEDGE,EDGE_DEG,ACTUATED",
                    help="a sledge configuration Sledge.fmu holds besides the shipped runs' "
                         "(skis, sledge file, the edge angle it is built at, servos 0/1), e.g. "
                         "XT,WC,default,40,1; repeatable")
    bu.set_defaults(func=_cmd_build)
    ch = sub.add_parser("check", help="FMU compliance: fmpy validate, fmutool -check, lifecycle")
    ch.add_argument("fmu", nargs="+", help="FMU files")
    ch.set_defaults(func=_cmd_check)
    b = sub.add_parser("bench", help="benchmarks that print figures")
    b.add_argument("what", choices=["contact", "run", "convergence", "robustness", "fmu", "s-turn", "model-form"],
                   help="contact: µs per contact evaluation; run: wall time and accuracy of whole "
                        "runs, the engine before the native step beside today's; convergence: track "
                        "error against wall time of the schemes and steps; robustness: whole runs over "
                        "snow x0.5-x3 and every effect's range; fmu: the FMUs against the kernel "
                        "and the engine; s-turn: the S-turn's co-simulations (FMPy container, "
                        "libcosim) against the engine; model-form: every "
                        "modelling choice and construction estimate moved, one at a time")
    b.add_argument("runs", nargs="*", metavar="RUN",
                   help="model-form: the runs (default: WC XT; a shipped name or a run JSON)")
    b.add_argument("--run", default="WC")
    b.add_argument("--json", help="contact, run, convergence, model-form, fmu: write the JSON here")
    b.add_argument("--out", help="model-form, convergence: figure folder (default results/model-form, "
                                 "results)")
    b.add_argument("--plot", action="store_true", help="convergence: the front as a figure")
    b.add_argument("--rounds", type=int, default=1, help="run: timed runs taking turns (best of)")
    b.add_argument("--no-baseline", action="store_true",
                   help="contact, run: skip the side-by-side comparison with the baseline build of "
                        "a972729 (built on first use: docs/performance.md)")
    b.add_argument("--repeats", type=int, default=3,
                   help="run: simulate WC and XT this many times in each tree, taking turns, "
                        "beside the baseline (default 3)")
    b.add_argument("--workers", type=int, help="model-form: parallel simulations (default: one per core)")
    b.add_argument("--refit", action="store_true",
                   help="model-form: also fit the default's snow (and an edge-angle offset) to a survey "
                        "of the bending-plate model (about 5 more minutes)")
    b.add_argument("--fmu", default="build/SledgeOnSnow.fmu",
                   help="container FMU for 'bench fmu'; its folder holds the FMUs of 'bench s-turn'")
    b.add_argument("--n-sub", type=int, default=16)
    b.add_argument("--repeat", type=int, default=20000)
    b.set_defaults(func=_cmd_bench)
    sy = sub.add_parser("synth", help="virtual survey: simulate a run (higher fidelity, effects), "
                                      "sample theodolite-like noisy points, write a survey CSV",
                        formatter_class=_LazyEpilogFormatter, epilog=_synth_epilog)
    sy.add_argument("run", help="shipped run name (WC, XT) or run JSON path")
    sy.add_argument("--law", choices=["elastic", "hypoplastic"], default="hypoplastic")
    sy.add_argument("--effect", action="append", metavar="NAME=V[,V...]",
                    help="add an effect (repeatable; list below)")
    sy.add_argument("--H", type=float, help="snow hardness, N/mm^3 (default: the paper's fit)")
    sy.add_argument("--p-star", type=float, help="ultimate shear pressure, kPa (default: the paper's fit)")
    sy.add_argument("--noise", type=float, default=0.03, help="survey noise sigma on x and y, m (default 0.03)")
    sy.add_argument("--spacing", type=float, default=2.0,
                    help="mean distance between points along the track, m (default 2; each x U(0.75, 1.25))")
    sy.add_argument("--times", action="store_true", help="add point times t_s (noise 0.02 s)")
    sy.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sy.add_argument("--out", required=True, help="survey CSV to write")
    sy.add_argument("--truth", help="also write the truth JSON (noise-free track, effects, ...) here")
    sy.add_argument("--dt", type=float, help="simulation step, s (default: the synth fidelity, 5e-4, implicit)")
    sy.add_argument("--n-sub", type=int, help="sub-segments per segment (default: the synth fidelity, 24)")
    sy.add_argument("--quiet", action="store_true", help="no progress display")
    sy.set_defaults(func=_cmd_synth)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    # No command renders with MuJoCo: without this, importing mujoco imports GLFW and searches
    # the system for its library (80 ms of the 140 ms import). A MUJOCO_GL set by the user wins.
    os.environ.setdefault("MUJOCO_GL", "disable")
    if getattr(args, "scheduler", None):
        # one switch for every pool of the command (harness.jobs.make_pool reads it)
        from harness.jobs import SCHEDULER_VARIABLE
        os.environ[SCHEDULER_VARIABLE] = args.scheduler
    if getattr(args, "insecure", False):
        from harness.jobs import INSECURE_VARIABLE
        os.environ[INSECURE_VARIABLE] = "1"
    try:
        if hasattr(args, "scheduler"):     # the scheduler's address judged before any work
            from harness.jobs import check_scheduler
            check_scheduler()
        return args.func(args)
    except (UserError, ValueError, OSError, RuntimeError) as exc:   # ScheduleError is a ValueError
        print(f"ski-fmu {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def console_main() -> None:
    """The ``ski-fmu`` command: :func:`main`, then exit with its status."""
    rc = main()
    # The command is done. The interpreter's teardown would still search every object for
    # reference cycles (0.1 s with numpy and MuJoCo loaded, 0.3 s with matplotlib too, measured
    # beside other work); frozen, they are left to the process's exit. The atexit handlers run.
    gc.freeze()
    sys.exit(rc)


if __name__ == "__main__":
    console_main()
