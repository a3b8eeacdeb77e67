"""The Sledge FMU and the co-simulated system: compliance, lifecycle, the container and the SSP
against the in-process engine, FMU state. The native contact FMUs have their own tests
(test_native_fmu.py).

The FMUs and the SSP are built once per session (``ski-fmu build`` into a temporary folder)."""
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy import fmi2

from fmi_helpers import to_step_mode
from fmu_src.check import check_fmutool, check_lifecycle, check_validate
from fmu_src.run import max_track_difference, simulate_via_fmu
from ski_fmu.engine import EngineConfig, simulate


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Sledge", "Sledge3", "SledgeOnSnow", "SkierSchedule",
                                  "SkierSchedule3", "SledgeOnSnowSchedule"])
def test_fmpy_validate_and_fmutool_report_no_problem(built, name):
    assert check_validate(built[name]) == []
    assert check_fmutool(built[name]) == []


@pytest.mark.parametrize("name", ["Sledge", "Sledge3", "SledgeOnSnow", "SkierSchedule",
                                  "SkierSchedule3", "SledgeOnSnowSchedule"])
def test_lifecycle(built, name):
    """instantiate, setup, initialise, step, terminate, free; reset then rerun gives identical
    outputs; a second instance alongside starts and steps alike (no shared state)."""
    assert check_lifecycle(built[name]) == []


@pytest.mark.slow
def test_container_track_equals_the_engine(built):
    """The WC experiment through SledgeOnSnow.fmu (FMPy's master, fixed step 5e-5 s, the native
    contact FMU) against the in-process engine at the same scheme and step (explicit, 5e-5 s):
    within 1 mm at every recorded time over the whole run."""
    eng = simulate("WC", config=EngineConfig(integrator="explicit"), progress=False)
    cos = simulate_via_fmu("WC", fmu=built["SledgeOnSnow"])
    d = max_track_difference(eng.t, eng.ref, cos.t, cos.ref)
    print(f"container vs engine: {1e3 * d:.3f} mm; running time {cos.run_time:.4f} vs {eng.run_time:.4f} s; "
          f"wall {cos.wall_time:.1f} s vs {eng.wall_time:.1f} s")
    assert cos.reached_length and d < 1e-3
    assert cos.run_time == pytest.approx(eng.run_time, abs=0.01)


@pytest.mark.slow
def test_ssp_through_libcosim_and_fmpy_agree_with_the_engine(built):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    ssp = str(built["ssp"])
    eng = simulate("WC", config=EngineConfig(integrator="explicit"), stop_time=0.5, progress=False)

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
    t = _steps(s, t, 20, h)
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    _steps(s, t, 20, h)
    ref = s.getReal(out)
    for restore in (state, s.deSerializeFMUstate(blob)):
        s.setFMUstate(restore)
        _steps(s, 20 * h, 20, h)
        assert s.getReal(out) == ref
    s.freeFMUstate(state)
    s.terminate()
    s.freeInstance()


def _steps(s, t: float, n: int, h: float) -> float:
    """``n`` doSteps of ``h`` from ``t`` on FMU instance ``s``; the time after them."""
    for _ in range(n):
        s.doStep(t, h)
        t += h
    return t


def _sledge_instance(built, log):
    """(instance of the built Sledge.fmu with ``log``'s callbacks, name -> value reference)."""
    path = str(built["Sledge"])
    md = read_model_description(path)
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Sledge", instanceName="s")
    s.instantiate(callbacks=log.callbacks)
    return s, {v.name: v.valueReference for v in md.modelVariables}


