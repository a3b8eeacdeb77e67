"""Benchmarks of the FMUs that print figures (not timed tests): ``ski-fmu bench fmu`` (the native
contact FMU against its kernel, the container FMU against the engine) and ``ski-fmu bench s-turn``
(the S-turn's co-simulations against the engine)."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np


def _pose_file(md, path) -> None:
    """The input of fmu_src/native/bench.c: the token, the parameters' value references, the demo
    carving pose as the FMU's 494 inputs, the outputs to read back (loads, then the totals)."""
    from ski_fmu.demo import carving_pose, demo_model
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

    from .native import build as nb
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

    from ski_fmu.engine import EngineConfig, simulate

    from .run import max_track_difference, simulate_via_fmu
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

    from ski_fmu.engine import EngineConfig, simulate
    from ski_fmu.runs import load_run
    from ski_fmu.schedule import load_schedule

    from .build import DEFAULT_SCHEDULE, SCHEDULE_SSP_STEP, s_turn_system
    from .run import max_track_difference, simulate_ssp_libcosim, simulate_via_fmu
    from .system import build_schedule_ssp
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
