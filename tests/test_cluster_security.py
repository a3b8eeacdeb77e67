"""The cluster's security (harness.jobs.check_scheduler, docs/cluster.md). A Dask scheduler runs
whatever code its clients send, so an address is judged from its string alone, before any
connection: ``tls://`` with Dask's own TLS configuration, ``tcp://`` only on a loopback or
private address, anything else refused unless ``--insecure``.

Nothing here sends a packet beyond loopback: the refused addresses are documentation ones
(192.0.2.0/24, 198.51.100.0/24, 2001:db8::/32, ``scheduler.example``), checked with every socket
connection and name lookup of this process made to fail the test; the command-line runs that name
them run inside a fresh network namespace (``unshare -n``: only a loopback, and that one down),
where nothing can leave even if the check were broken. The TLS cluster (a scheduler and a worker
started with the ``dask`` commands of docs/cluster.md, certificates made by its ``openssl``
commands) listens on 127.0.0.1 only, and every Dask client runs in a child process (a client
leaves threads behind, and later tests of this suite fork process pools: see tests/test_jobs.py).
"""
import csv
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.jobs import (INSECURE_VARIABLE, SCHEDULER_VARIABLE, DaskPool, JobRunner,
                          SchedulerRefused, check_scheduler, make_pool, split_address, tls_security)

ROOT = Path(__file__).resolve().parent.parent
CLI = ["-m", "harness.cli"]                      # the ski-fmu command, as tests/test_cli.py runs it
TLS_ENV = {"ca": "DASK_DISTRIBUTED__COMM__TLS__CA_FILE",
           "cert": "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT",
           "key": "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY"}
CONNECT_TIMEOUT = "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT"

PUBLIC = {                   # address -> the reason it is refused for
    "tcp://192.0.2.1:8786": "192.0.2.1 is not a loopback or private address",
    "198.51.100.7:8786": "198.51.100.7 is not a loopback or private address",   # bare: tcp
    "tcp://[2001:db8::1]:8786": "2001:db8::1 is not a loopback or private address",
    "tcp://[::ffff:192.0.2.1]:8786": "::ffff:192.0.2.1 is not a loopback or private address",
    "tcp://scheduler.example:8786": "scheduler.example is a host name",
    "scheduler.example:8786": "scheduler.example is a host name",
    "ws://203.0.113.9:8786": "203.0.113.9 is not a loopback or private address",
    "tcp://172.32.0.1:8786": "172.32.0.1 is not a loopback or private address",  # past 172.16/12
    "tcp://0.0.0.0:8786": "0.0.0.0 is not a loopback or private address",
    "tcp://127.1:8786": "127.1 is a host name",          # only dotted quads are read as addresses
    "udp://127.0.0.1:8786": "udp:// is not a transport this check can judge",
    # link-local: on a cloud machine the provider's network (169.254.169.254: its metadata service)
    "tcp://169.254.10.20:8786": "169.254.10.20 is not a loopback or private address",
    "tcp://[fe80::1%eth0]:8786": "fe80::1%eth0 is not a loopback or private address",
    "tcp://localhost.:8786": "localhost. is a host name",    # a DNS name, not /etc/hosts' localhost
}
PRIVATE = ["tcp://127.0.0.1:8786", "127.0.0.1:8786", "tcp://127.8.9.10:8786", "tcp://localhost:8786",
           "localhost:8786", "tcp://[::1]:8786", "tcp://10.1.2.3:8786", "tcp://172.16.0.1:8786",
           "tcp://172.31.255.254:8786", "tcp://192.168.1.20:8786", "tcp://[fd12:3456::1]:8786",
           "tcp://[::ffff:10.0.0.1]:8786",
           "ws://127.0.0.1:8786", "ucx://10.0.0.7:8786", "inproc://192.0.2.1/1/1"]


@pytest.fixture
def no_network(monkeypatch):
    """Every socket connection and name lookup of this process fails the test."""
    def tried(*args, **kwargs):
        raise AssertionError(f"a connection or lookup was tried: {args}")
    for name in ("connect", "connect_ex"):
        monkeypatch.setattr(socket.socket, name, tried)
    for name in ("create_connection", "getaddrinfo", "gethostbyname"):
        monkeypatch.setattr(socket, name, tried)
    monkeypatch.delenv(SCHEDULER_VARIABLE, raising=False)
    monkeypatch.delenv(INSECURE_VARIABLE, raising=False)
    with pytest.raises(AssertionError, match="was tried"):       # the guard itself works
        socket.create_connection(("127.0.0.1", 9))


