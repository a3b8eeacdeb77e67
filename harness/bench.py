"""Benchmarks of whole runs that print figures (not timed tests): ``ski-fmu bench run``,
``convergence``, ``robustness`` (``bench model-form`` is harness.modelform's study). The contact
kernel's benchmark is ski_fmu/bench.py, the FMUs' and the S-turn's fmu_src/bench.py."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def legacy_python_run(run="WC", law: str = "hypoplastic", dt: float = 5e-5, stop_time=None):
    """The engine as it was before the native step (``ski-fmu`` 0.1 up to issue 14): the same
    explicit coupling with Python between MuJoCo and the contact at every step (segment poses
    out, ContactModel.evaluate_into, forces in, mj_step2, mj_step1), the checks every 1 ms and a
    record every 10 ms. Kept only as the side-by-side baseline of ``bench run`` ("today's run")
    and as an oracle in the tests; the product path is ski_fmu.engine. Returns a dict: t, ref
    (n, 2), run_time, reached, wall_s."""
    import math

    from ski_fmu.engine import EngineConfig, build_models, launch
    from ski_fmu.runs import load_run
    wall0 = time.perf_counter()
    run = load_run(run)
    cfg = EngineConfig(integrator="explicit", dt=dt)
    law, snow, mbs, contact, _ = build_models(run, law, run.paper_snow(), run.phi_deg, run.v0, cfg)
    m, d = mbs.model, mbs.data
    result = contact.new_result()

    def step():
        out = contact.evaluate_into(*mbs.segment_state(), result)
        mbs.apply_forces(out.force, out.torque)
        mbs.step2()
        mbs.step1()

    mbs.reset(run.phi_deg, 0.0, bend="howe")
    g_full = m.opt.gravity.copy()
    m.opt.gravity[:] = (0.0, 0.0, g_full[2])
    mbs.step1()
    for _ in range(int(round(cfg.settle_time / dt))):
        step()
    m.opt.gravity[:] = g_full
    launch(mbs, run.phi_deg, run.v0)
    t_end = stop_time if stop_time is not None else cfg.time_limit_factor * run.run_time
    n_steps = int(math.ceil(t_end / dt - 1e-9))
    rec_every = int(round(cfg.record_interval / dt))
    chk_every = int(round(cfg.check_interval / dt))
    mbs.step1()
    ts, refs = [d.time], [d.xpos[mbs.ref_body, 0:2].copy()]
    last = refs[0].copy()
    length, reached, run_time = 0.0, False, t_end
    for k in range(1, n_steps + 1):
        step()
        if k % chk_every == 0 or k == n_steps:
            xy = d.xpos[mbs.ref_body, 0:2]
            if not np.all(np.isfinite(xy)):
                raise RuntimeError(f"legacy run diverged at t = {d.time:.3f} s")
            step_len = math.hypot(xy[0] - last[0], xy[1] - last[1])
            if stop_time is None and length + step_len >= run.track_length:
                frac = (run.track_length - length) / step_len if step_len > 0 else 1.0
                run_time = d.time - (1.0 - frac) * chk_every * dt
                reached = True
                ts.append(d.time)
                refs.append(xy.copy())
                break
            length += step_len
            last[:] = xy
        if k % rec_every == 0:
            ts.append(d.time)
            refs.append(d.xpos[mbs.ref_body, 0:2].copy())
    if not reached:
        run_time = float(d.time)
    return {"t": np.array(ts), "ref": np.array(refs), "run_time": float(run_time),
            "reached": reached, "wall_s": time.perf_counter() - wall0}


def write_json(figures: dict, path) -> Path:
    """``figures`` as JSON at ``path`` (its folder made), and a line saying so."""
    return _write_json(figures, path, path)


def _write_json(figures: dict, json_path, default: Path) -> Path:
    import json
    path = Path(json_path or default)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2))
    print(f"figures written to {path}")
    return path


def _gripping_deviation(sim, ref, grip_t) -> float:
    """Eq. 8 of the points of ``sim`` up to the reference's grip loss (all if it keeps grip)."""
    from .metrics import max_deviation
    k = sim.t <= grip_t if grip_t is not None else np.ones(len(sim.t), bool)
    return max_deviation(sim.ref[k], ref.ref)


