"""Run the co-simulated experiment through the container FMU (``ski-fmu simulate --via fmu``)."""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_FMU = Path("build") / "SledgeOnSnow.fmu"
DEFAULT_SCHEDULE_FMU = Path("build") / "SledgeOnSnowSchedule.fmu"


@dataclass
class FmuRunResult:
    run: str
    law: str
    v0: float
    heading_deg: float
    t: np.ndarray
    ref: np.ndarray
    speed: np.ndarray
    track_length: float
    run_time: float
    reached_length: bool
    target_length: float
    wall_time: float
    snow: dict = field(default_factory=dict)
    schedule: dict | None = None      # the skier actions played (Schedule.to_json)

    @property
    def final_speed(self) -> float:
        return float(self.speed[-1])

    def to_json(self) -> dict:
        return {"run": self.run, "law": self.law, "via": "fmu", "v0_m_s": self.v0,
                "heading_deg": self.heading_deg, "snow": self.snow,
                "track_length_m": self.track_length, "run_time_s": self.run_time,
                "reached_track_length": self.reached_length,
                "target_track_length_m": self.target_length, "final_speed_m_s": self.final_speed,
                "wall_time_s": self.wall_time,
                "track": np.column_stack([self.t, self.ref]).round(5).tolist(),
                **({"schedule": self.schedule} if self.schedule is not None else {})}


def simulate_via_fmu(run, law="hypoplastic", snow=None, v0=None, heading_deg=None, *, fmu=None,
                     stop_time=None, output_interval=0.01, schedule=None) -> FmuRunResult:
    """Simulate ``run`` with FMPy's master on the container FMU; stops when the reference point
    has travelled the run's track length (or at ``stop_time``). ``schedule`` (a schedule CSV):
    the skier actions, played by SkierSchedule in SledgeOnSnowSchedule.fmu (the default FMU
    then), the sledge built at its first row."""
    from fmpy import simulate_fmu

    from .system import schedule_start
    from .variables import snow_values

    from ski_fmu.runs import load_run
    fmu = Path(fmu or (DEFAULT_FMU if schedule is None else DEFAULT_SCHEDULE_FMU))
    if not fmu.is_file():
        raise FileNotFoundError(f"{fmu} not found: run 'ski-fmu build' first")
    run = load_run(run)
    snow = snow or run.paper_snow()
    v0 = run.v0 if v0 is None else float(v0)
    heading = run.phi_deg if heading_deg is None else float(heading_deg)
    start = {"law": 1 if law == "elastic" else 2, **snow_values(snow),
             "ski_left": run.ski, "ski_right": run.ski, "sledge": run.sledge,
             "slope_deg": run.slope_deg, "edge_angle_deg": run.edge_angle_deg,
             "heading_deg": heading, "v0": v0}
    if schedule is not None:
        from fmpy import read_model_description

        from ski_fmu.schedule import load_schedule
        table = load_schedule(schedule)
        names = {v.name for v in read_model_description(str(fmu)).modelVariables}
        if "schedule" not in names:
            raise ValueError(f"{fmu} plays no schedule (no parameter 'schedule'): use "
                             f"{DEFAULT_SCHEDULE_FMU}")
        # the table's path for SkierSchedule, absolute (the host's working directory may move),
        # and its first row for the sledge's build (edge angle, lean)
        start["schedule"] = str(Path(schedule).resolve())
        start.update(schedule_start(table, run.edge_angle_deg))
    t_end = stop_time if stop_time is not None else 2.0 * run.run_time
    import tempfile
    with tempfile.TemporaryDirectory(prefix="skifmu_via_") as tmp:
        fmu = with_sledge_config(fmu, start, schedule is not None, Path(tmp))
        return _run_container(run, law, snow, v0, heading, fmu, start, t_end, stop_time,
                              output_interval, None if schedule is None else table)


def with_sledge_config(fmu: Path, start: dict, schedule: bool, scratch: Path,
                       progress=print) -> Path:
    """``fmu`` if the Sledge inside it was built for the configuration the start values select
    (skis, sledge, the edge angle at initialisation, servos), else the same container built
    again in ``scratch`` from the FMUs beside ``fmu`` (``ski-fmu build``'s folder) with a
    Sledge that holds it (about 30 s)."""
    from .native.sledge_data import SledgeConfig, fmu_configurations
    want = SledgeConfig(start["ski_left"], start["ski_right"], start["sledge"],
                        float(start["edge_angle_deg"]), bool(start.get("actuated", 0)))
    import zipfile
    try:
        have = fmu_configurations(fmu)
    except zipfile.BadZipFile:
        raise RuntimeError(f"{fmu} is not an FMU (not a zip file)") from None
    if want in have:
        return fmu
    contact = fmu.parent / "SkiSnowContact.fmu"
    sched = fmu.parent / "SkierSchedule.fmu"
    if not contact.is_file() or (schedule and not sched.is_file()):
        raise ValueError(f"{fmu}'s Sledge has no model for {want} and the FMUs it was built from "
                         "are not beside it: run ski-fmu build --sledge-config "
                         f"{want.ski_left},{want.ski_right},{want.sledge},"
                         f"{want.edge_angle_deg:g},{int(want.actuated)}")
    from .build import COMM_STEP, build_component, s_turn_system
    progress(f"{fmu.name}: its Sledge has no model for {want}; building one into {scratch} ...")
    sledge = build_component("Sledge", scratch, sledge_configs=[*have, want])
    if schedule:
        from .system import build_schedule_container
        return build_schedule_container(contact, sledge, sched, scratch / fmu.name,
                                        **s_turn_system(COMM_STEP))
    from .system import build_container
    return build_container(contact, sledge, scratch / fmu.name, step=COMM_STEP)


