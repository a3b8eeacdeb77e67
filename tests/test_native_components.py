"""The native Sledge and SkierSchedule FMUs (fmu_src/native/sledge, fmu_src/native/schedule):
their start against the Python model's (ski_fmu.engine.start_state), their sledge
configurations, FMU state into a fresh instance, the schedule against ski_fmu.schedule to the
bit, and what their binaries need at run time (no Python). The whole runs against the engine
are in test_fmu.py, the run in a plain C process in test_native_fmu.py."""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy import fmi2
from fmpy.fmi1 import FMICallException

from fmi_helpers import Log
from fmu_src.native.sledge_data import SledgeConfig
from fmu_src.variables import SNOW_PARAMETERS, sledge_variables

DEFAULTS = {v.name: v.start for v in sledge_variables()}


def _instance(path, log=None, name="s"):
    md = read_model_description(str(path))
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(callbacks=log.callbacks if log else None)
    return s, {v.name: v.valueReference for v in md.modelVariables}, md


def _set(s, vr, md, values):
    types = {v.name: v.type for v in md.modelVariables}
    for k, x in values.items():
        if types[k] == "Real":
            s.setReal([vr[k]], [float(x)])
        elif types[k] == "String":
            s.setString([vr[k]], [str(x)])
        else:
            s.setInteger([vr[k]], [int(x)])


def _start(s):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()


def _python_start(p: dict):
    """The Python model's start (ski_fmu.engine.start_state at the FMU's explicit step, as the
    retired pythonfmu Sledge made it): the segment state (2 * 19 * 13) of its kinematics."""
    from ski_fmu.contact import LAWS, ContactModel, Snow
    from ski_fmu.engine import EngineConfig, start_state
    from ski_fmu.sledge import RunSetup, SledgeModel
    mbs = SledgeModel(p["ski_left"], p["ski_right"], p["sledge"],
                      RunSetup(slope_deg=p["slope_deg"], edge_angle_deg=p["edge_angle_deg"],
                               heading_deg=p["heading_deg"], v0=p["v0"]), dt=p["dt"],
                      actuated=bool(p["actuated"]))
    if p["actuated"]:
        mbs.incline_ref_deg = p["incline_ref_deg"]
        mbs.set_actions(p["edge_angle_deg"], p["lean_m"])
    law = {code: name for name, code in LAWS.items()}[p["law"]]
    contact = ContactModel(mbs.skis, Snow(**{k: p[k] for k in SNOW_PARAMETERS}), law=law,
                           n_sub=int(p["n_sub"]))
    cfg = EngineConfig(integrator="explicit", dt=p["dt"])
    start_state(mbs, contact, p["heading_deg"], p["v0"], p["settle_time"], config=cfg)
    mbs.step1()
    return np.concatenate(mbs.segment_state(), axis=-1).reshape(-1)


def _fmu_start(path, changes: dict):
    s, vr, md = _instance(path)
    _set(s, vr, md, changes)
    _start(s)
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    out = np.array(s.getReal([vr[n] for n in names]))
    s.terminate()
    s.freeInstance()
    return out


# The start pose is the configuration's pose at heading 0 turned by the heading in C (the
# Python model builds it at the heading): the two agree to rounding, a few ulps of a metre
# (2e-15 m measured), which the 0.3 s of settling keeps at that size; 1e-12 allows for it and
# is still a million times below any physical difference (a different settle would be mm off).
START_TOLERANCE = 1e-12


@pytest.mark.parametrize("changes", [
    {},                                                           # the WC run's defaults
    {"ski_left": "XT", "ski_right": "XT", "heading_deg": 72.0, "v0": 2.0, "H": 6e7,
     "p_star": 7.5e4, "law": 1, "n_sub": 8, "settle_time": 0.2},  # XT, elastic, coarse
    {"actuated": 1, "lean_m": 0.05, "incline_ref_deg": 30.0, "slope_deg": 20.0},
], ids=["WC", "XT-elastic", "WC-servos"])
def test_the_start_state_is_the_python_models(built, changes):
    p = {**DEFAULTS, **changes}
    out = _fmu_start(built["Sledge"], changes)
    fmu, run = out[:2 * 19 * 13], out[2 * 19 * 13:]
    d = float(np.max(np.abs(fmu - _python_start(p))))
    print(f"native Sledge start vs Python start_state: {d:.2e}")
    assert d < START_TOLERANCE
    # the launch: the reference point at the origin, every segment moving at v0 along the
    # heading (speed, track.x, track.y, length 0)
    assert run[8] == pytest.approx(p["v0"], abs=1e-12)
    assert np.allclose(run[[6, 7, 9]], 0.0, atol=1e-15)
    psi = math.radians(p["heading_deg"])
    vel = fmu.reshape(38, 13)[:, 7:10]
    assert np.allclose(vel, p["v0"] * np.array([math.sin(psi), math.cos(psi), 0.0]), atol=1e-12)


