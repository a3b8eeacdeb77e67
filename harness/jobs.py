"""Running many simulations on the machine's cores, or on a Dask cluster, with one progress display.

A fit or a simulation is a *job*: a picklable function and its arguments, run in a pool: the
local process pool (``workers`` >= 2), this process (``workers`` = 1), or a **Dask distributed**
cluster when a scheduler address is given (``--scheduler tcp://HOST:PORT`` on the command line,
which sets the environment variable ``SKI_FMU_SCHEDULER``; workers are started with the ordinary
``dask scheduler`` / ``dask worker`` commands on machines that have this package installed).
Every pool has the ``concurrent.futures`` interface (``submit``, ``map``, ``shutdown``):
:func:`make_pool` is the one place that chooses it. Simulations are deterministic, so the pool
changes where a job runs, never its numbers. A Dask worker that dies takes its running jobs with
it; the scheduler runs them again on the others (Dask's own retry), so a killed worker costs
time, not results.

Jobs report each simulation they finish through a :class:`Reporter` (a queue shared with the
pool: a multiprocessing queue locally, a Dask queue on a cluster), and :class:`JobRunner` shows
the count on stderr with tqdm while the jobs run.
"""
from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded(worker: bool = False):
    """One BLAS thread in this process: every pool worker is one of the cores already, and
    OpenBLAS's own threads (one per core, spinning after each call) only take CPU from the
    workers. numpy and scipy each bring an OpenBLAS; the one loaded later (scipy's, in a worker)
    reads its thread count from the environment when it loads, so a ``worker`` also sets the
    variables (unless the user did); the ones loaded already are limited through threadpoolctl.
    Measured, reproduce alone: 95-96 s (186-189 s of CPU) without, 90-92 s (177-180 s) with.
    Returns the limiter (``restore_original_limits()`` undoes it), or None."""
    if worker:
        for name in BLAS_THREAD_VARIABLES:
            os.environ.setdefault(name, "1")
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:               # optional at run time: a pool still works without it
        return None
    return threadpool_limits(1)


def _worker_init():
    single_threaded(worker=True)


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """The local process pool of the harness: ``workers`` processes, each single-threaded."""
    return ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)