def _grip_loss(sim):
    from .reproduce import grip_loss_time
    return grip_loss_time(sim)


def bench_run(run: str = "WC", json_path=None, rounds: int = 1, baseline=None,
              repeats: int = 3) -> dict:
    """Wall time and accuracy of whole runs, side by side in one process: the engine before the
    native step (legacy_python_run: explicit, dt 5e-5 s, Python per step), the native explicit
    step at 5e-5 s, and the default (native, implicit, dt 1e-3 s), each against the explicit
    reference at 2.5e-5 s -- for the hypoplastic law on ``run`` and on XT (or WC), with the
    paper's snow: Eq. 8 track deviation and running-time difference; and the elastic law on
    ``run``, compared by the time of grip loss (the spin-out after it is chaotic). ``rounds`` > 1
    repeats the timed runs taking turns (best wall time of each). With ``baseline`` (the
    directory of harness.baseline's build) also ``simulate`` of ``run`` and of the other run in
    this tree and in the baseline, ``repeats`` times taking turns (harness.baseline
    runs_side_by_side: key ``side_by_side``). Prints a table and writes JSON (``json_path``,
    default results/bench-run.json)."""
    from ski_fmu.engine import EngineConfig, simulate
    from ski_fmu.runs import load_run

    from .metrics import max_deviation
    name = load_run(run).name
    other = "XT" if name != "XT" else "WC"
    ref_cfg = EngineConfig(integrator="explicit", dt=2.5e-5)
    exp_cfg = EngineConfig(integrator="explicit")
    new_cfg = EngineConfig()
    simulate(name, stop_time=0.01, progress=False)        # warm-up: load and compile caches
    rows, figures = [], {"runs": {}}
    for r in (name, other):
        ref = simulate(r, config=ref_cfg, progress=False)
        legacy, native_exp, native = [], [], []
        for _ in range(rounds):
            if r == name:
                legacy.append(legacy_python_run(r))
            native_exp.append(simulate(r, config=exp_cfg, progress=False))
            native.append(simulate(r, config=new_cfg, progress=False))
        entry = {"reference": {"integrator": "explicit", "dt_s": 2.5e-5, "wall_s": ref.wall_time,
                               "run_time_s": ref.run_time}}
        if legacy:
            lg = min(legacy, key=lambda x: x["wall_s"])
            entry["legacy_python"] = {
                "integrator": "explicit (Python per step)", "dt_s": 5e-5, "wall_s": lg["wall_s"],
                "max_deviation_m": max_deviation(lg["ref"], ref.ref),
                "run_time_error_s": lg["run_time"] - ref.run_time}
        for key, sims in (("native_explicit", native_exp), ("default", native)):
            best = min(sims, key=lambda x: x.wall_time)
            entry[key] = {"integrator": best.config.integrator, "dt_s": best.config.dt,
                          "wall_s": best.wall_time, "max_deviation_m": max_deviation(best.ref, ref.ref),
                          "max_deviation_gripping_m": _gripping_deviation(best, ref, _grip_loss(ref)),
                          "run_time_error_s": best.run_time - ref.run_time,
                          "reached_track_length": best.reached_length}
        if "legacy_python" in entry:
            base = entry["legacy_python"]["wall_s"]
            for key in ("native_explicit", "default"):
                entry[key]["speedup_vs_legacy"] = base / entry[key]["wall_s"]
        figures["runs"][r] = entry
    # elastic law: grip loss time
    ref_el = simulate(name, law="elastic", config=ref_cfg, progress=False)
    new_el = simulate(name, law="elastic", config=new_cfg, progress=False)
    g_ref, g_new = _grip_loss(ref_el), _grip_loss(new_el)
    figures["elastic"] = {"run": name, "grip_loss_reference_t_s": g_ref, "grip_loss_default_t_s": g_new,
                          "grip_loss_difference_s": None if g_ref is None or g_new is None else g_new - g_ref,
                          "default_wall_s": new_el.wall_time, "reference_wall_s": ref_el.wall_time}
    print(f"Whole runs, hypoplastic, paper snow (best of {rounds}); accuracy against the explicit "
          f"reference at dt 2.5e-5 s")
    print(f"  {'run':4} {'engine':34} {'dt [s]':>8} {'wall [s]':>9} {'speed-up':>9} {'Eq. 8 [cm]':>11} "
          f"{'run time [s]':>13}")
    for r, entry in figures["runs"].items():
        print(f"  {r:4} {'reference (explicit, native)':34} {2.5e-5:8.1e} {entry['reference']['wall_s']:9.2f}")
        for key, label in (("legacy_python", "before: explicit, Python per step"),
                           ("native_explicit", "explicit, native"), ("default", "default: implicit, native")):
            if key not in entry:
                continue
            e = entry[key]
            sp = f"{e['speedup_vs_legacy']:8.1f}x" if "speedup_vs_legacy" in e else f"{'':9}"
            print(f"  {r:4} {label:34} {e['dt_s']:8.1e} {e['wall_s']:9.2f} {sp} "
                  f"{100 * e['max_deviation_m']:11.2f} {e['run_time_error_s']:+13.4f}")
    el = figures["elastic"]
    fmt = lambda t: "never" if t is None else f"{t:.2f} s"      # noqa: E731
    print(f"  {name} elastic (spins out after its grip loss: compared by the time of grip loss, "
          f"attack > 10 deg): {fmt(el['grip_loss_reference_t_s'])} (reference), "
          f"{fmt(el['grip_loss_default_t_s'])} (default, {el['default_wall_s']:.2f} s wall)")
    if baseline is not None:
        from .baseline import runs_side_by_side
        figures["side_by_side"] = runs_side_by_side(baseline, runs=(name, other), repeats=repeats)
    _write_json(figures, json_path, Path("results") / "bench-run.json")
    return figures


