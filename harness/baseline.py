"""The baseline build of issue 33 and the side-by-side comparisons against it.

The targets of issue 33 are ratios measured side by side in one run against the code before it
(commit a972729). This module builds that commit from the repository's own history into a
scratch directory and runs it beside this tree:

    python3 -m harness.baseline build [--commit C] [--dir D]     # extract and build (idempotent)
    python3 -m harness.baseline poses [--out F]                  # the WC poses of the kernel bench
    python3 -m harness.baseline compare reproduce|diagnose|benchmark [ARGS ...]

``ski-fmu bench contact`` and ``ski-fmu bench run`` call :func:`contact_side_by_side` and
:func:`runs_side_by_side` (``--no-baseline`` skips them). The kernel is timed by two worker
processes (ski_fmu/bench_worker.py, one per tree) whose batches take turns; a workload of
``compare`` runs alone in each tree, one after the other. How to repeat it: docs/performance.md.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE_COMMIT = "a972729"
DIR_VARIABLE = "SKI_FMU_BASELINE_DIR"
STAMP = ".ski-fmu-baseline"              # in the build directory: the commit it was built from
POSES = "bench-poses-WC.npz"             # in the build directory: recorded by this tree
POSE_EVERY = 50                          # steps between the recorded poses
BATCHES = 10
WORKER = ROOT / "ski_fmu" / "bench_worker.py"
# runs the worker by path without putting its folder (ski_fmu/) first on sys.path
WORKER_BOOT = "import runpy, sys; runpy.run_path(sys.argv[1], run_name='__main__')"


class BaselineError(RuntimeError):
    """The baseline cannot be built or run: one line saying why and what to do."""


def _say(progress, text: str) -> None:
    if progress:
        progress(text)


def _print(text: str) -> None:
    print(text, flush=True)


# ------------------------------------------------------------------------------- the build

def _git(repo: Path, *args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, **kw)


def resolve_commit(commit: str = BASELINE_COMMIT, repo: Path = ROOT) -> str:
    """The full hash of ``commit`` in the history of the repository at ``repo``, or a
    BaselineError saying how to get it."""
    try:
        top = _git(repo, "rev-parse", "--show-toplevel", text=True)
    except FileNotFoundError:
        raise BaselineError("the baseline is built from the repository's history and needs git, "
                            "which is not installed") from None
    if top.returncode != 0:
        raise BaselineError(f"the baseline is built from the repository's history, but {repo} is "
                            f"not a git checkout (use a clone of the ski-fmu repository)")
    got = _git(repo, "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}", text=True)
    if got.returncode == 0:
        return got.stdout.strip()
    shallow = _git(repo, "rev-parse", "--is-shallow-repository", text=True).stdout.strip()
    if shallow == "true":
        raise BaselineError(f"commit {commit} is not in this clone's history (a shallow clone): "
                            f"fetch the whole history with `git -C {repo} fetch --unshallow`, "
                            f"then try again")
    raise BaselineError(f"commit {commit} is not in the history of {repo}: fetch it "
                        f"(`git -C {repo} fetch origin {commit}`) or name another with --commit")


def default_dir(commit: str = BASELINE_COMMIT) -> Path:
    """Where the baseline is built: $SKI_FMU_BASELINE_DIR, else ~/.cache/ski-fmu/baseline-C."""
    env = os.environ.get(DIR_VARIABLE)
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "ski-fmu" / f"baseline-{commit[:7]}"


def _stamp(path: Path) -> str | None:
    try:
        return (path / STAMP).read_text().split()[0]
    except (OSError, IndexError):
        return None


def _library_built(path: Path) -> bool:
    return any((path / "ski_fmu").glob("_ski_contact*.so")) or \
        any((path / "ski_fmu").glob("_ski_contact*.pyd"))


def build(commit: str = BASELINE_COMMIT, dir=None, progress=_print, repo: Path = ROOT) -> Path:
    """The source tree of ``commit`` extracted from the history of ``repo`` (git archive, no
    network) into ``dir`` (default :func:`default_dir`) with its C library built in place
    (``python3 setup.py build_ext --inplace``). Nothing is done if ``dir`` already holds that
    commit's build (its stamp file). Returns ``dir``; a BaselineError of one line if the commit is
    not in the history or the build fails."""
    full = resolve_commit(commit, repo)
    path = Path(dir).expanduser() if dir is not None else default_dir(commit)
    path = path.resolve()
    if _stamp(path) == full and _library_built(path):
        _say(progress, f"baseline {full[:7]}: up to date in {path}")
        return path
    if path.exists() and any(path.iterdir()) and _stamp(path) is None:
        raise BaselineError(f"{path} exists and is not a baseline build (no {STAMP} file): "
                            f"remove it or choose another directory (--dir or ${DIR_VARIABLE})")
    path.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{path.name}-", dir=path.parent))
    try:
        _say(progress, f"baseline {full[:7]}: extracting it from the git history into {path}")
        archive = _git(repo, "archive", "--format=tar", full)
        if archive.returncode != 0:
            err = archive.stderr.decode(errors="replace").strip().splitlines()
            raise BaselineError(f"git archive {full[:7]} failed: "
                                f"{err[-1] if err else archive.returncode}")
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            if hasattr(tarfile, "data_filter"):
                tar.extractall(work, filter="data")
            else:                                                # before Python 3.11.4
                tar.extractall(work)
        _say(progress, f"baseline {full[:7]}: building its C library (python3 setup.py "
                       f"build_ext --inplace, about a minute)")
        log = work / "build.log"
        with open(log, "w") as f:
            done = subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"],
                                  cwd=work, stdout=f, stderr=subprocess.STDOUT)
        if done.returncode != 0 or not _library_built(work):
            lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
            why = lines[-1].strip() if lines else f"exit status {done.returncode}"
            kept = path.parent / f"{path.name}-failed-build.log"
            shutil.copyfile(log, kept)
            raise BaselineError(f"building the baseline {full[:7]} failed ({why}); the whole log: "
                                f"{kept}")
        (work / STAMP).write_text(f"{full}\n")
        if path.exists():
            shutil.rmtree(path)                   # an earlier build of another commit (stamped)
        os.replace(work, path)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    _say(progress, f"baseline {full[:7]}: built in {path}")
    return path


def cli_module(tree: Path) -> str:
    """The command line's module in a source tree: harness.cli now, ski_fmu.cli at a972729."""
    return "harness.cli" if (Path(tree) / "harness" / "cli.py").is_file() else "ski_fmu.cli"


