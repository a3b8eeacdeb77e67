"""Benchmarks that print figures (not timed tests). ``ski-fmu bench contact``."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

COLD = """
import time
t0 = time.perf_counter()
from ski_fmu.demo import carving_pose, demo_model
model, skis = demo_model(n_sub={n_sub})
pose = carving_pose(skis)
t1 = time.perf_counter()
model.evaluate(*pose)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _batches(call, repeat: int) -> list[float]:
    """µs per call in 10 batches of repeat / 10 calls."""
    return _interleaved({"call": call}, repeat)["call"]


def _interleaved(calls: dict, repeat: int) -> dict:
    """µs per call of each of ``calls`` (name: function) in 10 batches of repeat / 10 calls,
    the batches of the different calls taking turns (so that a busy machine slows them alike)."""
    n = max(1, repeat // 10)
    out = {name: [] for name in calls}
    for _ in range(10):
        for name, call in calls.items():
            t = time.perf_counter()
            for _ in range(n):
                call()
            out[name].append((time.perf_counter() - t) / n * 1e6)
    return out


def bench_contact(n_sub: int = 16, repeat: int = 20000) -> dict:
    """µs per contact evaluation for 2 skis x 19 segments x n_sub on the demo carving pose: the C
    kernel through ContactModel (evaluate, which allocates; evaluate_into with and without the
    sub-segment detail), the C kernel's own time (the bare ctypes call with prebuilt arguments,
    less that of a call that returns at once) and so the binding's overhead, beside the numba
    oracle's kernel (ski_fmu._numba_oracle, called directly, detail included) in the same run."""
    from ._numba_oracle import Oracle, _contact_kernel, oracle_par
    from .demo import carving_pose, demo_model

    res = subprocess.run([sys.executable, "-c", COLD.format(n_sub=n_sub)], capture_output=True,
                         text=True, check=True)
    t_import, t_first = (float(v) for v in res.stdout.split())
    figures = {"cold_import_s": t_import, "cold_first_evaluate_s": t_first}
    med = statistics.median
    for law in ("hypoplastic", "elastic"):
        model, skis = demo_model(law=law, n_sub=n_sub)
        pose = [np.ascontiguousarray(a) for a in carving_pose(skis)]
        out = model.evaluate(*pose)
        in_snow = int((out.edge_depth > 0).sum())
        f = {"sub_segments": out.edge_depth.size, "in_snow": in_snow}
        full, lean = model.new_result(), model.new_result(detail=False)
        call, args, err = model._call, model._args, model._err_arg
        times = {
            "evaluate": lambda: model.evaluate(*pose),
            "into": lambda: model.evaluate_into(*pose, full),
            "into_lean": lambda: model.evaluate_into(*pose, lean),
        }
        for name in ("into", "into_lean"):                   # binds the result's pointers
            times[name]()
        out_full, out_lean = full._c_out, lean._c_out
        times["call"] = lambda: call(*args, out_full, err)
        times["call_lean"] = lambda: call(*args, out_lean, err)
        times["call_null"] = lambda: call(None, args[1], args[2], out_full, err)   # returns at once
        oracle = Oracle(model)
        par = oracle_par(model._cpar)
        o_out = (np.empty((2, 19, 7)), np.empty((2, 3)), np.empty((2, 19, n_sub, 18)))
        times["numba"] = lambda: _contact_kernel(*pose, oracle.geo, oracle.runs, par, *o_out)
        # the oracle's numbers to round-off (the kernel computes some values in other forms):
        # within 1e-12 of each field's scale (its largest |value| over the ski's rows)
        got, ref = model.evaluate(*pose)._sub, oracle.evaluate(*pose)[1]._sub
        scale = np.abs(ref).reshape(-1, ref.shape[-1]).max(axis=0)
        assert np.all(np.abs(got - ref) <= 1e-12 * np.maximum(np.abs(ref), scale)), \
            float(np.max(np.abs(got - ref) / np.maximum(scale, 1e-300)))
        for fn in times.values():
            fn()                                             # warm-up (numba: compile / cache)
        for name, b in _interleaved(times, repeat).items():
            f[name + "_median_us"], f[name + "_min_us"] = med(b), min(b)
        # the kernel alone and the binding's overhead from the best batches (the least disturbed
        # by other work on the machine)
        null = f["call_null_min_us"]
        f["c_kernel_us"] = f["call_min_us"] - null
        f["c_kernel_lean_us"] = f["call_lean_min_us"] - null
        f["binding_overhead_us"] = f["into_min_us"] - f["c_kernel_us"]
        f["binding_overhead_lean_us"] = f["into_lean_min_us"] - f["c_kernel_lean_us"]
        # kept names of earlier versions of this benchmark
        f["median_us"], f["min_us"] = f["evaluate_median_us"], f["evaluate_min_us"]
        figures[law] = f
    print(f"contact evaluation, 2 skis x 19 segments x {n_sub} sub-segments (demo carving pose; "
          "µs, median of 10 batches, best in brackets):")
    for law in ("hypoplastic", "elastic"):
        f = figures[law]
        m = lambda k: f"{f[k + '_median_us']:6.1f} ({f[k + '_min_us']:.1f})"     # noqa: E731
        print(f"  {law}: {f['in_snow']} of {f['sub_segments']} sub-segments in the snow")
        print(f"    C kernel alone      {f['c_kernel_us']:6.1f}         with detail, "
              f"{f['c_kernel_lean_us']:.1f} without (best bare ctypes call less "
              f"{f['call_null_min_us']:.2f} for a call that returns at once)")
        print(f"    numba oracle kernel {m('numba')}  with detail (called directly)")
        print(f"    evaluate_into       {m('into')}  with detail; {m('into_lean')} without "
              f"(new_result(detail=False))")
        print(f"    binding overhead    {f['binding_overhead_us']:6.1f}         with detail, "
              f"{f['binding_overhead_lean_us']:.1f} without (best evaluate_into less the kernel)")
        print(f"    evaluate            {m('evaluate')}  (allocates the result)")
    print(f"  cold start: import + model set-up {t_import:.2f} s, first evaluation {t_first:.3f} s")
    return figures


def legacy_python_run(run="WC", law: str = "hypoplastic", dt: float = 5e-5, stop_time=None):
    """The engine as it was before the native step (``ski-fmu`` 0.1 up to issue 14): the same
    explicit coupling with Python between MuJoCo and the contact at every step (segment poses
    out, ContactModel.evaluate_into, forces in, mj_step2, mj_step1), the checks every 1 ms and a
    record every 10 ms. Kept only as the side-by-side baseline of ``bench run`` ("today's run")
    and as an oracle in the tests; the product path is ski_fmu.engine. Returns a dict: t, ref
    (n, 2), run_time, reached, wall_s."""
    import math

    from .engine import EngineConfig, build_models, launch
    from .runs import load_run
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


def _write_json(figures: dict, json_path, default: Path) -> Path:
    import json
    path = Path(json_path or default)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2))
    print(f"figures written to {path}")
    return path


