"""``ski-fmu sweep``: parameter studies of a run over snow, construction and the skier's set-up.

A study is a grid (``--param NAME=LO:HI:N``, every combination) or a Latin hypercube
(``--samples N`` points over the same ranges, ``N`` ignored per parameter) over the parameters of
:data:`PARAMS`, named and in the units of ``simulate``'s options. Every point is one simulation
(the default engine settings, the converged ones) run through the harness's one executor
(:func:`harness.jobs.make_pool`: the local processes, or a Dask cluster with ``--scheduler``),
and summarised by :func:`summarise` (turn radius at the fall line, run time, final speed, maximum
attack angle, grip loss, tail depth ratio).

Results are cached per point in ``DIR/points/`` (one JSON file each, written as the point
finishes, under a key of the run, the law, the engine settings, the point and
:data:`CACHE_VERSION`): a sweep that is stopped (killed, interrupted, a lost worker) continues
where it stopped when run again, computes nothing twice and loses nothing finished. ``DIR``
gets ``sweep.csv`` (one row per point: the swept parameters under their names, then the
:data:`OUTPUTS`), ``sweep.json`` and figures (lines for one parameter, heat maps for two,
scatter panels for more).
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .metrics import circle_radius, track_length

# The engine (MuJoCo), the pool and the summaries are imported by the functions that simulate:
# the parameter table, the CSV reader and strict_json load none of them (``ski-fmu sweep --help``
# and ``simulate --json`` use them).

CACHE_VERSION = 2          # raise when a point's physics or summary changes: old cache files are ignored
# (2: scheduled runs set the servos at every step; the tail depth ratio reads the outside ski)
RADIUS_WINDOW = 2.5        # m of track either side of the fall-line crossing for the turn radius's circle
FALL_LINE_TOL = 2.0        # deg: a track whose direction never comes this close to the fall line has none


class SweepError(ValueError):
    """Bad input for a sweep (one line for the user)."""


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    kind: str                  # snow, construction or action
    help: str
    lo: float                  # allowed range (inclusive; open at a zero bound)
    hi: float


PARAMS = {p.name: p for p in (
    Param("H", "N/mm^3", "snow", "snow hardness (Eq. 2)", 0.0, 100.0),
    Param("p_star", "kPa", "snow", "ultimate shear pressure (Eq. 6)", 0.0, 5000.0),
    Param("mu", "-", "snow", "Coulomb friction coefficient (Eq. 7)", 0.0, 1.0),
    Param("edge_angle_deg", "deg", "action", "edge angle of both skis", 0.0, 80.0),
    Param("lean_m", "m", "action", "fore/aft lean: the sledge's centre of mass moved along the "
          "skis (+ forward), constant for the run", -0.5, 0.5),
    Param("bending_scale", "-", "construction", "factor on the skis' bending stiffness "
          "(forebody and tail joints)", 0.0, 20.0),
    Param("torsion_scale", "-", "construction", "factor on the skis' torsion stiffness", 0.0, 20.0),
    Param("sidecut_radius_m", "m", "construction", "sidecut radius (waist width and position kept)",
          0.0, 200.0),
    Param("width_scale", "-", "construction", "factor on the skis' widths", 0.0, 3.0),
    Param("sledge_mass_kg", "kg", "construction", "mass of the sledge body (without the skis)",
          0.0, 1000.0),
)}

OUTPUTS = ("turn_radius_m", "run_time_s", "final_speed_m_s", "max_attack_deg", "grip_lost_t_s",
           "tail_depth_ratio", "grip_lost_x_m", "grip_lost_y_m")
OUTPUT_HELP = {
    "turn_radius_m": "radius of the track where its direction comes closest to the fall line "
                     f"(circle fitted to +-{RADIUS_WINDOW:g} m of track)",
    "run_time_s": "time to the run's track length (nan: not reached)",
    "final_speed_m_s": "speed of the reference point at the end",
    "max_attack_deg": "largest skid (attack) angle of the reference segment",
    "grip_lost_t_s": "first time the attack angle exceeds 10 deg after 0.5 s (nan: kept grip)",
    "tail_depth_ratio": "the outside ski's tail depth over its maximum depth while carving "
                        "(the right ski on the left edges, the left one on the right edges)",
    "grip_lost_x_m": "where the grip was lost (slope frame x)",
    "grip_lost_y_m": "where the grip was lost (slope frame y)",
}


# ---- the study's points ---------------------------------------------------------------------------
def parse_param(text: str) -> tuple:
    """``NAME=LO:HI:N`` (or ``NAME=V``, one value) -> (name, lo, hi, n)."""
    name, sep, rng = text.partition("=")
    name = name.strip()
    if not sep:
        raise SweepError(f"--param {text!r}: write NAME=LO:HI:N (e.g. edge_angle_deg=25:45:5)")
    if name not in PARAMS:
        raise SweepError(f"--param {text!r}: unknown parameter {name!r}; use one of {', '.join(PARAMS)}")
    parts = rng.split(":")
    try:
        if len(parts) == 1:
            lo = hi = float(parts[0])
            n = 1
        elif len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            raise ValueError
    except ValueError:
        raise SweepError(f"--param {text!r}: write NAME=LO:HI:N with numbers LO, HI and a whole N") from None
    p = PARAMS[name]
    if n < 1 or (n == 1 and lo != hi):
        raise SweepError(f"--param {text!r}: N must be >= 2 for a range (1 for a single value LO:LO:1)")
    for v in (lo, hi):
        if not math.isfinite(v) or not (p.lo < v if p.lo == 0.0 else p.lo <= v) or v > p.hi:
            raise SweepError(f"--param {text!r}: {name} must lie in "
                             f"{'(' if p.lo == 0.0 else '['}{p.lo:g}, {p.hi:g}] {p.unit}, got {v:g}")
    if hi < lo:
        raise SweepError(f"--param {text!r}: HI {hi:g} is below LO {lo:g}")
    return name, lo, hi, n


def grid_points(ranges: list) -> list[dict]:
    """Every combination of the ranges [(name, lo, hi, n)], the last parameter fastest."""
    axes = [(name, np.linspace(lo, hi, n)) for name, lo, hi, n in ranges]
    return [{name: float(v) for (name, _), v in zip(axes, combo)}
            for combo in itertools.product(*(vals for _, vals in axes))]


def lhs_points(ranges: list, samples: int, seed: int = 0) -> list[dict]:
    """``samples`` points of a Latin hypercube over the ranges (scipy's, seeded)."""
    from scipy.stats import qmc
    if samples < 1:
        raise SweepError(f"--samples must be at least 1, got {samples}")
    free = [(name, lo, hi) for name, lo, hi, _ in ranges]
    u = qmc.LatinHypercube(d=len(free), seed=seed).random(samples)
    return [{name: float(lo + (hi - lo) * u[k, j]) for j, (name, lo, hi) in enumerate(free)}
            for k in range(samples)]


# ---- one point: its simulation and summary ----------------------------------------------------------
def point_models(run, point: dict):
    """The (Run, Snow, ModelForm) of a point: the run with its ski, sledge and edge angle changed,
    the paper's snow of the run with H, p*, mu changed, and the form's stiffness factors."""
    from ski_fmu.modelform import ModelForm
    from ski_fmu.runs import load_run
    from ski_fmu.sledge import load_sledge
    run = load_run(run)
    snow = run.paper_snow()
    kw = {}
    if "H" in point:
        kw["H"] = point["H"] * 1e9
    if "p_star" in point:
        kw["p_star"] = point["p_star"] * 1e3
    if "mu" in point:
        kw["mu"] = point["mu"]
    snow = replace(snow, **kw)
    changes = {}
    if "edge_angle_deg" in point:
        changes["edge_angle_deg"] = point["edge_angle_deg"]
    if "sidecut_radius_m" in point or "width_scale" in point:
        from ski_fmu.ski import load_ski
        ski = load_ski(run.ski)
        if "width_scale" in point:
            ski = ski.with_width_scale(point["width_scale"])
        if "sidecut_radius_m" in point:
            ski = ski.with_sidecut_radius(point["sidecut_radius_m"])
        changes["ski"] = ski
        changes["sidecut_radius"] = ski.sidecut_radius
    if "sledge_mass_kg" in point or "lean_m" in point:
        sl = load_sledge(run.sledge)
        changes["sledge"] = replace(sl, mass=point.get("sledge_mass_kg", sl.mass),
                                    com_fore_aft=sl.com_fore_aft + point.get("lean_m", 0.0))
    form = ModelForm(bend_scale_fore=point.get("bending_scale", 1.0),
                     bend_scale_tail=point.get("bending_scale", 1.0),
                     torsion_scale=point.get("torsion_scale", 1.0))
    return (replace(run, **changes) if changes else run), snow, form


def turn_radius(sim) -> float:
    """Radius (m) of the track where its direction crosses the fall line: a circle fitted (least
    squares, algebraic) to the track within RADIUS_WINDOW of arc length either side; nan when the
    track's direction never comes within FALL_LINE_TOL of the fall line."""
    xy = sim.ref
    if len(xy) < 5:
        return math.nan
    d = np.diff(xy, axis=0)
    direction = np.degrees(np.arctan2(d[:, 0], d[:, 1]))         # from the fall line (+y)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-6
    if not moving.any():
        return math.nan
    k = int(np.argmin(np.where(moving, np.abs(direction), np.inf)))
    if abs(direction[k]) > FALL_LINE_TOL:
        return math.nan
    s = track_length(xy)
    return circle_radius(xy[np.abs(s - s[k]) <= RADIUS_WINDOW])


def summarise(sim) -> dict:
    """The outputs of :data:`OUTPUTS` of one simulation (nan where a figure does not exist)."""
    from .reproduce import grip_loss_time, tail_ratio
    grip = grip_loss_time(sim)
    gx = gy = math.nan
    if grip is not None:
        i = int(np.searchsorted(sim.t, grip))
        gx, gy = (float(v) for v in sim.ref[min(i, len(sim.ref) - 1)])
    return {"turn_radius_m": turn_radius(sim),
            "run_time_s": float(sim.run_time) if sim.reached_length else math.nan,
            "final_speed_m_s": float(sim.final_speed),
            "max_attack_deg": float(np.max(np.abs(sim.attack))),
            "grip_lost_t_s": math.nan if grip is None else float(grip),
            "tail_depth_ratio": tail_ratio(sim),
            "grip_lost_x_m": gx, "grip_lost_y_m": gy}


def run_point(run, law: str, point: dict, config: EngineConfig | None = None, schedule=None) -> dict:
    """Simulate one point (a job of the pool) and summarise it: {"outputs": {...}, "reached": bool,
    "diverged": message or None, "wall_time_s": s}. ``schedule``: the skier's actions of every
    point (ski_fmu.schedule)."""
    from ski_fmu.engine import EngineConfig, SimulationError, simulate
    t0 = time.perf_counter()
    try:
        r, snow, form = point_models(run, point)
    except ValueError as exc:                  # e.g. a sidecut radius that leaves no width
        return {"outputs": {k: math.nan for k in OUTPUTS}, "reached": False, "diverged": None,
                "error": str(exc), "wall_time_s": time.perf_counter() - t0}
    try:
        sim = simulate(r, law=law, snow=snow, config=config or EngineConfig(), form=form,
                       progress=False, on_divergence="stop", schedule=schedule)
    except SimulationError as exc:            # diverged before it recorded anything
        return {"outputs": {k: math.nan for k in OUTPUTS}, "reached": False, "diverged": str(exc),
                "wall_time_s": time.perf_counter() - t0}
    return {"outputs": summarise(sim), "reached": bool(sim.reached_length),
            "diverged": sim.extra.get("diverged"), "wall_time_s": time.perf_counter() - t0}


# ---- the cache --------------------------------------------------------------------------------------
def _config_key(config: EngineConfig) -> dict:
    from dataclasses import asdict
    return {k: v for k, v in sorted(asdict(config).items())}


def run_fingerprint(run) -> dict:
    """Everything of a run its simulations depend on: the run's fields and the contents of its
    ski and sledge files (a user's run named "WC" with another v0, or an edited ski file, is
    another study), and the package's version."""
    from dataclasses import asdict, fields
    from ski_fmu import __version__
    from ski_fmu.runs import load_run
    from ski_fmu.ski import load_ski
    from ski_fmu.sledge import load_sledge
    run = load_run(run)
    d = {f.name: getattr(run, f.name) for f in fields(run) if f.name not in ("raw", "path", "ski", "sledge")}
    d["ski"] = load_ski(run.ski).to_dict()
    d["sledge"] = {k: v for k, v in asdict(load_sledge(run.sledge)).items() if k not in ("path", "source")}
    d["package"] = __version__
    return d


def point_key(fingerprint: dict, law: str, point: dict, config: EngineConfig, schedule=None) -> str:
    """The cache key of a point: a hash of everything its numbers depend on (the run's
    :func:`run_fingerprint`, the law, the point, the engine settings, the schedule,
    CACHE_VERSION)."""
    text = json.dumps({"run": fingerprint, "law": law,
                       "point": {k: repr(float(v)) for k, v in sorted(point.items())},
                       "config": _config_key(config), "version": CACHE_VERSION,
                       "schedule": None if schedule is None else schedule.to_json()["rows"]},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _read_cached(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):      # absent, or cut off by a kill mid-write (never: see _write)
        return None


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)                 # atomic: a kill leaves the old file or the new one


# ---- the study ------------------------------------------------------------------------------------
# the study run without --param: Howe's trend (the turn radius against the edge angle as the snow
# softens). p* is held at 800 kPa so that the edges hold on the hardest snow: with the paper's p*
# they lose grip there (the capacity p* e_bar L falls with the edges' depth) and the radius at the
# fall line is then that of a skid.
DEFAULT_STUDY = ("edge_angle_deg=20:50:7", "H=0.1:5:5", "p_star=800")
DEFAULT_STUDY_SCHEDULED = ("H=0.1:5:5", "p_star=80:400:5")   # with --schedule: the snow


def run_sweep(run="WC", params=(), *, samples: int | None = None, seed: int = 0, law: str = "hypoplastic",
              out="results/sweep", workers: int | None = None, scheduler: str | None = None,
              config: EngineConfig | None = None, progress: bool | None = None, figures: bool = True,
              on_point=None, schedule=None) -> dict:
    """Run a study (module docstring): ``params`` a list of ``NAME=LO:HI:N`` texts (or parsed
    tuples). Returns the study's JSON document (also written to ``out/sweep.json``).
    ``on_point(done, total)`` is called after each point is stored (tests use it to interrupt a
    sweep or kill a worker in the middle)."""
    from concurrent.futures import as_completed

    from ski_fmu.engine import EngineConfig
    from ski_fmu.runs import load_run

    from .jobs import make_pool, scheduler_address
    run = load_run(run)
    config = config or EngineConfig()
    default = DEFAULT_STUDY if schedule is None else DEFAULT_STUDY_SCHEDULED
    ranges = [parse_param(p) if isinstance(p, str) else tuple(p) for p in (params or default)]
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise SweepError(f"a parameter is given twice: {', '.join(names)}")
    if schedule is not None:
        from ski_fmu.schedule import Schedule, load_schedule
        schedule = schedule if isinstance(schedule, Schedule) else load_schedule(schedule)
        clash = [n for n in names if n in ("edge_angle_deg", "lean_m")]
        if clash:
            raise SweepError(f"--schedule sets the edge angle and the lean over time: do not sweep "
                             f"{', '.join(clash)} with it")
    points = lhs_points(ranges, samples, seed) if samples is not None else grid_points(ranges)
    out = Path(out)
    cache = out / "points"
    cache.mkdir(parents=True, exist_ok=True)
    fp = run_fingerprint(run)
    keys = [point_key(fp, law, p, config, schedule) for p in points]
    results: dict = {}
    for k in dict.fromkeys(keys):
        got = _read_cached(cache / f"{k}.json")
        if got is not None:
            results[k] = got
    todo = list(dict.fromkeys(k for k in keys if k not in results))
    by_key = {k: p for k, p in zip(keys, points)}       # the distinct points
    t0 = time.perf_counter()
    cached = len(by_key) - len(todo)
    bar = None
    if progress is None:
        progress = sys.stderr.isatty()
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(by_key), initial=cached, desc=f"sweep {run.name}", unit="point",
                   file=sys.stderr, dynamic_ncols=True)
    done = cached

    def store(k, res):
        nonlocal done
        res = dict(res, point=by_key[k])
        _write_atomic(cache / f"{k}.json", json.dumps(res))
        results[k] = res
        done += 1
        if bar is not None:
            bar.update(1)
        if on_point is not None:
            on_point(done, len(by_key))

    try:
        remote = scheduler_address(scheduler) is not None
        pool = make_pool(workers, scheduler) if (len(todo) > 1 or (todo and remote)) else None
        if pool is None:
            for k in todo:
                store(k, run_point(run, law, by_key[k], config, schedule))
        else:
            try:
                futs = {pool.submit(run_point, run, law, by_key[k], config, schedule): k for k in todo}
                for f in as_completed(futs):
                    store(futs[f], f.result())
            finally:
                # on an error or an interruption the points not started are dropped (the finished
                # ones are stored already; a new run of the command computes the rest)
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        if bar is not None:
            bar.close()
    rows = [dict(by_key[k], **results[k]["outputs"]) for k in keys]
    doc = {"run": run.name, "law": law, "parameters": [
               {"name": n, "unit": PARAMS[n].unit, "kind": PARAMS[n].kind, "lo": lo, "hi": hi, "n": n_}
               for n, lo, hi, n_ in ranges],
           "design": f"latin hypercube, {samples} samples, seed {seed}" if samples else "grid",
           "schedule": None if schedule is None else schedule.to_json(),
           "points": len(points), "computed": len(todo), "cached": cached,
           "not_reached": sum(not results[k]["reached"] for k in keys),
           "errors": {json.dumps(by_key[k]): results[k]["error"] for k in keys if results[k].get("error")},
           "wall_time_s": time.perf_counter() - t0,
           "simulation_time_s": sum(results[k]["wall_time_s"] for k in todo),
           "outputs": {k: OUTPUT_HELP[k] for k in OUTPUTS}, "rows": rows}
    _write_csv(out / "sweep.csv", names, rows)
    (out / "sweep.json").write_text(json.dumps(strict_json(doc), indent=1, default=float))
    if figures and any(n_ > 1 or hi > lo for _, lo, hi, n_ in ranges):
        doc["figures"] = [str(p) for p in plot_sweep(doc, out)]
    return doc


