"""The C guard (fmu_src/guard) in front of pythonfmu: a small pythonfmu FMU is built, guarded and
driven with FMPy's FMU2Slave (status codes via FMICallException, messages via a logger callback)."""
from __future__ import annotations

import gc
import math
import shutil
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
fmi2 = pytest.importorskip("fmpy.fmi2")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmi_helpers import Log, status_of, to_step_mode  # noqa: E402

from fmu_src.guard import attach, generate_header, install_guard  # noqa: E402
from fmu_src.guard.build import GuardBuildError, compile_guard  # noqa: E402
from fmu_src.variables import Var  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
N = 500                       # bulk inputs x[i] and outputs z[i] for the timing
OK, WARNING, DISCARD, ERROR, FATAL = range(5)

# the test slave's variables in value-reference order (the script below registers the same list)
VARIABLES = [
    Var("u", "Real", "input", "continuous", start=1.0),
    Var("y", "Real", "output", "continuous"),                      # y = 2 u (feedthrough)
    Var("H", "Real", "parameter", "fixed", start=4e8, min=0.0, min_exclusive=True),
    Var("k", "Real", "parameter", "tunable", start=1.0, min=0.0, max=10.0),
    *[Var(f"x[{i}]", "Real", "input", "continuous", start=0.0) for i in range(N)],
    *[Var(f"z[{i}]", "Real", "output", "continuous") for i in range(N)],   # z = k x
    Var("n", "Integer", "parameter", "fixed", start=16, min=1, max=256),
    Var("mode", "Integer", "parameter", "tunable", start=0, min=0, max=3),  # do_step failure modes
    Var("ski", "String", "parameter", "fixed", start="WC"),
]
VR = {v.name: i for i, v in enumerate(VARIABLES)}

SLAVE = textwrap.dedent('''
    import numpy as np
    from pythonfmu import Fmi2Slave, Real, Integer, String, Fmi2Causality as C, Fmi2Variability as V
    from fmu_src.guard.attach import attach

    N = %(N)d

    class GuardTest(Fmi2Slave):
        """guard test slave: y = 2 u and z = k x, on demand (feedthrough) and in do_step"""
        author = "ski-fmu tests"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            reals = [("u", C.input, V.continuous, 1.0), ("y", C.output, V.continuous, 2.0),
                     ("H", C.parameter, V.fixed, 4e8), ("k", C.parameter, V.tunable, 1.0)]
            reals += [(f"x[{i}]", C.input, V.continuous, 0.0) for i in range(N)]
            reals += [(f"z[{i}]", C.output, V.continuous, 0.0) for i in range(N)]
            n_vars = len(reals) + 3
            name = kwargs.get("instance_name", "")
            self.block = None
            if name != "noattach":
                self.block = attach(kwargs.get("resources"), "GuardTest", n_vars + (name == "wrong_n"))
            if name == "fail_init" and self.block is not None:
                self.block.fail("instance name fail_init is refused")
            self.buf = self.block.real if self.block is not None else np.zeros(n_vars)
            self._idx = {}
            self._dirty = True
            for vr, (name, caus, var, start) in enumerate(reals):
                self.buf[vr] = start
                self.register_variable(Real(name, causality=caus, variability=var,
                                            getter=lambda vr=vr: float(self.buf[vr]),
                                            setter=lambda v, vr=vr: self.buf.__setitem__(vr, v)), nested=False)
            self.x = slice(4, 4 + N)
            self.z = slice(4 + N, 4 + 2 * N)
            self.n = 16
            self.mode = 0
            self.ski = "WC"
            self.register_variable(Integer("n", causality=C.parameter, variability=V.fixed))
            self.register_variable(Integer("mode", causality=C.parameter, variability=V.tunable))
            self.register_variable(String("ski", causality=C.parameter, variability=V.fixed))

        def _index(self, vrs):
            key = (len(vrs), vrs[0] if vrs else -1, vrs[-1] if vrs else -1)
            hit = self._idx.get(key)
            if hit is not None and hit[0] == vrs:
                return hit[1]
            a = np.asarray(vrs, dtype=np.intp)
            idx = slice(int(a[0]), int(a[-1]) + 1) if len(a) > 1 and np.all(np.diff(a) == 1) else a
            self._idx[key] = (list(vrs), idx)
            return idx

        def recompute(self):
            b = self.buf
            b[1] = 2.0 * b[0]
            b[self.z] = b[3] * b[self.x]
            self._dirty = False

        def get_real(self, vrs):
            if self.block is not None or self._dirty:   # with the guard: called only to recompute
                self.recompute()
            return self.buf[self._index(vrs)].tolist()

        def set_real(self, vrs, values):                # only without the guard
            self.buf[self._index(vrs)] = values
            self._dirty = True

        def exit_initialization_mode(self):
            if self.buf[2] > 1e12 and self.block is not None:
                self.block.fail(f"H = {self.buf[2]:g} N/m3 is implausibly large for snow")

        def do_step(self, t, dt):
            if self.mode == 1:
                self.block.fail(f"step at t = {t:g} refused (mode 1)", discard=True)
            elif self.mode == 2:
                raise RuntimeError("mode 2: an exception escapes from do_step")
            elif self.mode == 3:
                self.block.fail(f"step at t = {t:g} failed (mode 3)")
            self.recompute()
            return True

        def _get_fmu_state(self):
            return {"buf": self.buf.tolist(), "mode": self.mode}

        def _set_fmu_state(self, state):
            self.buf[:] = state["buf"]
            self.mode = state["mode"]
''') % {"N": N}