def _gripping_deviation(sim, ref, grip_t) -> float:
    """Eq. 8 of the points of ``sim`` up to the reference's grip loss (all if it keeps grip)."""
    from harness.metrics import max_deviation
    k = sim.t <= grip_t if grip_t is not None else np.ones(len(sim.t), bool)
    return max_deviation(sim.ref[k], ref.ref)


def _grip_loss(sim):
    from harness.reproduce import grip_loss_time
    return grip_loss_time(sim)


def bench_run(run: str = "WC", json_path=None, rounds: int = 1) -> dict:
    """Wall time and accuracy of whole runs, side by side in one process: the engine before the
    native step (legacy_python_run: explicit, dt 5e-5 s, Python per step), the native explicit
    step at 5e-5 s, and the default (native, implicit, dt 1e-3 s), each against the explicit
    reference at 2.5e-5 s -- for the hypoplastic law on ``run`` and on XT (or WC), with the
    paper's snow: Eq. 8 track deviation and running-time difference; and the elastic law on
    ``run``, compared by the time of grip loss (the spin-out after it is chaotic). ``rounds`` > 1
    repeats the timed runs taking turns (best wall time of each). Prints a table and writes JSON
    (``json_path``, default results/bench-run.json)."""
    from harness.metrics import max_deviation
    from .engine import EngineConfig, simulate
    from .runs import load_run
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
    from harness.metrics import max_deviation
    from .engine import EngineConfig, simulate
    from .runs import load_run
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
    from .effects import Effects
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
    from .contact import Snow
    from .engine import EngineConfig, SimulationError, simulate
    from .runs import load_run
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


