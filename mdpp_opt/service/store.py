"""Job records in SQLite: ``DATA/jobs.sqlite`` (the standard library's sqlite3, WAL mode).

One row per job, written at every change of status, so a server that dies loses nothing it
answered: a submitted job (202) is committed before the answer goes out. On start,
:meth:`JobStore.recover` applies the restart rules: done, failed and cancelled jobs stay;
a job that was ``running`` becomes ``interrupted`` (with the best plan its worker saved, if
any); ``queued`` jobs are returned to be run again, oldest first.

WAL with ``synchronous=NORMAL``: a commit survives the process being killed (the fault test
kills it with SIGKILL); only a power cut may lose the last commits.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

STATUSES = ("queued", "running", "done", "failed", "cancelled", "interrupted")
FINAL = ("done", "failed", "cancelled", "interrupted")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT UNIQUE NOT NULL,
    kind TEXT NOT NULL,
    parent TEXT,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    status TEXT NOT NULL,
    solver TEXT NOT NULL,
    time_limit REAL,
    seed INTEGER NOT NULL,
    request TEXT NOT NULL,
    plan_status TEXT,
    plan_solver TEXT,
    length REAL,
    makespan REAL,
    lower_bound REAL,
    gap REAL,
    error TEXT,
    has_plan INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, seq);
"""

RESULT_FIELDS = (
    "plan_status",
    "plan_solver",
    "length",
    "makespan",
    "lower_bound",
    "gap",
    "error",
    "has_plan",
)


class JobStore:
    """The job table; safe to use from several threads (one connection behind a lock).

    Parameters
    ----------
    path
        The database file (created with its folder).
    """

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute("PRAGMA busy_timeout=5000")
        self._db.executescript(_SCHEMA)

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def create(
        self,
        job_id: str,
        kind: str,
        solver: str,
        time_limit: float | None,
        seed: int,
        request: Mapping[str, Any],
        parent: str | None = None,
    ) -> None:
        """Record a new ``queued`` job (committed when this returns)."""
        with self._transaction() as db:
            db.execute(
                "INSERT INTO jobs (id, kind, parent, created, status, solver, time_limit, seed,"
                " request) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?, ?)",
                (job_id, kind, parent, time.time(), solver, time_limit, seed, json.dumps(request)),
            )

    def count(self, status: str) -> int:
        with self._lock:
            row = self._db.execute("SELECT COUNT(*) FROM jobs WHERE status = ?", (status,))
            return int(row.fetchone()[0])

    def get(self, job_id: str) -> dict[str, Any] | None:
        """The job's row as a dict (``request`` decoded), or ``None``."""
        with self._lock:
            row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _decoded(row) if row is not None else None

    def list(self, status: str | None = None, limit: int = 1000) -> list[dict[str, Any]]:
        """Jobs newest first, all or of one status (without their requests)."""
        query = "SELECT * FROM jobs"
        args: tuple[Any, ...] = ()
        if status is not None:
            query += " WHERE status = ?"
            args = (status,)
        query += " ORDER BY seq DESC LIMIT ?"
        with self._lock:
            rows = self._db.execute(query, (*args, limit)).fetchall()
        return [_decoded(row, request=False) for row in rows]

    def start(self, job_id: str) -> bool:
        """``queued`` -> ``running``; false if the job is no longer queued (cancelled)."""
        with self._transaction() as db:
            done = db.execute(
                "UPDATE jobs SET status = 'running', started = ? WHERE id = ? AND"
                " status = 'queued'",
                (time.time(), job_id),
            )
            return done.rowcount == 1

    def finish(self, job_id: str, status: str, **result: Any) -> bool:
        """Record the end of a job that has not ended yet; false if it already had."""
        unknown = set(result) - set(RESULT_FIELDS)
        if unknown or status not in FINAL:
            raise ValueError(f"bad finish: {status} {sorted(unknown)}")
        columns = ", ".join(f"{key} = ?" for key in result)
        sets = "status = ?, finished = ?" + (f", {columns}" if columns else "")
        with self._transaction() as db:
            done = db.execute(
                f"UPDATE jobs SET {sets} WHERE id = ? AND status IN ('queued', 'running')",
                (status, time.time(), *result.values(), job_id),
            )
            return done.rowcount == 1

    def amend(self, job_id: str, **result: Any) -> None:
        """Fill in result fields of a job that has ended (an interrupted job's saved plan)."""
        unknown = set(result) - set(RESULT_FIELDS)
        if unknown or not result:
            raise ValueError(f"bad amend: {sorted(unknown)}")
        columns = ", ".join(f"{key} = ?" for key in result)
        with self._transaction() as db:
            db.execute(f"UPDATE jobs SET {columns} WHERE id = ?", (*result.values(), job_id))

    def recover(self) -> list[str]:
        """Apply the restart rules; the ids of the queued jobs to run, oldest first."""
        with self._transaction() as db:
            db.execute(
                "UPDATE jobs SET status = 'interrupted', finished = ?,"
                " error = 'the server stopped while the job ran'"
                " WHERE status = 'running'",
                (time.time(),),
            )
            rows = db.execute("SELECT id FROM jobs WHERE status = 'queued' ORDER BY seq")
            return [row[0] for row in rows.fetchall()]


def _decoded(row: sqlite3.Row, request: bool = True) -> dict[str, Any]:
    data = dict(row)
    if request:
        data["request"] = json.loads(data["request"])
    else:
        data.pop("request", None)
    data["has_plan"] = bool(data["has_plan"])
    return data
