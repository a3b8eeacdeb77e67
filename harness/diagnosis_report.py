"""``diagnosis.md`` and its figures for ``ski-fmu diagnose``."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from . import figures


def _f(v, fmt=".3f"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:{fmt}}"


def verdict_text(v) -> str:
    """A verdict in one line (the document, or its ``verdict`` alone): a group as a / b, several
    terms in the order found as A + B."""
    if isinstance(v, dict):
        if v.get("verdict_kind") == "terms":
            return " + ".join(" / ".join(t) if isinstance(t, list) else t for t in v["verdict"])
        v = v["verdict"]
    return " / ".join(v) if isinstance(v, list) else str(v)


def write(doc: dict, survey, out) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sims = doc.pop("_sims", {})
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
    wf = doc.get("waterfall", [])
    if len(wf) > 1:
        L += ["### Waterfall: the gap after each term", "",
              "| step | fitted (± 1 sd from the fit's Jacobian) | score | Eq. 8 [m] | held-out RMS [m] | run-time err [s] | shrink |",
              "|---|---|---|---|---|---|---|"]
        for k, w in enumerate(wf):
            name = "baseline" if w["added"] is None else "+ " + verdict_text(w["added"])
            fitted = "; ".join(
                f"{n} " + ", ".join(f"{v:.3g} ± {w['params_sd'][n].get(q, float('nan')):.2g}" for q, v in pv.items())
                for n, pv in w["params"].items()) or (f"H {w['fitted_snow']['H_N_mm3']:.3f} N/mm³, "
                                                      f"p* {w['fitted_snow']['p_star_kPa']:.0f} kPa")
            L.append(f"| {name} | {fitted} | {w['score']:.1f} | {_f(w['max_deviation_m'])} | "
                     f"{_f(w['heldout_rms_m'])} | {_f(w['run_time_error_s'])} | "
                     f"{_f(w['shrink_max_deviation'], '.1f')}x |")
        L.append("")
    L += ["| | before | after |", "|---|---|---|",
          f"| Eq. 8 max deviation [m] | {_f(doc['max_deviation_before_m'])} | {_f(doc['max_deviation_after_m'])} |",
          f"| RMS distance [m] | {_f(doc['rms_before_m'])} | {_f(doc['rms_after_m'])} |",
          f"| held-out RMS [m] | {_f(doc['heldout_rms_before_m'])} | {_f(doc['heldout_rms_after_m'])} |",
          f"| run-time error [s] | {_f(doc['run_time_error_before_s'])} | {_f(doc['run_time_error_after_s'])} |"]
    if "time_rms_before_s" in doc:
        L.append(f"| point-time RMS [s] | {_f(doc['time_rms_before_s'])} | {_f(doc['time_rms_after_s'])} |")
    if doc.get("max_deviation_baseline_at_winner_snow_m") is not None:
        L.append(f"| baseline law at the winner's snow (the paper's comparison) [m] | "
                 f"{_f(doc['max_deviation_baseline_at_winner_snow_m'])} | {_f(doc['max_deviation_after_m'])} |")
    sh = doc["shrink"]
    L += ["", f"Shrink factors: max deviation {_f(sh['max_deviation'], '.1f')}x "
          f"(at the same snow {_f(sh.get('max_deviation_at_same_snow'), '.1f')}x), run-time error "
          f"{_f(sh['run_time_error'], '.1f')}x" + (f", point times {_f(sh['time_rms'], '.1f')}x" if sh.get("time_rms") else "") + ".", ""]
    L += ["## Where", "",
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
    L += ["", "## Which: the candidates", "",
          "Each promising candidate (by a one-simulation screening) is added and refitted with the "
          "baseline's H and p* on 2 of 3 survey points; the score is the held-out χ² (scaled to all "
          "points) + the run-time χ² + the snow's tension² + k ln N. Lower is better; baseline score "
          f"{doc['baseline_fit']['score']:.1f}.", "",
          "| effect | params | score | gain | Eq. 8 after [m] | held-out RMS [m] | run-time err [s] | tension H / p* |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        params = ", ".join(f"{k} {v:.3g}" for k, v in r["params"].items())
        if r["refitted"]:
            t = r["tension_sigma"]
            L.append(f"| {r['effect']} | {params} | {r['score']:.1f} | {r['score_gain']:.1f} | "
                     f"{_f(r['max_deviation_after_m'])} | {_f(r['heldout_rms_after_m'])} | "
                     f"{_f(r.get('run_time_error_after_s'))} | {t['H']:+.1f}σ / {t['p_star']:+.1f}σ |")
        else:
            L.append(f"| {r['effect']} | (screened: {params}) | – | screened gain {r['screened_gain']:.1f} | – | – | – | – |")
    L.append("")
    caps = {"residual": "Cross-track residual along the track (baseline), intervals beyond the noise shaded",
            "ranking": "Candidates: score gain over the baseline", "track": "Track before and after adding the verdict's effect"}
    for k, cap in caps.items():
        if k in figs:
            L += [f"![{cap}]({Path(figs[k]).name})", f"*{cap}.*", ""]
    path = out / "diagnosis.md"
    path.write_text("\n".join(L) + "\n")
    (out / "diagnosis.json").write_text(json.dumps(doc, indent=1, default=_json_default))
    return path


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
