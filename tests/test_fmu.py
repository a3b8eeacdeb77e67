"""The FMUs: compliance, co-simulation against the in-process engine, lifecycle, bad input.

The three FMUs and the SSP are built once per session (``ski-fmu build`` into a temporary folder)."""
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy import fmi2

from fmi_helpers import OK, Log, status_of, to_step_mode
from fmu_src.check import check_fmutool, check_lifecycle, check_validate
from fmu_src.contact_slave import _default_pose
from fmu_src.run import max_track_difference, simulate_via_fmu
from ski_fmu import ContactModel, Snow, load_ski
from ski_fmu.engine import simulate

ERROR, DISCARD = 3, 2


@pytest.fixture(scope="session")
def contact(built):
    md = read_model_description(str(built["SkiSnowContact"]))
    return extract(str(built["SkiSnowContact"])), md


def open_contact(contact, name="c", logging_on=False):
    unzip, md = contact
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName=name)
    s.log = Log()
    s.instantiate(callbacks=s.log.callbacks, loggingOn=logging_on)
    s.vr = {v.name: v.valueReference for v in md.modelVariables}
    return s


def vrs(s, names):
    return [s.vr[n] for n in names]


FORCES = [f"ski[{k}].seg[{i}].{q}.{c}" for k in (1, 2) for i in range(19) for q in ("force", "torque")
          for c in "xyz"]


@pytest.mark.parametrize("name", ["SkiSnowContact", "Sledge", "SledgeOnSnow"])
def test_fmpy_validate_and_fmutool_report_no_problem(built, name):
    assert check_validate(built[name]) == []
    assert check_fmutool(built[name]) == []


@pytest.mark.parametrize("name", ["SkiSnowContact", "Sledge", "SledgeOnSnow"])
def test_lifecycle(built, name):
    """instantiate, setup, initialise, step, terminate, free; reset then rerun gives identical
    outputs; a second instance alongside starts and steps alike (no shared state)."""
    assert check_lifecycle(built[name]) == []


def test_container_track_equals_the_engine(built, paper_runs):
    """The WC experiment through SledgeOnSnow.fmu (FMPy's master, fixed step 5e-5 s) against the
    in-process engine at the same step: within 2 cm at every recorded time."""
    eng = paper_runs[("WC", "hypoplastic")]
    cos = simulate_via_fmu("WC", fmu=built["SledgeOnSnow"])
    d = max_track_difference(eng.t, eng.ref, cos.t, cos.ref)
    print(f"container vs engine: {1e3 * d:.3f} mm; running time {cos.run_time:.4f} vs {eng.run_time:.4f} s; "
          f"wall {cos.wall_time:.1f} s vs {eng.wall_time:.1f} s")
    assert cos.reached_length and d < 0.02
    assert cos.run_time == pytest.approx(eng.run_time, abs=0.01)


