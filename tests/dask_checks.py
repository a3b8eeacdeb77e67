"""Run by tests/test_jobs.py in a child process (so that the Dask threads never live in the
process whose later tests fork process pools). The harness's one executor
(harness.jobs.make_pool): the local process pool by default, a Dask distributed cluster when a
scheduler is given. Tested with a LocalCluster of 2 worker processes:
the same numbers as the process pool (the simulations are deterministic, so bit for bit), a worker
killed while the jobs run costs no result, the progress queue works through the cluster, and a
scheduler that cannot be reached is one clear error."""
import logging
import os
import time

import numpy as np
import pytest

from harness.fit import FIT_CONFIG, Case, simulate_case
from harness.jobs import SCHEDULER_VARIABLE, DaskPool, JobRunner, make_pool

# XT at the fit settings, four snows, the first 3 s of the run (under a second each): the checks
# compare numbers bit for bit and count results, which no longer run would tell more of
CASES = [Case("XT", "hypoplastic", H, p, config=FIT_CONFIG, on_divergence="stop", stop_time=3.0)
         for H, p in ((0.6e9, 170e3), (0.8e9, 170e3), (0.6e9, 220e3), (1.0e9, 200e3))]


def _summary(res):
    return res.ref.copy(), float(res.run_time)


def _track(case):
    return _summary(simulate_case(case))


def _slow_track(case, report=None):
    out = _track(case)
    if report is not None:
        report()
    return out


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as c:
        yield c


@pytest.fixture(scope="module")
def local_results():
    """The local process pool's results. Its workers are *spawned*, not forked: this process may
    already run the LocalCluster's threads, and a fork of a process with threads can deadlock
    (a child inherits a held lock; seen once in a CI run: the fork hung)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_track, CASES))


def _same(a, b):
    return all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a, b))


def test_a_dask_cluster_gives_the_process_pools_numbers(local_results, cluster):
    with make_pool(scheduler=cluster.scheduler_address) as pool:
        assert isinstance(pool, DaskPool) and pool.workers == 2
        remote = list(pool.map(_track, CASES))
    assert _same(remote, local_results)
    # and the four snows really differ (the comparison is not of one track four times): their
    # positions 3 s into the run are 4 different arrays
    assert len({r[0].tobytes() for r in remote}) == 4


def test_a_worker_killed_while_the_jobs_run_costs_no_result(local_results, cluster):
    """One worker process is killed (os._exit, as a crash) after the first result: Dask runs its
    jobs again on the other worker or on the nanny's restarted one; every result arrives and is
    the process pool's, bit for bit."""
    with make_pool(scheduler=cluster.scheduler_address) as pool:
        futs = [pool.submit(_track, c) for c in CASES * 2]
        futs[0].result(timeout=120)
        victim = sorted(pool.client.scheduler_info()["workers"])[0]
        try:
            pool.client.run(os._exit, 1, workers=[victim])
        except Exception:       # noqa: BLE001 - the killed worker cannot answer the run call
            pass
        results = [f.result(timeout=300) for f in futs]
    assert _same(results[:4], local_results) and _same(results[4:], local_results)
    deadline = time.time() + 60          # the nanny restarts the worker: the cluster is whole again
    while len(cluster.scheduler_info["workers"]) < 2 and time.time() < deadline:
        time.sleep(0.5)
    assert len(cluster.scheduler_info["workers"]) == 2
    assert victim not in cluster.scheduler_info["workers"]     # it was killed, not spared


def test_the_job_runner_counts_simulations_through_the_cluster(local_results, cluster, monkeypatch):
    """reproduce's JobRunner with $SKI_FMU_SCHEDULER set: the jobs run on the cluster and each
    one's report reaches the runner's count through a Dask queue."""
    monkeypatch.setenv(SCHEDULER_VARIABLE, cluster.scheduler_address)
    with JobRunner(total=4, progress=False) as jobs:
        futs = [jobs.submit(_slow_track, c, label=f"case {i}") for i, c in enumerate(CASES)]
        results = [f.result(timeout=300) for f in futs]
        deadline = time.time() + 30
        while jobs.done < 4 and time.time() < deadline:
            time.sleep(0.1)
    assert jobs.done == 4
    assert _same(results, local_results)


def test_an_unreachable_scheduler_is_one_clear_error():
    with pytest.raises(RuntimeError, match="cannot reach the Dask scheduler"):
        DaskPool("tcp://127.0.0.1:9", timeout=2)


SWEEP = ["sledge_mass_kg=70:90:2", "mu=0.05:0.09:2"]      # XT, 4 points


def test_a_sweep_with_a_worker_killed_in_the_middle_finishes_with_every_point(cluster, tmp_path):
    """``ski-fmu sweep --scheduler``: one of the 2 workers killed (os._exit) once the first point is
    stored; the sweep finishes with all 4 points, and its sweep.csv is byte for byte that of the
    same sweep run in this process (the simulations are deterministic; no fork here: this process
    runs the cluster's threads)."""
    from distributed import Client
    from harness.sweep import run_sweep
    ref = run_sweep("XT", SWEEP, out=tmp_path / "local", workers=1, progress=False, figures=False)
    killed = []

    def kill_one(done, total):
        if done == 1 and not killed:
            with Client(cluster.scheduler_address, timeout=30) as c:
                victim = sorted(c.scheduler_info()["workers"])[0]
                try:
                    c.run(os._exit, 1, workers=[victim])
                except Exception:   # noqa: BLE001 - the killed worker cannot answer the run call
                    pass
            killed.append(victim)
    doc = run_sweep("XT", SWEEP, out=tmp_path / "dask", scheduler=cluster.scheduler_address,
                    progress=False, figures=False, on_point=kill_one)
    assert killed and ref["computed"] == 4 and len(list((tmp_path / "dask" / "points").glob("*.json"))) == 4
    with Client(cluster.scheduler_address, timeout=30) as c:
        assert killed[0] not in c.scheduler_info()["workers"]        # it was killed, not spared
    assert (tmp_path / "dask" / "sweep.csv").read_bytes() == (tmp_path / "local" / "sweep.csv").read_bytes()
    assert len({r["run_time_s"] for r in doc["rows"]}) == 4