def test_sledge_fmu_falls_freely_without_loads_and_discards_a_diverged_step(built):
    """The native Sledge's step (ske_cosim_step, the engine's C code) moves the outputs by the
    physics, keeps fmi2LastSuccessfulTime, and its divergence check ends a run pushed through
    the snow with fmi2Discard and a message naming the segment."""
    import ctypes

    from fmi_helpers import Log
    from fmpy.fmi1 import FMICallException
    log = Log()
    s, vr = _sledge_instance(built, log)
    to_step_mode(s)
    vz = [vr["sledge.vel.z"]]
    vz0 = s.getReal(vz)[0]
    state = {"t": 0.0}
    h = 5e-5

    for _ in range(200):
        s.doStep(state["t"], h)
        state["t"] += h
    # no snow forces given: the whole sledge's centre of mass falls freely for 10 ms, whatever
    # its skis do inside (the joints' forces are internal): dv_z = -g cos(slope) t. Tolerance
    # 1e-4: in a discrete step the momentum is exact only to first order while the released skis
    # spring back (the map from joint velocities to momentum moves within the step; 2.3e-5 here)
    g_n = 9.81 * math.cos(math.radians(s.getReal([vr["slope_deg"]])[0]))
    assert s.getReal(vz)[0] - vz0 == pytest.approx(-g_n * 200 * h, rel=1e-4)
    t_last = fmi2.fmi2Real()
    s.fmi2GetRealStatus(s.component, fmi2.fmi2LastSuccessfulTime, ctypes.byref(t_last))
    assert t_last.value == pytest.approx(200 * h)
    # a downward force of 1e4 N on every segment drives the skis through the snow within a few ms
    s.setReal([vr[f"ski[{k}].seg[{i}].force.z"] for k in (1, 2) for i in range(19)], [-1e4] * 38)
    status = None
    for _ in range(2000):
        try:
            s.doStep(state["t"], h)
        except FMICallException as e:
            status = e.status
            break
        state["t"] += h
    assert status == 2                                          # fmi2Discard
    assert any("below the snow" in m and "ski[" in m for m in log.messages())
    s.terminate()
    s.freeInstance()


S_TURN = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "s-turn.csv"


@pytest.fixture(scope="module")
def s_turn_engine():
    """The shipped S-turn on WC in the in-process engine at the co-simulation's scheme and step
    (explicit, 5e-5 s)."""
    return simulate("WC", config=EngineConfig(integrator="explicit"), schedule=S_TURN, progress=False)


def _heading_swings(t, xy, cuts):
    d = np.diff(xy, axis=0)
    head = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    t = np.asarray(t)[1:]
    return [head[(t >= a) & (t < b)][-1] - head[(t >= a) & (t < b)][0] for a, b in zip(cuts, cuts[1:])]


@pytest.mark.slow
def test_the_s_turn_container_agrees_with_the_engine_over_the_whole_run(built, s_turn_engine):
    """SledgeOnSnowSchedule.fmu (FMPy's container: SkierSchedule.fmu plays examples/s-turn.csv
    into the actuated Sledge's edge_angle_deg / lean_m, the Sledge and SkiSnowContact exchange
    poses and loads as SledgeOnSnow does) against the engine at the same step, both taking the
    schedule's value at each step's start: the issue asks 1 cm over the whole run; the two make
    the same step, so 1 mm here (measured 0.04 mm), the run time within 10 ms, and the
    co-simulated track turns left, right, left (heading swings beyond 10 deg each)."""
    from ski_fmu.schedule import load_schedule
    eng = s_turn_engine
    cos = simulate_via_fmu("WC", fmu=built["SledgeOnSnowSchedule"])
    d = max_track_difference(eng.t, eng.ref, cos.t, cos.ref)
    print(f"S-turn container vs engine: {1e3 * d:.3f} mm; running time {cos.run_time:.4f} vs "
          f"{eng.run_time:.4f} s; wall {cos.wall_time:.1f} s vs {eng.wall_time:.1f} s")
    assert cos.reached_length and d < 1e-3
    assert cos.run_time == pytest.approx(eng.run_time, abs=0.01)
    swings = _heading_swings(cos.t, cos.ref, [0.0, *load_schedule(S_TURN).edge_changes, cos.t[-1]])
    assert swings[0] < -10 and swings[1] > 10 and swings[2] < -10