def _refused(call, address, reason):
    t0 = time.perf_counter()
    with pytest.raises(SchedulerRefused) as err:
        call()
    elapsed = time.perf_counter() - t0
    msg = str(err.value)
    assert msg.startswith(f"refused the Dask scheduler {address}: {reason}"), msg
    assert "\n" not in msg and "--insecure" in msg and "tls://" in msg, msg
    if "transport" not in reason:
        assert "127.0.0.1 or a private interface" in msg and "runs any code" in msg, msg
    assert elapsed < 1.0, f"{elapsed:.2f} s"


@pytest.mark.parametrize("address", PUBLIC)
def test_a_public_plain_address_is_refused_at_once_before_any_connection(address, no_network,
                                                                         monkeypatch):
    """Whichever way the address comes (the argument of the check, of a DaskPool or a pool, or
    $SKI_FMU_SCHEDULER for make_pool and reproduce's JobRunner): refused within 1 s, with the
    reason and what to do, and no socket, no lookup."""
    reason = PUBLIC[address]
    _refused(lambda: check_scheduler(address), address, reason)
    _refused(lambda: DaskPool(address), address, reason)
    _refused(lambda: make_pool(scheduler=address), address, reason)
    monkeypatch.setenv(SCHEDULER_VARIABLE, address)
    _refused(lambda: make_pool(), address, reason)

    def runner():
        with JobRunner(total=1, progress=False):
            pass
    _refused(runner, address, reason)


@pytest.mark.parametrize("address", PUBLIC)
def test_insecure_accepts_them(address, no_network, monkeypatch):
    assert check_scheduler(address, insecure=True) == address
    monkeypatch.setenv(INSECURE_VARIABLE, "1")           # what --insecure sets
    assert check_scheduler(address) == address
    for value in ("0", "false", "no", "yes"):            # only "1" switches the check off
        monkeypatch.setenv(INSECURE_VARIABLE, value)
        with pytest.raises(SchedulerRefused):
            check_scheduler(address)


@pytest.mark.parametrize("address", PRIVATE)
def test_loopback_and_private_addresses_pass(address, no_network):
    assert check_scheduler(address) == address
    assert check_scheduler(f"  {address} ") == address          # as scheduler_address strips it
    assert check_scheduler("") is None                            # "": the local pool


def test_the_address_is_read_as_dask_reads_it():
    """split_address reads the scheme and host from the string as distributed.comm.addressing
    does (without importing it): the host judged is the host Dask would connect to."""
    from distributed.comm.addressing import parse_address, parse_host_port
    for address in [*PUBLIC, *PRIVATE[:-1], "tcp://h:1", "tls://[::1]:8786", "tcp://a://b:1",
                    "TCP://127.0.0.1:1"]:
        scheme, loc = parse_address(address)
        assert split_address(address) == (scheme.lower(), parse_host_port(loc, 8786)[0]), address
    assert split_address("tcp://::1:8786") == ("tcp", "")         # Dask refuses it too
    assert split_address("tcp://[::1]x") == ("tcp", "")


def _tls_config(ca=None, cert=None, key=None):
    import dask
    return dask.config.set({"distributed.comm.tls.ca-file": ca,
                            "distributed.comm.tls.client.cert": cert,
                            "distributed.comm.tls.client.key": key})


def test_tls_is_accepted_anywhere_with_dasks_tls_configuration(tmp_path, no_network):
    """tls:// is mutually authenticated and encrypted: any host, once Dask's configuration names
    the CA and the client's certificate (and key) files; without them, refused with the keys to
    set. The security object requires encryption on every connection."""
    files = {k: tmp_path / f"{k}.pem" for k in ("ca", "cert", "key")}
    for f in files.values():
        f.write_text("-")
    with _tls_config():
        with pytest.raises(SchedulerRefused, match=r"distributed\.comm\.tls\.ca-file is not set "
                                                   r"\(\$DASK_DISTRIBUTED__COMM__TLS__CA_FILE"):
            check_scheduler("tls://127.0.0.1:8786")
    with _tls_config(ca=str(files["ca"])):
        with pytest.raises(SchedulerRefused, match=r"client\.cert is not set \(\$DASK_DISTRIBUTED"
                                                   r"__COMM__TLS__CLIENT__CERT"):
            check_scheduler("tls://127.0.0.1:8786")
    with _tls_config(ca=str(files["ca"]), cert=str(tmp_path / "absent.pem")):
        with pytest.raises(SchedulerRefused, match="absent.pem', not a file"):
            check_scheduler("tls://127.0.0.1:8786")
    with _tls_config(ca=str(files["ca"]), cert=str(files["cert"])):      # key in the cert's file
        assert check_scheduler("tls://192.0.2.1:8786") == "tls://192.0.2.1:8786"
    with _tls_config(*(str(f) for f in files.values())):
        for address in ("tls://192.0.2.1:8786", "tls://[2001:db8::1]:8786",
                        "tls://scheduler.example:8786", "wss://scheduler.example:8786"):
            assert check_scheduler(address) == address
        sec = tls_security()
        assert sec.require_encryption is True
        assert (sec.tls_ca_file, sec.tls_client_cert, sec.tls_client_key) == \
            tuple(str(f) for f in files.values())


