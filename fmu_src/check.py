"""``ski-fmu check FMU...``: compliance and lifecycle checks of FMI 2.0 and 3.0 co-simulation FMUs.

1. ``fmpy validate`` (model description against the standard's rules),
2. ``fmutool -check`` (fmu-manipulation-toolbox: XSD and semantic checks),
3. lifecycle: instantiate, setup, initialise, outputs finite after initialisation, steps,
   reset and rerun (same outputs), a second instance alongside (no shared state), terminate, free.
Every check returns a list of problem strings (empty: passed), as FMPy's validation does.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

N_STEPS = 20


def check_validate(fmu: Path) -> list[str]:
    from fmpy.validation import validate_fmu
    return [f"fmpy validate: {p}" for p in validate_fmu(str(fmu))]


def check_fmutool(fmu: Path) -> list[str]:
    exe = shutil.which("fmutool")
    cmd = [exe] if exe else [sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmutool"]
    res = subprocess.run(cmd + ["-input", str(fmu), "-check"], capture_output=True, text=True)
    text = res.stdout + res.stderr
    problems = [f"fmutool -check: {line.strip()}" for line in text.splitlines() if "ERROR" in line]
    if res.returncode != 0 and not problems:
        problems.append(f"fmutool -check exited with {res.returncode}: {text.strip()[-300:]}")
    return problems


class _Slave:
    """One co-simulation instance, FMI 2.0 or 3.0 alike: start (instantiate and initialise),
    outputs, steps, reset, end."""

    def __init__(self, md, unzip, name):
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        self.fmi3 = md.fmiVersion.startswith("3")
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=unzip,
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=False)
        self.initialise()

    def initialise(self):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, vrs):
        return (self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal)(vrs)

    def run(self, step, n_steps):
        t = 0.0
        for _ in range(n_steps):
            self.fmu.doStep(t, step)
            t += step

    def end(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def check_lifecycle(fmu: Path) -> list[str]:
    from fmpy import extract, read_model_description
    problems = []
    md = read_model_description(str(fmu))
    if md.coSimulation is None:
        return ["lifecycle: not a co-simulation FMU"]
    step = md.coSimulation.fixedInternalStepSize if getattr(md.coSimulation, "fixedInternalStepSize", None) \
        else 5e-5
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    vrs = [v.valueReference for v in outs]
    unzip = extract(str(fmu))
    try:
        a = _Slave(md, unzip, "a")
        y0 = a.get(vrs)
        bad = [v.name for v, y in zip(outs, y0) if not math.isfinite(y)]
        if bad:
            problems.append(f"lifecycle: outputs not finite after initialisation: {bad[:5]}")
        a.run(step, N_STEPS)
        ya = a.get(vrs)
        # a second instance alongside: starts from the same initial outputs, unaffected by a
        b = _Slave(md, unzip, "b")
        if b.get(vrs) != y0:
            problems.append("lifecycle: a second instance does not start where the first did "
                            "(shared state?)")
        b.run(step, N_STEPS)
        if b.get(vrs) != ya or a.get(vrs) != ya:
            problems.append("lifecycle: two instances stepped alike give different outputs "
                            "(shared state?)")
        b.end()
        # reset and rerun
        try:
            a.fmu.reset()
        except Exception as exc:                       # e.g. the FMPy container has no reset
            problems.append(f"lifecycle: reset failed ({exc})")
        else:
            a.initialise()
            if a.get(vrs) != y0:
                problems.append("lifecycle: outputs after reset differ from the first initialisation")
            a.run(step, N_STEPS)
            if a.get(vrs) != ya:
                problems.append("lifecycle: a rerun after reset differs from the first run")
        a.end()
    except Exception as exc:
        problems.append(f"lifecycle: {type(exc).__name__}: {exc}")
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return problems


CHECKS = {"validate": check_validate, "fmutool": check_fmutool, "lifecycle": check_lifecycle}


def check(fmu, checks=tuple(CHECKS), progress=print) -> list[str]:
    """All problems of one FMU (empty list: compliant)."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return [f"{fmu}: no such file"]
    problems = []
    for name in checks:
        found = CHECKS[name](fmu)
        progress(f"  {name:>9}: {'ok' if not found else f'{len(found)} problem(s)'}")
        problems += found
    return problems
