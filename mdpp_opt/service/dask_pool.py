"""Jobs on a Dask cluster (``mdpp serve --scheduler ADDR``), with the interface of
:class:`mdpp_opt.service.pool.Pool`.

The cluster is reached through the batch machinery (:func:`mdpp_opt.batch.cluster.open_cluster`:
the same connection checks, and every worker must run this mdpp-opt). A job is one Dask task,
:func:`run_dask_job`, which runs :func:`mdpp_opt.service.jobs.run_job` on the worker. The
workers need no access to the server's disk: the task carries what the job reads (the
instance, an uploaded map's files, a replan's parent plan) and returns the files it wrote,
which the server then writes under ``DATA/plans/<id>/`` atomically, all together.

- progress: the task logs ``("start" | "progress", id, body)`` events on the topic
  :data:`TOPIC`; the server subscribes to it (a job is ``running`` from its start event);
- cancel: a Dask :class:`~distributed.Event` per job that the task polls and turns into its
  search's stop request; a task that has not started is cancelled outright;
- wall limit: past it, or :data:`~mdpp_opt.service.pool.CANCEL_GRACE` after a cancel, the
  future is cancelled and the job ends (``failed`` / ``cancelled``). Dask cannot kill a
  running task on a cluster it did not start, so that worker's thread may go on until the
  search ends; on the local cluster the batch starts for itself the worker is restarted.
- a server that dies loses its futures: the running jobs are ``interrupted`` at the next
  start without a saved plan (the files come back only with the task's result).
"""

from __future__ import annotations

import contextlib
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from mdpp_opt.service.pool import CANCEL_GRACE, TICK
from mdpp_opt.service.store import JobStore

TOPIC = "mdpp-serve"
STOP_EVERY = 0.25
"""Seconds between two looks of a task at its stop event."""


class DaskPool:
    """Jobs of ``store`` run on the Dask cluster at ``scheduler``.

    Parameters
    ----------
    store, payload, wall_limit
        As for :class:`~mdpp_opt.service.pool.Pool`; ``payload`` must give the job's data
        inline (:func:`inline_payload`).
    scheduler
        The scheduler's address (``tcp://host:8786``).
    folder
        A job's folder on the server, where its files are written.
    """

    def __init__(
        self,
        store: JobStore,
        scheduler: str,
        payload: Callable[[dict[str, Any]], dict[str, Any]],
        wall_limit: Callable[[dict[str, Any]], float],
        folder: Callable[[str], Path],
    ) -> None:
        self.store = store
        self.scheduler = scheduler
        self._folder = folder
        self._payload = payload
        self._wall_limit = wall_limit
        self._stack = contextlib.ExitStack()
        self._lock = threading.Lock()
        self._futures: dict[str, Any] = {}
        self._started: dict[str, float] = {}
        self._deadlines: dict[str, float] = {}
        self._cancel_deadlines: dict[str, float] = {}
        self._reasons: dict[str, str] = {}
        self._progress: dict[str, dict[str, Any]] = {}
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="mdpp-dask-results")
        self._closing = threading.Event()
        self._watchdog: threading.Thread | None = None
        self.cluster: Any = None

    def start(self, queued: list[str]) -> None:
        from mdpp_opt.batch.cluster import open_cluster

        self.cluster = self._stack.enter_context(open_cluster(scheduler=self.scheduler))
        self.cluster.client.subscribe_topic(TOPIC, self._on_event)
        for job_id in queued:
            self.submit(job_id)
        self._watchdog = threading.Thread(target=self._watch, name="mdpp-dask-watch", daemon=True)
        self._watchdog.start()

    def close(self) -> None:
        self._closing.set()
        if self._watchdog is not None:
            self._watchdog.join(5)
        with contextlib.suppress(Exception):
            self.cluster.client.unsubscribe_topic(TOPIC)
        self._writer.shutdown(wait=True)
        self._stack.close()

    def submit(self, job_id: str) -> None:
        record = self.store.get(job_id)
        if record is None:
            return
        try:
            payload = self._payload(record)
        except Exception as exc:
            self.store.finish(job_id, "failed", error=f"cannot start the job: {exc}")
            return
        future = self.cluster.client.submit(
            run_dask_job, payload, key=f"mdpp-serve-{job_id}", pure=False
        )
        with self._lock:
            self._futures[job_id] = future
        future.add_done_callback(lambda f, j=job_id: self._writer.submit(self._finished, j, f))

    def queued(self) -> int:
        with self._lock:
            return sum(1 for j in self._futures if j not in self._started)

    def progress(self, job_id: str) -> dict[str, Any] | None:
        return self._progress.get(job_id)

    def cancel(self, job_id: str) -> bool:
        with self._lock:
            future = self._futures.get(job_id)
            started = job_id in self._started
            if future is None:
                return False
            if not started:
                self._reasons[job_id] = "cancel"
        if not started:
            future.cancel()
            return True
        from distributed import Event

        Event(stop_event_name(job_id), client=self.cluster.client).set()
        with self._lock:
            self._cancel_deadlines[job_id] = time.monotonic() + CANCEL_GRACE
        return True

    def _on_event(self, event: tuple[float, Any]) -> None:
        kind, job_id, body = event[1]
        if kind == "start":
            record = self.store.get(job_id)
            if record is not None and self.store.start(job_id):
                now = time.monotonic()
                with self._lock:
                    self._started[job_id] = now
                    self._deadlines[job_id] = now + self._wall_limit(record)
        elif kind == "progress":
            self._progress[job_id] = body

    def _watch(self) -> None:
        while not self._closing.wait(TICK):
            now = time.monotonic()
            over = []
            with self._lock:
                for job_id, future in self._futures.items():
                    if job_id in self._reasons:
                        continue
                    if now >= self._cancel_deadlines.get(job_id, float("inf")):
                        self._reasons[job_id] = "cancel"
                    elif now >= self._deadlines.get(job_id, float("inf")):
                        limit = self._deadlines[job_id] - self._started[job_id]
                        self._reasons[job_id] = (
                            f"exceeded its wall limit of {limit:.3g} s (time limit + margin)"
                        )
                    else:
                        continue
                    over.append((job_id, future))
            for _, future in over:
                future.cancel()
                if self.cluster.local:
                    worker = self.cluster.worker_of(future.key)
                    if worker is not None:
                        self._writer.submit(self.cluster.restart_worker, worker)

    def _finished(self, job_id: str, future: Any) -> None:
        with self._lock:
            self._futures.pop(job_id, None)
            reason = self._reasons.pop(job_id, None)
            self._started.pop(job_id, None)
            self._deadlines.pop(job_id, None)
            self._cancel_deadlines.pop(job_id, None)
        self._progress.pop(job_id, None)
        if self._closing.is_set() and future.status == "cancelled":
            return  # the server is stopping: the record stays for the next start
        folder = self._folder(job_id)
        if future.status == "finished":
            result = future.result()
            files = result.pop("files", [])
            if files:
                from mdpp_opt.writers.outputs import write_all

                write_all([(folder / name, data) for name, data in files])
            status = result.pop("status")
            self.store.finish(job_id, status, **result)
        elif reason == "cancel" or (reason is None and future.status == "cancelled"):
            self.store.finish(job_id, "cancelled", has_plan=False)
        elif reason is not None:
            self.store.finish(job_id, "failed", error=reason, has_plan=False)
        else:
            error = future.exception()
            line = " ".join(str(error).split()) or type(error).__name__
            self.store.finish(job_id, "failed", error=f"the Dask task failed: {line}")