def strict_json(o):
    """The document with nan as null (strict JSON: sweep.json is read by other tools)."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: strict_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [strict_json(v) for v in o]
    return o


def _write_csv(path: Path, names: list, rows: list) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names + list(OUTPUTS))
        for r in rows:
            w.writerow([repr(float(r[n])) for n in names] +
                       ["" if not math.isfinite(r[k]) else repr(float(r[k])) for k in OUTPUTS])


def read_csv(path) -> list[dict]:
    """sweep.csv back as rows of floats (nan for an empty cell)."""
    with open(path, newline="") as fh:
        return [{k: (float(v) if v != "" else math.nan) for k, v in row.items()} for row in csv.DictReader(fh)]


# ---- figures ----------------------------------------------------------------------------------------
PLOTTED = ("turn_radius_m", "run_time_s", "final_speed_m_s", "max_attack_deg", "grip_lost_t_s",
           "tail_depth_ratio")


def _label(name: str) -> str:
    return f"{name} [{PARAMS[name].unit}]" if name in PARAMS else name


def plot_sweep(doc: dict, out: Path) -> list:
    """One parameter: each output against it; two on a grid: a heat map of each output (and the
    turn radius against the first parameter, one line per value of the second); otherwise (or a
    Latin hypercube): each output against each parameter as scatter panels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    swept = [p for p in doc["parameters"] if p["n"] > 1 or p["hi"] > p["lo"]]   # not the fixed ones
    names = [p["name"] for p in swept]
    rows = doc["rows"]
    data = {k: np.array([r[k] for r in rows], float) for k in names + list(PLOTTED)}
    paths = []
    title = f"sweep of {doc['run']} ({doc['law']}, {doc['points']} points)"
    fixed = [p for p in doc["parameters"] if p not in swept]
    if fixed:
        title += ", " + ", ".join(f"{p['name']} = {p['lo']:g} {p['unit']}" for p in fixed)
    if len(names) == 1 and doc["design"] == "grid":
        fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
        x = data[names[0]]
        for ax, k in zip(axes.flat, PLOTTED):
            ax.plot(x, data[k], "o-")
            ax.set_xlabel(_label(names[0]))
            ax.set_ylabel(k)
            ax.grid(alpha=0.3)
        fig.suptitle(title)
        paths.append(out / "sweep.png")
    elif len(names) == 2 and doc["design"] == "grid":
        a, b = names
        na, nb = swept[0]["n"], swept[1]["n"]
        fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
        xa, xb = data[a].reshape(na, nb)[:, 0], data[b].reshape(na, nb)[0]
        for ax, k in zip(axes.flat, PLOTTED):
            z = data[k].reshape(na, nb)
            m = ax.pcolormesh(xb, xa, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
            fig.colorbar(m, ax=ax, label=k)
            ax.set_xlabel(_label(b))
            ax.set_ylabel(_label(a))
        fig.suptitle(title)
        paths.append(out / "sweep.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
        for j in range(nb):
            ax.plot(xa, data["turn_radius_m"].reshape(na, nb)[:, j], "o-", label=f"{b} = {xb[j]:.3g}")
        ax.set_xlabel(_label(a))
        ax.set_ylabel("turn radius at the fall line [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(title)
        paths.append(out / "sweep_lines.png")
    else:
        fig, axes = plt.subplots(len(PLOTTED), len(names), figsize=(3.2 * len(names), 2.2 * len(PLOTTED)),
                                 squeeze=False, constrained_layout=True)
        for i, k in enumerate(PLOTTED):
            for j, n in enumerate(names):
                axes[i, j].plot(data[n], data[k], ".", ms=4)
                axes[i, j].set_xlabel(_label(n) if i == len(PLOTTED) - 1 else "")
                axes[i, j].set_ylabel(k if j == 0 else "")
        fig.suptitle(title)
        paths.append(out / "sweep.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
