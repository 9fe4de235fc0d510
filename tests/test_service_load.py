"""Load: many jobs from concurrent clients, none lost, each equal to its own ``mdpp solve``.

The run of the issue, 200 jobs from 20 clients, took 35 s on the shared two-core machine (10
``mdpp solve`` runs for the expected plans included), so it is in the default suite.
Latencies are measured by ``benchmarks/service.py`` (on a shared two-core machine they are no
test's business).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service_load import SOLVER, instances, run_load
from tests.service_support import cli_plan, running

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


def check_load(tmp_path: Path, jobs: int, clients: int, distinct: int) -> None:
    files = instances(tmp_path / "instances", distinct)
    expected = [cli_plan(path, "--solver", SOLVER, "--seed", "0") for path in files]
    with running(tmp_path / "data", "--workers", "2") as server:
        result = run_load(server.url, files, jobs, clients)
        with server.client() as client:
            listed = client.get("/v1/plans", params={"limit": 1000}).json()["jobs"]
    assert result.errors == []
    assert len(result.jobs) == jobs  # none lost
    assert {job["id"] for job in listed} == set(result.jobs)
    assert all(job["status"] == "done" for job in listed)
    for k, plan in result.jobs.values():
        want = expected[k]
        assert (plan["order"], plan["length"], plan["path"]) == (
            want["order"],
            want["length"],
            want["path"],
        )
    assert len(result.submit) == jobs


def test_load_200_jobs_from_20_clients(tmp_path: Path) -> None:
    check_load(tmp_path, jobs=200, clients=20, distinct=10)
