"""Run files: the paper's Table 1 and published results per run (DESIGN.md section 7).

Shipped: ``WC`` and ``XT``. A run file is JSON; ``load_run(name_or_path)`` validates it and
refuses bad files with a message naming the file and the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .contact import Snow
from .datafile import read_data_json, shipped_names


class RunFileError(ValueError):
    """A run definition that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Run:
    name: str
    ski: str                     # shipped ski name or path (relative paths: to the run file)
    sledge: str
    phi_deg: float               # start heading from the fall line, deg (psi = +phi, DESIGN 2)
    v0: float                    # m/s, Table 1
    track_length: float          # s, m
    run_time: float              # T, s (from video)
    H_measured: float            # N/m^3
    H_sd: float
    p_star_measured: float       # Pa
    p_star_sd: float
    sidecut_radius: float        # m, nominal ski radius (Table 1)
    edge_angle_deg: float = 35.0
    slope_deg: float = 13.0
    H_paper: float | None = None         # the paper's fitted snow, N/m^3 and Pa
    p_star_paper: float | None = None
    paper_deviation: dict = field(default_factory=dict)   # law -> max deviation (Eq. 8), m
    path: str = ""
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def measured_snow(self, **kw) -> Snow:
        return Snow(H=self.H_measured, p_star=self.p_star_measured, **kw)

    def paper_snow(self, **kw) -> Snow:
        """The paper's fitted snow (section 3), the default snow of a simulation."""
        if self.H_paper is None or self.p_star_paper is None:
            return self.measured_snow(**kw)
        return Snow(H=self.H_paper, p_star=self.p_star_paper, **kw)


def shipped_runs() -> list[str]:
    return shipped_names("runs")


def _num(d: dict, key: str, where: str, *, lo=None, hi=None, lo_open=False, hi_open=False,
         default=None) -> float:
    if key not in d:
        if default is not None:
            return default
        raise RunFileError(f"{where}: missing key '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise RunFileError(f"{where}: '{key}' must be a finite number, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise RunFileError(f"{where}: '{key}' must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise RunFileError(f"{where}: '{key}' must be {'<' if hi_open else '<='} {hi}, got {v!r}")
    return float(v)


def run_from_dict(d: dict, where: str = "run", base: Path | None = None) -> Run:
    if not isinstance(d, dict):
        raise RunFileError(f"{where}: the top level must be a JSON object")
    for key in ("name", "ski", "measured_snow"):
        if key not in d:
            raise RunFileError(f"{where}: missing key '{key}'")
    if not isinstance(d["name"], str) or not d["name"]:
        raise RunFileError(f"{where}: 'name' must be a non-empty string")
    if not isinstance(d["ski"], str) or not d["ski"]:
        raise RunFileError(f"{where}: 'ski' must be a ski name or a path")
    ski = d["ski"]
    if base is not None and (ski.endswith(".json") or "/" in ski) and not Path(ski).is_absolute():
        ski = str(base / ski)
    ms = d["measured_snow"]
    if not isinstance(ms, dict):
        raise RunFileError(f"{where}: 'measured_snow' must be an object")
    w = f"{where}: measured_snow"
    paper = d.get("paper", {}) or {}
    fitted = paper.get("fitted_snow", {}) or {}
    return Run(
        name=d["name"], ski=ski, sledge=str(d.get("sledge", "default")),
        phi_deg=_num(d, "phi_deg", where, lo=-180, hi=180),
        v0=_num(d, "v0_m_s", where, lo=0.0),
        track_length=_num(d, "track_length_m", where, lo=0.0, lo_open=True),
        run_time=_num(d, "run_time_s", where, lo=0.0, lo_open=True),
        H_measured=_num(ms, "H_N_mm3", w, lo=0.0, lo_open=True) * 1e9,
        H_sd=_num(ms, "H_sd_N_mm3", w, lo=0.0) * 1e9,
        p_star_measured=_num(ms, "p_star_kPa", w, lo=0.0) * 1e3,
        p_star_sd=_num(ms, "p_star_sd_kPa", w, lo=0.0) * 1e3,
        sidecut_radius=_num(d, "sidecut_radius_m", where, lo=0.0, lo_open=True),
        edge_angle_deg=_num(d, "edge_angle_deg", where, lo=0.0, hi=90.0, lo_open=True, hi_open=True,
                            default=35.0),
        slope_deg=_num(d, "slope_deg", where, lo=0.0, hi=60.0, default=13.0),
        H_paper=(_num(fitted, "H_N_mm3", f"{where}: paper.fitted_snow", lo=0.0, lo_open=True) * 1e9
                 if fitted else None),
        p_star_paper=(_num(fitted, "p_star_kPa", f"{where}: paper.fitted_snow", lo=0.0) * 1e3
                      if fitted else None),
        paper_deviation=dict(paper.get("max_deviation_m", {}) or {}),
        path=where, raw=d,
    )


def load_run(name_or_path) -> Run:
    """Load a shipped run by name (``"WC"``, ``"XT"``) or a run JSON file by path."""
    if isinstance(name_or_path, Run):
        return name_or_path
    d, where, path = read_data_json("run", "runs", name_or_path, RunFileError)
    return run_from_dict(d, where=where, base=None if path is None else path.parent)