def test_the_sledge_fmu_refuses_actions_it_cannot_perform(built):
    """Without servos (actuated = 0, the default) an edge angle or lean that leaves the start
    ends the step with fmi2Discard and a message saying so; an edge angle <= 0 at initialisation
    (the sledge is built on its left edges) is fmi2Error naming the input (the physics is built
    when initialisation ends, or at a get of an output in it)."""
    from fmi_helpers import Log, status_of
    log = Log()
    s, vr = _sledge_instance(built, log)
    to_step_mode(s)
    assert status_of(s.doStep, 0.0, 5e-5) == 0
    s.setReal([vr["edge_angle_deg"]], [30.0])
    assert status_of(s.doStep, 5e-5, 5e-5) == 2                            # fmi2Discard
    assert any("no servos" in m and "actuated = 1" in m for m in log.messages())
    s.terminate()
    s.freeInstance()
    log.clear()
    s, vr = _sledge_instance(built, log)
    s.setupExperiment(startTime=0.0)
    s.setReal([vr["edge_angle_deg"]], [-5.0])
    # the inputs may still be set in initialisation mode: the sledge is built at its end
    assert status_of(s.enterInitializationMode) == 0
    assert status_of(s.exitInitializationMode) == 3                       # fmi2Error
    assert any("edge_angle_deg = -5" in m for m in log.messages())
    s.freeInstance()