def test_a_configuration_it_was_not_built_for_is_refused_naming_those_it_has(built):
    log = Log()
    s, vr, md = _instance(built["Sledge"], log)
    _set(s, vr, md, {"ski_left": "XT", "edge_angle_deg": 40.0})
    s.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException) as e:
        s.enterInitializationMode()
        s.exitInitializationMode()
    assert e.value.status == 3                                  # fmi2Error
    msg = " ".join(log.messages())
    assert "no sledge model for ski_left = XT" in msg and "edge_angle_deg = 40" in msg
    assert "ski_left WC, ski_right WC, sledge default, edge_angle_deg 35, actuated 0" in msg
    assert "--sledge-config" in msg
    s.freeInstance()


@pytest.mark.slow
def test_a_configuration_added_at_build_time_starts_as_the_python_model(tmp_path):
    """ski-fmu build --sledge-config XT,WC,default,40,1: a mixed pair at another edge angle with
    servos, built into the FMU, starts as the Python model does."""
    from fmu_src.build import build_component
    path = build_component("Sledge", tmp_path,
                           sledge_configs=[SledgeConfig.parse("XT,WC,default,40,1")])
    changes = {"ski_left": "XT", "edge_angle_deg": 40.0, "actuated": 1, "heading_deg": -30.0}
    d = float(np.max(np.abs(_fmu_start(path, changes)[:2 * 19 * 13]
                            - _python_start({**DEFAULTS, **changes}))))
    assert d < START_TOLERANCE
    with pytest.raises(ValueError, match="five values"):
        SledgeConfig.parse("XT,WC,40")


def test_an_fmu_state_restored_into_a_fresh_instance_repeats_the_run(built):
    """fmi2SerializeFMUstate of a running Sledge, restored into another instance that was only
    instantiated (FMI 2.0 allows fmi2SetFMUstate there): both step on to the same bits."""
    path = built["Sledge"]
    a, vr, md = _instance(path, name="a")
    _start(a)
    loads = [vr[f"ski[{k}].seg[{i}].force.z"] for k in (1, 2) for i in range(19)]
    a.setReal(loads, [40.0] * 38)                    # some load, so the state matters
    t, h = 0.0, 5e-5
    for _ in range(30):
        a.doStep(t, h)
        t += h
    blob = a.serializeFMUstate(a.getFMUstate())
    b, _, _ = _instance(path, name="b")
    b.setFMUstate(b.deSerializeFMUstate(blob))
    out = [vr[n] for n in ("track.x", "track.y", "track.length", "ski[2].seg[14].pos.z",
                           "sledge.vel.z")]
    for s in (a, b):
        tt = t
        for _ in range(30):
            s.doStep(tt, h)
            tt += h
    ya, yb = a.getReal(out), b.getReal(out)
    assert ya == yb and ya[2] > 0.0
    for s in (a, b):
        s.terminate()
        s.freeInstance()


# ------------------------------------------------------------------------- SkierSchedule

def test_the_schedule_fmu_plays_the_table_as_schedule_at_to_the_bit(built):
    from fmu_src.build import DEFAULT_SCHEDULE
    from ski_fmu.schedule import load_schedule
    table = load_schedule(DEFAULT_SCHEDULE)
    s, vr, _ = _instance(built["SkierSchedule"])
    _start(s)
    out = [vr["edge_angle_deg"], vr["lean_m"]]
    assert tuple(s.getReal(out)) == table.at(0.0)
    # uneven steps through every row, exactly onto some rows, and past the end
    t, rng = 0.0, np.random.default_rng(7)
    got, want = [], []
    while t < 10.0:
        h = 0.5 if t in (4.5, 6.5) else float(rng.uniform(0.001, 0.09))
        s.doStep(t, h)
        t += h
        got.append(tuple(s.getReal(out)))
        want.append(table.at(t))
    assert got == want
    assert min(g[0] for g in got) == pytest.approx(-35.0)      # the right turn is played
    s.terminate()
    s.freeInstance()


BAD_TABLES = {
    "t_s,edge_angle_deg\n0,35\n": "missing lean_m",
    "t_s,edge_angle_deg,lean_m\n0,35,0\n1,30\n": "line 3: three numbers",
    "t_s,edge_angle_deg,lean_m\n0,35,0\n1,3x,0\n": "line 3: three numbers",
    "t_s,edge_angle_deg,lean_m\n0,35,0\n1,35,0\n1,20,0\n": "must increase strictly",
    "t_s,edge_angle_deg,lean_m\n0,-35,0\n": "left edges",
    "t_s,edge_angle_deg,lean_m\n0.5,35,0\n": "first row must be at t_s = 0",
    "t_s,edge_angle_deg,lean_m\n0,35,0.6\n": "|lean_m| must be <= 0.5",
    "# only a comment\n": "empty",
}


