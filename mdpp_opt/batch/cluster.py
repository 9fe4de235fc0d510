"""Where a batch runs: a local cluster of worker processes, or an existing Dask cluster.

The local cluster (the default) has one single-threaded worker process per core: the ordering
solvers are CPU-bound Python and numpy, so threads would share one interpreter lock, and
processes keep an instance that crashes its worker from taking the others with it. It is
configured for batches of independent instances:

- ``allowed-failures: 0``: a task whose worker dies is not tried again on another worker
  (Dask's default tries it three more times, killing three more workers for an instance that
  crashes), so it becomes one ``error`` row at the first death;
- ``worker-saturation: 1.0``: a worker is sent no more tasks than it has threads (Dask's
  default 1.1 rounds up to two tasks for a one-thread worker, the second waiting behind the
  first);
- the workers run :mod:`mdpp_opt.batch.worker_setup` at start (restarts too): they ignore
  Ctrl-C, which the batch handles, and import the job's modules while the cluster starts;
- no dashboards, ports chosen by the system, everything on the loopback interface; Dask's
  own log lines are silenced (``-v`` shows them).

``--scheduler tcp://host:port`` connects to a cluster someone started (``dask scheduler`` and
``dask worker``, with mdpp-opt installed on every worker); its configuration is its own (see
the README: ``allowed-failures`` there too is best set to 0). Its workers must run this
mdpp-opt: those present at connect time are checked at once, those that join later before
they are given an input (:mod:`mdpp_opt.batch.scheduling`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mdpp_opt.batch.errors import ClusterError

if TYPE_CHECKING:
    from distributed import Client

logger = logging.getLogger(__name__)

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a scheduler before giving up."""

WORKER_WAIT = 60.0
"""Seconds to wait for an existing cluster to have at least one worker."""

CLOSE_TIMEOUT = 10.0
"""Seconds the local cluster may take to shut down."""

LOCAL_CONFIG = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.scheduler.worker-saturation": 1.0,
}

PRELOAD = "mdpp_opt.batch.worker_setup"


@dataclass
class Cluster:
    """A connected Dask client and what the batch needs to know about its cluster.

    Attributes
    ----------
    client
        The connected :class:`distributed.Client`.
    local
        Whether the batch started the cluster itself (its workers can be restarted at will).
    address
        The scheduler's address.
    cluster
        The :class:`distributed.LocalCluster` the batch started, if it did (its nannies).
    """

    client: Client
    local: bool
    address: str
    cluster: object = None
    notes: list[str] = field(default_factory=list)
    """What the batch should tell about the cluster (workers it would not use)."""

    def capacity(self) -> int | None:
        """The cluster's worker threads now (``None`` when the scheduler does not answer)."""
        if getattr(self.client, "status", None) != "running":
            return None
        try:
            return sum(self.client.nthreads(callback_timeout=CONNECT_TIMEOUT).values())
        except Exception:
            return None

    def restart_worker(self, worker: str) -> bool:
        """Restart one worker process (its nanny starts a new one); whether it was restarted.

        A task stuck in C code cannot be stopped, and a graceful restart waits seconds for it
        to give way. On the batch's own local cluster the process is this one's child, so it
        is killed at once instead (its task was cancelled before, so the death fails no other
        task). Otherwise Dask is asked to restart it through its nanny (a worker started
        without one cannot be restarted).
        """
        import signal

        for nanny in getattr(self.cluster, "workers", {}).values():
            process = getattr(nanny, "process", None)
            if getattr(nanny, "worker_address", None) == worker and process is not None:
                with contextlib.suppress(OSError, TypeError):
                    os.kill(process.pid, signal.SIGKILL)
                    self._wait_until_gone(worker)
                    return True
        try:
            result = self.client.restart_workers(
                [worker], timeout=CLOSE_TIMEOUT, raise_for_error=False
            )
        except Exception:
            return False
        return isinstance(result, dict) and result.get(worker) == "OK"

    def _wait_until_gone(self, worker: str) -> None:
        """Until the scheduler has dropped ``worker`` (its nanny reports the death at once): a
        task sent before would go to the dead worker and fail with it."""
        deadline = time.monotonic() + CLOSE_TIMEOUT
        while time.monotonic() < deadline:
            try:
                if worker not in self.client.nthreads():
                    return
            except Exception:
                return
            time.sleep(0.02)


