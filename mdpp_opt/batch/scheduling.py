"""Running a batch's jobs on the cluster: at most one task per worker thread, outcomes as they
come, a hard wall limit, a cluster that goes away, and a clean stop.

The client keeps no more tasks on the cluster than its usable workers have threads (looked up
every :data:`PROBE` seconds, and at once after a restart), and sends the next input when one
finishes. A worker therefore never holds a task waiting behind the one it runs, so when a
worker dies only the instance it was planning is lost (Dask fails every task a dead worker
held), and the "running" count of the progress bar is what really runs. The cost is one round
trip to the scheduler per instance between two tasks on a worker (milliseconds;
``benchmarks/batch.py`` measures it).

Each input is read here, on the machine running the batch, just before it is sent
(:func:`~mdpp_opt.readers.from_bytes.read_instance_files`): its bytes go with the task, and each
map file is read once per batch and placed on the cluster once (``Client.scatter``), every task
naming it fetching it from there. Should that copy be lost with its worker, it is placed again
and the tasks that needed it are sent again.

The wall limit of a task counts from when the job itself says it started (a Dask event the
job sends first thing), not from when it was sent nor from when the scheduler lists it on a
worker: a task can wait there behind one that the batch gave up but the worker still runs.

On an existing cluster every worker must run this mdpp-opt: those present at connect time are
checked by :func:`~mdpp_opt.batch.cluster.open_cluster`, those that join later when they are
first seen, and tasks are sent only to checked workers (a worker of another version is named
in :attr:`~mdpp_opt.batch.cluster.Cluster.notes` and never used).

Outcomes are handed to the caller in the client's thread (it writes the files), in the order
they finish. Every way a task can end becomes an :class:`~mdpp_opt.batch.job.Outcome`:

- the job returned: its outcome (a bad input is already a row there);
- the input could not be read here: its row, without a task;
- its worker died (a crash, or the memory limit): a row with :class:`WorkerDied`'s message;
- it ran past the wall limit: the task is cancelled and its worker restarted (a thread stuck in
  C code cannot be stopped otherwise; on an existing cluster through its nanny, and a worker
  that cannot be restarted is not used again, its thread being still busy): a row with
  :class:`WallLimitExceeded`'s message (other tasks on that worker are sent again);
- the scheduler stopped answering for :data:`SCHEDULER_WAIT` seconds, or the cluster had no
  usable worker for :data:`~mdpp_opt.batch.cluster.WORKER_WAIT` seconds: every input not yet
  finished is a row saying so, and the batch ends;
- the cluster lost it otherwise, or the job could not even be unpacked on the worker: a row
  with the reason.

A :class:`StopFlag` (set by the batch's signal handler) ends the loop at once: the tasks still
running are cancelled, and their indices returned as unfinished.
"""

from __future__ import annotations

import contextlib
import math
import queue
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from mdpp_opt.batch import cluster as cluster_module
from mdpp_opt.batch.cluster import Cluster, worker_version
from mdpp_opt.batch.errors import ClusterError, WallLimitExceeded, WorkerDied
from mdpp_opt.batch.job import STARTED_TOPIC, Job, Outcome, read_job, run_job
from mdpp_opt.batch.summary import failed_row
from mdpp_opt.errors import MdppError

TICK = 0.25
"""Seconds between progress redraws (and wall-limit checks) while nothing finishes."""

PROBE = 1.0
"""Seconds between two questions to the scheduler: is it there, which workers has it."""

PROBE_TIMEOUT = 5.0
"""Seconds the scheduler may take to answer one."""

SCHEDULER_WAIT = 10.0
"""Seconds without an answer from the scheduler after which the batch ends."""

INLINE_LIMIT = 1 << 20
"""Instance files up to this size (bytes) travel inside their task; larger ones beside it."""

RESENDS = 3
"""How often one input is sent again (its shared files lost, its worker restarted for another
input's wall limit) before it is given up as dropped."""