# the schemes of the convergence study: (label, EngineConfig keywords)
CONVERGENCE_SCHEMES = (
    ("explicit 1e-4", dict(integrator="explicit", dt=1e-4)),
    ("explicit 5e-5", dict(integrator="explicit", dt=5e-5)),
    ("MuJoCo discrete 2e-4 (contact explicit)", dict(integrator="discrete", dt=2e-4)),
    ("implicit 2e-3", dict(dt=2e-3, check_interval=2e-3)),
    ("implicit 1e-3", dict(dt=1e-3)),
    ("implicit 5e-4", dict(dt=5e-4)),
    ("implicit 2.5e-4", dict(dt=2.5e-4)),
    ("implicit 1e-3, no pose block", dict(dt=1e-3, pose_jacobian="none")),
    ("implicit 1e-3, pose diagonal", dict(dt=1e-3, pose_jacobian="diagonal")),
    ("implicit 1e-3, differences", dict(dt=1e-3, jacobian="differences")),
)


def bench_convergence(run: str = "WC", json_path=None, plot: bool = False, out=None) -> dict:
    """The convergence front: Eq. 8 track deviation and running-time error against wall time for
    the explicit scheme at several steps, MuJoCo's discrete integrator (joint springs implicit,
    the contact explicit; MuJoCo's RK4 cannot be split into mj_step1/mj_step2) and the
    implicit scheme at several steps and Jacobian choices, each against the explicit reference
    at 2.5e-5 s (hypoplastic, the paper's snow). A scheme that diverges is reported as such.
    Prints a table, writes JSON (default results/bench-convergence-RUN.json) and, with ``plot``,
    the front as a figure (``out``, default results/)."""
    from ski_fmu.engine import EngineConfig, simulate
    from ski_fmu.runs import load_run

    from .metrics import max_deviation
    name = load_run(run).name
    simulate(name, stop_time=0.01, progress=False)
    ref = simulate(name, config=EngineConfig(integrator="explicit", dt=2.5e-5), progress=False)
    grip = _grip_loss(ref)
    print(f"{name} hypoplastic, paper snow; reference explicit dt = 2.5e-5 s: running time "
          f"{ref.run_time:.4f} s, {ref.wall_time:.1f} s wall, grip lost at "
          f"{'never' if grip is None else f'{grip:.2f} s'} (after it the track is sensitive to "
          f"any change: Eq. 8 is given for the whole run and up to the grip loss)")
    rows = []
    for label, kw in CONVERGENCE_SCHEMES:
        try:
            r = simulate(name, config=EngineConfig(**kw), progress=False)
            row = {"scheme": label, **{k: v for k, v in kw.items()}, "wall_s": r.wall_time,
                   "max_deviation_m": max_deviation(r.ref, ref.ref),
                   "max_deviation_gripping_m": _gripping_deviation(r, ref, grip),
                   "run_time_error_s": r.run_time - ref.run_time, "reached": r.reached_length}
            print(f"  {label:40} {r.wall_time:7.2f} s wall   Eq. 8 {100 * row['max_deviation_m']:6.2f} cm "
                  f"(gripping {100 * row['max_deviation_gripping_m']:5.2f} cm)   "
                  f"running time {row['run_time_error_s']:+.4f} s")
        except RuntimeError as exc:
            row = {"scheme": label, **kw, "diverged": str(exc)}
            print(f"  {label:34} diverged: {exc}")
        rows.append(row)
    figures = {"run": name, "reference": {"dt_s": 2.5e-5, "wall_s": ref.wall_time,
                                          "run_time_s": ref.run_time, "grip_loss_t_s": grip},
               "schemes": rows}
    _write_json(figures, json_path, Path("results") / f"bench-convergence-{name}.json")
    if plot:
        png = plot_convergence(figures, Path(out or "results") / f"convergence_{name}.png")
        print(f"  figure: {png}")
    return figures


