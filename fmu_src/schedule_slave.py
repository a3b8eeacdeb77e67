"""SkierSchedule: a schedule table (DESIGN 7, ``ski_fmu.schedule``) played as signals, as an FMI
2.0 co-simulation slave: the edge angle and the lean a controller would give the Sledge FMU's
inputs ``edge_angle_deg`` and ``lean_m``.

The table is the CSV built into the FMU's resources (``schedule.csv``, by default the shipped
S-turn ``examples/s-turn.csv``) or a path given in the String parameter ``schedule``. After
initialisation the outputs are the table at t = 0; a doStep from t of h sets them to the table
at t + h (linear between rows, the last row's after it), so that a fixed-step master hands the
Sledge the value at the start of each of its steps.
"""
from __future__ import annotations

from pathlib import Path

from pythonfmu import DefaultExperiment

from .base import FmuInputError, SkiFmuSlave
from .variables import schedule_variables

VARIABLES = schedule_variables()
_NAMES = {v.name: vr for vr, v in enumerate(VARIABLES)}
EDGE, LEAN = _NAMES["edge_angle_deg"], _NAMES["lean_m"]
BUILT_IN = "schedule.csv"          # the table in resources/ (fmu_src.build)


class SkierSchedule(SkiFmuSlave):
    VARIABLES = VARIABLES
    description = ("Skier actions from a schedule table (t_s,edge_angle_deg,lean_m, linear "
                   "between rows): the Sledge FMU's edge_angle_deg and lean_m inputs")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=9.5, step_size=5e-5)
        self.table = None

    def initialize(self):
        from ski_fmu.schedule import ScheduleError, load_schedule
        name = str(self.param("schedule")).strip()
        # a relative path is taken from the host process's working directory (said in the error)
        path = Path(name).resolve() if name else Path(self.resources) / BUILT_IN
        try:
            self.table = load_schedule(path)
        except ScheduleError as exc:
            raise FmuInputError(f"schedule: {exc}") from None
        self._play(0.0)

    def _play(self, t: float) -> None:
        self._buf[EDGE], self._buf[LEAN] = self.table.at(t)

    def step(self, t, h):
        if self.table is None:
            raise FmuInputError("doStep before the schedule was read (initialise the FMU first)")
        self._play(t + h)

    # FMU state: the outputs live in the value buffer; the table comes from the parameters