class StopFlag:
    """A stop request that wakes the loop at once; safe to set from a signal handler.

    :meth:`set` only assigns a flag and puts into :class:`queue.SimpleQueue` objects, whose
    ``put`` is reentrant (the Python documentation promises it for signal handlers).
    """

    def __init__(self) -> None:
        self._set = False
        self._queues: list[queue.SimpleQueue[object]] = []
        self.signal: int | None = None
        """The signal that set it, if one did."""

    @property
    def is_set(self) -> bool:
        return self._set

    def set(self) -> None:
        self._set = True
        for events in tuple(self._queues):
            events.put(None)

    def watch(self, events: queue.SimpleQueue[object]) -> None:
        self._queues.append(events)


@dataclass
class _Running:
    index: int
    future: Any
    shared: dict[str, Any]
    workers: list[str] | None
    started: float | None = None
    """When the job said it started (``time.monotonic``), for the wall limit."""


@dataclass(frozen=True)
class _Started:
    key: str
    at: float


def run_jobs(
    cluster: Cluster,
    jobs: Sequence[Job],
    on_outcome: Callable[[int, Outcome], None],
    *,
    wall_limit: float | None = None,
    on_tick: Callable[[int], None] | None = None,
    stop: StopFlag | None = None,
) -> list[int]:
    """Run every job; call ``on_outcome(index, outcome)`` as each ends.

    Parameters
    ----------
    cluster
        Where to run (:func:`~mdpp_opt.batch.cluster.open_cluster`).
    jobs
        The jobs, in input order (sent in that order). A job for a file is read here when it
        is about to be sent (see the module docstring).
    on_outcome
        Called in this thread for every job that ends, in the order they end.
    wall_limit
        Seconds a job may run (from when it starts on a worker) before it is recorded as
        exceeding it and its worker is restarted; ``None``: no limit.
    on_tick
        Called with the number of jobs running, after every outcome and at least every
        :data:`TICK` seconds (the progress bar).
    stop
        Ends the loop when set.

    Returns
    -------
    list of int
        The indices of the jobs that did not end because ``stop`` was set (or an exception,
        e.g. ``KeyboardInterrupt``, left the loop: then nothing is returned, it propagates).
        Their tasks are cancelled.
    """
    client = cluster.client
    events: queue.SimpleQueue[object] = queue.SimpleQueue()
    stop = stop or StopFlag()
    stop.watch(events)
    token = secrets.token_hex(4)
    waiting = deque(range(len(jobs)))
    running: dict[str, _Running] = {}
    sent = [0] * len(jobs)
    files = _SharedFiles(cluster)
    watch = _Watch(cluster)
    unsubscribe = _listen(client, events)
    unfinished: list[int] = []

    def resend(entry: _Running) -> bool:
        """Put an input back at the head of the queue; ``False`` once it was sent too often."""
        if sent[entry.index] > RESENDS:
            return False
        waiting.appendleft(entry.index)
        return True

    try:
        while (waiting or running) and not stop.is_set:
            gone = watch.look()
            if gone is not None:
                ended = sorted([entry.index for entry in running.values()] + list(waiting))
                _cancel(client, running)
                running.clear()
                waiting.clear()
                for index in ended:
                    on_outcome(index, _failure(jobs[index], ClusterError(gone)))
                break
            while waiting and len(running) < watch.capacity():
                index = waiting.popleft()
                try:
                    prepared = files.prepare(jobs[index])
                except Exception:
                    if client.status == "running":
                        raise
                    waiting.appendleft(index)  # its maps could not be placed: wait and see
                    watch.lost()
                    break
                if isinstance(prepared, Outcome):
                    on_outcome(index, prepared)
                    continue
                job, shared = prepared
                workers = watch.allowed()
                sent[index] += 1
                try:
                    future = client.submit(
                        run_job,
                        job,
                        shared,
                        key=f"mdpp-batch-{token}-{index}-{sent[index]}",
                        pure=False,
                        retries=0,
                        workers=workers,
                        allow_other_workers=False,
                    )
                except Exception:  # the client lost its scheduler meanwhile: wait and see
                    waiting.appendleft(index)
                    watch.lost()
                    break
                running[future.key] = _Running(index, future, shared, workers)
                future.add_done_callback(events.put)
            if on_tick is not None:
                on_tick(len(running))
            for event in _next_events(events, _timeout(running, wall_limit)):
                if isinstance(event, _Started):
                    entry = running.get(event.key)
                    if entry is not None and entry.started is None:
                        entry.started = event.at
                    continue
                entry = running.pop(str(getattr(event, "key", None)), None)
                if entry is None:
                    continue
                if _lost(event, entry, client) and resend(entry):
                    files.refresh(entry.shared)
                    continue
                on_outcome(entry.index, _outcome(jobs[entry.index], event))
            for key in watch.stranded(running):
                entry = running.pop(key)
                _cancel(client, {key: entry})
                if not resend(entry):
                    on_outcome(entry.index, _failure(jobs[entry.index], _dropped()))
            if wall_limit is not None:
                for key, entry in list(running.items()):
                    if key not in running:  # sent again while another was given up
                        continue
                    if entry.started is None or time.monotonic() - entry.started <= wall_limit:
                        continue
                    del running[key]
                    restarted = _abandon(cluster, watch, entry, key, running, resend)
                    error = _over(wall_limit, restarted, cluster.local)
                    on_outcome(entry.index, _failure(jobs[entry.index], error))
        unfinished = sorted([entry.index for entry in running.values()] + list(waiting))
    finally:
        _cancel(client, running)
        unsubscribe()
        files.release()
    return unfinished


