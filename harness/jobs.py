"""Running many simulations on the machine's cores, or on a Dask cluster, with one progress display.

A fit or a simulation is a *job*: a picklable function and its arguments, run in a pool: the
local process pool (``workers`` >= 2), this process (``workers`` = 1), or a **Dask distributed**
cluster when a scheduler address is given (``--scheduler tls://HOST:PORT`` on the command line,
which sets the environment variable ``SKI_FMU_SCHEDULER``; workers are started with the ordinary
``dask scheduler`` / ``dask worker`` commands on machines that have this package installed).
A Dask scheduler runs whatever code its clients send, so :func:`check_scheduler` judges the
address before any connection: ``tls://`` (Dask's TLS, configured in Dask's own configuration),
or a plain ``tcp://`` one on a loopback or private address, else refused unless ``--insecure``
(docs/cluster.md).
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

import ipaddress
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


INSECURE_VARIABLE = "SKI_FMU_SCHEDULER_INSECURE"      # "1": the command line's --insecure

# Where a plain (unencrypted, unauthenticated) scheduler may be: loopback and the private ranges
# (RFC 1918; IPv6 unique local fc00::/7). Not link-local (169.254/16, fe80::/10): on a cloud
# machine that "link" is the provider's network (169.254.169.254 is its metadata service). Not
# ipaddress's is_private either, which also counts the documentation ranges (192.0.2.0/24, ...).
PRIVATE_NETWORKS = tuple(ipaddress.ip_network(n) for n in (
    "127.0.0.0/8", "10.0.0.0/8", "172.16.0.0/12", "192.168.0.0/16", "::1/128", "fc00::/7"))
PLAIN_SCHEMES = ("tcp", "ws", "ucx")       # Dask's unencrypted transports: judged by the host
TLS_SCHEMES = ("tls", "wss")               # Dask's TLS transports: mutual authentication


class SchedulerRefused(ValueError):
    """A scheduler address refused before any connection (see :func:`check_scheduler`)."""


def split_address(address: str) -> tuple[str, str]:
    """``(scheme, host)`` of a Dask address, read as distributed.comm.addressing reads it
    (``parse_address``, ``parse_host_port``) but from the string alone: no import of distributed,
    no lookup. A bare ``HOST:PORT`` is ``tcp`` (Dask's default scheme); an IPv6 host is in
    brackets (``tcp://[::1]:8786``); the host is "" when none can be read."""
    scheme, sep, loc = address.rpartition("://")
    scheme = scheme.lower() if sep else "tcp"
    if loc.startswith("["):
        host, sep, tail = loc[1:].partition("]")
        return scheme, host if sep and (not tail or tail.startswith(":")) else ""
    host, sep, _ = loc.rpartition(":")
    if not sep:
        return scheme, loc
    return scheme, "" if ":" in host else host


def _not_private(host: str) -> str | None:
    """Why ``host`` cannot be trusted with a plain scheduler, or None if it is loopback/private."""
    if host.lower() == "localhost":     # /etc/hosts; "localhost." (a DNS name) is a host name
        return None
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        if not host:
            return "no host can be read in it"
        return f"{host} is a host name (loopback or private cannot be told without a lookup)"
    mapped = getattr(ip, "ipv4_mapped", None)
    if any((mapped or ip) in net for net in PRIVATE_NETWORKS):
        return None
    return f"{host} is not a loopback or private address"


def tls_security():
    """Dask's own TLS security objects (``distributed.security.Security``) for a ``tls://``
    scheduler, from Dask's configuration, which ``dask scheduler`` and ``dask worker`` read too:
    ``distributed.comm.tls.ca-file``, ``.client.cert`` and ``.client.key`` (a YAML file in
    ~/.config/dask, or $DASK_DISTRIBUTED__COMM__TLS__CA_FILE, ...__CLIENT__CERT,
    ...__CLIENT__KEY). Encryption is required on every connection of this client. Raises
    :class:`SchedulerRefused` if the CA or the client's certificate is not set or not a file."""
    from distributed.security import Security
    sec = Security(require_encryption=True)
    files = {"distributed.comm.tls.ca-file": sec.tls_ca_file,
             "distributed.comm.tls.client.cert": sec.tls_client_cert,
             "distributed.comm.tls.client.key": sec.tls_client_key}
    for key, value in files.items():
        if value is None and key.endswith(".key"):
            continue                   # the key may be in the certificate's file
        if not value or ("\n" not in value and not os.path.isfile(value)):   # "\n": a PEM itself
            env = "$DASK_" + key.upper().replace(".", "__").replace("-", "_")
            raise SchedulerRefused(
                f"a tls:// scheduler needs Dask's TLS configuration: {key} is "
                + (f"{value!r}, not a file" if value else
                   f"not set ({env} or a Dask config file: docs/cluster.md)"))
    return sec


def check_scheduler(address: str | None = None, insecure: bool | None = None) -> str | None:
    """The scheduler address to use (``address``, else $SKI_FMU_SCHEDULER, as
    :func:`scheduler_address`; None: the local pool), if it may be used: decided from the string
    alone, before any connection (no lookup, no socket). ``tls://`` (and ``wss://``) with Dask's
    TLS configuration (:func:`tls_security`); ``tcp://``, a bare ``HOST:PORT``, ``ws://`` and
    ``ucx://`` only on a loopback or private address (:data:`PRIVATE_NETWORKS`, or
    ``localhost``), since a Dask scheduler runs whatever code its clients send and these
    transports neither encrypt nor authenticate; ``inproc://`` (this process only); any other
    address only with ``insecure`` (default: $SKI_FMU_SCHEDULER_INSECURE is 1, as
    ``--insecure`` sets it). Raises :class:`SchedulerRefused`, one line: why, and what to do."""
    addr = scheduler_address(address)
    if addr is None:
        return None
    if insecure is None:
        insecure = os.environ.get(INSECURE_VARIABLE, "").strip() == "1"
    scheme, host = split_address(addr)
    if scheme in TLS_SCHEMES:
        tls_security()
        return addr
    if insecure or scheme == "inproc":
        return addr
    if scheme not in PLAIN_SCHEMES:
        raise SchedulerRefused(
            f"refused the Dask scheduler {addr}: {scheme}:// is not a transport this check can "
            "judge; use tls:// (docs/cluster.md) or tcp:// on a loopback or private address, or "
            "pass --insecure if you trust every machine that can reach it")
    why = _not_private(host)
    if why is not None:
        raise SchedulerRefused(
            f"refused the Dask scheduler {addr}: {why}, and a Dask scheduler runs any code its "
            f"clients send ({scheme}:// is unencrypted and unauthenticated); bind it to 127.0.0.1 "
            "or a private interface, use tls:// (docs/cluster.md), or pass --insecure if you "
            "trust every machine that can reach it")
    return addr


class DaskPool:
    """A Dask distributed cluster as a pool with the ``concurrent.futures`` interface (Dask's
    own ``Client.get_executor``), its workers single-threaded. ``workers``: the cluster's
    threads when connected. The address passes :func:`check_scheduler` (``insecure`` as there)
    before anything else; ``timeout``: seconds to connect (default: Dask's
    ``distributed.comm.timeouts.connect``, 30 s)."""

    def __init__(self, address: str, timeout: float | None = None, insecure: bool | None = None):
        check_scheduler(address, insecure)
        try:
            from distributed import Client
        except ImportError as exc:          # a dependency of the package; a clear line if absent
            raise RuntimeError("a Dask scheduler was given but dask[distributed] is not installed "
                               "(pip install 'dask[distributed]')") from exc
        try:
            security = tls_security() if split_address(address)[0] in TLS_SCHEMES else None
            self.client = Client(address, security=security, set_as_default=False,
                                 **({} if timeout is None else {"timeout": timeout}))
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
