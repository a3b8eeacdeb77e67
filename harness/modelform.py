"""``ski-fmu bench model-form``: what the modelling choices and construction estimates do to a run.

Every choice the design leaves open (``ski_fmu.modelform.ModelForm``, the snow's c_n and friction
crossing speed, n_sub, the settling time) and every construction estimate (stiffness, masses,
sledge inertia, centre of mass) is moved to a defensible alternative, one at a time, against the
default model at the paper's fitted snow with Table 1's v0, at the converged settings. Per entry:

* ``max_deviation_m``: Eq. 8 of the default track (its recorded points, every 0.01 s) against the
  entry's track polyline; ``rms_deviation_m`` likewise; ``max_deviation_gripping_m``: Eq. 8 over
  the default's points while both runs still grip (before the earlier grip loss), which separates
  a changed carving path from a changed moment of grip loss;
* ``run_time_change_s``: the entry's time to travel s minus the default's;
* ``grip_lost_t_s``: first time after 0.5 s with an attack angle beyond 10 deg (None: none);
* ``fall_line_radius_m``: the radius of a circle fitted to the track within 3 m of arc length of
  the fall line;
* ``max_shear_demand_ratio``: the largest ratio of the lateral force the motion needs from the
  snow to the shear capacity of the edges (the grip budget, see :func:`grip_budget`), before the
  grip is lost (the run's end without a grip loss); 1 means the edges hold no more;
* ``normal_force_sd_N``: the standard deviation of the total normal force over the same span
  (the weight's share m g cos(alpha) is constant: a large value is a flutter, e.g. of the
  frontal rule of Eq. 4 on a soft plate).

``--json`` writes ``{"runs": {RUN: {"default": ..., "choices": [...]}}}``; the figures are a
tornado of the deviations and the grip budget along the default run. Two ``reference`` rows (an
edge-angle offset of -4 and +4 deg, ski_fmu.effects) give the scale the diagnosis knows.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ski_fmu.effects import Effects
from ski_fmu.engine import EngineConfig, simulate
from ski_fmu.modelform import ModelForm
from ski_fmu.runs import load_run

from .jobs import JobRunner
from .metrics import circle_radius, max_deviation, rms_deviation, track_length
from .reproduce import fall_line_index, grip_loss_time

DEFAULT_OUT = Path("results") / "model-form"
RUNS = ("WC", "XT")
FALL_LINE_WINDOW_M = 3.0        # half-width of the arc-length window of the fall-line circle fit
SMOOTH_S = 0.05                 # s, moving average on the centre of mass acceleration (vibration)


@dataclass(frozen=True)
class Entry:
    """One alternative: ``name`` (what is moved), ``value`` (to what, as text), ``kind`` ("choice":
    a modelling choice the design leaves open; "estimate": a construction estimate; "reference": an effect of the library, for scale), and
    what it changes: a ModelForm, Snow fields (``snow``), EngineConfig fields (``config``),
    ``effects``."""

    name: str
    value: str
    kind: str
    form: ModelForm = field(default_factory=ModelForm)
    snow: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    effects: Effects = field(default_factory=Effects)


def entries() -> list[Entry]:
    """The study's alternatives, in a fixed order (choices, then estimates)."""
    F, out = ModelForm, []

    def add(name, value, kind="choice", **kw):
        out.append(Entry(name, value, kind, **kw))

    add("binding", "plate: bends under the boot, roll held", form=F(binding="plate"))
    add("binding", "toe: the sledge holds seg[10] only", form=F(binding="toe"))
    add("binding", "plate, and joint damping x5 (no flutter)", form=F(binding="plate", damping_scale=5.0))
    add("plate_cells", "off (file's EI/spacing next to the block)", form=F(plate_cells=False))
    add("joint_rule", "cell compliance (1/k = int dx/EI)", form=F(joint_rule="cell"))
    for f in (0.5, 2.0):
        add("joint_damping", f"x{f:g}", form=F(damping_scale=f))
    for f in (0.5, 2.0, 0.0):
        add("c_n", f"x{f:g}", snow={"c_n": 5.0e5 * f})
    for v in (0.003, 0.03):
        add("v_mu", f"{v:g} m/s (default 0.01)", snow={"v_mu": v})
    for ts in (0.15, 0.6):
        add("settle_time", f"{ts:g} s (default 0.3)", config={"settle_time": ts})
    add("prebend", "rest shape (not Howe-bent)", form=F(prebend="rest"))
    for f in (0.0, 1.5):
        add("camber", f"x{f:g}", form=F(camber_scale=f))
    for f in (0.0, 1.5):
        add("shovel_rise", f"x{f:g}", form=F(shovel_rise_scale=f))
    for n in (8, 32):
        add("n_sub", f"{n} (default 16)", config={"n_sub": n})
    add("edge_roll", "about the lower edge (not the base centre)", form=F(edge_roll="edge"))
    add("normal_point", "centroid of the penetrated area", form=F(contact_forms=("centroid",)))
    add("shear_point", "centre of the penetrated width", form=F(contact_forms=("shear_mid",)))
    for f in (0.7, 1.3):
        add("bending_forebody", f"x{f:g}", "estimate", form=F(bend_scale_fore=f))
    for f in (0.7, 1.3):
        add("bending_tail", f"x{f:g}", "estimate", form=F(bend_scale_tail=f))
    for f in (0.7, 1.3):
        add("torsion", f"x{f:g}", "estimate", form=F(torsion_scale=f))
    for f in (0.85, 1.15):
        add("ski_mass", f"x{f:g}", "estimate", form=F(ski_mass_scale=f))
    for f in (0.85, 1.15):
        add("binding_mass", f"x{f:g}", "estimate", form=F(binding_mass_scale=f))
    for f in (0.8, 1.2):
        add("sledge_inertia", f"x{f:g}", "estimate", form=F(sledge_inertia_scale=f))
    for d in (-0.03, 0.03):
        add("com_height", f"{d * 100:+.0f} cm", "estimate", form=F(com_height_offset=d))
    for d in (-0.02, 0.02):
        add("com_lateral", f"{d * 100:+.0f} cm (+: towards the turn centre)", "estimate",
            form=F(com_lateral_offset=d))
    for d in (-4.0, 4.0):
        add("edge_angle_offset", f"{d:+.0f} deg (an effect, for scale)", "reference",
            effects=Effects(edge_angle_offset=d))
    return out