def default_workers() -> int:
    """The cores this process may use (its CPU affinity where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def open_cluster(
    workers: int | None = None, scheduler: str | None = None, *, verbose: bool = False
) -> Iterator[Cluster]:
    """Start a local cluster of ``workers`` processes, or connect to ``scheduler``.

    Parameters
    ----------
    workers
        Worker processes of the local cluster (default: :func:`default_workers`).
    scheduler
        Address of an existing cluster's scheduler (``tcp://host:8786``); ``workers`` is then
        ignored.
    verbose
        Let Dask's own log lines through.

    Raises
    ------
    ClusterError
        If the scheduler cannot be reached, has no workers, or its workers lack mdpp-opt.
    """
    from mdpp_opt.progress import stage

    levels = {} if verbose else _silence_dask()
    try:
        if scheduler is None:
            count = workers or default_workers()
            stage(logger, "starting %d local worker process%s...", count, "es" * (count != 1))
            with _local_cluster(count, verbose) as cluster:
                yield cluster
        else:
            stage(logger, "connecting to the Dask scheduler at %s...", scheduler)
            with _existing_cluster(scheduler) as cluster:
                yield cluster
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


def _silence_dask() -> dict[str, int]:
    """Silence Dask's loggers (its configuration gives some their own level, such as
    ``distributed.client``'s reconnect errors); their former levels."""
    names = ["distributed"] + [
        name for name in logging.root.manager.loggerDict if name.startswith("distributed.")
    ]
    levels = {}
    for name in names:
        logger_ = logging.getLogger(name)
        levels[name] = logger_.level
        logger_.setLevel(logging.CRITICAL)
    return levels


def check_scheduler_address(address: str) -> None:
    """Refuse an address no Dask client could connect to (a bad scheme), before any work.

    Raises
    ------
    ClusterError
        Naming the scheme and those Dask knows.
    """
    from distributed.comm import parse_address
    from distributed.comm.registry import backends, get_backend

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
    except (ValueError, TypeError):
        known = ", ".join(sorted(backends))
        scheme = address.split("://", 1)[0] if "://" in address else address
        raise ClusterError(
            f"--scheduler {address!r}: unknown address scheme {scheme!r} (use one of {known})"
        ) from None
    if not location:
        raise ClusterError(f"--scheduler {address!r}: no host to connect to") from None


@contextmanager
def _local_cluster(workers: int, verbose: bool) -> Iterator[Cluster]:
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(LOCAL_CONFIG):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
            worker_dashboard_address=None,
            # The scheduler's HTTP server (health checks) runs even without a dashboard, on
            # 8787 unless told otherwise: a port of the system's choosing, so that two
            # batches (or a batch beside a cluster) never warn about each other.
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            preload=[PRELOAD],
            silence_logs=logging.WARNING if verbose else logging.CRITICAL,
        )
    try:
        client = Client(cluster, set_as_default=False)
        try:
            yield Cluster(client, True, cluster.scheduler_address, cluster)
        finally:
            client.close(timeout=CLOSE_TIMEOUT)
    finally:
        cluster.close(timeout=CLOSE_TIMEOUT)


@contextmanager
def _existing_cluster(address: str) -> Iterator[Cluster]:
    from distributed import Client

    check_scheduler_address(address)
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ClusterError(f"cannot reach the Dask scheduler at {address}: {reason}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT)
        except TimeoutError:
            raise ClusterError(
                f"the Dask scheduler at {address} has no workers (waited {WORKER_WAIT:g} s)"
            ) from None
        _check_workers(client, address)
        yield Cluster(client, False, address)
    finally:
        client.close(timeout=CLOSE_TIMEOUT)


def _check_workers(client: Client, address: str) -> None:
    """Every worker must run this mdpp-opt: a plan is the same wherever it is made."""
    ours = worker_version()
    try:
        theirs = client.run(worker_version)
    except Exception as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ClusterError(
            f"the workers of {address} cannot run mdpp-opt (install it on every worker): {reason}"
        ) from None
    other = sorted({str(v) for v in theirs.values() if v != ours})
    if other:
        raise ClusterError(
            f"the workers of {address} run mdpp-opt {', '.join(other)}, this is {ours}"
        )


def worker_version() -> str | None:
    """The mdpp-opt version where this runs (on a worker, through ``client.run``)."""
    from mdpp_opt.batch.records import installed_version

    return installed_version()