def robustness_cases() -> list:
    """The sweep of ``bench robustness``: (label, run, law, snow scale (H, p*), Effects) for the
    shipped runs and both laws at H x0.5, x1, x3 and p* x0.5, x2, and every effect at both ends
    of its typical range (ski_fmu.effects.EFFECTS, 'typical'), hypoplastic."""
    from ski_fmu.effects import Effects
    cases = []
    for run in ("WC", "XT"):
        for law in ("hypoplastic", "elastic"):
            for fh, fp in ((1, 1), (0.5, 1), (3, 1), (1, 0.5), (1, 2), (0.5, 2), (3, 0.5)):
                cases.append((f"{run} {law} H x{fh:g} p* x{fp:g}", run, law, (fh, fp), Effects()))
        ends = {"air_drag": (0.2, 0.6), "speed_friction": (0.0, 0.01),
                "edge_angle_offset": (-5.0, 5.0), "slope_offset": (-1.0, 1.0),
                "snow_gradient": (-0.1, 0.1), "plastic_snow": (0.85, 0.95),
                "extra_mass": (0.0, 20.0)}
        for name, values in ends.items():
            for v in values:
                cases.append((f"{run} {name}={v:g}", run, "hypoplastic", (1, 1), Effects(**{name: v})))
        for rel in (-0.3, 0.3):
            cases.append((f"{run} hardness_step={rel:g},30", run, "hypoplastic", (1, 1),
                          Effects(hardness_step=(rel, 30.0))))
    return cases


