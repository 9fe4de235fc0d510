"""The worker processes that run the jobs: progress, cancel and the hard wall limit.

``--workers N`` long-lived processes (``spawn``: the server has threads, so no ``fork``),
each running one job at a time through :func:`mdpp_opt.service.jobs.run_job` and talking to
the server over its own pipe:

- server -> worker: ``("job", payload)``, ``("stop", id)`` (cancel: the search ends within
  about a second with its best plan), ``("exit", None)``;
- worker -> server: ``("progress", id, {...})`` every quarter second, ``("done", id,
  result)`` once its files are written.

Threads in the server (never the event loop) dispatch queued jobs to free workers, read each
pipe, and watch the clocks: a job past its wall limit (time limit + margin: the geometry
stages are not bounded by the time limit and cannot be interrupted) or still running
:data:`CANCEL_GRACE` seconds after a cancel has its worker killed (SIGKILL) and replaced.

A worker whose server dies (its pipe closes: ``kill -9``) asks its search to stop, writes
the best plan with ``result.json`` and exits; the restarted server finds them
(:meth:`JobStore.recover` marks the job ``interrupted``, and the app reads the saved plan).
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mdpp_opt.service.store import JobStore

CANCEL_GRACE = 2.5
"""Seconds a cancelled job may take to stop before its worker is killed."""

TICK = 0.1
"""Seconds between two looks of the watchdog."""

Payload = Callable[[dict[str, Any]], dict[str, Any]]
"""Builds a job's payload for the worker from its record."""


@dataclass
class _Slot:
    """One worker process and the job it runs."""

    index: int
    process: Any = None
    conn: Any = None
    job: str | None = None
    started: float = 0.0
    deadline: float = float("inf")
    cancel_deadline: float = float("inf")
    killed_for: str | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


class Pool:
    """``workers`` processes running the jobs of ``store``, first queued first run.

    Parameters
    ----------
    store
        The job records; the pool moves jobs from ``queued`` to their final status.
    workers
        How many jobs run at once (one process each).
    payload
        The job's payload for :func:`~mdpp_opt.service.jobs.run_job`, from its record.
    wall_limit
        A job's hard limit in seconds, from its record; past it the worker is killed.
    """

    def __init__(
        self,
        store: JobStore,
        workers: int,
        payload: Payload,
        wall_limit: Callable[[dict[str, Any]], float],
    ) -> None:
        self.store = store
        self.workers = workers
        self._payload = payload
        self._wall_limit = wall_limit
        self._context = multiprocessing.get_context("spawn")
        self._queue: collections.deque[str] = collections.deque()
        self._cond = threading.Condition()
        self._progress: dict[str, dict[str, Any]] = {}
        self._cancelled: set[str] = set()  # asked while between the queue and a worker
        self._closing = threading.Event()
        self._slots = [_Slot(i) for i in range(workers)]
        self._threads: list[threading.Thread] = []

    # --- life cycle ------------------------------------------------------------------------

    def start(self, queued: list[str]) -> None:
        """Start the workers and run ``queued`` (job ids, oldest first) before new ones."""
        with self._cond:
            self._queue.extend(queued)
        for slot in self._slots:
            self._spawn(slot)
        self._thread(self._dispatch, "mdpp-dispatch")
        self._thread(self._watch, "mdpp-watchdog")

    def close(self) -> None:
        """Stop the workers. A running job's worker sees its pipe close, as after a crash of
        the server: it stops the search and saves the best plan (the job is ``interrupted``
        at the next start, with that plan); it is killed if it takes longer than
        :data:`CANCEL_GRACE` seconds and a little more."""
        self._closing.set()
        with self._cond:
            self._cond.notify_all()
        for slot in self._slots:
            with contextlib.suppress(Exception):
                if slot.job is None:
                    slot.conn.send(("exit", None))
                slot.conn.close()
        deadline = time.monotonic() + CANCEL_GRACE + 2.0
        for slot in self._slots:
            if slot.process is None:
                continue
            slot.process.join(max(0.0, deadline - time.monotonic()))
            if slot.process.is_alive():
                slot.process.kill()
            slot.process.join(5.0)
        for thread in self._threads:
            thread.join(5.0)

    def _thread(self, target: Callable[..., None], name: str, *args: Any) -> None:
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _spawn(self, slot: _Slot) -> None:
        parent, child = self._context.Pipe()
        process = self._context.Process(
            target=worker_main, args=(child,), name=f"mdpp-worker-{slot.index}", daemon=False
        )
        process.start()
        child.close()
        with slot.lock:
            slot.process, slot.conn = process, parent
            slot.job, slot.killed_for = None, None
            slot.deadline = slot.cancel_deadline = float("inf")
        self._thread(self._read, f"mdpp-reader-{slot.index}", slot, parent, process)

    # --- jobs ------------------------------------------------------------------------------

    def submit(self, job_id: str) -> None:
        """Queue a job recorded as ``queued`` in the store."""
        with self._cond:
            self._queue.append(job_id)
            self._cond.notify_all()

    def queued(self) -> int:
        with self._cond:
            return len(self._queue)

    def progress(self, job_id: str) -> dict[str, Any] | None:
        """The last progress a running job reported."""
        return self._progress.get(job_id)

    def cancel(self, job_id: str) -> bool:
        """Cancel a queued job at once, or ask a running one to stop; false if neither."""
        with self._cond:
            if job_id in self._queue:
                self._queue.remove(job_id)
                return self.store.finish(job_id, "cancelled", has_plan=False)
        for slot in self._slots:
            with slot.lock:
                if slot.job != job_id:
                    continue
                slot.cancel_deadline = min(slot.cancel_deadline, time.monotonic() + CANCEL_GRACE)
                conn = slot.conn
            with contextlib.suppress(OSError, ValueError):
                conn.send(("stop", job_id))
            return True
        record = self.store.get(job_id)
        if record is not None and record["status"] in ("queued", "running"):
            # Taken from the queue, not yet on a worker: _run stops it when it gets there.
            with self._cond:
                self._cancelled.add(job_id)
            return True
        return False

    def _dispatch(self) -> None:
        while not self._closing.is_set():
            with self._cond:
                slot = self._free_slot()
                while not self._closing.is_set() and (not self._queue or slot is None):
                    self._cond.wait(1.0)
                    slot = self._free_slot()
                if self._closing.is_set():
                    return
                job_id = self._queue.popleft()
            self._run(slot, job_id)

    def _free_slot(self) -> _Slot | None:
        for slot in self._slots:
            if slot.job is None and slot.process is not None and slot.process.is_alive():
                return slot
        return None

    def _run(self, slot: _Slot, job_id: str) -> None:
        record = self.store.get(job_id)
        if record is None or not self.store.start(job_id):
            return  # cancelled while queued
        try:
            payload = self._payload(record)
        except Exception as exc:  # a record the worker could not run: say so, go on
            self.store.finish(job_id, "failed", error=f"cannot start the job: {exc}")
            return
        now = time.monotonic()
        with slot.lock:
            slot.job, slot.started = job_id, now
            slot.deadline = now + self._wall_limit(record)
            slot.cancel_deadline = float("inf")
            conn = slot.conn
        self._progress[job_id] = {"stage": "starting", "elapsed": 0.0}
        with contextlib.suppress(OSError, ValueError):  # a dead worker: its reader reports
            conn.send(("job", payload))
        with self._cond:
            late = job_id in self._cancelled
            self._cancelled.discard(job_id)
        if late:
            self.cancel(job_id)

    def _read(self, slot: _Slot, conn: Any, process: Any) -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            kind, job_id, body = message
            if kind == "progress":
                if slot.job == job_id:
                    self._progress[job_id] = body
            elif kind == "done":
                status = body.pop("status")
                self.store.finish(job_id, status, **body)
                self._progress.pop(job_id, None)
                with slot.lock:
                    slot.job = None
                    slot.deadline = slot.cancel_deadline = float("inf")
                with self._cond:
                    self._cond.notify_all()
        process.join(5.0)
        with slot.lock:
            job_id, reason = slot.job, slot.killed_for
            slot.job = None
        if job_id is not None:
            if reason == "cancel":
                self.store.finish(job_id, "cancelled", has_plan=False)
            elif reason is not None:
                self.store.finish(job_id, "failed", error=reason, has_plan=False)
            else:
                self.store.finish(
                    job_id,
                    "failed",
                    error=f"the worker process died (exit code {process.exitcode})",
                    has_plan=False,
                )
            self._progress.pop(job_id, None)
        if not self._closing.is_set():
            self._spawn(slot)
            with self._cond:
                self._cond.notify_all()

    def _watch(self) -> None:
        while not self._closing.wait(TICK):
            now = time.monotonic()
            for slot in self._slots:
                with slot.lock:
                    if slot.job is None or slot.killed_for is not None:
                        continue
                    if now >= slot.cancel_deadline:
                        slot.killed_for = "cancel"
                    elif now >= slot.deadline:
                        slot.killed_for = (
                            f"exceeded its wall limit of {slot.deadline - slot.started:.3g} s"
                            " (time limit + margin); its worker was killed"
                        )
                    else:
                        continue
                    process = slot.process
                with contextlib.suppress(Exception):
                    process.kill()


