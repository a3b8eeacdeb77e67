"""``diagnosis.md`` and its figures for ``ski-fmu diagnose``, from the diagnosis's document."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def fmt(v, spec=".3f") -> str:
    """A figure of the report: ``v`` formatted with ``spec``, '–' where it is unknown (None, inf
    or nan)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:{spec}}"


def verdict_text(v) -> str:
    """A verdict in one line (the document, or its ``verdict`` alone): a group as a / b, several
    terms in the order found as A + B."""
    if isinstance(v, dict):
        if v.get("verdict_kind") == "terms":
            return " + ".join(" / ".join(t) if isinstance(t, list) else t for t in v["verdict"])
        v = v["verdict"]
    return " / ".join(v) if isinstance(v, list) else str(v)


def _figures(doc: dict, sims: dict, survey, out: Path) -> dict:
    """The residual along the track, the tracks before and after, the candidates' ranking."""
    from .. import figures                 # matplotlib: loaded where a figure is drawn
    figs = {}
    loc = doc["where_detail"]
    if loc.get("s_m"):
        figs["residual"] = figures.plot_residual(doc["run"], loc, out / "residual.png")
    if sims.get("before") is not None:
        tracks = {"before": (sims["before"].ref, "-", f"baseline {doc['baseline']} "
                             f"({doc['max_deviation_before_m']:.2f} m)")}
        if sims.get("after") is not None:
            xy = sims["winner_effects"].transform_points(sims["after"].ref)
            tracks["after"] = (xy, "--", f"+ {verdict_text(doc)} ({doc['max_deviation_after_m']:.2f} m)")
        figs["track"] = figures.plot_before_after(doc["run"], tracks, survey.xy, out / "track.png")
    rows = [r for r in doc["ranking"]]
    if rows:
        figs["ranking"] = figures.plot_ranking(doc["run"], rows, doc["baseline_fit"]["score"], out / "ranking.png")
    return figs


def _verdict_section(doc: dict) -> list:
    L = [f"# Diagnosis: {doc['run']} against {doc['survey']['path']}", "",
         f"Baseline: **{doc['baseline']}** law, snow refitted to the survey "
         f"(H = {doc['baseline_fit']['H_N_mm3']:.3f} N/mm³, p* = {doc['baseline_fit']['p_star_kPa']:.0f} kPa; "
         f"tension H {doc['baseline_fit']['tension_sigma']['H']:+.1f}σ, p* {doc['baseline_fit']['tension_sigma']['p_star']:+.1f}σ).", "",
         f"## Verdict: **{verdict_text(doc)}**", ""]
    if doc.get("verdict_note"):
        L += [doc["verdict_note"] + ".", ""]
    if doc.get("construction_only"):
        L += ["Construction terms only: the survey's ski or sledge differs from our estimated files "
              "(the fitted factors below); no unmodelled effect is needed.", ""]
    if doc.get("attribution_flags"):
        L += ["What the verdict cannot vouch for:", ""] + [f"* {x}" for x in doc["attribution_flags"]] + [""]
    return L


def _waterfall_table(doc: dict) -> list:
    wf = doc.get("waterfall", [])
    if len(wf) <= 1:
        return []
    L = ["### Waterfall: the gap after each term", "",
         "| step | fitted (± 1 sd from the fit's Jacobian) | score | Eq. 8 [m] | held-out RMS [m] | run-time err [s] | shrink |",
         "|---|---|---|---|---|---|---|"]
    for k, w in enumerate(wf):
        name = "baseline" if w["added"] is None else "+ " + verdict_text(w["added"])
        fitted = "; ".join(
            f"{n} " + ", ".join(f"{v:.3g} ± {w['params_sd'][n].get(q, float('nan')):.2g}" for q, v in pv.items())
            for n, pv in w["params"].items()) or (f"H {w['fitted_snow']['H_N_mm3']:.3f} N/mm³, "
                                                  f"p* {w['fitted_snow']['p_star_kPa']:.0f} kPa")
        L.append(f"| {name} | {fitted} | {w['score']:.1f} | {fmt(w['max_deviation_m'])} | "
                 f"{fmt(w['heldout_rms_m'])} | {fmt(w['run_time_error_s'])} | "
                 f"{fmt(w['shrink_max_deviation'], '.1f')}x |")
    L.append("")
    return L