def _run_container(run, law, snow, v0, heading, fmu, start, t_end, stop_time, output_interval,
                   table) -> FmuRunResult:
    from fmpy import simulate_fmu

    def step_finished(time, recorder):
        if stop_time is None and recorder.rows and recorder.rows[-1][4] >= run.track_length:
            return False
        return True

    import zipfile
    wall0 = _time.perf_counter()
    try:
        res = simulate_fmu(str(fmu), stop_time=t_end, output_interval=output_interval, start_values=start,
                           output=["track.x", "track.y", "speed", "track.length"],
                           step_finished=step_finished)
    except zipfile.BadZipFile:
        raise RuntimeError(f"{fmu} is not an FMU (not a zip file)") from None
    except Exception as exc:          # FMPy's FMICallException and friends: one line for the user
        raise RuntimeError(f"co-simulation of {fmu} failed: {exc}") from None
    wall = _time.perf_counter() - wall0
    t, x, y, sp, length = (res[k] for k in ("time", "track.x", "track.y", "speed", "track.length"))
    reached = stop_time is None and length[-1] >= run.track_length
    if reached:
        k = max(1, int(np.argmax(length >= run.track_length)))
        frac = (run.track_length - length[k - 1]) / max(length[k] - length[k - 1], 1e-12)
        run_time = float(t[k - 1] + frac * (t[k] - t[k - 1]))
        track_length = run.track_length
    else:
        run_time, track_length = float(t[-1]), float(length[-1])
    return FmuRunResult(run=run.name, law=law, v0=v0, heading_deg=heading, t=np.asarray(t, float),
                        ref=np.column_stack([x, y]), speed=np.asarray(sp, float),
                        track_length=track_length, run_time=run_time, reached_length=reached,
                        target_length=run.track_length, wall_time=wall,
                        snow={"H_N_mm3": snow.H / 1e9, "p_star_kPa": snow.p_star / 1e3},
                        schedule=None if table is None else table.to_json())


def max_track_difference(a_t, a_xy, b_t, b_xy) -> float:
    """Largest distance between two tracks at the times both have a sample of (the last sample of
    a run that stops at its track length is at the interpolated stop time and is skipped)."""
    a_t, b_t = np.asarray(a_t), np.asarray(b_t)
    j = np.clip(np.searchsorted(b_t, a_t), 1, len(b_t) - 1)
    j = np.where(np.abs(b_t[j - 1] - a_t) < np.abs(b_t[j] - a_t), j - 1, j)     # nearest sample
    common = np.abs(b_t[j] - a_t) < 1e-6
    if common.sum() < 0.9 * min(len(a_t), len(b_t)):
        raise ValueError("the two tracks are not sampled at the same times")
    return float(np.max(np.hypot(*(np.asarray(a_xy)[common] - np.asarray(b_xy)[j[common]]).T)))


@dataclass
class SspRunResult:
    t: np.ndarray                # s, every output_interval
    ref: np.ndarray              # (n, 2) m, the reference point
    length: np.ndarray           # (n,) m, its path
    edge_angle: np.ndarray       # (n,) deg, the Sledge's edge_angle_deg input
    wall_time: float
    step: float                  # s, the master's step (the SSD's annotation)


def simulate_ssp_libcosim(ssp, stop_time: float | None = None, output_interval: float = 0.01,
                          progress=None) -> SspRunResult:
    """Run an SSP of ``ski-fmu build`` (SledgeOnSnow.ssp, SledgeOnSnowSchedule.ssp) with
    libcosim's fixed-step master (step and parameter values from the SSD) to ``stop_time``
    (default: the SSD's); the Sledge's reference point every ``output_interval``."""
    import re
    import zipfile

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    step = float(re.search(r'baseStepSize="([^"]+)"', ssd).group(1))
    if stop_time is None:
        stop_time = float(re.search(r'<ssd:DefaultExperiment[^>]*stopTime="([^"]+)"', ssd).group(1))
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    i = ex.slave_index_from_instance_name("sledge")
    vr = {x.name.decode(): x.reference for x in ex.slave_variables(i)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    names = ["track.x", "track.y", "track.length"] + (["edge_angle_deg"] if "edge_angle_deg" in vr else [])
    wall0 = _time.perf_counter()
    rows = []
    n = int(round(stop_time / output_interval))
    for k in range(1, n + 1):
        if not ex.simulate_until(int(round(k * output_interval * 1e9))):
            raise RuntimeError(f"libcosim stopped at t = {(k - 1) * output_interval:.2f} s "
                               f"(the FMUs' log says why)")
        rows.append([k * output_interval, *obs.last_real_values(i, [vr[x] for x in names])])
        if progress is not None:
            progress(k * output_interval)
    a = np.array(rows)
    edge = a[:, 4] if a.shape[1] > 4 else np.full(len(a), np.nan)
    return SspRunResult(t=a[:, 0], ref=a[:, 1:3], length=a[:, 3], edge_angle=edge,
                        wall_time=_time.perf_counter() - wall0, step=step)
