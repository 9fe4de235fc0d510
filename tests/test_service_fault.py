"""Faults: ``kill -9`` of the server while a job runs, then a restart on the same data.

Checks the restart rules of DESIGN.md: done jobs and their files are kept, the job that was
running is ``interrupted`` with the best plan its worker saved, queued jobs run.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import pytest

from tests.service_support import PAPER, Server, long_instance, running, wait_for

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_kill_9_during_a_job_then_restart(tmp_path: Path) -> None:
    data = tmp_path / "data"
    paper = json.loads(PAPER.read_text())
    server = Server(data, "--workers", "1").start()
    try:
        with server.client() as client:
            done_id = client.post(
                "/v1/plans", json={"instance": paper, "solver": "held-karp"}
            ).json()["id"]
            assert wait_for(client, done_id)["status"] == "done"
            done_files = {p.name: digest(p) for p in (data / "plans" / done_id).iterdir()}
            long = {"instance": long_instance(), "solver": "routing", "time_limit": 60}
            running_id = client.post("/v1/plans", json=long).json()["id"]
            queued_id = client.post(
                "/v1/plans", json={"instance": paper, "solver": "held-karp", "seed": 1}
            ).json()["id"]
            deadline = time.monotonic() + 60
            while True:  # the long job has an order to save
                job = client.get(f"/v1/plans/{running_id}").json()
                if job["progress"]["best_length"] is not None:
                    break
                assert time.monotonic() < deadline, job
                time.sleep(0.1)
            assert client.get(f"/v1/plans/{queued_id}").json()["status"] == "queued"
        killed = time.monotonic()
        server.kill_server_only()  # SIGKILL: no shutdown code runs in the server
        # Its worker sees the pipe close, stops the search and writes the best plan.
        plan_file = data / "plans" / running_id / "result.json"
        while not plan_file.exists():
            assert time.monotonic() - killed < 20, "the orphaned worker saved no plan"
            time.sleep(0.1)
        server.stop()  # whatever is left of its process group
        with running(data, "--workers", "1") as again, again.client() as client:
            done = client.get(f"/v1/plans/{done_id}").json()
            assert done["status"] == "done" and done["plan_status"] == "optimal"
            assert {p.name: digest(p) for p in (data / "plans" / done_id).iterdir()} == done_files
            assert client.get(f"/v1/plans/{done_id}/plan.json").status_code == 200
            interrupted = client.get(f"/v1/plans/{running_id}").json()
            assert interrupted["status"] == "interrupted", interrupted
            assert interrupted["length"] is not None and interrupted["plan_status"] == "feasible"
            plan = client.get(f"/v1/plans/{running_id}/plan.json")
            assert plan.status_code == 200
            assert sorted(plan.json()["order"]) == list(range(len(long_instance()["tasks"])))
            assert plan.json()["length"] == interrupted["length"]
            queued = wait_for(client, queued_id)
            assert queued["status"] == "done", queued
            listed = {job["id"]: job["status"] for job in client.get("/v1/plans").json()["jobs"]}
            assert listed == {done_id: "done", running_id: "interrupted", queued_id: "done"}
            # No temporary file of an atomic write is left behind.
            assert not list((data / "plans").rglob("*.tmp"))
    finally:
        server.stop()


def test_a_stopped_server_leaves_its_running_job_interrupted_with_its_best_plan(
    tmp_path: Path,
) -> None:
    data = tmp_path / "data"
    server = Server(data, "--workers", "1").start()
    try:
        with server.client() as client:
            body = {"instance": long_instance(), "solver": "routing", "time_limit": 60}
            job_id = client.post("/v1/plans", json=body).json()["id"]
            deadline = time.monotonic() + 60
            while client.get(f"/v1/plans/{job_id}").json()["progress"]["best_length"] is None:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        asked = time.monotonic()
        server.stop()  # SIGTERM: uvicorn's graceful shutdown
        assert time.monotonic() - asked < 15
        with running(data, "--workers", "1") as again, again.client() as client:
            job = client.get(f"/v1/plans/{job_id}").json()
            assert job["status"] == "interrupted" and job["length"] is not None, job
            assert client.get(f"/v1/plans/{job_id}/plan.json").status_code == 200
    finally:
        server.stop()