# --- the command line, in a fresh network namespace ------------------------------------------

def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SKI_FMU_", "DASK_"))}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def netns():
    """The command prefix of a fresh network namespace (``unshare -n``; as an unprivileged user
    ``unshare -rn``), or a skip."""
    why = "unshare not found"
    for prefix in (["unshare", "-n"], ["unshare", "-rn"]):
        try:
            proc = subprocess.run(prefix + ["true"], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired) as exc:
            why = str(exc)
            continue
        if proc.returncode == 0:
            return prefix
        why = proc.stderr.strip()
    pytest.skip(f"a network namespace cannot be made here (unshare -n: {why})")


def _sweep(args, out, env, prefix=(), timeout=600):
    return subprocess.run([*prefix, sys.executable, *CLI, "sweep", "XT", *args, "--out", str(out),
                           "--quiet"], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=timeout)


def test_the_command_refuses_a_public_scheduler_in_one_line(netns, tmp_path):
    """``ski-fmu sweep --scheduler tcp://192.0.2.1:8786`` and the same address given by
    $SKI_FMU_SCHEDULER: the command's one-line error, exit status 2, before any work (no output
    folder)."""
    runs = [(["--scheduler", "tcp://192.0.2.1:8786"], {}),
            ([], {SCHEDULER_VARIABLE: "tcp://[2001:db8::1]:8786"})]
    procs = [subprocess.Popen([*netns, sys.executable, *CLI, "sweep", "XT", "--param", "mu=0.07",
                               *args, "--out", str(tmp_path / f"out{i}"), "--quiet"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                              env=_clean_env(**extra))
             for i, (args, extra) in enumerate(runs)]          # side by side: about 3 s
    for i, ((args, extra), proc) in enumerate(zip(runs, procs)):
        _, err = proc.communicate(timeout=120)
        address = args[1] if args else extra[SCHEDULER_VARIABLE]
        assert proc.returncode == 2, err
        assert err.startswith(f"ski-fmu sweep: error: refused the Dask scheduler {address}: "), err
        assert "is not a loopback or private address" in err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert not (tmp_path / f"out{i}").exists()


@pytest.mark.slow
def test_insecure_is_honoured_it_tries_and_cannot_reach(netns, tmp_path):
    """With ``--insecure`` the documentation address is really tried: in the namespace there is no
    route, so the connection fails (Dask retries for its connect timeout, 1 s here) and the error
    is the unreachable scheduler's, not the refusal."""
    proc = _sweep(["--param", "mu=0.07", "--scheduler", "tcp://192.0.2.1:8786", "--insecure"],
                  tmp_path / "out", _clean_env(**{CONNECT_TIMEOUT: "1s"}), netns, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("ski-fmu sweep: error: cannot reach the Dask scheduler at "
                                  "tcp://192.0.2.1:8786"), proc.stderr
    assert "refused" not in proc.stderr


# --- a TLS cluster on 127.0.0.1 ---------------------------------------------------------------

def _openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=120)


def _make_ca(folder: Path, name: str) -> Path:
    """The commands of docs/cluster.md: a CA, and a certificate signed by it for each role."""
    folder.mkdir(parents=True)
    _openssl("req", "-x509", "-newkey", "rsa:3072", "-nodes", "-days", "365",
             "-subj", f"/CN={name}", "-keyout", "ca.key", "-out", "ca.pem", cwd=folder)
    for role in ("scheduler", "worker", "client"):
        _openssl("req", "-newkey", "rsa:3072", "-nodes", "-subj", f"/CN=ski-fmu {role}",
                 "-keyout", f"{role}.key", "-out", f"{role}.csr", cwd=folder)
        _openssl("x509", "-req", "-in", f"{role}.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
                 "-CAcreateserial", "-days", "365", "-out", f"{role}.pem", cwd=folder)
    return folder


def _wait_for(predicate, what, logs, timeout=120):
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            tails = "\n".join(f"--- {p.name}\n" + p.read_text()[-3000:] for p in logs if p.exists())
            raise AssertionError(f"{what} did not happen in {timeout} s\n{tails}")
        time.sleep(0.3)


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """A Dask scheduler and one single-threaded worker, TLS on 127.0.0.1, started as
    docs/cluster.md starts them (the ``dask`` command: ``python -m dask``)."""
    if shutil.which("openssl") is None:
        pytest.skip("the openssl command is not installed")
    base = tmp_path_factory.mktemp("tls")
    tls, other = _make_ca(base / "tls", "ski-fmu cluster CA"), _make_ca(base / "other", "other CA")
    env = _clean_env()
    sched_file, logs = base / "scheduler.json", [base / "scheduler.log", base / "worker.log"]

    def flags(role):
        return ["--tls-ca-file", str(tls / "ca.pem"), "--tls-cert", str(tls / f"{role}.pem"),
                "--tls-key", str(tls / f"{role}.key")]
    procs = []
    try:
        with open(logs[0], "w") as log:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                 "--dashboard-address", "127.0.0.1:0", "--protocol", "tls", *flags("scheduler"),
                 "--scheduler-file", str(sched_file)], stdout=log, stderr=log, cwd=base, env=env))
        _wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0,
                  "the scheduler's start", logs)
        time.sleep(0.5)                                  # the file written whole
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:"), address
        with open(logs[1], "w") as log:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--host", "127.0.0.1",
                 "--dashboard-address", "127.0.0.1:0", "--nworkers", "1", "--nthreads", "1",
                 *flags("worker")], stdout=log, stderr=log, cwd=base, env=env))
        _wait_for(lambda: "Registered to" in logs[1].read_text(), "the worker's registration", logs)
        yield {"address": address, "tls": tls, "other": other, "logs": logs}
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=30)


