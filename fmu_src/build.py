"""``ski-fmu build``: the native contact FMUs SkiSnowContact.fmu (FMI 2.0) and SkiSnowContact3.fmu
(FMI 3.0), Sledge.fmu, the container SledgeOnSnow.fmu and the SSP; SkierSchedule.fmu (a schedule
table played as the skier actions) and the S-turn system as SSP and container
(SledgeOnSnowSchedule.ssp / .fmu).

Every variable list comes from :mod:`fmu_src.variables`. Every component FMU is C, compiled from
its own sources by :mod:`fmu_src.native.build` (one FMI layer, a model file each): the contact
FMUs and SkierSchedule.fmu for linux x86-64 with gcc and, where the ``cross`` extra is installed,
for the other platforms with zig's C compiler; Sledge.fmu for linux x86-64, with MuJoCo's C
library from the mujoco wheel bundled beside its binary and its sledge configurations
(:mod:`fmu_src.native.sledge_data`) in its resources. No FMU needs Python at run time. The
containers and the SSPs use the FMI 2.0 contact FMU.
"""
from __future__ import annotations

from pathlib import Path

from . import variables as V

HERE = Path(__file__).resolve().parent
# the schedule table built into SkierSchedule.fmu (its parameter ``schedule`` empty)
DEFAULT_SCHEDULE = HERE.parent / "examples" / "s-turn.csv"

COMM_STEP = 5e-5          # s, the communication step of the system = the engine's converged dt
SCHEDULE_STOP_TIME = 9.5  # s, the shipped S-turn's last row (the run's length is reached at 9.48 s)
# s, the step of SledgeOnSnowSchedule.ssp (and the Sledge's dt in it). libcosim's master is
# Jacobi: the Sledge steps with the snow forces of the poses one communication step old. At
# 5e-5 s that delay took the S-turn 98 mm from the engine, growing from the flat skis of the
# first edge change (the whole base in the snow: likely the stiffest contact); at 2.5e-5 s
# 2.3 mm (`ski-fmu bench s-turn`). The container updates poses before loads (no delay): 5e-5 s.
SCHEDULE_SSP_STEP = 2.5e-5


def build_component(name: str, out: Path, schedule=None, sledge_configs=None,
                    fmi_version: int = 2) -> Path:
    """Build one native component FMU (``Sledge``, ``SkierSchedule``; ``fmi_version`` 2:
    Sledge.fmu, 3: Sledge3.fmu) into ``out``;
    ``schedule``: the CSV built into SkierSchedule.fmu (default DEFAULT_SCHEDULE, checked
    here); ``sledge_configs``: the Sledge's configurations
    (:class:`fmu_src.native.sledge_data.SledgeConfig`; default: every shipped run's)."""
    from .native.build import build_fmu, schedule_spec, sledge_spec
    specs = {"Sledge": lambda: sledge_spec(sledge_configs),
             "SkierSchedule": lambda: schedule_spec(schedule)}
    if name not in specs:
        raise ValueError(f"unknown FMU {name!r}: use one of {', '.join(specs)}")
    return build_fmu(specs[name](), Path(out), fmi_version)


def build_all(out="build", progress=print, sledge_configs=None) -> dict[str, Path]:
    """Every FMU and SSP of ``ski-fmu build`` into ``out``; ``sledge_configs``: the Sledge's
    configurations beyond the default ones (``--sledge-config``)."""
    from .native.build import build_native, cross_skipped
    out = Path(out)
    paths = {}
    skipped = cross_skipped()
    if skipped:
        progress(f"contact and schedule FMUs: linux x86-64 only; {skipped}; Sledge.fmu: built "
                 "by gcc for this machine's glibc instead of glibc 2.27")
    for version, name in ((2, "SkiSnowContact"), (3, "SkiSnowContact3")):
        progress(f"building {name}.fmu (native C, FMI {version}.0) ...")
        paths[name] = build_native(out, version)
    from .native.sledge_data import default_configs
    configs = list(dict.fromkeys([*default_configs(), *(sledge_configs or [])]))
    progress(f"building Sledge.fmu, Sledge3.fmu (native C, MuJoCo's C library bundled; "
             f"{len(configs)} sledge configurations) ...")
    paths["Sledge"] = build_component("Sledge", out, sledge_configs=configs)
    paths["Sledge3"] = build_component("Sledge", out, sledge_configs=configs, fmi_version=3)
    from .system import build_container, build_ssp
    progress("building SledgeOnSnow.fmu (FMPy container) ...")
    paths["SledgeOnSnow"] = build_container(paths["SkiSnowContact"], paths["Sledge"],
                                            out / "SledgeOnSnow.fmu", step=COMM_STEP)
    progress("building SledgeOnSnow.ssp (SSP 1.0) ...")
    paths["ssp"] = build_ssp(paths["SkiSnowContact"], paths["Sledge"], out / "SledgeOnSnow.ssp",
                             step=COMM_STEP)
    progress("building SkierSchedule.fmu, SkierSchedule3.fmu (native C) and "
             "SledgeOnSnowSchedule.ssp ...")
    paths["SkierSchedule"] = build_component("SkierSchedule", out)
    paths["SkierSchedule3"] = build_component("SkierSchedule", out, fmi_version=3)
    from .system import build_schedule_container, build_schedule_ssp
    components = (paths["SkiSnowContact"], paths["Sledge"], paths["SkierSchedule"])
    paths["schedule_ssp"] = build_schedule_ssp(*components, out / "SledgeOnSnowSchedule.ssp",
                                               **s_turn_system(SCHEDULE_SSP_STEP))
    progress("building SledgeOnSnowSchedule.fmu (FMPy container) ...")
    paths["SledgeOnSnowSchedule"] = build_schedule_container(
        *components, out / "SledgeOnSnowSchedule.fmu", **s_turn_system(COMM_STEP))
    return paths


def s_turn_system(step: float) -> dict:
    """The settings of the S-turn systems at communication step ``step`` (the Sledge's dt
    equal to it): the shipped table (DEFAULT_SCHEDULE) on its run, WC, with the run's set-up
    and paper snow, the inclination referred to the run's edge angle."""
    from ski_fmu.runs import load_run
    from ski_fmu.schedule import load_schedule
    run = load_run("WC")
    return dict(step=step, stop_time=SCHEDULE_STOP_TIME, table=load_schedule(DEFAULT_SCHEDULE),
                incline_ref_deg=run.edge_angle_deg,
                parameters={"heading_deg": run.phi_deg, "v0": run.v0, "slope_deg": run.slope_deg,
                            **V.snow_values(run.paper_snow()), "dt": step})