class _Watch:
    """What the batch knows of the cluster: whether the scheduler answers, its usable workers
    and their threads (see the module docstring)."""

    def __init__(self, cluster: Cluster) -> None:
        self.cluster = cluster
        self.threads: dict[str, int] = {}
        self.checked: set[str] = set()
        self.refused: set[str] = set()
        self.looked = -math.inf
        self.silent_since: float | None = None
        self.empty_since: float | None = None

    def look(self, now_: bool = False) -> str | None:
        """Ask the scheduler (every :data:`PROBE` s, or at once with ``now_``); why the batch
        must end, if it must."""
        now = time.monotonic()
        if now_ or now - self.looked >= PROBE:
            self.looked = now
            self._probe(now)
        if self.silent_since is not None and now - self.silent_since > SCHEDULER_WAIT:
            return (
                f"the Dask scheduler at {self.cluster.address} went away "
                f"(no answer for {SCHEDULER_WAIT:g} s)"
            )
        wait = cluster_module.WORKER_WAIT
        if self.empty_since is not None and now - self.empty_since > wait:
            return f"the Dask cluster at {self.cluster.address} had no usable worker for {wait:g} s"
        return None

    def lost(self) -> None:
        """The scheduler failed to take a task: as if it failed to answer."""
        self.silent_since = self.silent_since or time.monotonic()

    def _probe(self, now: float) -> None:
        client = self.cluster.client
        try:
            if client.status != "running":
                raise ConnectionError(client.status)
            threads = client.nthreads(callback_timeout=PROBE_TIMEOUT)
        except Exception:
            self.silent_since = self.silent_since or now
            return
        self.silent_since = None
        self.threads = {str(worker): int(n) for worker, n in threads.items()}
        self._check_new()
        if self.usable():
            self.empty_since = None
        else:
            self.empty_since = self.empty_since or now

    def _check_new(self) -> None:
        """Check the version of workers seen for the first time (an existing cluster's)."""
        if self.cluster.local:
            return
        new = sorted(set(self.threads) - self.checked - self.refused)
        if not new:
            return
        ours = worker_version()
        try:
            theirs = self.cluster.client.run(worker_version, workers=new, on_error="return")
        except Exception:
            return  # asked again at the next look
        for worker in new:
            if worker not in theirs:  # gone meanwhile, or not answering yet: asked again
                continue
            version = theirs[worker]
            if isinstance(version, BaseException) or version != ours:
                what = (
                    "cannot run mdpp-opt"
                    if isinstance(version, BaseException)
                    else (f"runs mdpp-opt {version}, this is {ours}")
                )
                self.refuse(worker, f"worker {worker} {what}; not used")
            else:
                self.checked.add(worker)

    def refuse(self, worker: str, note: str) -> None:
        """Never use ``worker`` again in this batch, and say why."""
        if worker not in self.refused:
            self.refused.add(worker)
            self.cluster.notes.append(note)

    def usable(self) -> dict[str, int]:
        """The workers tasks may go to, with their threads."""
        return {
            worker: n
            for worker, n in self.threads.items()
            if worker not in self.refused and (self.cluster.local or worker in self.checked)
        }

    def capacity(self) -> int:
        """How many tasks may be on the cluster now: the usable workers' threads (none while
        the scheduler does not answer)."""
        if self.silent_since is not None or self.cluster.client.status != "running":
            return 0
        return sum(self.usable().values())

    def allowed(self) -> list[str] | None:
        """The workers a task may run on (``None``: any; the local cluster's are all ours)."""
        if self.cluster.local:
            return None
        return sorted(self.usable())

    def stranded(self, running: dict[str, _Running]) -> list[str]:
        """Tasks not started whose every allowed worker is gone: they could never run."""
        if self.cluster.local:
            return []
        usable = self.usable()
        return [
            key
            for key, entry in running.items()
            if entry.started is None
            and entry.workers is not None
            and not any(worker in usable for worker in entry.workers)
        ]