def _client_env(ca, cert, key, **extra):
    return _clean_env(**{TLS_ENV["ca"]: str(ca), TLS_ENV["cert"]: str(cert),
                         TLS_ENV["key"]: str(key)}, **extra)


SWEEP = ["--param", "mu=0.05:0.09:2"]                    # XT, 2 points


@pytest.mark.slow
def test_a_tls_cluster_gives_the_local_pools_numbers(tls_cluster, tmp_path):
    """``ski-fmu sweep --scheduler tls://127.0.0.1:PORT``, the client configured by Dask's
    variables: the sweep runs on the TLS cluster, and its sweep.csv is byte for byte that of the
    local process pool (the simulations are deterministic)."""
    tls = tls_cluster["tls"]
    remote = _sweep([*SWEEP, "--scheduler", tls_cluster["address"]], tmp_path / "tls",
                    _client_env(tls / "ca.pem", tls / "client.pem", tls / "client.key"))
    assert remote.returncode == 0, remote.stderr + remote.stdout
    local = _sweep([*SWEEP, "--workers", "2"], tmp_path / "local", _clean_env())
    assert local.returncode == 0, local.stderr
    got = (tmp_path / "tls" / "sweep.csv").read_bytes()
    assert got == (tmp_path / "local" / "sweep.csv").read_bytes()
    with open(tmp_path / "tls" / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and len({r["run_time_s"] for r in rows}) == 2   # two different runs
    assert all(float(r["run_time_s"]) > 0 for r in rows)


@pytest.mark.slow
def test_a_tls_scheduler_admits_no_client_it_cannot_authenticate(tls_cluster, tmp_path):
    """Against the TLS scheduler, each of these fails (connect timeout 3 s): plain tcp:// to its
    port; a client that trusts another CA (it cannot trust the scheduler); a client that trusts
    the cluster's CA but shows a certificate of another CA (the scheduler cannot trust it); and a
    client with no TLS configuration at all is refused before it tries."""
    tls, other, address = tls_cluster["tls"], tls_cluster["other"], tls_cluster["address"]
    port = address.rsplit(":", 1)[1]
    timeout = {CONNECT_TIMEOUT: "3s"}
    cases = {
        "plain tcp": (f"tcp://127.0.0.1:{port}", _clean_env(**timeout)),
        "another CA": (address, _client_env(other / "ca.pem", other / "client.pem",
                                            other / "client.key", **timeout)),
        "a foreign certificate": (address, _client_env(tls / "ca.pem", other / "client.pem",
                                                       other / "client.key", **timeout)),
        "no TLS configuration": (address, _clean_env(**timeout, **{k: "" for k in TLS_ENV.values()})),
    }
    procs = {name: subprocess.Popen(
        [sys.executable, *CLI, "sweep", "XT", "--param", "mu=0.07", "--scheduler", addr,
         "--out", str(tmp_path / name.replace(" ", "_")), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
        for name, (addr, env) in cases.items()}
    results = {name: (p.wait(timeout=300), p.stderr.read()) for name, p in procs.items()}
    for p in procs.values():
        p.stdout.close()
        p.stderr.close()
    for name, (rc, err) in results.items():
        assert rc == 2, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        expected = ("a tls:// scheduler needs Dask's TLS configuration" if name.startswith("no ")
                    else f"cannot reach the Dask scheduler at {cases[name][0]}")
        assert err.startswith(f"ski-fmu sweep: error: {expected}"), (name, err)