SCHEDULER_VARIABLE = "SKI_FMU_SCHEDULER"


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The Dask scheduler to use: ``scheduler``, else $SKI_FMU_SCHEDULER, else None (local)."""
    addr = scheduler if scheduler is not None else os.environ.get(SCHEDULER_VARIABLE, "")
    return addr.strip() or None


class DaskPool:
    """A Dask distributed cluster as a pool with the ``concurrent.futures`` interface (Dask's
    own ``Client.get_executor``), its workers single-threaded. ``workers``: the cluster's
    threads when connected."""

    def __init__(self, address: str, timeout: float = 30.0):
        try:
            from distributed import Client
        except ImportError as exc:          # a dependency of the package; a clear line if absent
            raise RuntimeError("a Dask scheduler was given but dask[distributed] is not installed "
                               "(pip install 'dask[distributed]')") from exc
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except OSError as exc:
            raise RuntimeError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
        self.address = address
        from ._dask_plugin import SingleThreadedWorker
        self.client.register_plugin(SingleThreadedWorker(), name=SingleThreadedWorker.name)
        self._executor = self.client.get_executor(pure=False)

    @property
    def workers(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, *args, **kwargs):
        return self._executor.submit(fn, *args, **kwargs)

    def map(self, fn, *iterables, timeout=None):
        return self._executor.map(fn, *iterables, timeout=timeout)

    def queue(self):
        """A queue the jobs on the workers can put into and this process read."""
        from distributed import Queue
        return Queue(client=self.client)

    def shutdown(self, wait: bool = True, cancel_futures: bool = False, before_close=None):
        """Wait for the jobs (or cancel them), call ``before_close`` (the client still open: a
        progress queue's last message) and disconnect; the cluster itself keeps running."""
        try:
            self._executor.shutdown(wait=wait and not cancel_futures)
            if before_close is not None:
                before_close()
        finally:
            self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown(cancel_futures=exc[0] is not None)
        return False


def make_pool(workers: int | None = None, scheduler: str | None = None):
    """The pool of a harness command: a :class:`DaskPool` when a scheduler is given (argument or
    $SKI_FMU_SCHEDULER), else the local process pool of ``workers`` processes (default: one per
    core), or None for one worker (run in this process)."""
    addr = scheduler_address(scheduler)
    if addr is not None:
        return DaskPool(addr)
    workers = default_workers() if workers is None else max(1, int(workers))
    return worker_pool(workers) if workers > 1 else None


def pool_size(pool) -> int:
    """How many simulations ``pool`` runs at once: a DaskPool's threads, a process pool's
    workers; 1 for None (this process)."""
    if pool is None:
        return 1
    n = getattr(pool, "workers", None)
    if n is None:
        n = getattr(pool, "_max_workers", 1)     # concurrent.futures executors
    return max(1, int(n))


def default_workers() -> int:
    """One worker per core (this machine has 2), at most 4."""
    return max(1, min(4, os.cpu_count() or 1))


class Reporter:
    """Picklable callback ``report(n_sims, best)`` a job calls after each simulation; it forwards
    one tick (and the job's label and best figure) to the runner's display."""

    def __init__(self, queue, label: str):
        self.queue, self.label = queue, label

    def __call__(self, n_sims=None, best=None):
        if self.queue is not None:
            self.queue.put((self.label, best))


def _call(fn, args, kwargs):
    return fn(*args, **kwargs)


class JobRunner:
    """``with JobRunner(workers, total, desc) as jobs: fut = jobs.submit(fn, *a, label=..., **kw)``.

    ``fn`` receives a ``report`` keyword (a :class:`Reporter`) if ``wants_report``; every call of
    it advances the display by one simulation. ``total`` is the expected number of simulations
    (an estimate: the bar's total grows if it is exceeded)."""

    def __init__(self, workers: int | None = None, total: int = 0, desc: str = "simulations",
                 progress: bool | None = None, scheduler: str | None = None):
        self.scheduler = scheduler_address(scheduler)
        self.workers = default_workers() if workers is None else max(1, int(workers))
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.total, self.desc = total, desc
        self._pool = None
        self._queue = None
        self._bar = None
        self._thread = None
        self._manager = None
        self._limits = None
        self.done = 0

    def __enter__(self):
        if self.progress:
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, desc=self.desc, unit="sim", file=sys.stderr,
                             leave=False, dynamic_ncols=True)
        self._pool = make_pool(self.workers, self.scheduler or "")
        if self._pool is not None:
            if isinstance(self._pool, DaskPool):
                self._queue = self._pool.queue()
            else:
                import multiprocessing
                self._manager = multiprocessing.Manager()
                self._queue = self._manager.Queue()
            self._limits = single_threaded()
            self._thread = threading.Thread(target=self._drain, daemon=True)
            self._thread.start()
        return self

    def _tick(self, label, best):
        self.done += 1
        if self._bar is not None:
            if self.done > self._bar.total:
                self._bar.total = self.done
            text = label if best is None else f"{label}: best {best:.2f} m"
            self._bar.set_postfix_str(text, refresh=False)
            self._bar.update(1)

    def _stop_drain(self):
        self._queue.put(None)
        self._thread.join(timeout=5)

    def _drain(self):
        while True:
            item = self._queue.get()
            if item is None:
                return
            self._tick(*item)

    def reporter(self, label: str):
        if self._queue is not None:
            return Reporter(self._queue, label)
        return lambda n_sims=None, best=None: self._tick(label, best)

    def submit(self, fn, *args, label: str = "", wants_report: bool = True, **kwargs) -> Future:
        if wants_report:
            kwargs["report"] = self.reporter(label)
        if self._pool is not None:
            return self._pool.submit(_call, fn, args, kwargs)
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:       # noqa: BLE001 - handed to the caller via the future
            fut.set_exception(exc)
        return fut

    def __exit__(self, *exc):
        if self._pool is not None:
            if self._manager is None:          # a Dask pool: its queue closes with the client
                self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None,
                                    before_close=self._stop_drain)
            else:
                self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None)
                self._stop_drain()
                self._manager.shutdown()
            if self._limits is not None:
                self._limits.restore_original_limits()
        if self._bar is not None:
            self._bar.close()
        return False