def _before_after_table(doc: dict) -> list:
    L = ["| | before | after |", "|---|---|---|",
         f"| Eq. 8 max deviation [m] | {fmt(doc['max_deviation_before_m'])} | {fmt(doc['max_deviation_after_m'])} |",
         f"| RMS distance [m] | {fmt(doc['rms_before_m'])} | {fmt(doc['rms_after_m'])} |",
         f"| held-out RMS [m] | {fmt(doc['heldout_rms_before_m'])} | {fmt(doc['heldout_rms_after_m'])} |",
         f"| run-time error [s] | {fmt(doc['run_time_error_before_s'])} | {fmt(doc['run_time_error_after_s'])} |"]
    if "time_rms_before_s" in doc:
        L.append(f"| point-time RMS [s] | {fmt(doc['time_rms_before_s'])} | {fmt(doc['time_rms_after_s'])} |")
    if doc.get("max_deviation_baseline_at_winner_snow_m") is not None:
        L.append(f"| baseline law at the winner's snow (the paper's comparison) [m] | "
                 f"{fmt(doc['max_deviation_baseline_at_winner_snow_m'])} | {fmt(doc['max_deviation_after_m'])} |")
    sh = doc["shrink"]
    L += ["", f"Shrink factors: max deviation {fmt(sh['max_deviation'], '.1f')}x "
          f"(at the same snow {fmt(sh.get('max_deviation_at_same_snow'), '.1f')}x), run-time error "
          f"{fmt(sh['run_time_error'], '.1f')}x" + (f", point times {fmt(sh['time_rms'], '.1f')}x" if sh.get("time_rms") else "") + ".", ""]
    return L


def _where_section(doc: dict) -> list:
    loc = doc["where_detail"]
    L = ["## Where", "",
         f"Noise: σ = {doc['noise']['sigma_pos_m'] * 100:.1f} cm per point (survey {doc['noise']['source']}; "
         f"with the fit settings' own {doc['noise'].get('fit_settings_error_m', math.nan) * 100:.1f} cm, "
         f"{doc['noise'].get('fit_settings_error_source', 'assumed')}); intervals are where the 3-point smoothed cross-track "
         f"residual exceeds 3σ/√3 = {loc.get('threshold_m', 0):.2f} m. Growth: {loc.get('growth', {}).get('shape', '–')} "
         f"(mean |residual| {loc.get('growth', {}).get('first_third_mean_abs_m', math.nan):.2f} m in the first third, "
         f"{loc.get('growth', {}).get('last_third_mean_abs_m', math.nan):.2f} m in the last).", ""]
    if loc.get("intervals"):
        L += ["| from [m] | to [m] | onset t [s] | peak [m] | direction | phase | speed [m/s] | skid [°] | shear at capacity | tail/max depth |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for iv in loc["intervals"]:
            m = iv["model_there"]
            L.append(f"| {iv['s_from_m']:.1f} | {iv['s_to_m']:.1f} | {iv['onset_t_s']:.2f} | {iv['peak_offset_m']:+.2f} | "
                     f"{iv['direction']} | {iv['phase']} | {m['speed_m_s']:.1f} | {m['skid_angle_deg']:.1f} | "
                     f"{'yes' if m['shear_saturated'] else 'no'} | {m['tail_to_max_depth']:.2f} |")
    else:
        L.append("No interval exceeds the noise.")
    return L


def _candidates_section(doc: dict) -> list:
    L = ["", "## Which: the candidates", "",
         "Each promising candidate (by a one-simulation screening) is added and refitted with the "
         "baseline's H and p* on 2 of 3 survey points; the score is the held-out χ² (scaled to all "
         "points) + the run-time χ² + the snow's tension² + k ln N. Lower is better; baseline score "
         f"{doc['baseline_fit']['score']:.1f}.", "",
         "| effect | params | score | gain | Eq. 8 after [m] | held-out RMS [m] | run-time err [s] | tension H / p* |",
         "|---|---|---|---|---|---|---|---|"]
    for r in doc["ranking"]:
        params = ", ".join(f"{k} {v:.3g}" for k, v in r["params"].items())
        if r["refitted"]:
            t = r["tension_sigma"]
            L.append(f"| {r['effect']} | {params} | {r['score']:.1f} | {r['score_gain']:.1f} | "
                     f"{fmt(r['max_deviation_after_m'])} | {fmt(r['heldout_rms_after_m'])} | "
                     f"{fmt(r.get('run_time_error_after_s'))} | {t['H']:+.1f}σ / {t['p_star']:+.1f}σ |")
        else:
            L.append(f"| {r['effect']} | (screened: {params}) | – | screened gain {r['screened_gain']:.1f} | – | – | – | – |")
    L.append("")
    return L


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write(doc: dict, survey, out) -> Path:
    """``out``/diagnosis.md with its figures and ``out``/diagnosis.json (the document without its
    simulations, which it pops). Returns the path of diagnosis.md."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sims = doc.pop("_sims", {})
    figs = _figures(doc, sims, survey, out)
    L = (_verdict_section(doc) + _waterfall_table(doc) + _before_after_table(doc) + _where_section(doc)
         + _candidates_section(doc))
    caps = {"residual": "Cross-track residual along the track (baseline), intervals beyond the noise shaded",
            "ranking": "Candidates: score gain over the baseline", "track": "Track before and after adding the verdict's effect"}
    for k, cap in caps.items():
        if k in figs:
            L += [f"![{cap}]({Path(figs[k]).name})", f"*{cap}.*", ""]
    path = out / "diagnosis.md"
    path.write_text("\n".join(L) + "\n")
    (out / "diagnosis.json").write_text(json.dumps(doc, indent=1, default=_json_default))
    return path