# ----------------------------------------------------------------------------- one run's figures

def _moving_average(a, n):
    if n <= 1:
        return a
    k = np.ones(n) / n
    pad = np.pad(a, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, k, mode="valid")


def grip_budget(sim, slope_deg: float) -> dict:
    """Where the lateral demand and the shear capacity come from along a run (arrays over the
    recorded samples, N): the snow must supply the in-plane force m (a - g) of the centre of mass
    across its path, towards the turn centre (left of travel):

    * ``centripetal`` = m a . n (m v^2 / R of the centre of mass's path),
    * ``gravity`` = -m g sin(alpha) sin(psi): the slope's pull across the path, helping before the
      fall line (psi > 0) and adding to the demand after it,
    * ``demand`` = their sum; ``capacity`` = sum over both skis of p* e_bar L (Eq. 6 at full
      crossing), per ski in ``capacity_ski``; ``ratio`` = |demand| / capacity (the demand is
      negative, outwards, early in the turn, where gravity pulls towards the centre);
    * ``utilisation`` = sum |F_s| / capacity, what the edges actually deliver (the smooth
      crossing's share: 1 when every sub-segment skids).
    """
    m = float(sim.extra["total_mass_kg"])
    t = sim.t
    com = sim.sledge_pos[:, :2]
    n_avg = max(1, int(round(SMOOTH_S / max(np.median(np.diff(t)), 1e-9))))
    v = np.gradient(com, t, axis=0)
    a = np.gradient(v, t, axis=0)
    a = np.column_stack([_moving_average(a[:, 0], n_avg), _moving_average(a[:, 1], n_avg)])
    speed = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)
    n_left = np.column_stack([-v[:, 1], v[:, 0]]) / speed[:, None]
    centripetal = m * np.einsum("ij,ij->i", a, n_left)
    g_plane = 9.81 * math.sin(math.radians(slope_deg))
    gravity = -m * g_plane * n_left[:, 1]
    demand = centripetal + gravity
    cap_ski = sim.capacity
    cap = np.maximum(cap_ski.sum(axis=1), 1e-9)
    return {"t": t, "centripetal": centripetal, "gravity": gravity, "demand": demand,
            "capacity": cap, "capacity_ski": cap_ski, "ratio": np.abs(demand) / cap,
            "utilisation": sim.Fs.sum(axis=1) / cap, "Fn_ski": sim.Fn, "mass_kg": m}


def fall_line_radius(sim) -> float:
    """Radius (m) of the least-squares circle (Kasa fit) through the reference track within
    FALL_LINE_WINDOW_M of arc length of the fall line."""
    s = track_length(sim.ref)
    s0 = s[fall_line_index(sim)]
    return circle_radius(sim.ref[np.abs(s - s0) <= FALL_LINE_WINDOW_M])


