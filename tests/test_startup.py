"""Start-up: each command imports what it needs when it needs it (module graph facts, in fresh
interpreters), and the track plot drawn in the forked child (harness.forked) is the one drawn in
the parent, byte for byte."""
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]
# where harness.forked forks its child: Linux with a second usable CPU
FORKS = sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) > 1
# what parsing any command line must not load (the parser needs only argparse)
HEAVY = ("numpy", "matplotlib", "mujoco", "glfw", "dask", "distributed", "scipy", "fmpy", "numba")
# what a simulation never uses
NOT_SIMULATE = ("dask", "distributed", "scipy", "fmpy", "numba")
# a command line of every subcommand (parsed only, not run)
COMMAND_LINES = [["--help"], ["demo"], ["simulate", "WC"], ["reproduce"],
                 ["diagnose", "--run", "WC", "--track", "t.csv"], ["diagnose-benchmark"],
                 ["sweep", "WC"], ["build"], ["check", "a.fmu"], ["bench", "contact"],
                 ["synth", "WC", "--out", "s.csv"]]

LOADED_AFTER = """
import contextlib, io, json, sys
from harness import cli
found = {{}}
for argv in {argv!r}:
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            cli.build_parser().parse_args(argv)
        except SystemExit:
            pass
    found[" ".join(argv)] = sorted({{m.split(".")[0] for m in sys.modules}} & set({heavy!r}))
print(json.dumps(found))
"""


def fresh(code: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})


def test_parsing_any_command_line_loads_no_heavy_module():
    """``import harness.cli`` and parsing ``--help`` or any subcommand's arguments load neither
    numpy nor matplotlib, MuJoCo, Dask, SciPy, FMPy or numba."""
    proc = fresh(LOADED_AFTER.format(argv=COMMAND_LINES, heavy=HEAVY))
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert list(found) == [" ".join(a) for a in COMMAND_LINES]
    assert found == {k: [] for k in found}


def test_a_simulation_loads_no_cluster_fmi_or_numba_module_and_plots_in_the_child(tmp_path):
    """``simulate`` (cut short) through ``harness.cli.main``: its process loads no Dask,
    distributed, SciPy, FMPy or numba, nor GLFW (MUJOCO_GL=disable); where the child is forked
    not even matplotlib (the child draws the track plot), which is written all the same."""
    code = (f"import json, sys\nfrom harness import cli\n"
            f"rc = cli.main(['simulate', 'WC', '--stop-time', '0.05', '--quiet', "
            f"'--out', {str(tmp_path)!r}])\n"
            f"print(json.dumps([rc, sorted({{m.split('.')[0] for m in sys.modules}})]))")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={**env, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    rc, loaded = json.loads(proc.stdout.splitlines()[-1])
    assert rc == 0
    assert {"numpy", "mujoco", "ski_fmu"} <= set(loaded)
    assert set(loaded) & set(NOT_SIMULATE + ("glfw",)) == set()
    if FORKS:
        assert "matplotlib" not in loaded
    assert (tmp_path / "track_WC_hypoplastic.png").stat().st_size > 10_000


FORKED_PLOTS = """
import json, os, signal, sys
from pathlib import Path
from harness.forked import ForkedModule
child = ForkedModule("ski_fmu.plots")
child.start()                                  # as the CLI does: before numpy is imported
import numpy as np
from types import SimpleNamespace
a = np.linspace(0.0, np.pi / 2, 200)           # a quarter circle of 20 m radius run in 4 s
track = SimpleNamespace(law="hypoplastic", ref=20.0 * np.column_stack([1.0 - np.cos(a), np.sin(a)]),
                        run_time=4.0, track_length=10 * np.pi)
out = Path(sys.argv[1])
pid = child.pid
there = child.call("plot_track", [track], out / "child.png", title="a turn")
alive = child.pid == pid and "matplotlib" not in sys.modules   # drawn there
from ski_fmu.plots import plot_track
here = plot_track([track], out / "parent.png", title="a turn")
(out / "file").write_text("")
try:                                           # the child's exception, raised here
    child.call("plot_track", [track], out / "file" / "x.png")
    error = None
except OSError as exc:
    error = type(exc).__name__
os.kill(pid, signal.SIGKILL)                   # the child gone: the call is made here
again = child.call("plot_track", [track], out / "again.png", title="a turn")
after_kill = child.pid
child.close()
try:
    os.waitpid(pid, os.WNOHANG)
    reaped = False
except ChildProcessError:
    reaped = True
print(json.dumps({"pid": pid, "me": os.getpid(), "there": str(there), "alive": alive,
                  "error": error, "after_kill": after_kill, "reaped": reaped,
                  "files": [str(p) for p in (there, here, again)]}))
"""


@pytest.mark.skipif(not FORKS, reason="the child is forked on Linux with 2 CPUs or more only")
def test_the_forked_plot_is_the_parents_byte_for_byte_and_its_errors_are_raised_here(tmp_path):
    proc = subprocess.run([sys.executable, "-c", FORKED_PLOTS, str(tmp_path)], capture_output=True,
                          text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["pid"] not in (None, got["me"]) and got["alive"]
    assert got["there"] == str(tmp_path / "child.png")
    there, here, again = (Path(f).read_bytes() for f in got["files"])
    assert there == here == again and len(here) > 10_000
    assert got["error"] in ("FileExistsError", "NotADirectoryError")
    assert got["after_kill"] is None and got["reaped"]


def test_the_track_plot_of_a_result_equals_that_of_what_the_child_is_sent(tmp_path):
    """The CLI sends the child law, ref, run_time and track_length of the result: plot_track of
    the SimResult itself draws the same bytes."""
    from ski_fmu.engine import EngineConfig, simulate
    from ski_fmu.plots import plot_track

    res = simulate("WC", config=EngineConfig(settle_time=0.05), stop_time=0.3, progress=False)
    sent = pickle.loads(pickle.dumps(SimpleNamespace(law=res.law, ref=res.ref, run_time=res.run_time,
                                                     track_length=res.track_length)))
    a = plot_track([res], tmp_path / "res.png", title="WC")
    b = plot_track([sent], tmp_path / "sent.png", title="WC")
    assert a.read_bytes() == b.read_bytes()