def tree_env(tree: Path) -> dict:
    """The environment of a process that runs ``tree``'s code (its folder on PYTHONPATH only)."""
    return {**os.environ, "PYTHONPATH": str(tree)}


# ------------------------------------------------------------------------------- the poses

def record_poses(path, run: str = "WC", every: int = POSE_EVERY, progress=_print) -> Path:
    """The segment poses and velocities of this tree's default ``run`` (hypoplastic, the engine's
    default step) every ``every`` steps from the start to the track length, into ``path`` (npz:
    pos, quat, vel, omega, each (n, 2, 19, .), and t), for the kernel benchmark's pose set."""
    import numpy as np

    from ski_fmu.engine import EngineConfig, build_models, start_state
    from ski_fmu.runs import load_run
    run = load_run(run)
    cfg = EngineConfig()
    _say(progress, f"recording the poses of the default {run.name} run every {every} steps "
                   f"(this tree's engine) into {path}")
    law, snow, mbs, contact, _ = build_models(run, "hypoplastic", run.paper_snow(), run.phi_deg,
                                              run.v0, cfg)
    start_state(mbs, contact, run.phi_deg, run.v0, cfg.settle_time, bend=mbs.form.prebend,
                config=cfg)
    thickness = np.stack([s.thickness for s in mbs.skis])
    stepper = cfg.stepper(mbs, contact, check_every=1, target_length=run.track_length,
                          thickness=thickness)
    mbs.step1()
    stepper.reset_path()
    rows = {k: [] for k in ("pos", "quat", "vel", "omega")}
    times = []
    t_end = cfg.time_limit_factor * run.run_time
    while mbs.data.time < t_end:
        status, rep = stepper.step(every)
        if status != 0:
            raise BaselineError(f"the {run.name} run for the poses failed at t = "
                                f"{mbs.data.time:.3f} s ({stepper.error_message(status)})")
        if rep.reached:
            break
        for k, a in zip(rows, mbs.segment_state()):
            rows[k].append(np.array(a))
        times.append(mbs.data.time)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, t=np.array(times), **{k: np.array(v) for k, v in rows.items()})
    return path


# ------------------------------------------------------------------------------- the workers

