"""``report.md`` of ``ski-fmu reproduce``: our results side by side with the paper's."""
from __future__ import annotations

import math
import time
from pathlib import Path

WITHIN = 0.10        # the predicted running time should be within 10 % of Table 1's T


def _f(v, fmt=".2f", unit=""):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:{fmt}}{unit}"


def _sig(t: dict) -> str:
    return f"H {t['H']:+.1f}σ, p* {t['p_star']:+.1f}σ"


def table(doc: dict) -> str:
    """The reproduced Table 1 / section 3 figures, ours next to the paper's (markdown)."""
    names = list(doc["runs"])
    head = "| | " + " | ".join(f"{n} here | {n} paper" for n in names) + " |"
    sep = "|---|" + "---|---|" * len(names)
    rows = []

    def row(label, ours, paper):
        cells = []
        for n in names:
            rd = doc["runs"][n]
            cells += [ours(rd), paper(rd)]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")

    row("measured H [N/mm³] (Table 1)", lambda d: f"{d['measured_snow']['H_N_mm3']:.2f} ± {d['measured_snow']['H_sd_N_mm3']:.2f}",
        lambda d: f"{d['measured_snow']['H_N_mm3']:.2f} ± {d['measured_snow']['H_sd_N_mm3']:.2f}")
    row("measured p* [kPa] (Table 1)", lambda d: f"{d['measured_snow']['p_star_kPa']:.0f} ± {d['measured_snow']['p_star_sd_kPa']:.0f}",
        lambda d: f"{d['measured_snow']['p_star_kPa']:.0f} ± {d['measured_snow']['p_star_sd_kPa']:.0f}")
    row("fitted H [N/mm³], hypoplastic", lambda d: _f(d["fitted"]["H_N_mm3"], ".3f"),
        lambda d: _f(d["paper"]["fitted_snow"]["H_N_mm3"]))
    row("fitted p* [kPa], hypoplastic", lambda d: _f(d["fitted"]["p_star_kPa"], ".1f"),
        lambda d: _f(d["paper"]["fitted_snow"]["p_star_kPa"], ".0f"))
    row("tension of the fit", lambda d: _sig(d["fitted"]["tension_sigma"]),
        lambda d: "H {:+.1f}σ".format((d["paper"]["fitted_snow"]["H_N_mm3"] - d["measured_snow"]["H_N_mm3"]) / d["measured_snow"]["H_sd_N_mm3"]))
    row("v0 [m/s]", lambda d: _f(d["v0_m_s"], ".1f"), lambda d: _f(d["v0_m_s"], ".1f"))
    row("**max deviation, hypoplastic [m]** (Eq. 8)", lambda d: f"**{d['max_deviation_m']['hypoplastic']:.2f}**",
        lambda d: _f(d["paper"]["max_deviation_m"].get("hypoplastic")))
    row("**max deviation, elastic at the same snow [m]**", lambda d: f"**{d['max_deviation_m']['elastic']:.2f}**",
        lambda d: _f(d["paper"]["max_deviation_m"].get("elastic")))
    row("ratio elastic / hypoplastic", lambda d: f"{d['max_deviation_m']['elastic'] / max(d['max_deviation_m']['hypoplastic'], 1e-9):.0f}x",
        lambda d: f"{d['paper']['max_deviation_m']['elastic'] / d['paper']['max_deviation_m']['hypoplastic']:.0f}x")
    row("RMS distance, hypoplastic / elastic [m]", lambda d: f"{d['rms_m']['hypoplastic']:.3f} / {d['rms_m']['elastic']:.2f}",
        lambda d: "–")
    row("elastic refitted alone: max deviation [m]", lambda d: _f(d["max_deviation_m"]["elastic_refit"]), lambda d: "–")
    row("elastic refit snow (H, p*)", lambda d: f"{d['elastic_refit']['H_N_mm3']:.3f}, {d['elastic_refit']['p_star_kPa']:.0f} kPa",
        lambda d: "–")
    row("elastic refit tension", lambda d: _sig(d["elastic_refit"]["tension_sigma"]), lambda d: "–")
    row("run time, hypoplastic fit / survey [s]", lambda d: f"{d['run_time_s']['hypoplastic']:.2f} / {_f(d['run_time_s']['survey'])}",
        lambda d: _f(d["paper"]["run_time_s"], ".1f"))
    row("predicted running time [s] (Table 1 v0, paper's snow)", lambda d: f"{d['predicted_run_time_s']:.2f} ({100 * d['predicted_run_time_error_rel']:+.1f} %)",
        lambda d: _f(d["table1_run_time_s"], ".1f"))
    row("outside ski tail/max depth, hypoplastic / elastic", lambda d: f"{d['tail_to_max_depth']['hypoplastic']:.2f} / {d['tail_to_max_depth']['elastic']:.2f}",
        lambda d: "–")
    return "\n".join([head, sep] + rows)


