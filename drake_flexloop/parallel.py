"""The package's one parallel mechanism: Dask (``dask.distributed``), embedded or on a cluster.

:func:`dask_session` opens a client on an embedded ``LocalCluster`` (worker
processes, one thread each: pydrake and numba run one point per process)
or on an existing cluster given by its scheduler's address, and closes
what it opened. :func:`map_unordered` runs a function on a list of
arguments there and yields each result as it finishes; a task whose worker
dies (or that raises) is retried (``retries``). The sweeps
(:mod:`drake_flexloop.sweeps.runner`) and the rig-realism study
(:mod:`drake_flexloop.analysis.rig_realism`) and the tracking study
(:mod:`drake_flexloop.experiments.tracking`) run on it, the two studies through :func:`run_jobs`, which
adds the results in order and the progress with its estimate of the time left.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ["SchedulerError", "SCHEDULER_WAIT_S", "SCHEDULER_ANSWER_S", "dask_session", "map_unordered", "JobProgress", "run_jobs"]


def _local_cluster(LocalCluster, n: int):
    """A LocalCluster of n worker processes that ignore SIGINT: a Ctrl-C reaches every process of the
    terminal's group, and only this one should answer it (by closing the cluster), not each worker with a
    traceback. The workers inherit the ignored signal from this process while they start; it is restored
    here afterwards (a Ctrl-C in those 1 to 2 s is lost).

    Their logs, and the scheduler's, show CRITICAL records only: Dask's own shutdown can race a worker's
    heartbeat against the closing scheduler, which that worker logs at ERROR with a traceback, on a
    Ctrl-C and on a normal close alike, and which this process cannot quiet once the worker runs. Nothing
    is lost by it: a task's error, or a worker's death, reaches the caller as the task's exception."""
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                            silence_logs=logging.CRITICAL)
    finally:
        if main:
            signal.signal(signal.SIGINT, old)


class SchedulerError(ValueError):
    """A scheduler address that cannot be used: malformed, not answering, or with no worker joining."""


#: How long a scheduler given by address has to have a worker (s).
SCHEDULER_WAIT_S = 30.0
#: How long the service at a scheduler's address has to answer as a Dask scheduler does (s): it speaks first,
#: Dask's handshake, as soon as a connection is accepted.
SCHEDULER_ANSWER_S = 10.0
#: Longest first message read from the service at a scheduler's address (bytes); Dask's handshake is ~60.
_HANDSHAKE_MAX = 1 << 16


def _probe_scheduler(scheduler: str, timeout: float = None) -> None:
    """SchedulerError unless the service at the TCP address ``scheduler`` answers within ``timeout`` (default
    :data:`SCHEDULER_ANSWER_S`) with Dask's handshake: a closed port, a host that does not answer, a service
    that says nothing (an HTTP server waits for a request) or something else are refused here, each in one
    line, before Dask's client would wait or misread the answer. Addresses of other protocols than tcp are
    left to the client."""
    import socket
    import struct

    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    timeout = SCHEDULER_ANSWER_S if timeout is None else timeout
    try:
        protocol, loc = parse_address(scheduler)
        if protocol != "tcp":
            return
        host, port = parse_host_port(loc)
        if not 0 < int(port) < 65536:
            raise ValueError(f"port {port} is not in 1 to 65535")
    except (ValueError, TypeError) as err:
        raise SchedulerError(f"--scheduler {scheduler}: not an address ({' '.join(str(err).split())}); valid: the "
                             "address a running 'dask scheduler' prints, tcp://host:port") from None
    what = f"--scheduler {scheduler}"
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except ConnectionRefusedError:
        raise SchedulerError(f"{what}: nothing listens there (connection refused); start a scheduler with "
                             "'dask scheduler' and give the address it prints") from None
    except TimeoutError:
        raise SchedulerError(f"{what}: no answer in {timeout:g} s; valid: the address of a running Dask "
                             "scheduler, tcp://host:port") from None
    except OSError as err:
        raise SchedulerError(f"{what}: cannot connect ({err.strerror or err}); valid: the address of a running "
                             "Dask scheduler, tcp://host:port") from None
    data = b""
    try:
        with sock:
            while True:
                if len(data) >= 8:
                    (size,) = struct.unpack("<Q", data[:8])
                    if size > _HANDSHAKE_MAX or len(data) >= 8 + size:
                        break
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                sock.settimeout(left)
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
    except TimeoutError:
        said = f" (it sent {len(data)} bytes)" if data else ""
        raise SchedulerError(f"{what}: the service there gave no Dask handshake in {timeout:g} s{said}, so it is "
                             "not a Dask scheduler; valid: the address a running 'dask scheduler' prints") from None
    except OSError as err:
        raise SchedulerError(f"{what}: the connection failed ({err.strerror or err}) before a Dask handshake; "
                             "valid: the address of a running Dask scheduler") from None
    if b"pickle-protocol" not in data[:8 + _HANDSHAKE_MAX]:
        raise SchedulerError(f"{what}: the service there is not a Dask scheduler (it answered {data[:24]!r}"
                             f"{'...' if len(data) > 24 else ''}); valid: the address a running 'dask scheduler' "
                             "prints")