def worker_main(conn: Any) -> None:
    """A worker process: run the jobs that come over ``conn`` until told to exit.

    A reader thread takes the messages, so a ``stop`` reaches the running search at once; a
    closed pipe (the server died) stops the running job, which still writes its best plan,
    and then the process ends.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle
    from mdpp_opt.ordering.stop import StopRequest
    from mdpp_opt.service.jobs import run_job

    with contextlib.suppress(Exception):  # warm up: the first job should not pay imports
        import mdpp_opt.solve  # noqa: F401

    jobs: queue.SimpleQueue[dict[str, Any] | None] = queue.SimpleQueue()
    send_lock = threading.Lock()
    current: dict[str, Any] = {"id": None, "request": None}
    orphan = threading.Event()

    def send(message: tuple[str, str, dict[str, Any]]) -> None:
        if orphan.is_set():
            return
        with send_lock:
            conn.send(message)

    def read() -> None:
        while True:
            try:
                kind, body = conn.recv()
            except (EOFError, OSError):
                orphan.set()
                request = current["request"]
                if request is not None:
                    request.set()
                jobs.put(None)
                return
            if kind == "job":
                jobs.put(body)
            elif kind == "stop" and current["id"] == body and current["request"] is not None:
                current["request"].set()
            elif kind == "exit":
                jobs.put(None)
                return

    threading.Thread(target=read, name="mdpp-worker-reader", daemon=True).start()
    while True:
        payload = jobs.get()
        if payload is None:
            break
        request = StopRequest()
        current["id"], current["request"] = payload["id"], request
        if orphan.is_set():
            request.set()
        job_id = payload["id"]
        try:
            result = run_job(payload, request, lambda p, j=job_id: send(("progress", j, p)))
        except Exception as exc:  # a bug: the job fails with one line, the worker goes on
            result = {"status": "failed", "error": f"internal error: {type(exc).__name__}: {exc}"}
        current["id"] = current["request"] = None
        with contextlib.suppress(OSError, ValueError):
            send(("done", job_id, result))
        if orphan.is_set():
            break
    os._exit(0)  # no atexit work: the server's handlers are not ours