def summarise(sim, gb: dict) -> dict:
    """The per-run figures of the study (no comparison with the default yet); ``gb`` is the
    run's :func:`grip_budget`."""
    grip = grip_loss_time(sim)
    upto = (sim.t > 0.5) & ((sim.t < grip) if grip is not None else True)
    if not upto.any():
        upto = np.ones_like(sim.t, dtype=bool)
    ratio = gb["ratio"][upto]
    return {"run_time_s": sim.run_time, "reached_track_length": sim.reached_length,
            "grip_lost_t_s": grip, "fall_line_radius_m": fall_line_radius(sim),
            "max_shear_demand_ratio": float(np.max(ratio)),
            "normal_force_sd_N": float(np.std(sim.Fn[upto].sum(axis=1))),
            "max_attack_deg": float(np.max(np.abs(sim.attack))),
            "wall_time_s": sim.wall_time, "diverged": sim.extra.get("diverged")}


# ----------------------------------------------------------------------------- jobs

def _entry_job(run_name: str, entry: Entry | None, report=None):
    """Simulate the run with one entry (None: the default model); returns its summary, track and
    (for the default and the entries that keep or lose grip) the grip budget."""
    run = load_run(run_name)
    cfg = replace(EngineConfig(), **(entry.config if entry else {}))
    snow = replace(run.paper_snow(), **(entry.snow if entry else {}))
    form = entry.form if entry else ModelForm()
    sim = simulate(run, "hypoplastic", snow, config=cfg, form=form, progress=False,
                   on_divergence="stop", effects=entry.effects if entry else None)
    if report is not None:
        report(1, None)
    gb = grip_budget(sim, run.slope_deg)
    return {"summary": summarise(sim, gb), "t": sim.t, "ref": sim.ref,
            "attack": sim.attack, "budget": {k: v for k, v in gb.items() if k != "mass_kg"},
            "depth": sim.depth}


def _compare(default: dict, other: dict) -> dict:
    d_ref, o_ref = default["ref"], other["ref"]
    s = other["summary"]
    g = s["grip_lost_t_s"]
    t_grip = min(x if x is not None else math.inf for x in (g, default["summary"]["grip_lost_t_s"]))
    gripping = default["t"] < t_grip
    return {"max_deviation_m": max_deviation(d_ref, o_ref), "rms_deviation_m": rms_deviation(d_ref, o_ref),
            "max_deviation_gripping_m": max_deviation(d_ref[gripping], o_ref),
            "run_time_change_s": s["run_time_s"] - default["summary"]["run_time_s"],
            "grip_lost_t_s": g, "fall_line_radius_m": s["fall_line_radius_m"],
            "fall_line_radius_change_m": s["fall_line_radius_m"] - default["summary"]["fall_line_radius_m"],
            "max_shear_demand_ratio": s["max_shear_demand_ratio"],
            "normal_force_sd_N": s["normal_force_sd_N"],
            "max_attack_deg": s["max_attack_deg"], "reached_track_length": s["reached_track_length"],
            "diverged": s["diverged"], "wall_time_s": s["wall_time_s"]}


REFIT_FORM = ModelForm(binding="plate", damping_scale=5.0)     # the largest quiet alternative
REFIT_SPACING_M = 2.0
REFIT_OFFSETS_DEG = (-4.0, -2.0, 2.0, 4.0)


def refit_gap(run_name: str, form: ModelForm = REFIT_FORM, report=None) -> dict:
    """What a snow fit makes of a model-form gap: a noise-free survey (a point every 2 m and the
    run time) of the run simulated with ``form`` at the paper's snow, fitted with the default
    model in H and p* (harness.fit, its fit settings and priors), then with an edge-angle
    offset of each of REFIT_OFFSETS_DEG added and the snow refitted. Returns Eq. 8, RMS, snow and
    tension of each fit."""
    from .fit import fit_snow
    from .synth import sample_along
    from .tracks import Track
    other = simulate(run_name, form=form, progress=False)
    s_end = track_length(other.ref)[-1]
    xy, _ = sample_along(other.ref, other.t, np.arange(1.0, s_end, REFIT_SPACING_M))
    survey = Track(xy=xy, meta={"run": run_name, "run_time_s": other.run_time})

    def row(f):
        return {"H_N_mm3": f.H / 1e9, "p_star_kPa": f.p_star / 1e3, "max_deviation_m": f.max_deviation,
                "rms_m": f.rms, "tension_sigma": f.tension, "n_sims": f.n_sims}
    base = fit_snow(run_name, survey, "hypoplastic", report=report)
    out = {"form": form.changes(), "survey_points": len(xy), "snow_only": row(base), "edge_angle_offset": {}}
    for d in REFIT_OFFSETS_DEG:
        f = fit_snow(run_name, survey, "hypoplastic", effects={"edge_angle_offset": d},
                     start=(base.H, base.p_star), max_sims=10, report=report)
        out["edge_angle_offset"][f"{d:+g}"] = row(f)
    return out