class _SharedFiles:
    """Reads the inputs here and places each map file's bytes on the cluster once."""

    def __init__(self, cluster: Cluster) -> None:
        self.client = cluster.client
        self.read: dict[str, Any] = {}  # path -> bytes or the exception reading it raised
        self.futures: dict[str, Any] = {}

    def prepare(self, job: Job) -> tuple[Job, dict[str, Any]] | Outcome:
        """The job with its bytes and the placed files it names, or the outcome of an input
        that cannot be read."""
        prepared = read_job(job, self.read)
        if isinstance(prepared, Outcome):
            return prepared
        ready, shared = prepared
        placed = {path: self._placed(path, data) for path, data in shared.items()}
        if ready.data is not None and len(ready.data) > INLINE_LIMIT:
            # Placed beside the task rather than in it (Dask warns of large tasks).
            placed[ready.item.path] = self.client.scatter(ready.data, hash=False)
            ready = replace(ready, data=None)
        return ready, placed

    def _placed(self, path: str, content: bytes) -> Any:
        future = self.futures.get(path)
        if future is None or future.status != "finished":
            future = self.client.scatter(content, hash=False)
            self.futures[path] = future
        return future

    def refresh(self, shared: dict[str, Any]) -> None:
        """Forget placed copies that were lost (the next job naming them places them anew)."""
        for path, future in shared.items():
            if self.futures.get(path) is future and future.status != "finished":
                del self.futures[path]

    def release(self) -> None:
        self.futures.clear()


_LISTENERS: dict[str, list[queue.SimpleQueue[object]]] = {}
_LISTENERS_LOCK = threading.Lock()


def _listen(client: Any, events: queue.SimpleQueue[object]) -> Callable[[], None]:
    """Deliver the jobs' start events on ``client`` into ``events``; returns the undo."""
    cid = str(getattr(client, "id", id(client)))

    def handler(event: Any) -> None:
        try:
            key = str(event[1]["key"])
        except (TypeError, KeyError, IndexError):
            return
        started = _Started(key, time.monotonic())
        with _LISTENERS_LOCK:
            targets = tuple(_LISTENERS.get(cid, ()))
        for target in targets:
            target.put(started)

    with _LISTENERS_LOCK:
        first = cid not in _LISTENERS
        _LISTENERS.setdefault(cid, []).append(events)
    if first:
        with contextlib.suppress(Exception):
            client.subscribe_topic(STARTED_TOPIC, handler)

    def undo() -> None:
        with _LISTENERS_LOCK:
            mine = _LISTENERS.get(cid, [])
            if events in mine:
                mine.remove(events)
            last = not mine
            if last:
                _LISTENERS.pop(cid, None)
        if last and getattr(client, "status", None) == "running":
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(STARTED_TOPIC)

    return undo


def _next_events(events: queue.SimpleQueue[object], timeout: float) -> list[object]:
    """Wait up to ``timeout`` for an event, then take every event already there."""
    found: list[object] = []
    try:
        found.append(events.get(timeout=max(timeout, 0.0)))
        while True:
            found.append(events.get_nowait())
    except queue.Empty:
        pass
    return [item for item in found if item is not None]


def _timeout(running: dict[str, _Running], wall_limit: float | None) -> float:
    """Until the next redraw, or the next wall-limit deadline if that is sooner."""
    started = [entry.started for entry in running.values() if entry.started is not None]
    if wall_limit is None or not started:
        return TICK
    return min(TICK, min(started) + wall_limit - time.monotonic() + 0.01)


