"""Reaching a Dask cluster for a study: a new local one, or an existing scheduler that must answer
within a time limit (an address that does not is one StudyError line saying what answers there)."""
from __future__ import annotations

import os
import signal
import socket
import threading

from esoservo.study.spec import StudyError

CONNECT_TIMEOUT = 8.0            # s in all before a scheduler that does not answer is refused (the command: < 10 s)
PROBE_TIME = 2.0                 # s of it kept for saying what answers there instead (_what_answers)


def connect(scheduler=None, workers=None, timeout=None):
    """A dask.distributed Client: to `scheduler` (an address) or to a new LocalCluster of
    `workers` processes (default: one per core) with one thread each. Returns (client, cluster).
    A scheduler that does not answer within `timeout` s (default CONNECT_TIMEOUT), or an
    address Dask does not accept, is a StudyError naming the address and what answered."""
    import logging
    import time
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    deadline = time.monotonic() + timeout     # from here: importing distributed takes a while
    from distributed import Client, LocalCluster
    if scheduler:
        return _client_within(scheduler, timeout, deadline), None
    import dask
    n = workers or os.cpu_count() or 1
    # the workers' statistical profiler samples every thread's stack every 10 ms, which costs a
    # pure-Python stepping loop a good part of its time; nobody reads those profiles here
    # Ctrl-C is the client's alone: a terminal sends SIGINT to the whole process group, and a
    # worker process that gets it prints its tracebacks (~30 lines each) while the client stops
    # the cluster anyway. A worker process inherits an ignored SIGINT from the process that
    # spawns it (Python then installs no handler of its own), so SIGINT is ignored while the
    # cluster starts its workers (a Ctrl-C in those few seconds is lost), and `dask_setup` (a
    # worker preload) ignores it in a worker the nanny starts later (after one died).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    try:
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR,
                                   preload=[__name__])
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


def dask_setup(worker):
    """A worker preload (distributed calls it in each worker process that `connect` starts):
    SIGINT ignored there, as in the workers started with the cluster, and the worker's own
    log lines kept off the user's terminal. Why the logs: after a Ctrl-C the cluster closes its
    workers, then its scheduler; a worker still inside a run (one thread, a pure-Python loop)
    winds down after the scheduler has gone and logs "Failed to communicate with scheduler
    during heartbeat" with a ~30-line traceback. Nothing a worker could log is lost to the
    study: a run's failure comes back to the client with the task and is stored with its
    reason (status "lost" or the run's own), and our workers are the study's alone."""
    import logging
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _client_within(address, timeout, deadline):
    """Client(address) or a StudyError within `timeout` s: Dask's own timeout does not
    cover a server that accepts the connection and never speaks its protocol (an HTTP server
    waits for a request forever), so the attempt runs in a thread we stop waiting for; the
    last PROBE_TIME s of the budget go to asking what answers instead."""
    import time
    probe = min(PROBE_TIME, timeout / 2)
    from distributed import Client
    from distributed.comm import parse_address
    where = f"--scheduler {address}"
    try:
        scheme, _ = parse_address(address)
        from distributed.comm.registry import get_backend
        get_backend(scheme)
    except (ValueError, TypeError) as e:
        raise StudyError(f"{where}: not an address Dask accepts ({str(e).splitlines()[0]}); "
                         "give tcp://HOST:PORT (or tls://, ws://, wss://)") from None
    done = {}

    def attempt():
        try:
            done["client"] = Client(address, timeout=max(0.1, deadline - probe - time.monotonic()))
        except BaseException as e:   # reported by the caller's thread
            done["error"] = e

    thread = threading.Thread(target=attempt, name="esoservo-connect", daemon=True)
    thread.start()
    thread.join(max(0.0, deadline - probe - time.monotonic()))
    if "client" in done:
        return done["client"]
    error = done.get("error")
    if error is not None and not isinstance(error, (OSError, TimeoutError)):
        raise StudyError(f"{where}: not an address Dask accepts ({type(error).__name__}: "
                         f"{str(error).splitlines()[0] if str(error) else ''}); give tcp://HOST:PORT") from None
    raise StudyError(f"{where}: no Dask scheduler answered within {timeout:g} s "
                     f"({_what_answers(address, probe / 3)}); start one with `dask scheduler` and give "
                     "its tcp://HOST:PORT") from None


def _what_answers(address, wait=2.0):
    """A few words on what listens at a scheduler's address (after Dask failed to talk to it)."""
    from distributed.comm import parse_address, parse_host_port
    try:
        _, location = parse_address(address)
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        return "no host:port in the address"
    try:
        sock = socket.create_connection((host, port), timeout=wait)
    except socket.timeout:
        return f"nothing accepted a connection to {host}:{port}"
    except OSError as e:
        return f"{host}:{port}: {e.strerror or type(e).__name__}"
    with sock:
        try:   # a Dask scheduler speaks first (its handshake); an HTTP server waits for a request
            first = sock.recv(64)
            return (f"{host}:{port} accepted and sent {len(first)} bytes, but no Dask handshake"
                    if first else f"{host}:{port} accepted and closed the connection")
        except socket.timeout:
            pass
        try:
            sock.sendall(b"HEAD / HTTP/1.0\r\n\r\n")
            reply = sock.recv(200).split(b"\r\n")[0].decode("latin-1")
        except OSError:
            reply = ""
    if reply.startswith("HTTP/"):
        return f"an HTTP server answered at {host}:{port} ({reply.strip()}), not a Dask scheduler"
    return f"{host}:{port} accepted the connection but said nothing"