def write_report(doc: dict, figs: dict, path) -> Path:
    path = Path(path)
    out = path.parent
    lines = ["# ski-fmu reproduce: the paper's carved turns, WC and XT", "",
             f"Made by `ski-fmu reproduce` on {time.strftime('%Y-%m-%d %H:%M')} in "
             f"{doc['wall_time_s']:.0f} s ({doc['settings']['workers']} workers).", ""]
    synth = [n for n, rd in doc["runs"].items() if rd["survey"]["synthetic"]]
    if synth:
        lines += [f"**The surveys of {', '.join(synth)} are virtual surveys** made by `ski-fmu synth` "
                  "(the paper's theodolite points are not published): a higher-fidelity simulation with "
                  "snow varying along the slope, theodolite-like spacing and noise. Their headers give the "
                  "command that regenerates them. A fit against them tests the pipeline and the model's "
                  "identifiability, not the model against reality.", ""]
    s = doc["settings"]
    lines += [f"Fits: the converged step recorded every 0.02 s (dt = {s['fit']['dt_s']:g} s, {s['fit']['n_sub']} sub-segments, at most "
              f"{s['fit']['max_simulations']} simulations per fit); every figure below is a converged "
              f"simulation (dt = {s['final']['dt_s']:g} s, {s['final']['n_sub']} sub-segments) at the fitted values. "
              "Priors: Table 1's measured snow; tension = (fitted − measured) / sd.", "",
              "## Table (ours next to the paper's)", "", table(doc), ""]
    for name, rd in doc["runs"].items():
        lines += _run_section(name, rd, figs.get(name, {}), out)
    if "via_fmu" in doc:
        lines += ["## Through the container FMU (`--via fmu`)", "",
                  "| simulation | max distance to the engine's track [m] | run time FMU / engine [s] | wall FMU / engine [s] |",
                  "|---|---|---|---|"]
        for k, v in doc["via_fmu"].items():
            lines.append(f"| {k} | {v['max_track_difference_m']:.2e} | {v['run_time_fmu_s']:.3f} / "
                         f"{v['run_time_engine_s']:.3f} | {v['wall_time_fmu_s']:.1f} / {v['wall_time_engine_s']:.1f} |")
        lines.append("")
    path.write_text("\n".join(lines) + "\n")
    return path


def _run_section(name, rd, figs, out: Path) -> list:
    md, at = rd["max_deviation_m"], rd["max_deviation_at"]
    L = [f"## {name}", ""]
    h = at["hypoplastic"]
    L.append(f"- Hypoplastic, fitted: Eq. 8 = {md['hypoplastic']:.2f} m (paper {_f(rd['paper']['max_deviation_m'].get('hypoplastic'))}), "
             f"RMS {rd['rms_m']['hypoplastic']:.3f} m; the largest deviation is at survey point {h['point_index']} "
             f"({h['s_m']:.1f} m along the track, {h['phase']}).")
    e = at["elastic"]
    gl = rd["grip_lost_at_s"]["elastic"]
    L.append(f"- Elastic at the same snow: Eq. 8 = {md['elastic']:.2f} m (paper {_f(rd['paper']['max_deviation_m'].get('elastic'))}), "
             f"largest at {e['s_m']:.1f} m ({e['phase']})"
             + (f"; the elastic run loses grip at t = {gl:.2f} s (attack angle > 10°)." if gl else "."))
    et = rd["elastic_refit"]
    L.append(f"- Elastic refitted on its own: Eq. 8 = {md['elastic_refit']:.2f} m at H = {et['H_N_mm3']:.3f} N/mm³, "
             f"p* = {et['p_star_kPa']:.0f} kPa ({_sig(et['tension_sigma'])} from the measured snow). "
             "A refit that needs the snow far from its measurement is the evidence against the law.")
    rel = rd["predicted_run_time_error_rel"]
    pred = f"- Predicted running time (Table 1's v0 = {rd['v0_m_s']:.1f} m/s, the paper's fitted snow): " \
           f"{rd['predicted_run_time_s']:.2f} s against T = {rd['table1_run_time_s']:.1f} s ({100 * rel:+.1f} %)"
    if abs(rel) <= WITHIN and rd["predicted_reached_track_length"]:
        pred += ", within 10 %."
    elif not rd["predicted_reached_track_length"]:
        pred += ": the run did not reach the track length s, so the time is the time limit. " \
                "The predicted run spun out or stalled; see the speed figure."
    else:
        pred += (": outside 10 %. The running time is set by the speed along the track: friction μ, "
                 "v0 and the energy lost to skidding; a difference here with a good track points at μ or v0.")
    L.append(pred)
    u = rd.get("uncertainty")
    if u:
        from .uncertainty import band_text
        L.append(f"- Uncertainty of the prediction ({u['n']} Monte Carlo runs over Table 1's snow sd, "
                 f"log-normal, around the paper's snow): run time {band_text(u['run_time_s'])} s (5-95 %), "
                 f"T = {rd['table1_run_time_s']:.1f} s {'inside' if u['run_time_within'] else 'outside'} the band; "
                 f"track band half-width {u['half_width_at_max_deviation_m']:.2f} m where the prediction "
                 f"departs most from the survey ({u['max_deviation_m']:.2f} m, "
                 f"{'inside' if u['max_deviation_point_within'] else 'outside'} the band), up to "
                 f"{u['max_half_width_m']:.2f} m; {100 * u['survey_share_within']:.0f} % of the survey points lie "
                 f"inside (within 2 noise sd of it): the survey is {'within' if u['survey_within_band'] else 'NOT within'} the band "
                 "(90 % of its points inside).")
    t = rd["tail_to_max_depth"]
    L.append(f"- Outside ski tail (segments 14–18) over its maximum depth while carving: hypoplastic {t['hypoplastic']:.2f}, "
             f"elastic {t['elastic']:.2f}: the hypoplastic tail runs in the groove the forebody cut and "
             "penetrates deeper, as the paper describes.")
    L.append("")
    captions = {"track": "Tracks (hypoplastic solid, elastic dashed, elastic refit dotted, survey +, largest deviation circled; fall line = y axis, downhill is down)",
                "depth": "Penetration depth along the outside ski at the fall line",
                "speed": "Speed over time", "attack": "Attack angle along the track",
                "band": "The prediction at the paper's snow, its 5-95 % band over the snow's measurement sd, and the survey"}
    for k, cap in captions.items():
        if k in figs:
            L += [f"![{name}: {cap}]({Path(figs[k]).relative_to(out)})", f"*{cap}.*", ""]
    return L