def _remote_client(scheduler: str):
    from distributed import Client

    _probe_scheduler(scheduler)
    try:
        client = Client(scheduler, timeout=f"{SCHEDULER_ANSWER_S:g}s")
    except (OSError, ValueError, TypeError) as err:  # TimeoutError is an OSError
        raise SchedulerError(f"--scheduler {scheduler}: {' '.join(str(err).split()) or type(err).__name__}; "
                             "valid: the address a running 'dask scheduler' prints, tcp://host:port") from None
    try:
        client.wait_for_workers(1, timeout=SCHEDULER_WAIT_S)
    except (OSError, TimeoutError):
        client.close()
        raise SchedulerError(f"--scheduler {scheduler}: no worker joined in {SCHEDULER_WAIT_S:g} s; start one with "
                             f"'dask worker {scheduler}'") from None
    return client


@contextmanager
def dask_session(scheduler: str | None = None, workers: int | None = None, client=None):
    """A ``(client, n_workers)`` pair for the block: ``client`` as given, else a client of the scheduler at
    ``scheduler`` (``tcp://host:port``; SchedulerError if it does not answer or has no worker within
    :data:`SCHEDULER_WAIT_S`), else of an embedded LocalCluster of ``workers`` processes (default: one per
    core). What the block opened is closed after it, also on an error or Ctrl-C."""
    if client is not None:
        yield client, max(1, len(client.scheduler_info().get("workers", {})))
        return
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if scheduler:
            client = _remote_client(scheduler)
            n = max(1, len(client.scheduler_info().get("workers", {})))
        else:
            n = workers or os.cpu_count() or 1
            cluster = _local_cluster(LocalCluster, n)
            client = Client(cluster)
        yield client, n
    except BaseException:
        # an error or Ctrl-C here: the tasks in flight are dropped on purpose, so the scheduler's complaints
        # about them (keys it can no longer gather) are noise over the one line the caller prints
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        raise
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def map_unordered(fn, args_list, *, workers: int | None = None, scheduler: str | None = None, client=None,
                  retries: int = 2):
    """Yield ``(i, fn(*args_list[i]))`` for every i, in the order they finish, computed on Dask
    (:func:`dask_session`). A task that fails, because its worker dies or because it raises, is run again up
    to ``retries`` times; then its error re-raises here."""
    from distributed import as_completed

    with dask_session(scheduler, workers, client) as (c, _):
        futures = {c.submit(fn, *args, retries=retries, pure=False): i for i, args in enumerate(args_list)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


@dataclass(frozen=True)
class JobProgress:
    """What :func:`run_jobs` reports after each job: the count, the wall time (s), an estimate of the time left
    (s) and the job's result.

    ``remaining_s`` is the elapsed time scaled by the cost of the jobs not yet done over that of the jobs done
    (the ``costs`` of :func:`run_jobs`), 0 at the end.
    """

    done: int
    total: int
    elapsed_s: float
    remaining_s: float
    result: Any


def run_jobs(fn, tasks, *, workers: int = 1, costs=None, progress=None, clock=time.perf_counter) -> list:
    """``[fn(*task) for task in tasks]``: in this process for one worker or one task, else on an embedded
    cluster of ``workers`` processes (:func:`map_unordered`, in the order they finish). ``progress``, if given,
    is called with a :class:`JobProgress` after each job; ``costs`` are the jobs' relative costs for its time
    left (default: equal)."""
    tasks = list(tasks)
    costs = [1.0] * len(tasks) if costs is None else [float(c) for c in costs]
    total_cost = sum(costs)
    results: list = [None] * len(tasks)
    t0 = clock()
    done_cost = 0.0

    def finished(i: int, result, done: int) -> None:
        nonlocal done_cost
        results[i] = result
        done_cost += costs[i]
        if progress is not None:
            elapsed = clock() - t0
            left = 0.0 if done == len(tasks) else elapsed * max(total_cost - done_cost, 0.0) / max(done_cost, 1e-9)
            progress(JobProgress(done, len(tasks), elapsed, left, result))

    if workers <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            finished(i, fn(*task), i + 1)
    else:
        for done, (i, result) in enumerate(map_unordered(fn, tasks, workers=workers), 1):
            finished(i, result, done)
    return results