@pytest.mark.parametrize("text", BAD_TABLES, ids=range(len(BAD_TABLES)))
def test_the_schedule_fmu_refuses_a_bad_table_as_load_schedule_does(built, tmp_path, text):
    from ski_fmu.schedule import ScheduleError, load_schedule
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ScheduleError, match=BAD_TABLES[text].replace("|", r"\|")):
        load_schedule(f)
    log = Log()
    s, vr, _ = _instance(built["SkierSchedule"], log)
    s.setString([vr["schedule"]], [str(f)])
    s.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException) as e:
        s.enterInitializationMode()
        s.exitInitializationMode()
    assert e.value.status == 3
    msg = " ".join(log.messages())
    assert str(f) in msg and BAD_TABLES[text] in msg, msg
    s.freeInstance()


# --------------------------------------------------------------- what the binaries need

def test_the_components_need_no_python_and_bundle_mujoco_with_its_licence(built):
    """Sledge.fmu's binary needs the C library, libm and libdl (MuJoCo is loaded with dlopen
    from beside it); the bundled MuJoCo needs only the system's libraries; SkierSchedule's only
    libc. No FMU holds Python code or a library of Python's."""
    lief = pytest.importorskip("lief")
    lief.logging.disable()
    system = {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "librt.so.1",
              "ld-linux-x86-64.so.2"}
    for name in ("Sledge", "SkierSchedule", "SledgeOnSnow", "SledgeOnSnowSchedule"):
        with zipfile.ZipFile(built[name]) as z:
            names = z.namelist()
            assert not [n for n in names if n.endswith((".py", ".pyc")) or "python" in n.lower()]
            if name.startswith("SledgeOnSnow"):
                continue                                     # FMPy's container binary and ours
            libs = {n: z.read(n) for n in names if n.startswith("binaries/linux64/")
                    and ".so" in n}
        own = lief.parse(list(libs[f"binaries/linux64/{name}.so"]))
        assert set(own.libraries) <= ({"libc.so.6", "libm.so.6", "libdl.so.2"} if name == "Sledge"
                                      else {"libc.so.6", "libm.so.6"}), own.libraries
        if name == "Sledge":
            mj = [n for n in libs if "libmujoco.so." in n]
            assert len(mj) == 1
            assert set(lief.parse(list(libs[mj[0]])).libraries) <= system
            assert any(n.startswith("binaries/linux64/MuJoCo-LICENSE") for n in names)
            assert b"libpython" not in libs[mj[0]] and b"libpython" not in libs[
                "binaries/linux64/Sledge.so"]


def test_the_slope_sets_gravity_the_snow_normal_part_alone_settles(built):
    """With no loads the sledge's centre of mass falls freely with the whole gravity of the
    slope (the settling used only its snow-normal part): dv = g (0, sin a, -cos a) t."""
    s, vr, md = _instance(built["Sledge"])
    _set(s, vr, md, {"slope_deg": 25.0})
    _start(s)
    v = [vr[f"sledge.vel.{c}"] for c in "xyz"]
    v0 = np.array(s.getReal(v))
    t, h = 0.0, 5e-5
    for _ in range(100):
        s.doStep(t, h)
        t += h
    dv = np.array(s.getReal(v)) - v0
    a = math.radians(25.0)
    # the momentum is exact to first order only while the released skis spring back (see
    # test_fmu.py's free fall): 1e-4 of g t on each component (2.3e-5 of it measured)
    assert dv == pytest.approx(9.81 * t * np.array([0.0, math.sin(a), -math.cos(a)]),
                               abs=1e-4 * 9.81 * t)
    s.terminate()
    s.freeInstance()


def test_the_fmi3_sledge_and_schedule_step_to_the_fmi2_ones_bits(built):
    """Sledge3.fmu and SkierSchedule3.fmu: the same model files behind the FMI 3.0 API, the same
    value references (the time, FMI 3.0's independent variable, comes last); 40 steps under a
    load give the FMI 2.0 FMUs' outputs to the bit."""
    from fmpy.fmi3 import FMU3Slave
    for name, n_out in (("Sledge", 2 * 19 * 13 + 10), ("SkierSchedule", 2)):
        md3 = read_model_description(str(built[name + "3"]))
        s3 = FMU3Slave(guid=md3.guid, unzipDirectory=extract(str(built[name + "3"])),
                       modelIdentifier=name, instanceName="s3")
        s3.instantiate()
        s3.enterInitializationMode(startTime=0.0)
        s3.exitInitializationMode()
        s2, vr, md2 = _instance(built[name])
        _start(s2)
        outs = [v.valueReference for v in md2.modelVariables if v.causality == "output"]
        assert len(outs) == n_out
        assert {v.name: v.valueReference for v in md3.modelVariables if v.name != "time"} == vr
        loads = [vr[f"ski[{k}].seg[{i}].force.z"] for k in (1, 2) for i in range(19)] \
            if name == "Sledge" else []
        t, h = 0.0, 5e-5
        for k in range(40):
            if loads and k == 10:
                s2.setReal(loads, [35.0] * 38)
                s3.setFloat64(loads, [35.0] * 38)
            s2.doStep(t, h)
            s3.doStep(t, h)
            t += h
        assert s2.getReal(outs) == s3.getFloat64(outs)
        for s in (s2, s3):
            s.terminate()
            s.freeInstance()
