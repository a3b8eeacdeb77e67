"""Surveyed tracks: the CSV format of DESIGN.md section 7.

    # run: WC
    # source: ...
    # synthetic: true
    # run_time_s: 9.6
    x_m,y_m[,t_s]
    0.000,0.000[,0.00]
    ...

Points are in the slope frame S (m), origin at the start of the reference point; ``t_s`` (s) is
optional (a survey with point times, e.g. GNSS or synchronised video). Header lines are
``# key: value``; ``run_time_s`` is the measured total running time. :func:`load_track` refuses a
malformed file with a message that names the file and the line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

COLUMNS = ("x_m", "y_m")
TIME_COLUMN = "t_s"
MIN_POINTS = 3


class TrackFileError(ValueError):
    """A survey file that cannot be used; the message names the file and the line."""


@dataclass
class Track:
    """A surveyed track: points (n, 2) m in S, optional point times (n,) s, header metadata."""

    xy: np.ndarray
    t: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    path: str = ""

    @property
    def run(self) -> str | None:
        return self.meta.get("run")

    @property
    def run_time(self) -> float | None:
        """The measured total running time (header ``run_time_s``), s."""
        v = self.meta.get("run_time_s")
        return None if v is None else float(v)

    @property
    def synthetic(self) -> bool:
        return str(self.meta.get("synthetic", "false")).strip().lower() in ("true", "yes", "1")

    def __len__(self) -> int:
        return len(self.xy)


def _num(text: str, where: str, column: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise TrackFileError(f"{where}: {column} = {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise TrackFileError(f"{where}: {column} = {text.strip()!r} is not finite")
    return v


def parse_track(text: str, where: str = "track") -> Track:
    meta: dict = {}
    header = None
    rows = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if ":" in body and header is None:
                key, value = body.split(":", 1)
                meta[key.strip()] = value.strip()
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            if tuple(header[:2]) != COLUMNS or len(header) > 3 or (len(header) == 3 and header[2] != TIME_COLUMN):
                raise TrackFileError(
                    f"{where}, line {n}: columns must be 'x_m,y_m' or 'x_m,y_m,t_s', got {line!r}")
            continue
        if len(cells) != len(header):
            raise TrackFileError(f"{where}, line {n}: {len(cells)} values, expected {len(header)} "
                                 f"({','.join(header)})")
        rows.append([_num(c, f"{where}, line {n}", h) for c, h in zip(cells, header)] + [n])
    if header is None:
        raise TrackFileError(f"{where}: no header line 'x_m,y_m[,t_s]'")
    if len(rows) < MIN_POINTS:
        raise TrackFileError(f"{where}: {len(rows)} points, a track needs at least {MIN_POINTS}")
    a = np.array(rows)
    t = None
    if len(header) == 3:
        t = a[:, 2]
        bad = np.nonzero(np.diff(t) <= 0)[0]
        if len(bad):
            k = bad[0] + 1
            raise TrackFileError(f"{where}, line {int(a[k, -1])}: t_s = {t[k]:g} does not increase "
                                 f"(previous {t[k - 1]:g})")
    if "run_time_s" in meta:
        try:
            rt = float(meta["run_time_s"])
        except ValueError:
            raise TrackFileError(f"{where}: header run_time_s = {meta['run_time_s']!r} is not a number") from None
        if not (math.isfinite(rt) and rt > 0):
            raise TrackFileError(f"{where}: header run_time_s must be a positive time, got {meta['run_time_s']!r}")
    return Track(xy=a[:, 0:2].copy(), t=t, meta=meta, path=where)


def load_track(path) -> Track:
    """Read a survey CSV (DESIGN 7); raises :class:`TrackFileError` naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackFileError(f"{path}: cannot read track file ({exc})") from None
    return parse_track(text, where=str(path))


def write_track(path, track: Track, decimals: int = 3, time_decimals: int | None = None) -> Path:
    """Write a track in the survey format (the header first, then the points); coordinates with
    ``decimals`` digits, times with ``time_decimals`` (default: ``decimals``)."""
    path = Path(path)
    td = decimals if time_decimals is None else time_decimals
    lines = [f"# {k}: {v}" for k, v in track.meta.items()]
    cols = list(COLUMNS) + ([TIME_COLUMN] if track.t is not None else [])
    lines.append(",".join(cols))
    for i, (x, y) in enumerate(track.xy):
        row = [f"{x:.{decimals}f}", f"{y:.{decimals}f}"]
        if track.t is not None:
            row.append(f"{track.t[i]:.{td}f}")
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return path


SURVEYS = Path(__file__).parent / "surveys"


def shipped_tracks() -> list[str]:
    """Names of the shipped virtual surveys (``harness/surveys/NAME.csv``)."""
    return sorted(p.stem for p in SURVEYS.glob("*.csv"))


def shipped_track(name: str) -> Track:
    """Load a shipped virtual survey by run name (``"WC"``, ``"XT"``; made by ``ski-fmu synth``,
    see harness/surveys/README.md)."""
    path = SURVEYS / f"{name}.csv"
    if not path.is_file():
        raise TrackFileError(f"no shipped survey {name!r}: shipped are {', '.join(shipped_tracks()) or 'none'}")
    return load_track(path)
