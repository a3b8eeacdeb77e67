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
        np.testing.assert_array_equal(model.evaluate(*pose)._sub, oracle.evaluate(*pose)[1]._sub)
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


def bench_run(run: str = "WC") -> dict:
    """Wall time of a whole run (hypoplastic, the paper's snow, default step) in-process."""
    from .engine import simulate
    simulate(run, stop_time=0.01, progress=False)            # warm-up: compile / load caches
    t = time.perf_counter()
    res = simulate(run, progress=False)
    wall = time.perf_counter() - t
    steps = res.run_time / res.config.dt
    print(f"{run} run (hypoplastic, paper snow, dt = {res.config.dt:g} s): {res.run_time:.2f} s simulated "
          f"in {wall:.2f} s wall ({wall / steps * 1e6:.1f} µs per coupled step, {steps:.0f} steps)")
    return {"wall_s": wall, "sim_s": res.run_time, "us_per_step": wall / steps * 1e6}


def bench_convergence(run: str = "WC") -> dict:
    """End point and running time at dt, dt/2 (and 2 dt): the step is chosen by convergence."""
    from harness.metrics import max_deviation
    from .engine import EngineConfig, simulate
    from .sledge import DEFAULT_DT
    res = {}
    for dt in (2 * DEFAULT_DT, DEFAULT_DT, DEFAULT_DT / 2):
        try:
            res[dt] = simulate(run, config=EngineConfig(dt=dt), progress=False)
        except RuntimeError as exc:
            print(f"  dt = {dt:g}: {exc}")
    ref = res[DEFAULT_DT / 2]
    print(f"{run} hypoplastic, paper snow; reference dt = {DEFAULT_DT / 2:g} s: end point "
          f"({ref.ref[-1, 0]:.3f}, {ref.ref[-1, 1]:.3f}) m at {ref.run_time:.4f} s")
    out = {}
    for dt, r in res.items():
        if dt == DEFAULT_DT / 2:
            continue
        end = float(np.hypot(*(r.ref[-1] - ref.ref[-1])))
        dev = max_deviation(r.ref, ref.ref)
        out[dt] = {"end_point_m": end, "max_deviation_m": dev, "run_time_s": r.run_time}
        print(f"  dt = {dt:g} s: end point moves {100 * end:.2f} cm, Eq. 8 against the reference "
              f"{100 * dev:.2f} cm, running time {r.run_time:.4f} s")
    return out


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
    from .engine import simulate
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
        engines.append(simulate(run, progress=False))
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