def _cancel(client: Any, running: dict[str, _Running]) -> None:
    """Cancel the tasks (nothing to do when the cluster is going away already)."""
    if not running or getattr(client, "status", None) != "running":
        return
    with contextlib.suppress(Exception):
        client.cancel([entry.future for entry in running.values()], force=True)


def _lost(future: Any, entry: _Running, client: Any) -> bool:
    """Whether the task ended without running through no fault of its own: the connection to
    the scheduler dropped, or a shared file it needed was lost with its worker."""
    if getattr(future, "status", None) in ("finished", "error"):
        return False
    if getattr(client, "status", None) != "running":
        return True
    return any(getattr(f, "status", None) != "finished" for f in entry.shared.values())


def _outcome(job: Job, future: Any) -> Outcome:
    """The outcome of a task that ended, however it ended (see the module docstring)."""
    from distributed.scheduler import KilledWorker

    status = getattr(future, "status", None)
    try:
        if status == "finished":
            outcome = future.result()
            if isinstance(outcome, Outcome):
                return outcome
            return _failure(job, MdppError("internal error: the worker returned no outcome"))
        if status == "error":
            exc = future.exception()
            if isinstance(exc, KilledWorker):
                return _failure(
                    job,
                    WorkerDied(
                        "the worker planning it died (a crash, or killed for its memory); "
                        "the other inputs went on"
                    ),
                )
            detail = " ".join(str(exc).split())
            what = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
            return _failure(job, MdppError(f"internal error on the worker: {what}"))
    except Exception as exc:  # e.g. the result could not be unpacked here
        return _failure(job, MdppError(f"internal error: {type(exc).__name__}: {exc}"))
    return _failure(job, _dropped())


def _dropped() -> MdppError:
    return MdppError("the Dask cluster dropped the task (scheduler lost?)")


def _over(wall_limit: float, restarted: bool, local: bool) -> WallLimitExceeded:
    if restarted:
        then = "its worker was restarted"
    elif local:
        then = "the task was cancelled"
    else:
        then = "the task was cancelled; its worker could not be restarted and is not used again"
    return WallLimitExceeded(
        f"still running after the wall limit of {_seconds(wall_limit)}; {then}"
    )


def _seconds(value: float) -> str:
    return f"{value:g} s" if value < 120 or not math.isfinite(value) else f"{value / 60:g} min"


def _abandon(
    cluster: Cluster,
    watch: _Watch,
    entry: _Running,
    key: str,
    running: dict[str, _Running],
    resend: Callable[[_Running], bool],
) -> bool:
    """Give up a task past its wall limit and free its worker for real; whether the worker was
    restarted.

    The task is cancelled, but a cancelled task runs on in its worker's thread: the worker is
    restarted (see :meth:`~mdpp_opt.batch.cluster.Cluster.restart_worker`). The batch's other
    tasks on that worker (a worker of several threads) are cancelled first and sent again. A
    worker that cannot be restarted is not used again.
    """
    processing = _processing(cluster)
    worker = next((w for w, keys in processing.items() if key in keys), None)
    siblings = [k for k in processing.get(worker, ()) if k != key and k in running]
    _cancel(cluster.client, {key: entry, **{k: running[k] for k in siblings}})
    for sibling in siblings:
        other = running.pop(sibling)
        if not resend(other):
            running[sibling] = other  # left to end as it will
    if worker is None:
        return False
    restarted = cluster.restart_worker(worker)
    if not restarted and not cluster.local:
        watch.refuse(
            worker,
            f"worker {worker} could not be restarted after an input passed the wall limit "
            "(started without a nanny?); not used again",
        )
    watch.look(now_=True)
    return restarted


def _processing(cluster: Cluster) -> dict[str, set[str]]:
    try:
        processing = cluster.client.processing()
    except Exception:
        return {}
    return {str(worker): {str(k) for k in keys} for worker, keys in processing.items()}


def _failure(job: Job, error: MdppError) -> Outcome:
    item = job.item
    return Outcome(failed_row(item.stem, item.shown, str(error)), error=error)