# ---- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    """The guarded GuardTest.fmu, extracted: (unzip dir, model description)."""
    from pythonfmu import FmuBuilder
    d = tmp_path_factory.mktemp("guard")
    script = d / "guardtest_slave.py"
    script.write_text(SLAVE)
    path = FmuBuilder.build_FMU(script, dest=d, project_files=[REPO / "fmu_src"],
                                canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    with zipfile.ZipFile(path) as z:
        before = set(z.namelist())
    install_guard(path, VARIABLES, feedthrough_outputs=True)
    with zipfile.ZipFile(path) as z:
        after = set(z.namelist())
    assert "binaries/linux64/GuardTest.so" in before and "binaries/win64/GuardTest.dll" in before
    assert after == (before - {"binaries/win64/GuardTest.dll"}) | {"binaries/linux64/GuardTest_pythonfmu.so"}
    md = read_model_description(path)
    return extract(path, unzipdir=d / "unzipped"), md, path


def open_slave(fmu, name="g", logging_on=False, plain=False):
    unzip, md, _ = fmu
    lib = None
    if plain:   # pythonfmu's own library, bypassing the guard
        lib = str(Path(unzip) / "binaries" / "linux64" / "GuardTest_pythonfmu.so")
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="GuardTest", instanceName=name,
                       libraryPath=lib)
    s.log = Log()
    s.instantiate(callbacks=s.log.callbacks, loggingOn=logging_on)
    return s


# ---- build helper ------------------------------------------------------------------------------
def test_header_table(tmp_path):
    h = generate_header(VARIABLES, feedthrough_outputs=True)
    assert f"#define SKIFMU_N_VARS {len(VARIABLES)}" in h
    rows = [line for line in h.splitlines() if line.startswith("    {")]
    assert len(rows) == len(VARIABLES)
    assert rows[1].startswith("    {1, 4, 5, 0, 0, 0, 1,") and '"y"' in rows[1]          # Real output, feedthrough
    assert rows[2].startswith("    {1, 1, 2, 1, 1, 0, 0,") and '"H"' in rows[2]          # fixed, min exclusive
    assert rows[0].startswith("    {1, 3, 5, 0, 0, 0, 0,")                              # input: not feedthrough
    rows2 = [line for line in generate_header(VARIABLES, feedthrough_outputs=False).splitlines()
             if line.startswith("    {")]
    assert rows2[1].startswith("    {1, 4, 5, 0, 0, 0, 0,")                             # no feedthrough
    h3 = generate_header(VARIABLES, feedthrough_outputs=["y"])
    assert '0, "z[0]"' in h3 and '1, 0.0, 0.0, "y"' in h3
    with pytest.raises(GuardBuildError):
        generate_header(VARIABLES, feedthrough_outputs=["u"])
    with pytest.raises(GuardBuildError):
        generate_header([Var("a", "Real", "parameter", "fixed", min=2.0, max=1.0)], False)
    # odd names are escaped into valid C
    compile_guard(generate_header([Var('a"b\\c?\u00e9', "Real", "input", "continuous")], False),
                  tmp_path / "odd.so")