def study(runs=RUNS, out=DEFAULT_OUT, json_path=None, workers=None, progress=None, log=print,
          select=None, refit=False) -> dict:
    """Run the study for ``runs``; returns (and writes) the JSON document and the figures.
    ``select``: names of entries to keep (default: all), e.g. for tests; ``refit``: also run
    :func:`refit_gap` per run (about 56 coarse simulations a run)."""
    from . import figures
    t0 = time.perf_counter()
    out = Path(out)
    ents = [e for e in entries() if select is None or e.name in select]
    n = len(runs) * (len(ents) + 1 + (56 if refit else 0))
    results: dict = {}
    with JobRunner(workers, total=n, desc="model-form runs", progress=progress) as jobs:
        futs = {(r, None): jobs.submit(_entry_job, r, None, label=f"{r} default") for r in runs}
        for r in runs:
            for i, e in enumerate(ents):
                futs[(r, i)] = jobs.submit(_entry_job, r, e, label=f"{r} {e.name}")
        refits = {r: jobs.submit(refit_gap, r, label=f"{r} refit") for r in runs} if refit else {}
        for key, f in futs.items():
            results[key] = f.result()
        refits = {r: f.result() for r, f in refits.items()}
    doc = {"command": "ski-fmu bench model-form", "snow": "the paper's fitted snow, Table 1's v0",
           "settings": {"dt_s": EngineConfig().dt, "n_sub": EngineConfig().n_sub,
                        "integrator": EngineConfig().integrator},
           "runs": {}}
    for r in runs:
        base = results[(r, None)]
        rows = []
        for i, e in enumerate(ents):
            row = {"name": e.name, "value": e.value, "kind": e.kind, **_compare(base, results[(r, i)])}
            rows.append(row)
        doc["runs"][r] = {"default": base["summary"], "choices": rows}
        tops = sorted(rows, key=lambda x: -x["max_deviation_m"])
        figs = {"tornado": figures.plot_tornado(r, rows, out / f"model_form_{r}.png")}
        alt = [k for k, e in enumerate(ents) if e.name == "binding"][-1:]
        extra = {f"{ents[alt[0]].name}: {ents[alt[0]].value}": results[(r, alt[0])]} if alt else {}
        figs["grip"] = figures.plot_grip_budget(r, {"default": base, **extra}, out / f"grip_budget_{r}.png")
        doc["runs"][r]["figures"] = {k: str(v) for k, v in figs.items()}
        _print_table(r, base["summary"], tops, log)
        if r in refits:
            doc["runs"][r]["refit"] = refits[r]
            _print_refit(r, refits[r], log)
    doc["wall_time_s"] = time.perf_counter() - t0
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(doc, indent=1, default=_json_default))
    log(f"model-form study: {n} runs in {doc['wall_time_s']:.0f} s; figures in {out}/")
    return doc


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


def _print_refit(run, rf, log):
    f = rf["snow_only"]
    log(f"{run}: a survey of {rf['form']} fitted with the default in H, p*: Eq. 8 {f['max_deviation_m']:.2f} m, "
        f"RMS {f['rms_m']:.2f} m at H {f['H_N_mm3']:.2f} N/mm^3, p* {f['p_star_kPa']:.0f} kPa "
        f"(tension {f['tension_sigma']['H']:+.1f} / {f['tension_sigma']['p_star']:+.1f} sd)")
    for d, g in rf["edge_angle_offset"].items():
        log(f"   with an edge-angle offset of {d} deg: Eq. 8 {g['max_deviation_m']:.2f} m, RMS {g['rms_m']:.2f} m")


def _print_table(run, base, rows, log):
    g = base["grip_lost_t_s"]
    log(f"\n{run}: default run time {base['run_time_s']:.3f} s, grip lost "
        f"{'at %.2f s' % g if g is not None else 'never'}, fall-line radius {base['fall_line_radius_m']:.1f} m, "
        f"largest shear demand/capacity {base['max_shear_demand_ratio']:.2f}, normal force sd "
        f"{base['normal_force_sd_N']:.0f} N")
    log(f"{'choice':<18} {'value':<44} {'Eq.8 m':>7} {'gripping':>8} {'dT s':>7} {'grip lost':>9} {'R m':>6} "
        f"{'dem/cap':>7} {'Fn sd N':>7}")
    for x in rows:
        gl = f"{x['grip_lost_t_s']:.2f}" if x["grip_lost_t_s"] is not None else "none"
        log(f"{x['name']:<18} {x['value'][:44]:<44} {x['max_deviation_m']:7.3f} "
            f"{x['max_deviation_gripping_m']:8.3f} {x['run_time_change_s']:+7.3f} "
            f"{gl:>9} {x['fall_line_radius_m']:6.1f} {x['max_shear_demand_ratio']:7.2f} "
            f"{x['normal_force_sd_N']:7.0f}")