def _pose_file(md, path) -> None:
    """The input of fmu_src/native/bench.c: the token, the parameters' value references, the demo
    carving pose as the FMU's 494 inputs, the outputs to read back (loads, then the totals)."""
    from .demo import carving_pose, demo_model
    vr = {v.name: v.valueReference for v in md.modelVariables}
    _, skis = demo_model()
    pose = np.concatenate(carving_pose(skis), axis=-1).ravel()
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [f"ski[{k}].seg[{i}].{q}.{c}" for k in (1, 2) for i in range(19) for q in ("force", "torque")
            for c in "xyz"] + [f"ski[{k}].{t}" for k in (1, 2) for t in ("Fn", "Fs", "Ff")]
    params = ("H", "p_star", "mu", "v_star", "e1_ratio", "e2_ratio", "c_n", "law", "n_sub")
    lines = [f"TOKEN {md.guid}", "PARAMS " + " ".join(str(vr[n]) for n in params)]
    lines += [f"IN {r} {float(x)!r}" for r, x in zip(inputs, pose)]
    lines += [f"OUT {vr[n]}" for n in outs]
    Path(path).write_text("\n".join(lines) + "\n")


def bench_native(contact_fmu="build/SkiSnowContact.fmu", repeat: int = 2000, cycles: int = 1000) -> dict:
    """The native contact FMU (FMI 2.0 CS) against its kernel alone, side by side in one plain C
    process (fmu_src/native/bench.c, compiled with the FMU's own sources and flags): µs per
    set poses + doStep + get loads (also with one call per value, as FMPy's container makes
    them), per set + get (the ME pattern), per skc_evaluate, per tangent (one direction,
    6, 12, 24 directions in one call, fmi2GetDirectionalDerivative), and the resident memory
    after ``cycles`` instantiate/initialise/free cycles."""
    import json
    import tempfile
    import zipfile

    from fmpy import read_model_description

    from fmu_src.native import build as nb
    contact_fmu = Path(contact_fmu)
    if not contact_fmu.is_file():
        raise FileNotFoundError(f"{contact_fmu} not found: run 'ski-fmu build' first")
    with tempfile.TemporaryDirectory(prefix="skifmu_bench_") as tmp:
        unzip, exe = Path(tmp) / "fmu", Path(tmp) / "bench"
        with zipfile.ZipFile(contact_fmu) as z:
            z.extractall(unzip)
        src = unzip / "sources"
        cmd = [nb.compiler(), *nb.KERNEL_FLAGS, f"-I{src}", "-o", str(exe), str(nb.HERE / "bench.c"),
               str(src / "ski_contact.c"), str(src / "ski_json.c"), "-lm", "-ldl"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        _pose_file(read_model_description(str(contact_fmu)), Path(tmp) / "pose.txt")
        out = subprocess.run([str(exe), str(unzip), str(Path(tmp) / "pose.txt"), str(repeat), str(cycles)],
                             check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def bench_fmu(run: str = "WC", fmu: str = "build/SledgeOnSnow.fmu", json_path=None, rounds: int = 2) -> dict:
    """The native contact FMU against its kernel alone (bench_native), then the WC run through the
    container FMU against the in-process engine, taking turns for ``rounds`` rounds (the best wall
    time of each, so that a busy machine slows both alike): wall times, µs per co-simulation step,
    the largest track difference. Prints the figures and writes them as JSON (``json_path``,
    default results/bench-fmu.json)."""
    import json

    from fmu_src.run import max_track_difference, simulate_via_fmu
    from .engine import EngineConfig, simulate
    native = bench_native(Path(fmu).with_name("SkiSnowContact.fmu"))
    print(f"native contact FMU (plain C host, demo carving pose, medians of 15 batches): kernel alone "
          f"{native['kernel_us']:.1f} µs, set poses + doStep + get loads {native['fmu_cs_us']:.1f} µs "
          f"({native['fmu_cs_us'] / native['kernel_us']:.2f}x), set + get {native['fmu_me_us']:.1f} µs "
          f"({native['fmu_me_us'] / native['kernel_us']:.2f}x), one call per value as FMPy's container "
          f"{native['fmu_scalar_us']:.1f} µs ({native['fmu_scalar_us'] / native['kernel_us']:.2f}x); "
          f"same forces: {native['same_forces']}; "
          f"{native['cycles']} instantiate/free cycles: resident memory {native['rss_before_kb']} -> "
          f"{native['rss_after_kb']} kB")
    multi = ", ".join(f"{n} directions {us:.0f} µs ({native['tangents_ratio'][n]:.1f}x, "
                      f"{native['tangents_ratio'][n] / int(n):.2f}x per direction)"
                      for n, us in native["tangents_us"].items())
    print(f"  derivatives (forward mode, same batches): one direction {native['tangent_us']:.1f} µs "
          f"({native['tangent_ratio']:.2f}x the kernel), fmi2GetDirectionalDerivative "
          f"{native['fmu_dd_us']:.1f} µs ({native['fmu_dd_ratio']:.2f}x); in one call: {multi}")
    engines, containers = [], []
    for _ in range(rounds):
        # the engine at the container's scheme and step (explicit, 5e-5 s): same numbers
        engines.append(simulate(run, config=EngineConfig(integrator="explicit"), progress=False))
        containers.append(simulate_via_fmu(run, fmu=fmu))
    eng = min(engines, key=lambda r: r.wall_time)
    res = min(containers, key=lambda r: r.wall_time)
    steps = res.run_time / eng.config.dt
    diff = max_track_difference(eng.t, eng.ref, res.t, res.ref)
    print(f"{run} hypoplastic, best of {rounds} taking turns: engine {eng.wall_time:.2f} s wall, container FMU "
          f"{res.wall_time:.2f} s wall ({res.wall_time / eng.wall_time:.2f}x; {res.wall_time / steps * 1e6:.0f} µs "
          f"per co-simulation step incl. start-up); running time {eng.run_time:.4f} s vs {res.run_time:.4f} s; "
          f"largest track difference {1e3 * diff:.3f} mm")
    figures = {"native": native, "engine_wall_s": eng.wall_time, "fmu_wall_s": res.wall_time,
               "engine_walls_s": [r.wall_time for r in engines], "fmu_walls_s": [r.wall_time for r in containers],
               "ratio": res.wall_time / eng.wall_time, "us_per_step": res.wall_time / steps * 1e6,
               "max_track_difference_m": diff}
    path = Path(json_path or Path("results") / "bench-fmu.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2))
    print(f"figures written to {path}")
    return figures


def bench_s_turn(build: str = "build", json_path=None) -> dict:
    """The shipped S-turn (examples/s-turn.csv on WC) co-simulated against the engine: the FMPy
    container SledgeOnSnowSchedule.fmu (5e-5 s) and libcosim on SledgeOnSnowSchedule.ssp (its
    step, 2.5e-5 s, and on the same SSP rebuilt at 5e-5 s, to show what Jacobi's delay costs),
    each against the engine's explicit scheme at the same step; the engine's own step
    convergence (5e-5 against 2.5e-5 s). Prints the largest track differences over the whole
    run and the wall times; JSON (default results/bench-s-turn.json)."""
    import json
    import tempfile

    from fmu_src.build import DEFAULT_SCHEDULE, SCHEDULE_SSP_STEP, s_turn_system
    from fmu_src.run import max_track_difference, simulate_ssp_libcosim, simulate_via_fmu
    from fmu_src.system import build_schedule_ssp

    from .engine import EngineConfig, simulate
    from .runs import load_run
    from .schedule import load_schedule
    build = Path(build)
    need = [build / n for n in ("SledgeOnSnowSchedule.fmu", "SledgeOnSnowSchedule.ssp",
                                "SkiSnowContact.fmu", "Sledge.fmu", "SkierSchedule.fmu")]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"{', '.join(missing)} not found: run 'ski-fmu build' first")
    table = load_schedule(DEFAULT_SCHEDULE)          # the table built into SkierSchedule.fmu
    run = load_run("WC")
    fig = {"schedule": str(DEFAULT_SCHEDULE), "run": run.name}

    def engine(dt):
        r = simulate(run, config=EngineConfig(integrator="explicit", dt=dt), schedule=table, progress=False)
        print(f"  engine, explicit {dt:g} s: {r.wall_time:.1f} s wall, s = {r.track_length:.1f} m at "
              f"{r.run_time:.3f} s")
        return r
    print("S-turn on WC: the engine (explicit) and the co-simulations, whole run")
    e1, e2 = engine(5e-5), engine(SCHEDULE_SSP_STEP)
    fig["engine_step_convergence_m"] = max_track_difference(e1.t, e1.ref, e2.t, e2.ref)
    fig["engine_wall_s"] = {"5e-05": e1.wall_time, repr(SCHEDULE_SSP_STEP): e2.wall_time}
    print(f"  engine 5e-5 s against {SCHEDULE_SSP_STEP:g} s: {1e3 * fig['engine_step_convergence_m']:.2f} mm")
    c = simulate_via_fmu(run, fmu=build / "SledgeOnSnowSchedule.fmu")
    fig["container_vs_engine_m"] = max_track_difference(e1.t, e1.ref, c.t, c.ref)
    fig["container_wall_s"] = c.wall_time
    print(f"  FMPy container (5e-5 s, poses before loads): {c.wall_time:.1f} s wall, "
          f"{1e3 * fig['container_vs_engine_m']:.3f} mm from the engine at 5e-5 s")
    lc = simulate_ssp_libcosim(build / "SledgeOnSnowSchedule.ssp")
    fig["libcosim_step_s"] = lc.step
    fig["libcosim_vs_engine_m"] = max_track_difference(e2.t, e2.ref, lc.t, lc.ref)
    fig["libcosim_vs_engine_5e-5_m"] = max_track_difference(e1.t, e1.ref, lc.t, lc.ref)
    fig["libcosim_wall_s"] = lc.wall_time
    print(f"  libcosim (Jacobi, {lc.step:g} s): {lc.wall_time:.1f} s wall, "
          f"{1e3 * fig['libcosim_vs_engine_m']:.2f} mm from the engine at the same step, "
          f"{1e3 * fig['libcosim_vs_engine_5e-5_m']:.2f} mm from it at 5e-5 s")
    with tempfile.TemporaryDirectory(prefix="skifmu_sturn_") as tmp:
        coarse = build_schedule_ssp(
            build / "SkiSnowContact.fmu", build / "Sledge.fmu", build / "SkierSchedule.fmu",
            Path(tmp) / "coarse.ssp", **s_turn_system(5e-5))
        lc5 = simulate_ssp_libcosim(coarse)
    fig["libcosim_5e-5_vs_engine_m"] = max_track_difference(e1.t, e1.ref, lc5.t, lc5.ref)
    fig["libcosim_5e-5_wall_s"] = lc5.wall_time
    print(f"  libcosim at 5e-5 s: {lc5.wall_time:.1f} s wall, "
          f"{1e3 * fig['libcosim_5e-5_vs_engine_m']:.1f} mm from the engine at 5e-5 s (the snow "
          f"forces one step late)")
    path = Path(json_path or Path("results") / "bench-s-turn.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(fig, indent=2))
    print(f"figures written to {path}")
    return fig