def test_install_checks_the_table(fmu, tmp_path):
    _, _, path = fmu
    copy = tmp_path / "copy.fmu"
    shutil.copy(path, copy)
    with pytest.raises(GuardBuildError, match="does not match"):
        install_guard(copy, VARIABLES[:-1], True)
    wrong = list(VARIABLES)
    wrong[2] = Var("H", "Real", "parameter", "tunable")
    with pytest.raises(GuardBuildError, match="variable 2"):
        install_guard(copy, wrong, True)
    install_guard(copy, VARIABLES, False)               # re-guarding an installed FMU works
    with zipfile.ZipFile(copy) as z, zipfile.ZipFile(path) as z0:
        assert sorted(z.namelist()) == sorted(z0.namelist())
        assert z.read("binaries/linux64/GuardTest_pythonfmu.so") == z0.read("binaries/linux64/GuardTest_pythonfmu.so")


def test_missing_compiler(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-cc-skifmu")
    with pytest.raises(GuardBuildError, match="not found: building a guarded FMU needs gcc"):
        compile_guard(generate_header(VARIABLES, True), tmp_path / "x.so")


def test_guard_without_pythonfmu_library(fmu, tmp_path):
    unzip, md, _ = fmu
    lib = compile_guard(generate_header(VARIABLES, True), tmp_path / "Lonely.so")
    s = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="Lonely", libraryPath=str(lib))
    log = Log()
    with pytest.raises(Exception, match="Failed to instantiate"):
        s.instantiate(callbacks=log.callbacks)
    assert log.records[0][0] == FATAL and "cannot load pythonfmu's library" in log.records[0][2]
    assert "Lonely_pythonfmu.so" in log.records[0][2]


def test_attach_without_guard(tmp_path):
    assert attach(str(tmp_path), "GuardTest", 3) is None                  # build time: no binaries
    assert attach("", "GuardTest", 3) is None


# ---- the guard at run time ---------------------------------------------------------------------
def test_normal_run_and_feedthrough(fmu):
    s = open_slave(fmu)
    assert s.getReal([VR["u"], VR["y"], VR["H"]]) == [1.0, 2.0, 4e8]   # start values from __init__
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([VR["H"], VR["k"]], [3e8, 2.0])                  # fixed and tunable: fine in init mode
    s.setReal([VR["u"]], [1.5])
    assert s.getReal([VR["y"]]) == [3.0]                       # feedthrough without a step
    s.exitInitializationMode()
    s.setReal([VR["u"]], [4.0])
    assert s.getReal([VR["y"], VR["u"]]) == [8.0, 4.0]         # set u, get y, no doStep: 2 u
    x = np.arange(N, dtype=float)
    s.setReal(list(range(VR["x[0]"], VR["x[0]"] + N)), list(x))
    s.doStep(0.0, 0.1)
    z = s.getReal(list(range(VR["z[0]"], VR["z[0]"] + N)))
    assert np.array_equal(z, 2.0 * x)
    s.setReal([VR["k"]], [3.0])                                 # tunable parameter in step mode
    assert s.getReal([VR["z[0]"] + 7]) == [21.0]
    assert s.getInteger([VR["n"], VR["mode"]]) == [16, 0]
    assert s.getString([VR["ski"]]) == [b"WC"]
    s.doStep(0.1, 0.1)
    s.terminate()
    assert s.log.records == []
    s.freeInstance()