@pytest.mark.slow
def test_the_s_turn_ssp_runs_in_libcosim_and_fmpy(built, s_turn_engine):
    """SledgeOnSnowSchedule.ssp, the same three FMUs at 2.5e-5 s. libcosim's fixed-step master
    over its first 0.5 s, and FMPy's SSP master (Python, about 20 ms a step here) over its first
    0.01 s: within 1 mm of the engine (at 5e-5 s: the two steps' runs lie 0.7 mm apart over the
    whole S-turn), the schedule's edge angle reaching the Sledge. The whole run in libcosim
    (about 100 s here) is `ski-fmu bench s-turn`: 2.3 mm from the engine."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    from fmu_src.run import simulate_ssp_libcosim
    ssp = str(built["schedule_ssp"])
    eng = s_turn_engine
    lc = simulate_ssp_libcosim(ssp, stop_time=0.5, output_interval=0.1)
    assert lc.step == pytest.approx(2.5e-5)
    worst = max(float(np.hypot(*(xy - eng.ref[int(np.argmin(np.abs(eng.t - t)))])))
                for t, xy in zip(lc.t, lc.ref))
    print(f"S-turn libcosim vs engine over 0.5 s: {1e3 * worst:.3f} mm")
    assert worst < 1e-3 and np.all(lc.edge_angle == 35.0)
    ssd = read_ssd(ssp)
    params = [Parameter(name=f"{c.name}.{p.name}", type=p.type, value=p.value)
              for c in ssd.system.elements for b in c.parameterBindings for ps in b.parameterValues
              for p in ps.parameters if p.type != "String"]
    r = simulate_ssp(ssp, start_time=0.0, stop_time=0.01, step_size=2.5e-5,
                     parameter_set=ParameterSet(parameters=params))
    k = int(np.argmin(np.abs(eng.t - 0.01)))
    d = math.hypot(r["sledge.track.x"][-1] - eng.ref[k, 0], r["sledge.track.y"][-1] - eng.ref[k, 1])
    assert np.hypot(*eng.ref[k]) > 0.005 and d < 1e-3
    assert r["sledge.edge_angle_deg"][-1] == pytest.approx(35.0)


def _edge_angle(q):
    """Edge angle (deg, + on the left edge) of a segment from its quaternion (w, x, y, z): the
    elevation of its lateral axis, as SledgeModel.edge_angles."""
    w, x, y, z = q
    r21 = 2.0 * (y * z + w * x)                  # R[2, 1] of the rotation matrix
    return math.degrees(math.asin(max(-1.0, min(1.0, -r21))))


def test_an_actuated_sledge_fmu_follows_its_inputs_and_its_state_holds_the_targets(built):
    """actuated = 1, no snow forces (free fall: no external torque): an edge-angle input of
    25 deg (built at 35) rolls both skis towards 25 deg. The hinge servo makes the skis' roll
    relative to the sledge -10 deg; the sledge's counter-roll takes a share of it (angular
    momentum), so the skis' own edge angle falls by 5-10 deg and both skis alike. An FMU state
    saved while the inputs change, restored after they changed again, repeats the outputs (the
    servos' targets are part of the state)."""
    from fmi_helpers import Log
    log = Log()
    s, vr = _sledge_instance(built, log)
    s.setupExperiment(startTime=0.0)
    s.setInteger([vr["actuated"]], [1])
    s.enterInitializationMode()
    s.exitInitializationMode()
    quat = [[vr[f"ski[{k}].seg[10].quat.{c}"] for c in "wxyz"] for k in (1, 2)]
    b0 = [_edge_angle(s.getReal(q)) for q in quat]
    t, h = 0.0, 5e-5
    s.setReal([vr["edge_angle_deg"]], [25.0])
    # 0.05 s: the servo settles in ~0.02 s; the free fall must stay short of the depth check
    # (the skis 12 mm below the snow at its end)
    t = _steps(s, t, 1000, h)
    b1 = [_edge_angle(s.getReal(q)) for q in quat]
    drop = [a - b for a, b in zip(b0, b1)]
    print(f"actuated Sledge.fmu: edge angles {b0} -> {b1}")
    assert all(5.0 < d < 10.0 for d in drop) and abs(drop[0] - drop[1]) < 0.2
    state = s.getFMUstate()
    s.setReal([vr["edge_angle_deg"], vr["lean_m"]], [20.0, 0.05])
    out = [vr[n] for n in ("track.x", "track.y", "sledge.pos.z")] + quat[1]
    t0 = t
    t = _steps(s, t, 100, h)
    ref = s.getReal(out)
    s.setReal([vr["edge_angle_deg"], vr["lean_m"]], [30.0, -0.05])
    t = _steps(s, t, 50, h)
    s.setFMUstate(state)
    s.setReal([vr["edge_angle_deg"], vr["lean_m"]], [20.0, 0.05])
    _steps(s, t0, 100, h)
    assert s.getReal(out) == ref
    s.freeFMUstate(state)
    s.terminate()
    s.freeInstance()


def test_any_schedule_runs_through_the_schedule_container(built, tmp_path):
    """simulate_via_fmu(schedule=F) (``ski-fmu simulate --via fmu --schedule F``): the container
    plays a user's table (SkierSchedule's top-level ``schedule``, the sledge built at its first
    row: 30 deg, leaning 0.05 m) and its first 0.5 s equal the engine's with the same schedule
    within 1 mm (measured at the same step, both holding each step's start value)."""
    table = tmp_path / "lean.csv"
    table.write_text("t_s,edge_angle_deg,lean_m\n0,30,0.05\n0.3,25,0.1\n")
    eng = simulate("WC", config=EngineConfig(integrator="explicit"), schedule=table, stop_time=0.5,
                   progress=False)
    cos = simulate_via_fmu("WC", fmu=built["SledgeOnSnowSchedule"], schedule=table, stop_time=0.5)
    d = max_track_difference(eng.t, eng.ref, cos.t, cos.ref)
    print(f"user schedule through the container vs engine over 0.5 s: {1e3 * d:.4f} mm")
    assert d < 1e-3 and cos.schedule["rows"][0] == [0.0, 30.0, 0.05]
    # and the schedule matters: the plain container (35 deg, no lean) is elsewhere
    plain = simulate_via_fmu("WC", fmu=built["SledgeOnSnow"], stop_time=0.5)
    assert max_track_difference(eng.t, eng.ref, plain.t, plain.ref) > 10 * max(d, 1e-5)
