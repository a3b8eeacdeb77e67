"""The skier's actions as functions of time: a schedule (DESIGN 7).

A schedule file is a CSV with the header ``t_s,edge_angle_deg,lean_m`` and one row per time
(strictly increasing, the first at t = 0), linear between rows and held after the last; ``#``
lines are comments:

* ``edge_angle_deg``: the edge angle of both skis, deg: positive on their left edges (a turn to
  the left, the runs' turns), negative on their right edges, 0 flat;
* ``lean_m``: the fore/aft lean as the shift of the sledge's centre of mass along the skis, m
  (+ forward).

In the model (``ski_fmu.sledge``, actuated) both are servos: each ski rolls against the sledge
about its forward axis through the base centre of its seg[10] on a stiff hinge spring whose rest
angle follows the schedule, and half of the sledge's mass is a rider on a slide joint along the
skis whose spring's rest position follows it (the centre of mass moves by half the rider's
travel). Springs rather than MuJoCo actuators because the native step integrates the joint
springs implicitly (``ski_engine.c``): a stiff servo then costs no smaller step.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

COLUMNS = ("t_s", "edge_angle_deg", "lean_m")
MAX_EDGE_DEG = 80.0          # beyond it a ski stands on its side wall
MAX_LEAN_M = 0.5             # a centre of mass half a metre fore or aft is off the sledge


class ScheduleError(ValueError):
    """A schedule that cannot be used; the message names the file and the line."""


@dataclass(frozen=True)
class Schedule:
    t: np.ndarray                # (n,) s, strictly increasing, t[0] = 0
    edge_angle_deg: np.ndarray   # (n,)
    lean_m: np.ndarray           # (n,)
    path: str = ""

    def __post_init__(self):
        where = self.path or "schedule"
        t, b, lean = (np.asarray(a, float) for a in (self.t, self.edge_angle_deg, self.lean_m))
        if t.ndim != 1 or len(t) < 1 or not (len(t) == len(b) == len(lean)):
            raise ScheduleError(f"{where}: t_s, edge_angle_deg and lean_m need one value per row")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(b)) and np.all(np.isfinite(lean))):
            raise ScheduleError(f"{where}: every value must be a finite number")
        if t[0] != 0.0:
            raise ScheduleError(f"{where}: the first row must be at t_s = 0, got {t[0]:g}")
        if np.any(np.diff(t) <= 0.0):
            k = int(np.nonzero(np.diff(t) <= 0.0)[0][0])
            raise ScheduleError(f"{where}: t_s must increase strictly (row {k + 2}: {t[k + 1]:g} after {t[k]:g})")
        if np.any(np.abs(b) > MAX_EDGE_DEG):
            raise ScheduleError(f"{where}: |edge_angle_deg| must be <= {MAX_EDGE_DEG:g}, got {b[np.argmax(np.abs(b))]:g}")
        if np.any(np.abs(lean) > MAX_LEAN_M):
            raise ScheduleError(f"{where}: |lean_m| must be <= {MAX_LEAN_M:g} m, got {lean[np.argmax(np.abs(lean))]:g}")
        if b[0] <= 0.0:
            raise ScheduleError(f"{where}: the run starts on the skis' left edges (edge_angle_deg > 0 "
                                f"at t_s = 0, got {b[0]:g}); mirror the schedule for a right turn first")
        for name, a in (("t", t), ("edge_angle_deg", b), ("lean_m", lean)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def at(self, t: float) -> tuple:
        """(edge angle deg, lean m) at time t: linear between rows, the last row's after it."""
        return (float(np.interp(t, self.t, self.edge_angle_deg)), float(np.interp(t, self.t, self.lean_m)))

    @property
    def edge_changes(self) -> list:
        """Times (s) at which the edge angle crosses 0 (an edge change through flat skis)."""
        b, t = self.edge_angle_deg, self.t
        out = []
        for k in range(len(b) - 1):
            if b[k] * b[k + 1] < 0.0 or (b[k + 1] == 0.0 and k + 2 < len(b) and b[k] * b[k + 2] < 0.0):
                out.append(float(t[k] + (t[k + 1] - t[k]) * b[k] / (b[k] - b[k + 1])))
        return out

    def to_json(self) -> dict:
        return {"path": self.path, "rows": [[float(a), float(b), float(c)] for a, b, c in
                                            zip(self.t, self.edge_angle_deg, self.lean_m)]}


def constant(edge_angle_deg: float, lean_m: float = 0.0) -> Schedule:
    return Schedule(np.array([0.0]), np.array([float(edge_angle_deg)]), np.array([float(lean_m)]))


def load_schedule(path) -> Schedule:
    """Read a schedule CSV (module docstring); errors name the file and the line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScheduleError(f"{path}: cannot read the schedule ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ScheduleError(f"{path}: not a text (CSV) file") from None
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1)
            if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ScheduleError(f"{path}: empty (needs the header {','.join(COLUMNS)} and rows)")
    head = [c.strip() for c in rows[0][1]]
    missing = [c for c in COLUMNS if c not in head]
    if missing:
        raise ScheduleError(f"{path}: the header must name {', '.join(COLUMNS)}; missing {', '.join(missing)}")
    idx = [head.index(c) for c in COLUMNS]
    vals = []
    for n, r in rows[1:]:
        try:
            vals.append([float(r[i]) for i in idx])
        except (ValueError, IndexError):
            raise ScheduleError(f"{path}: line {n}: three numbers {','.join(COLUMNS)} expected, got {','.join(r)!r}") from None
        if not all(math.isfinite(v) for v in vals[-1]):
            raise ScheduleError(f"{path}: line {n}: values must be finite")
    if not vals:
        raise ScheduleError(f"{path}: no rows after the header")
    a = np.array(vals)
    return Schedule(a[:, 0], a[:, 1], a[:, 2], path=str(path))