def test_output_cannot_be_set(fmu):
    s = open_slave(fmu)
    assert status_of(s.setReal, [VR["y"]], [1.0]) == ERROR
    assert s.log.records == [(ERROR, "logStatusError", "fmi2SetReal: y is an output and cannot be set")]
    # after fmi2Error only reset/free/getters: a further step is refused, not crashed
    assert status_of(s.enterInitializationMode) == ERROR
    assert "error state" in s.log.messages()[-1]
    assert s.getReal([VR["u"]]) == [1.0]
    s.freeInstance()


def test_fixed_parameter_after_initialization(fmu):
    s = open_slave(fmu)
    to_step_mode(s)
    s.setReal([VR["k"]], [5.0])                                   # tunable: ok
    assert status_of(s.setReal, [VR["H"]], [5e8]) == ERROR
    assert s.log.messages() == ["fmi2SetReal: fixed parameter H cannot be set in step mode "
                                "(only before fmi2ExitInitializationMode)"]
    assert s.getReal([VR["H"]]) == [4e8]                           # not forwarded, not written
    s.freeInstance()
    s = open_slave(fmu)
    to_step_mode(s)
    assert status_of(s.setInteger, [VR["n"]], [8]) == ERROR         # fixed Integer parameter alike
    assert "fixed parameter n cannot be set in step mode" in s.log.messages()[0]
    s.reset()
    s.setInteger([VR["n"]], [8])                                    # allowed again after the reset
    assert s.getInteger([VR["n"]]) == [8]
    s.freeInstance()


@pytest.mark.parametrize("value, text", [(math.nan, "u = nan is not finite"),
                                         (math.inf, "u = inf is not finite"),
                                         (-math.inf, "u = -inf is not finite")])
def test_non_finite_input(fmu, value, text):
    s = open_slave(fmu)
    to_step_mode(s)
    assert status_of(s.setReal, [VR["x[0]"], VR["u"]], [1.0, value]) == ERROR
    assert s.log.messages(ERROR) == ["fmi2SetReal: " + text]
    assert s.getReal([VR["x[0]"], VR["u"]]) == [0.0, 1.0]           # all or nothing
    s.freeInstance()


def test_ranges(fmu):
    cases = [([VR["H"]], [-1.0], "fmi2SetReal: H = -1 is below its minimum 0 (exclusive)"),
             ([VR["H"]], [0.0], "fmi2SetReal: H = 0 is below its minimum 0 (exclusive)"),
             ([VR["k"]], [10.5], "fmi2SetReal: k = 10.5 is above its maximum 10"),
             ([VR["k"]], [-0.1], "fmi2SetReal: k = -0.1 is below its minimum 0")]
    for vrs, vals, msg in cases:
        s = open_slave(fmu)
        assert status_of(s.setReal, vrs, vals) == ERROR
        assert s.log.messages() == [msg]
        s.freeInstance()
    s = open_slave(fmu)
    s.setReal([VR["k"]], [10.0])                                      # the bounds themselves
    s.setReal([VR["k"]], [0.0])
    assert status_of(s.setInteger, [VR["n"]], [0]) == ERROR
    assert s.log.messages() == ["fmi2SetInteger: n = 0 is below its minimum 1"]
    s.freeInstance()


def test_python_side_error_without_logging(fmu):
    for logging_on in (False, True):
        s = open_slave(fmu, logging_on=logging_on)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([VR["H"]], [5e12])
        assert status_of(s.exitInitializationMode) == ERROR
        assert "H = 5e+12 N/m3 is implausibly large for snow" in s.log.messages(ERROR)
        assert status_of(s.doStep, 0.0, 0.1) == ERROR                 # error state
        s.freeInstance()


