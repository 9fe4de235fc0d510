"""``mdpp serve --scheduler``: the jobs on a Dask cluster (a local one, started by the test).

The cluster's workers share no disk with the server: the job carries its map and returns its
files. Checks a plan equal to ``mdpp solve``'s, an uploaded map, progress and cancel.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service_support import (
    PAPER,
    ROOMS,
    ROOMS_IMAGE,
    ROOT,
    Server,
    cli_plan,
    free_port,
    long_instance,
    running,
    wait_for,
)

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,
        worker_dashboard_address=None,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close(timeout=20)


@pytest.fixture(scope="module")
def server(scheduler: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    data = tmp_path_factory.mktemp("dask") / "data"
    with running(data, "--scheduler", scheduler) as started:
        yield started


def test_a_job_on_the_cluster_plans_what_mdpp_solve_plans(server: Server) -> None:
    with server.client() as client:
        body = {"instance": json.loads(PAPER.read_text()), "solver": "held-karp"}
        job = wait_for(client, client.post("/v1/plans", json=body).json()["id"])
        assert job["status"] == "done", job
        plan = client.get(f"/v1/plans/{job['id']}/plan.json").json()
        expected = cli_plan(PAPER, "--solver", "held-karp")
        assert (plan["order"], plan["length"]) == (expected["order"], expected["length"])
        assert (server.data / "plans" / job["id"] / "route.yaml").is_file()


def test_an_uploaded_map_travels_with_the_job(server: Server, tmp_path: Path) -> None:
    with server.client() as client:
        files = {
            "yaml": ("rooms.yaml", ROOMS.read_bytes()),
            "image": ("rooms.pgm", ROOMS_IMAGE.read_bytes()),
        }
        info = client.post("/v1/maps", files=files).json()
        instance = {
            "map": info["reference"],
            "start": [0.25, 5.25],
            "tasks": [[-0.25, 4.25], [1.75, 5.75]],
            "robot_radius": 0.2,
        }
        body = {"instance": instance, "solver": "held-karp"}
        job = wait_for(client, client.post("/v1/plans", json=body).json()["id"])
        assert job["status"] == "done", job
        local = tmp_path / "rooms.json"
        local.write_text(json.dumps({**instance, "map": str(ROOMS)}))
        assert job["length"] == cli_plan(local, "--solver", "held-karp")["length"]


def test_progress_and_cancel_on_the_cluster(server: Server) -> None:
    with server.client() as client:
        body = {"instance": long_instance(), "solver": "routing", "time_limit": 50}
        job_id = client.post("/v1/plans", json=body).json()["id"]
        deadline = time.monotonic() + 90
        while True:
            job = client.get(f"/v1/plans/{job_id}").json()
            if job["status"] == "running" and job["progress"]["best_length"] is not None:
                break
            assert time.monotonic() < deadline, job
            time.sleep(0.1)
        asked = time.monotonic()
        assert client.delete(f"/v1/plans/{job_id}").status_code == 200
        job = wait_for(client, job_id, timeout=15)
        assert job["status"] == "cancelled", job
        assert time.monotonic() - asked < 3
        assert job["length"] is not None  # the search stopped and kept its best
        assert client.get(f"/v1/plans/{job_id}/plan.json").status_code == 200


@pytest.mark.slow  # about 11 s: it waits out the connect timeout
def test_an_unreachable_scheduler_is_one_line_exit_2(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mdpp_opt",
            "serve",
            "--data",
            str(tmp_path),
            "--scheduler",
            address,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot reach the Dask scheduler"), lines