def test_ssp_through_libcosim_and_fmpy_agree_with_the_engine(built):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    ssp = str(built["ssp"])
    eng = simulate("WC", stop_time=0.5, progress=False)

    def engine_at(t):
        k = int(np.argmin(np.abs(eng.t - t)))
        assert abs(eng.t[k] - t) < 1e-6
        return eng.ref[k]

    # libcosim: its fixed-step master from the SSD's annotation and parameter bindings; compared
    # every 0.1 s over 0.5 s (the sledge travels about 0.5 m) with a 1 mm tolerance
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(ssp)
    i = ex.slave_index_from_instance_name("sledge")
    v = {x.name.decode(): x.reference for x in ex.slave_variables(i)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    worst = 0.0
    for k in range(1, 6):
        assert ex.simulate_until(k * 100_000_000)
        xy = np.array(obs.last_real_values(i, [v["track.x"], v["track.y"]]))
        worst = max(worst, float(np.hypot(*(xy - engine_at(0.1 * k)))))
    print(f"libcosim vs engine over 0.5 s: {1e3 * worst:.4f} mm")
    assert worst < 1e-3
    # FMPy's SSP master (about 20 ms a step here): the first 0.01 s (8 mm of travel), 1 mm
    # tolerance. It ignores the SSD's bindings (passed as a parameter set; no String support),
    # starts every connector at 0 and stamps a row with the start time of its step.
    ssd = read_ssd(ssp)
    params = [Parameter(name=f"{c.name}.{p.name}", type=p.type, value=p.value)
              for c in ssd.system.elements for b in c.parameterBindings for ps in b.parameterValues
              for p in ps.parameters if p.type != "String"]
    r = simulate_ssp(ssp, start_time=0.0, stop_time=0.01, step_size=5e-5,
                     parameter_set=ParameterSet(parameters=params))
    ref = engine_at(0.01)
    d = math.hypot(r["sledge.track.x"][-1] - ref[0], r["sledge.track.y"][-1] - ref[1])
    assert np.hypot(*ref) > 0.005 and d < 1e-3


def test_contact_outputs_at_t0_and_parameters_before_initialisation(contact):
    pose = _default_pose()
    for H in (4.0e8, 2.0e8):
        s = open_contact(contact)
        s.setReal(vrs(s, ["H"]), [H])                     # before initialisation: takes effect
        to_step_mode(s)
        got = np.array(s.getReal(vrs(s, FORCES))).reshape(2, 19, 2, 3)
        ref = ContactModel([load_ski("WC")] * 2, Snow(H=H, p_star=1.4e5)).evaluate(
            pose[..., 0:3], pose[..., 3:7], pose[..., 7:10], pose[..., 10:13])
        np.testing.assert_allclose(got[:, :, 0], ref.force, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got[:, :, 1], ref.torque, rtol=1e-12, atol=1e-12)
        assert s.getReal(vrs(s, ["ski[1].Fn"]))[0] == pytest.approx(ref.Fn[0], rel=1e-12)
        # a fixed parameter set after initialisation is refused with fmi2Error and a message
        assert status_of(s.setReal, vrs(s, ["H"]), [3e8]) == ERROR
        assert any("H" in m and "step mode" in m for m in s.log.messages(ERROR))
        s.terminate()
        s.freeInstance()


def test_bad_input_errors_name_the_variable_and_the_host_survives(contact, tmp_path):
    # NaN / Inf pose: refused at fmi2SetReal
    for bad in (float("nan"), float("inf")):
        s = open_contact(contact)
        to_step_mode(s)
        assert status_of(s.setReal, vrs(s, ["ski[1].seg[3].pos.x"]), [bad]) == ERROR
        assert any("ski[1].seg[3].pos.x" in m for m in s.log.messages(ERROR))
        s.terminate()
        s.freeInstance()
    # a quaternion of length 0: the step is discarded, the message names ski, segment, quantity
    s = open_contact(contact)
    to_step_mode(s)
    s.setReal(vrs(s, [f"ski[2].seg[4].quat.{c}" for c in "wxyz"]), [0.0] * 4)
    assert status_of(s.doStep, 0.0, 5e-5) in (ERROR, DISCARD)
    assert any("ski[2]" in m and "seg[4]" in m and "quaternion" in m for m in s.log.messages())
    s.freeInstance()
    # negative H: refused at fmi2SetReal
    s = open_contact(contact)
    assert status_of(s.setReal, vrs(s, ["H"]), [-1.0]) == ERROR
    assert any(m.count("H") and "minimum" in m for m in s.log.messages(ERROR))
    s.freeInstance()
    # unknown ski name, unreadable ski file: initialisation fails with the parameter named
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json")
    for value, words in (("NOPE", ["ski_left", "unknown ski 'NOPE'"]), (str(broken), ["ski_left", "not valid JSON"])):
        s = open_contact(contact)
        s.setString(vrs(s, ["ski_left"]), [value])
        s.setupExperiment(startTime=0.0)
        st = status_of(s.enterInitializationMode)
        if st == OK:
            st = status_of(s.exitInitializationMode)
        assert st == ERROR
        msgs = " ".join(s.log.messages(ERROR))
        assert all(w in msgs for w in words), msgs
        s.freeInstance()
    # the process is alive and a fresh instance works
    s = open_contact(contact)
    to_step_mode(s)
    assert s.getReal(vrs(s, ["ski[2].Fn"]))[0] > 0.0
    s.terminate()
    s.freeInstance()


def test_c_host_loads_the_contact_fmu(built):
    """examples/c_host: a plain C host (dlopen, LD_PRELOAD of libpython) instantiates the contact
    FMU, moves the right ski 1 mm deeper through its inputs and sees a larger normal force; a NaN
    input is refused with fmi2Error (3) and a message naming the variable."""
    import shutil
    import subprocess
    from pathlib import Path
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    script = Path(__file__).parent.parent / "examples" / "c_host" / "run.sh"
    res = subprocess.run(["bash", str(script), str(built["SkiSnowContact"])], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 mm deeper" in res.stdout and "fmi2SetReal(NaN) returned 3" in res.stdout
    assert "ski[2].seg[0].pos.z = nan is not finite" in res.stdout


def test_sledge_fmu_state_save_and_restore(built):
    """fmi2GetFMUstate / SetFMUstate / (de)serialise: stepping on from a restored state repeats
    the same outputs."""
    path = str(built["Sledge"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Sledge", instanceName="s")
    s.instantiate()
    to_step_mode(s)
    out = [vr[n] for n in ("track.x", "track.y", "speed", "ski[2].seg[14].pos.z")]
    t, h = 0.0, 5e-5
    for _ in range(20):
        s.doStep(t, h)
        t += h
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    for _ in range(20):
        s.doStep(t, h)
        t += h
    ref = s.getReal(out)
    for restore in (state, s.deSerializeFMUstate(blob)):
        s.setFMUstate(restore)
        t2 = 20 * h
        for _ in range(20):
            s.doStep(t2, h)
            t2 += h
        assert s.getReal(out) == ref
    s.freeFMUstate(state)
    s.terminate()
    s.freeInstance()