def test_python_side_discard_and_fatal(fmu):
    s = open_slave(fmu)
    to_step_mode(s)
    s.setInteger([VR["mode"]], [1])
    assert status_of(s.doStep, 0.0, 0.1) == DISCARD
    assert s.log.records == [(DISCARD, "logStatusDiscard", "step at t = 0 refused (mode 1)")]
    assert status_of(s.doStep, 0.1, 0.1) == ERROR                    # step failed: no further steps
    s.terminate()
    s.freeInstance()

    for _ in range(3):                                                # an exception -> fmi2Fatal
        s = open_slave(fmu)
        to_step_mode(s)
        s.setInteger([VR["mode"]], [2])
        assert status_of(s.doStep, 0.0, 0.1) == FATAL
        assert any("fmi2Fatal" in m for m in s.log.messages(FATAL))   # logged with logging off
        for call, args in ((s.getReal, ([0],)), (s.getInteger, ([VR["n"]],)), (s.doStep, (0.0, 0.1)),
                           (s.reset, ()), (s.terminate, ())):
            assert status_of(call, *args) == ERROR                    # refused, no crash
        s.freeInstance()
        gc.collect()    # pythonfmu's own fmi2FreeInstance after fmi2Fatal corrupts refcounts (segfault here)

    s = open_slave(fmu)
    to_step_mode(s)
    s.setInteger([VR["mode"]], [3])
    assert status_of(s.doStep, 0.0, 0.1) == ERROR
    assert s.log.messages() == ["step at t = 0 failed (mode 3)"]
    s.reset()                                                          # reset recovers the instance
    to_step_mode(s)
    s.doStep(0.0, 0.1)
    s.freeInstance()


def test_bad_arguments_do_not_crash(fmu):
    s = open_slave(fmu)
    f = s.dll
    c = s.component
    assert f.fmi2SetReal(c, None, 3, None) == ERROR
    assert "nvr = 3 but the value reference array is NULL" in s.log.messages()[-1]
    s.reset()
    vr = (fmi2.fmi2ValueReference * 1)(99999)
    val = (fmi2.fmi2Real * 1)(1.0)
    assert f.fmi2GetReal(c, vr, 1, val) == ERROR
    assert "unknown value reference 99999" in s.log.messages()[-1]
    s.reset()
    vr[0] = VR["n"]
    assert f.fmi2SetReal(c, vr, 1, val) == ERROR
    assert "n (value reference 1004) is an Integer variable" in s.log.messages()[-1]
    s.reset()
    sv = (fmi2.fmi2String * 1)(None)
    vr[0] = VR["ski"]
    assert f.fmi2SetString(c, vr, 1, sv) == ERROR
    assert "the value for ski is a NULL pointer" in s.log.messages()[-1]
    s.reset()
    assert f.fmi2SetReal(c, vr, 0, None) == OK                         # nvr = 0: nothing to do
    assert f.fmi2SetReal(None, vr, 1, val) == ERROR                    # NULL instance
    assert f.fmi2DoStep(None, 0.0, 0.1, 1) == ERROR
    assert f.fmi2GetDirectionalDerivative(c, None, 0, None, 0, None, None) == ERROR
    assert status_of(s.doStep, 0.0, 0.1) == ERROR                      # not in step mode yet
    assert "fmi2DoStep is not allowed in instantiated state" in s.log.messages()[-1]
    s.reset()
    to_step_mode(s)
    assert status_of(s.doStep, 0.0, -0.1) == ERROR
    s.freeInstance()


@pytest.mark.parametrize("name, text", [
    ("fail_init", "instance name fail_init is refused"),
    ("noattach", "the Python slave did not attach to the guard's shared block"),
    ("wrong_n", "was built for 1007 variables, the Python slave has 1008: rebuild the FMU")])
def test_instantiation_refused(fmu, name, text):
    with pytest.raises(Exception, match="Failed to instantiate"):
        open_slave(fmu, name)
    # the FMU2Slave is gone; its logger saw the message (fetch it from the last Log created)
    assert any(text in m for m in Log.last.messages(ERROR))


def test_two_instances_have_their_own_blocks(fmu):
    a, b = open_slave(fmu, "a"), open_slave(fmu, "b")
    to_step_mode(a)
    to_step_mode(b)
    a.setReal([VR["u"]], [1.0])
    b.setReal([VR["u"]], [5.0])
    a.doStep(0.0, 0.1)
    b.doStep(0.0, 0.1)
    assert a.getReal([VR["y"]]) == [2.0] and b.getReal([VR["y"]]) == [10.0]
    assert status_of(b.setReal, [VR["y"]], [0.0]) == ERROR             # b's error does not touch a
    assert b.log.messages() and not a.log.records
    a.doStep(0.1, 0.1)
    b.freeInstance()
    a.doStep(0.2, 0.1)
    assert a.getReal([VR["y"]]) == [2.0]
    a.freeInstance()


