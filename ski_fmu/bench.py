"""Benchmarks that print figures (not timed tests). ``ski-fmu bench contact``."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time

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
    batches = []
    n = max(1, repeat // 10)
    for _ in range(10):
        t = time.perf_counter()
        for _ in range(n):
            call()
        batches.append((time.perf_counter() - t) / n * 1e6)
    return batches


def bench_contact(n_sub: int = 16, repeat: int = 20000) -> dict:
    """µs per ContactModel.evaluate for 2 skis x 19 segments x n_sub on the demo carving pose
    (and per evaluate_into, which reuses the result buffers)."""
    from .demo import carving_pose, demo_model

    res = subprocess.run([sys.executable, "-c", COLD.format(n_sub=n_sub)], capture_output=True,
                         text=True, check=True)
    t_import, t_first = (float(v) for v in res.stdout.split())
    figures = {"cold_import_s": t_import, "cold_first_evaluate_s": t_first}
    for law in ("hypoplastic", "elastic"):
        model, skis = demo_model(law=law, n_sub=n_sub)
        pose = carving_pose(skis)
        out = model.evaluate(*pose)                      # warm-up (compile or load the cache)
        in_snow = int((out.edge_depth > 0).sum())
        batches = _batches(lambda: model.evaluate(*pose), repeat)
        result = model.new_result()
        into = _batches(lambda: model.evaluate_into(*pose, result), repeat)
        figures[law] = {"median_us": statistics.median(batches), "min_us": min(batches),
                        "into_median_us": statistics.median(into), "into_min_us": min(into),
                        "sub_segments": out.edge_depth.size, "in_snow": in_snow}
    print(f"contact evaluation, 2 skis x 19 segments x {n_sub} sub-segments (demo carving pose):")
    for law in ("hypoplastic", "elastic"):
        f = figures[law]
        print(f"  {law:>11}: {f['median_us']:7.1f} µs per evaluation (median of 10 batches, "
              f"best {f['min_us']:.1f}); {f['in_snow']} of {f['sub_segments']} sub-segments in the snow")
        print(f"  {'':>11}  {f['into_median_us']:7.1f} µs per evaluate_into (reused result buffers; "
              f"best {f['into_min_us']:.1f})")
    print(f"  cold start: import + model set-up {t_import:.2f} s, first evaluation {t_first:.3f} s "
          "(numba compiles once, then loads its cache)")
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


def bench_fmu(run: str = "WC", fmu: str = "build/SledgeOnSnow.fmu") -> dict:
    """The WC run through the container FMU against the in-process engine: wall times, µs per
    co-simulation step, and the largest track difference."""
    from fmu_src.run import max_track_difference, simulate_via_fmu
    from .engine import simulate
    eng = simulate(run, progress=False)
    res = simulate_via_fmu(run, fmu=fmu)
    steps = res.run_time / eng.config.dt
    diff = max_track_difference(eng.t, eng.ref, res.t, res.ref)
    print(f"{run} hypoplastic: engine {eng.wall_time:.2f} s wall, container FMU {res.wall_time:.2f} s wall "
          f"({res.wall_time / eng.wall_time:.2f}x; {res.wall_time / steps * 1e6:.0f} µs per co-simulation "
          f"step incl. start-up); running time {eng.run_time:.4f} s vs {res.run_time:.4f} s; "
          f"largest track difference {100 * diff:.3f} cm")
    return {"engine_wall_s": eng.wall_time, "fmu_wall_s": res.wall_time, "ratio": res.wall_time / eng.wall_time,
            "us_per_step": res.wall_time / steps * 1e6, "max_track_difference_m": diff}