class WorkerProcess:
    """A bench worker (ski_fmu/bench_worker.py) running ``tree``'s code; :meth:`request` sends one
    request and returns its reply. ``argv`` replaces the command (tests: a fake worker)."""

    def __init__(self, tree: Path, label: str, argv=None):
        self.tree, self.label = Path(tree), label
        argv = argv or [sys.executable, "-c", WORKER_BOOT, str(WORKER)]
        self.proc = subprocess.Popen(argv, cwd=self.tree, env=tree_env(self.tree), text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.measures: list = []

    def request(self, op: str, **kw) -> dict:
        self.proc.stdin.write(json.dumps({"op": op, **kw}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise BaselineError(f"the {self.label} bench worker ({self.tree}) stopped "
                                f"(exit status {self.proc.wait()}); its messages are above")
        try:
            reply = json.loads(line)
        except json.JSONDecodeError:
            raise BaselineError(f"the {self.label} bench worker ({self.tree}) answered "
                                f"{line.strip()[:80]!r}, not a reply of the protocol") from None
        if not reply.pop("ok"):
            raise BaselineError(f"the {self.label} bench worker ({self.tree}): {reply['error']}")
        return reply

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.close()
                self.proc.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def interleaved_batches(workers: dict, measures: list, calls: dict, batches: int = BATCHES) -> dict:
    """µs a call of each measure in each worker that has it: ``batches`` batches of ``calls[m]``
    calls, the workers' batches of a measure taking turns (which goes first alternates) and the
    measures taking turns within a round, so that a busy machine slows both trees alike.
    Returns {measure: {worker label: [µs, ...]}}."""
    out = {m: {label: [] for label, w in workers.items() if m in w.measures} for m in measures}
    labels = list(workers)
    for b in range(batches):
        for i, m in enumerate(measures):
            order = labels if (b + i) % 2 == 0 else labels[::-1]
            for label in order:
                if label in out[m]:
                    out[m][label].append(workers[label].request("time", measure=m,
                                                                calls=calls[m])["us"])
    return out


# the rows of the kernel table: (key, label, measure kind, the NULL call it is taken less)
KERNEL_ROWS = (("primal_detail", "primal, with the sub-segment detail", "primal", "null"),
               ("primal_lean", "primal, without the detail", "primal_lean", "null"),
               ("primal_tangent", "primal + the engine's tangent (10 dir.)", "tangent",
                "null_tangent"),
               ("numba", "numba oracle kernel, with detail", "numba", None))


def kernel_figures(samples: dict, law: str, pose: str, labels=("new", "baseline")) -> dict:
    """The kernel's own µs a call (the bare call less the NULL call: best less best, median less
    median) in each tree, and the ratios new / baseline, from the batches of
    :func:`interleaved_batches`; the numba oracle's are its whole call (the current tree's)."""
    med = statistics.median
    rows = {}
    for key, _, kind, null in KERNEL_ROWS:
        got = samples.get(f"{law}/{pose}/{kind}")
        if not got:
            continue
        row = {}
        for label, xs in got.items():
            nulls = samples[f"{law}/{pose}/{null}"][label] if null else [0.0]
            row[label] = {"us": min(xs) - min(nulls), "median_us": med(xs) - med(nulls),
                          "batches": len(xs)}
        new, base = labels
        if new in row and base in row:
            row["ratio"] = row[new]["us"] / row[base]["us"]
            row["ratio_median"] = row[new]["median_us"] / row[base]["median_us"]
        rows[key] = row
    if "numba" in rows and "new" in rows.get("primal_detail", {}):
        d, n = rows["primal_detail"]["new"], rows["numba"]["new"]
        rows["detail_vs_numba"] = {"ratio": d["us"] / n["us"],
                                   "ratio_median": d["median_us"] / n["median_us"]}
    return rows


def contact_side_by_side(base=None, n_sub: int = 16, repeat: int = 20000,
                         batches: int = BATCHES, poses=None, progress=_print,
                         new: Path = ROOT) -> dict:
    """The contact kernel of this tree (``new``) and of the baseline build (``base``, built on
    first use) side by side in one run: per law, on the demo carving pose and on the poses of a
    WC run (``poses``, default recorded once by this tree into the build directory), the kernel
    primal with and without the sub-segment detail, primal + the engine's tangent, and the numba
    oracle's kernel (this tree only). ``repeat`` calls a measure in each tree (a quarter for the
    tangent), in ``batches`` batches taking turns. Prints the table; returns the figures."""
    base = Path(base) if base is not None else build(progress=progress)
    if poses is None:
        poses = base / POSES
        if not poses.is_file():
            record_poses(poses, progress=progress)
    _say(progress, f"side by side: starting the workers of {new} and of {base}")
    with WorkerProcess(new, "new") as w_new, WorkerProcess(base, "baseline") as w_base:
        workers = {"new": w_new, "baseline": w_base}
        info = {}
        for label, w in workers.items():
            got = w.request("setup", n_sub=n_sub, poses=str(poses), numba=label == "new")
            w.measures, info[label] = got["measures"], got["info"]
        measures = list(dict.fromkeys(w_new.measures + w_base.measures))
        per_batch = max(1, repeat // batches)
        calls = {m: max(1, per_batch // 4) if "tangent" in m else per_batch for m in measures}
        _say(progress, f"side by side: {len(measures)} measures x {batches} batches in each tree")
        samples = interleaved_batches(workers, measures, calls, batches)
    figures = {"baseline_build": {"commit": _stamp(base), "dir": str(base)}, "new_tree": str(new),
               "n_sub": n_sub, "batches": batches, "calls_per_batch": calls, "poses": str(poses),
               "info": info, "samples_us": samples, "kernel": {}}
    for law in ("hypoplastic", "elastic"):
        figures["kernel"][law] = {pose: kernel_figures(samples, law, pose)
                                  for pose in ("demo", "wc") if f"{law}/{pose}/primal" in samples}
    print_contact_table(figures)
    return figures


def print_contact_table(figures: dict) -> None:
    commit = (figures["baseline_build"]["commit"] or "?")[:7]
    n_wc = figures["info"]["new"].get("hypoplastic/wc", {}).get("poses", 0)
    print(f"contact kernel side by side in one run: this tree (new) and {commit} (baseline), "
          f"µs an evaluation, the bare ctypes call less one that returns at once; best of "
          f"{figures['batches']} batches taking turns (median in brackets)")
    print(f"  {'law':12} {'poses':10} {'':40} {'new':>17} {'baseline':>17} {'new/baseline':>14}")
    fmt = lambda r, k: f"{r[k]['us']:7.2f} ({r[k]['median_us']:.2f})" if k in r else f"{'-':>7}"  # noqa: E731
    for law, by_pose in figures["kernel"].items():
        for pose, rows in by_pose.items():
            where = "demo" if pose == "demo" else f"WC ({n_wc})"
            for key, label, _, _ in KERNEL_ROWS:
                if key not in rows:
                    continue
                r = rows[key]
                ratio = f"{r['ratio']:6.3f} ({r['ratio_median']:.3f})" if "ratio" in r else ""
                print(f"  {law:12} {where:10} {label:40} {fmt(r, 'new'):>17} "
                      f"{fmt(r, 'baseline'):>17} {ratio:>14}")
            if "detail_vs_numba" in rows:
                r = rows["detail_vs_numba"]
                print(f"  {law:12} {where:10} {'new C kernel with detail / numba oracle':40} "
                      f"{'':>17} {'':>17} {r['ratio']:6.3f} ({r['ratio_median']:.3f})")


# ------------------------------------------------------------------------------- whole runs

def run_command(tree: Path, args: list, capture: bool = True) -> tuple:
    """``python3 -m <tree's cli> ARGS`` in ``tree``: (wall seconds from start to exit, the
    completed process)."""
    argv = [sys.executable, "-m", cli_module(tree), *args]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=tree, env=tree_env(tree), text=True,
                          capture_output=capture)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or "").strip().splitlines()
        raise BaselineError(f"{' '.join(args[:2])} in {tree} failed (exit status "
                            f"{proc.returncode}): {tail[-1] if tail else ''}")
    return wall, proc


def _simulate(tree: Path, run: str, scratch: Path, tag: str, extra=()) -> dict:
    out = scratch / tag
    out.mkdir(parents=True, exist_ok=True)
    wall, _ = run_command(tree, ["simulate", run, "--json", str(out / "sim.json"), "--out",
                                 str(out), "--quiet", *extra])
    doc = json.loads((out / "sim.json").read_text())
    return {"command_s": wall, "wall_time_s": doc["wall_time_s"], "run_time_s": doc["run_time_s"],
            "end": doc["track"][-1]}


def runs_side_by_side(base=None, runs=("WC", "XT"), repeats: int = 3, progress=_print,
                      new: Path = ROOT) -> dict:
    """``simulate RUN`` (default arguments) in this tree and in the baseline build, taking turns
    (which goes first alternates), ``repeats`` times each: the engine's own ``wall_time_s`` and
    the whole command's wall time (process start to exit), their medians and the ratios new /
    baseline, and the difference of the two trees' end points and running times. One short run
    in each tree first (disk caches, the baseline's numba cache). Prints a table; returns the
    figures."""
    import math
    base = Path(base) if base is not None else build(progress=progress)
    trees = {"new": Path(new), "baseline": base}
    med = statistics.median
    figures = {"baseline_build": {"commit": _stamp(base), "dir": str(base)}, "repeats": repeats,
               "runs": {}}
    with tempfile.TemporaryDirectory(prefix="ski-fmu-bench-run-") as tmp:
        scratch = Path(tmp)
        _say(progress, "side by side: a short warm-up run in each tree")
        for label, tree in trees.items():
            _simulate(tree, runs[0], scratch, f"warm-{label}", ["--stop-time", "0.05"])
        got = {r: {label: [] for label in trees} for r in runs}
        for k in range(repeats):
            for i, r in enumerate(runs):
                order = list(trees) if (k + i) % 2 == 0 else list(trees)[::-1]
                for label in order:
                    _say(progress, f"side by side: simulate {r} in the {label} tree "
                                   f"({k + 1} of {repeats})")
                    got[r][label].append(_simulate(trees[label], r, scratch, f"{r}-{label}-{k}"))
    for r, by in got.items():
        entry = {}
        for label, xs in by.items():
            entry[label] = {"wall_time_s": [x["wall_time_s"] for x in xs],
                            "command_s": [x["command_s"] for x in xs],
                            "wall_time_median_s": med(x["wall_time_s"] for x in xs),
                            "command_median_s": med(x["command_s"] for x in xs),
                            "run_time_s": xs[0]["run_time_s"], "end": xs[0]["end"],
                            "repeats_identical": all(x["end"] == xs[0]["end"] and
                                                     x["run_time_s"] == xs[0]["run_time_s"]
                                                     for x in xs)}
        n, b = entry["new"], entry["baseline"]
        entry["ratio_engine"] = n["wall_time_median_s"] / b["wall_time_median_s"]
        entry["ratio_command"] = n["command_median_s"] / b["command_median_s"]
        entry["end_point_difference_m"] = math.hypot(n["end"][1] - b["end"][1],
                                                     n["end"][2] - b["end"][2])
        entry["run_time_difference_s"] = n["run_time_s"] - b["run_time_s"]
        figures["runs"][r] = entry
    print_runs_table(figures)
    return figures


def print_runs_table(figures: dict) -> None:
    commit = (figures["baseline_build"]["commit"] or "?")[:7]
    print(f"whole runs side by side (simulate RUN, default arguments; this tree and {commit}, "
          f"taking turns; median of {figures['repeats']}, s)")
    print(f"  {'run':4} {'':34} {'new':>8} {'baseline':>9} {'new/baseline':>13}")
    for r, e in figures["runs"].items():
        n, b = e["new"], e["baseline"]
        print(f"  {r:4} {'engine (wall_time_s)':34} {n['wall_time_median_s']:8.2f} "
              f"{b['wall_time_median_s']:9.2f} {e['ratio_engine']:13.3f}")
        print(f"  {r:4} {'whole command (start to exit)':34} {n['command_median_s']:8.2f} "
              f"{b['command_median_s']:9.2f} {e['ratio_command']:13.3f}")
        same = "" if n["repeats_identical"] and b["repeats_identical"] else \
            "  (a tree's repeats differ!)"
        print(f"  {r:4} end points {1e3 * e['end_point_difference_m']:.3f} mm apart, running "
              f"times {e['run_time_difference_s']:+.4f} s (new - baseline){same}")


# ------------------------------------------------------------------------------- workloads

def _table_lines(stdout: str) -> list:
    return [ln for ln in stdout.splitlines() if ln.startswith("|")]


def _workload(name: str, out: Path, extra: list) -> tuple:
    """(command arguments, a function of (completed process, out) -> the output to compare)."""
    js = str(out / "out.json")
    if name == "reproduce":
        return (["reproduce", "--json", js, "--out", str(out), "--quiet", *extra],
                lambda proc: {"table": _table_lines(proc.stdout)})
    if name == "diagnose":
        return (["diagnose", "--run", "WC", "--track", "harness/surveys/WC.csv", "--baseline",
                 "elastic", "--json", js, "--out", str(out), "--quiet", *extra],
                lambda proc: {"verdict": json.loads(Path(js).read_text())["verdict"]})
    if name == "benchmark":
        return (["diagnose-benchmark", "--cases", "24", "--seed", "0", "--json", js, "--out",
                 str(out), "--quiet", *extra],
                lambda proc: {"verdicts": [[c["case"], c["verdict"]] for c in
                                           json.loads(Path(js).read_text())["cases"]]})
    raise BaselineError(f"unknown workload {name!r}: use reproduce, diagnose or benchmark")


WORKLOADS = ("reproduce", "diagnose", "benchmark")


def compare(name: str, extra=(), base=None, progress=_print, new: Path = ROOT) -> dict:
    """A whole workload -- ``reproduce`` (its table), ``diagnose`` (the paper's WC survey with
    the elastic baseline: its verdict) or ``benchmark`` (``diagnose-benchmark --cases 24 --seed
    0``: the cases' verdicts) -- run alone in this tree and then in the baseline build, with
    ``extra`` arguments for both (the later of a repeated option wins, e.g. ``--cases 1``):
    wall times, the ratio new / baseline and whether the outputs agree. Prints them; returns
    the figures."""
    base = Path(base) if base is not None else build(progress=progress)
    trees = {"new": Path(new), "baseline": base}
    figures = {"workload": name, "extra": list(extra),
               "baseline_build": {"commit": _stamp(base), "dir": str(base)}}
    with tempfile.TemporaryDirectory(prefix=f"ski-fmu-compare-{name}-") as tmp:
        for label, tree in trees.items():
            out = Path(tmp) / label
            out.mkdir()
            args, result = _workload(name, out, list(extra))
            _say(progress, f"compare {name}: the {label} tree ({tree}), alone")
            wall, proc = run_command(tree, args)
            figures[label] = {"wall_s": wall, "output": result(proc)}
    n, b = figures["new"], figures["baseline"]
    figures["ratio"] = n["wall_s"] / b["wall_s"]
    figures["outputs_agree"] = n["output"] == b["output"]
    commit = (figures["baseline_build"]["commit"] or "?")[:7]
    print(f"{name} {' '.join(extra)}: this tree {n['wall_s']:.1f} s, {commit} {b['wall_s']:.1f} s "
          f"(one after the other), ratio {figures['ratio']:.3f}; outputs "
          f"{'agree' if figures['outputs_agree'] else 'DIFFER'}")
    shown = ("new", "baseline") if not figures["outputs_agree"] else ("new",)
    for label in shown:
        for key, value in figures[label]["output"].items():
            text = "\n    ".join(value) if key == "table" else json.dumps(value)
            print(f"  {key} ({'both trees' if len(shown) == 1 else label}):\n    {text}")
    return figures


# ------------------------------------------------------------------------------- command line

def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python3 -m harness.baseline", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="extract the baseline commit from the git history and build it")
    b.add_argument("--commit", default=BASELINE_COMMIT, help=f"(default {BASELINE_COMMIT})")
    b.add_argument("--dir", help=f"build directory (default ${DIR_VARIABLE}, else "
                                 f"~/.cache/ski-fmu/baseline-COMMIT)")
    ps = sub.add_parser("poses", help="record the WC poses of the kernel benchmark (this tree)")
    ps.add_argument("--out", help=f"npz to write (default: {POSES} in the build directory)")
    ps.add_argument("--every", type=int, default=POSE_EVERY, help="steps between poses")
    c = sub.add_parser("compare", help="a whole workload in each tree, alone, one after the other")
    c.add_argument("workload", choices=WORKLOADS)
    c.add_argument("--json", help="write the figures here")
    c.add_argument("--dir", help="the baseline build directory (built if needed)")
    args, extra = p.parse_known_args(argv)
    if extra and args.command != "compare":
        p.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        if args.command == "build":
            build(args.commit, args.dir)
        elif args.command == "poses":
            record_poses(args.out or build() / POSES, every=args.every)
        else:
            base = build(dir=args.dir)
            figures = compare(args.workload, extra, base=base)
            if args.json:
                from .bench import write_json
                write_json(figures, args.json)
    except BaselineError as exc:
        print(f"harness.baseline {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