def test_reset_reattaches(fmu):
    s = open_slave(fmu)
    to_step_mode(s)
    s.setReal([VR["u"]], [3.0])
    s.doStep(0.0, 0.1)
    assert s.getReal([VR["y"]]) == [6.0]
    s.reset()                                                         # a new Python object, same block
    assert s.getReal([VR["u"], VR["y"]]) == [1.0, 2.0]                 # start values again
    to_step_mode(s)
    s.setReal([VR["u"]], [2.5])
    assert s.getReal([VR["y"]]) == [5.0]                              # the new object computes into it
    assert s.log.records == []
    s.freeInstance()


def test_fmu_state(fmu):
    s = open_slave(fmu)
    to_step_mode(s)
    s.setReal([VR["u"]], [2.0])
    s.doStep(0.0, 0.1)
    state = s.getFMUstate()
    data = s.serializeFMUstate(state)
    s.setReal([VR["u"]], [7.0])
    s.doStep(0.1, 0.1)
    assert s.getReal([VR["y"]]) == [14.0]
    s.setFMUstate(state)
    assert s.getReal([VR["u"], VR["y"]]) == [2.0, 4.0]
    s.setReal([VR["u"]], [9.0])
    state2 = s.deSerializeFMUstate(data)
    s.setFMUstate(state2)
    assert s.getReal([VR["u"]]) == [2.0]
    s.doStep(0.1, 0.1)                                                 # restored to step mode
    s.freeFMUstate(state)
    s.freeFMUstate(state2)
    assert s.log.records == []
    s.freeInstance()


def test_unguarded_library_still_works(fmu):
    s = open_slave(fmu, plain=True)
    to_step_mode(s)
    s.setReal([VR["u"]], [4.0])
    assert s.getReal([VR["y"]]) == [8.0]
    s.setReal([VR["y"]], [1.0])                    # plain pythonfmu does not refuse anything
    s.freeInstance()


def _time_us(f, *args, repeat=2000):
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat // 5):
            f(*args)
        best = min(best, (time.perf_counter() - t0) / (repeat // 5))
    return best * 1e6


def test_timing_500_values(fmu):
    xs = (fmi2.fmi2ValueReference * N)(*range(VR["x[0]"], VR["x[0]"] + N))
    zs = (fmi2.fmi2ValueReference * N)(*range(VR["z[0]"], VR["z[0]"] + N))
    vals = (fmi2.fmi2Real * N)(*np.linspace(0.0, 1.0, N))
    out = (fmi2.fmi2Real * N)()
    result = {}
    for kind in ("guard", "plain"):
        s = open_slave(fmu, plain=(kind == "plain"))
        to_step_mode(s)
        set_real, get_real, c = s.dll.fmi2SetReal, s.dll.fmi2GetReal, s.component
        assert set_real(c, xs, N, vals) == OK and get_real(c, zs, N, out) == OK
        assert list(out) == list(vals)
        result[kind] = (_time_us(set_real, c, xs, N, vals), _time_us(get_real, c, zs, N, out),
                        _time_us(lambda: (set_real(c, xs, N, vals), get_real(c, zs, N, out))))
        s.freeInstance()
    s = open_slave(fmu)
    empty = _time_us(s.dll.fmi2SetReal, s.component, xs, 0, vals)
    s.freeInstance()
    print(f"\n500 Reals, raw ctypes call (an empty call costs {empty:.1f}), best of 5 (us): "
          f"guard set {result['guard'][0]:.1f} get {result['guard'][1]:.1f} "
          f"set+get with feedthrough recompute {result['guard'][2]:.1f} | "
          f"plain pythonfmu set {result['plain'][0]:.1f} get {result['plain'][1]:.1f} "
          f"set+get {result['plain'][2]:.1f}")
    assert result["guard"][0] < result["plain"][0] and result["guard"][1] < result["plain"][1]