def stop_event_name(job_id: str) -> str:
    return f"mdpp-serve-stop-{job_id}"


def inline_payload(payload: dict[str, Any], maps: Path, plans: Path) -> dict[str, Any]:
    """``payload`` with what the job reads from the server's disk carried along: the files
    of the uploaded map its instance names, and for a replan the parent's plan."""
    from mdpp_opt.service.instances import MAP_PREFIX, map_folder, map_reference

    inline = dict(payload)
    reference = map_reference(payload["instance"])
    if reference is not None and reference.startswith(MAP_PREFIX):
        folder = map_folder(maps, reference[len(MAP_PREFIX) :])
        inline["map_files"] = {
            "id": folder.name,
            "files": {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()},
        }
    if payload["kind"] == "replan":
        inline["parent_plan"] = (Path(payload["parent_folder"]) / "plan.json").read_bytes()
    return inline


def run_dask_job(payload: dict[str, Any]) -> dict[str, Any]:
    """The Dask task of a job: :func:`~mdpp_opt.service.jobs.run_job` in a scratch folder on
    the worker; its result with ``files``, ``[(name, bytes)]``, of everything it wrote."""
    from distributed import Event, get_client, get_worker

    from mdpp_opt.ordering.stop import StopRequest
    from mdpp_opt.service.jobs import run_job

    worker = get_worker()
    job_id = payload["id"]

    def emit(kind: str, body: dict[str, Any]) -> None:
        worker.log_event(TOPIC, (kind, job_id, body))

    emit("start", {})
    request = StopRequest()
    stop = Event(stop_event_name(job_id), client=get_client())
    done = threading.Event()

    def watch() -> None:
        while not done.wait(STOP_EVERY):
            with contextlib.suppress(Exception):
                if stop.is_set():
                    request.set()
                    return

    threading.Thread(target=watch, name="mdpp-stop-watch", daemon=True).start()
    try:
        with tempfile.TemporaryDirectory(prefix="mdpp-serve-") as scratch:
            root = Path(scratch)
            local = dict(payload, folder=str(root / "job"), maps=str(root / "maps"))
            (root / "job").mkdir()
            (root / "maps").mkdir()
            if "map_files" in payload:
                folder = root / "maps" / payload["map_files"]["id"]
                folder.mkdir()
                for name, data in payload["map_files"]["files"].items():
                    (folder / Path(name).name).write_bytes(data)
            if payload["kind"] == "replan":
                (root / "parent").mkdir()
                (root / "parent" / "plan.json").write_bytes(payload["parent_plan"])
                local["parent_folder"] = str(root / "parent")
            result = run_job(local, request, lambda body: emit("progress", body))
            result["files"] = [(p.name, p.read_bytes()) for p in (root / "job").iterdir()]
            return result
    finally:
        done.set()
