"""The harness's one executor (harness.jobs.make_pool): the local process pool by default, a Dask
distributed cluster when a scheduler is given. The cluster tests (tests/dask_checks.py: a
LocalCluster of 2 worker processes gives the process pool's numbers bit for bit, a worker killed
while the jobs run costs no result, the progress queue works through the cluster, an unreachable
scheduler is one clear error) run in a child pytest: a Dask client leaves threads in its process,
and this suite's later tests fork process pools, which a thread holding a lock at the fork can
deadlock."""
import subprocess
import sys
from pathlib import Path

import pytest

from harness.jobs import SCHEDULER_VARIABLE, scheduler_address


def test_the_scheduler_comes_from_the_argument_or_the_environment(monkeypatch):
    monkeypatch.delenv(SCHEDULER_VARIABLE, raising=False)
    assert scheduler_address() is None
    monkeypatch.setenv(SCHEDULER_VARIABLE, "tcp://10.0.0.1:8786")
    assert scheduler_address() == "tcp://10.0.0.1:8786"
    assert scheduler_address("") is None            # "" forces the local pool (a case job's own)
    assert scheduler_address("tcp://h:1") == "tcp://h:1"


@pytest.mark.slow
def test_the_dask_cluster_checks_pass_in_their_own_process():
    here = Path(__file__).parent
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(here / "dask_checks.py")], capture_output=True, text=True,
                          cwd=here.parent, timeout=900)
    tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-40:])
    assert proc.returncode == 0, tail
    n = (here / "dask_checks.py").read_text().count("\ndef test_")     # every check ran
    assert f"{n} passed" in proc.stdout and n >= 5, tail