def bench_robustness(json_path=None, check_reference: bool = True) -> dict:
    """Every case of robustness_cases at full size (whole runs, default engine): completed, or
    stopped by the model itself (a segment deeper than the ski is thick, a grip loss so strong
    the run spins out) -- which ``check_reference`` confirms by running the explicit scheme at
    5e-5 s on that case -- or a numerical failure of the implicit step. Prints one line per case
    and writes JSON (default results/bench-robustness.json)."""
    from ski_fmu.contact import Snow
    from ski_fmu.engine import EngineConfig, SimulationError, simulate
    from ski_fmu.runs import load_run
    rows = []
    t0 = time.perf_counter()
    for label, run, law, (fh, fp), eff in robustness_cases():
        sn = load_run(run).paper_snow()
        snow = Snow(H=fh * sn.H, p_star=fp * sn.p_star)
        row = {"case": label}
        try:
            r = simulate(run, law=law, snow=snow, effects=eff, progress=False)
            row.update(outcome="completed", run_time_s=r.run_time, reached=r.reached_length,
                       wall_s=r.wall_time, substeps_per_step=r.extra["implicit_substeps_per_step"],
                       fallback_steps=r.extra["implicit_fallback_steps"])
        except SimulationError as exc:
            row.update(outcome="stopped", message=str(exc))
            if check_reference:
                try:
                    simulate(run, law=law, snow=snow, effects=eff, progress=False,
                             config=EngineConfig(integrator="explicit"))
                    row["reference"] = "completed"
                except SimulationError as ref_exc:
                    row["reference"] = f"stopped: {ref_exc}"
        rows.append(row)
        extra = (f"{row['wall_s']:.1f} s wall, {row['substeps_per_step']:.2f} sub-steps a step"
                 if row["outcome"] == "completed" else f"{row['message']} | explicit: {row.get('reference')}")
        print(f"  {label:40} {row['outcome']:9} {extra}", flush=True)
    numerical = [r for r in rows if r["outcome"] == "stopped" and r.get("reference") == "completed"]
    figures = {"cases": rows, "completed": sum(r["outcome"] == "completed" for r in rows),
               "stopped_like_the_reference": sum(r["outcome"] == "stopped" and
                                                 str(r.get("reference", "")).startswith("stopped")
                                                 for r in rows),
               "numerical_failures": len(numerical), "wall_s": time.perf_counter() - t0}
    print(f"{len(rows)} cases: {figures['completed']} completed, {figures['stopped_like_the_reference']} "
          f"stopped by the model (the explicit reference stops too), {figures['numerical_failures']} "
          f"numerical failures; {figures['wall_s']:.0f} s")
    _write_json(figures, json_path, Path("results") / "bench-robustness.json")
    return figures


def plot_convergence(figures: dict, path) -> Path:
    """Track deviation against wall time, one marker per scheme (the convergence front)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for row in figures["schemes"]:
        if "wall_s" not in row:
            continue
        implicit = row.get("integrator", "implicit") == "implicit"
        color = "tab:blue" if implicit else "tab:red"
        whole = 100 * max(row["max_deviation_m"], 1e-4)
        grip = 100 * max(row["max_deviation_gripping_m"], 1e-4)
        ax.scatter(row["wall_s"], whole, marker="o" if implicit else "s", color=color)
        ax.scatter(row["wall_s"], grip, marker="o" if implicit else "s", facecolors="none",
                   edgecolors=color)
        ax.plot([row["wall_s"]] * 2, [grip, whole], color=color, lw=0.6)
        ax.annotate(row["scheme"], (row["wall_s"], whole), fontsize=7, xytext=(4, 3),
                    textcoords="offset points")
    ax.axhline(2.0, color="grey", lw=0.8, ls="--")
    ax.text(ax.get_xlim()[0], 2.0, " 2 cm", va="bottom", fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import ScalarFormatter
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(ScalarFormatter())
    ax.tick_params(which="minor", labelsize=6)
    ax.set_xlabel("wall time of the run [s]")
    ax.set_ylabel("Eq. 8 deviation from explicit dt 2.5e-5 s [cm]")
    ax.set_title(f"{figures['run']}: track error against cost (circles implicit, squares explicit;\n"
                 "filled: whole run, open: up to the reference's grip loss)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path

