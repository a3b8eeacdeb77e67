"""examples/c_host/system_host.c: the whole WC experiment through SledgeOnSnow.fmu in a plain C
importer (issue 35 item 4), against FMPy's run of the same FMU."""
from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fmu_src.run import simulate_via_fmu

REPO = Path(__file__).resolve().parents[1]
END = re.compile(r"^end t=(\S+) track\.x=(\S+) track\.y=(\S+) track\.length=(\S+) speed=\S+ "
                 r"wall_s=(\S+)$", re.M)


@pytest.mark.slow
def test_the_c_host_runs_the_wc_experiment_to_fmpys_end_point_without_python(built, tmp_path):
    """run_system.sh builds system_host.c and runs SledgeOnSnow.fmu to 9.6 s with every
    parameter at its start value (the WC run); FMPy runs the same FMU through simulate_via_fmu
    ("WC"), which sets the WC run's values, the same ones. The end points agree within 1 cm (the
    acceptance). They are expected to be bit-identical: the host makes FMPy's doStep calls
    (communication points k * 0.01 s), so the container takes the same 5e-5 s sub-steps on
    the same binaries with the same inputs, and no getter changes a state: measured so. The
    engine (explicit, 5e-5 s, in this process) ends within 1 cm too (measured 0.000 mm: the
    same C step and kernel). No libpython is mapped in the host's process: every FMU inside is
    native C."""
    if shutil.which("gcc") is None or shutil.which("unzip") is None:
        pytest.skip("no C compiler or no unzip")
    fmu = built["SledgeOnSnow"]
    res = subprocess.run(["bash", str(REPO / "examples" / "c_host" / "run_system.sh"), str(fmu), "9.6"],
                         capture_output=True, text=True, timeout=3600)
    end = END.search(res.stdout)
    assert end, res.stdout + res.stderr[-3000:]          # "end" only after fmi2OK throughout
    t, x, y, length, wall = map(float, end.groups())
    fmpy = simulate_via_fmu("WC", fmu=fmu, stop_time=9.6)
    assert t == pytest.approx(9.6) and fmpy.t[-1] == pytest.approx(9.6)
    fx, fy = fmpy.ref[-1]
    d = math.hypot(x - fx, y - fy)
    print(f"\nC host: end ({x:.9g}, {y:.9g}) m, length {length:.9g} m, {wall:.1f} s wall; FMPy: "
          f"({fx:.9g}, {fy:.9g}) m, length {fmpy.track_length:.9g} m, {fmpy.wall_time:.1f} s wall; "
          f"difference {d:.3g} m, bit-identical: {(x, y, length) == (fx, fy, fmpy.track_length)}")
    assert d < 0.01 and abs(length - fmpy.track_length) < 0.01
    from ski_fmu.engine import EngineConfig, simulate
    eng = simulate("WC", config=EngineConfig(integrator="explicit"), stop_time=9.6, progress=False)
    de = math.hypot(x - eng.ref[-1][0], y - eng.ref[-1][1])
    print(f"C host vs engine at {eng.t[-1]:.4f} s: {de:.3g} m")
    assert eng.t[-1] == pytest.approx(9.6, abs=1e-9) and de < 0.01
    assert "libpython in this process: no" in res.stdout, res.stdout
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]


def test_the_c_host_runs_the_s_turn_container_without_python(built):
    """The S-turn system (SledgeOnSnowSchedule.fmu: the native SkierSchedule plays the shipped
    table into the native Sledge's servos) in the same plain C process for 0.5 s: no libpython
    mapped, and the end point FMPy's to the bit (the same doStep calls)."""
    if shutil.which("gcc") is None or shutil.which("unzip") is None:
        pytest.skip("no C compiler or no unzip")
    fmu = built["SledgeOnSnowSchedule"]
    res = subprocess.run(["bash", str(REPO / "examples" / "c_host" / "run_system.sh"), str(fmu),
                          "0.5"], capture_output=True, text=True, timeout=600)
    end = END.search(res.stdout)
    assert end and res.returncode == 0, res.stdout + res.stderr[-3000:]
    assert "libpython in this process: no" in res.stdout
    from fmpy import simulate_fmu
    r = simulate_fmu(str(fmu), stop_time=0.5, output_interval=0.01,
                     output=["track.x", "track.y", "track.length"])
    assert tuple(map(float, end.groups()[1:4])) == (float(r["track.x"][-1]),
                                                      float(r["track.y"][-1]),
                                                      float(r["track.length"][-1]))
