"""Re-planning through the service: ``POST /v1/plans/{id}/replan`` and the page's Replan.

These need ``mdpp_opt.replan`` (issue 24), which the service imports only when a replan job
runs: until that is merged the jobs here fail with "re-planning is not available in this
installation", and so do these tests. The lead runs them after merging both.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from selenium.webdriver.support.ui import Select, WebDriverWait

from tests.browser_support import chromium
from tests.service_support import PAPER, ROOT, Server, running, wait_for
from tests.test_service_browser import click_at, hook, hooks, route_points, wait_until_done

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")

EVENTS = {"position": [20.0, 10.0], "done": ["T1"], "add": [{"id": "n1", "xy": [88.0, 12.0]}]}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with running(tmp_path_factory.mktemp("replan") / "data", "--workers", "2") as started:
        yield started


@pytest.fixture()
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


def solved(client: httpx.Client) -> str:
    body = {"instance": json.loads(PAPER.read_text()), "solver": "held-karp"}
    job_id = client.post("/v1/plans", json=body).json()["id"]
    assert wait_for(client, job_id)["status"] == "done"
    return job_id


def cli_replan(tmp_path: Path, plan: dict, events: dict) -> tuple[dict, dict]:
    """``mdpp replan`` of the paper instance: (new plan, new instance)."""
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    (tmp_path / "events.json").write_text(json.dumps(events))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mdpp_opt",
            "replan",
            str(PAPER),
            str(tmp_path / "plan.json"),
            str(tmp_path / "events.json"),
            "-o",
            str(tmp_path / "new-plan.json"),
            "--instance-out",
            str(tmp_path / "new-instance.json"),
            "--seed",
            "0",
        ],
        capture_output=True,
        text=True,
        check=False,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return (
        json.loads((tmp_path / "new-plan.json").read_text()),
        json.loads((tmp_path / "new-instance.json").read_text()),
    )


def test_a_replan_is_a_new_job_on_the_replanned_instance(
    client: httpx.Client, tmp_path: Path
) -> None:
    parent = solved(client)
    answer = client.post(f"/v1/plans/{parent}/replan", json=EVENTS)
    assert answer.status_code == 202, answer.text
    job = wait_for(client, answer.json()["id"])
    assert job["status"] == "done", job
    assert job["kind"] == "replan" and job["parent"] == parent
    instance = client.get(f"/v1/plans/{job['id']}/instance.json").json()
    assert instance["start"] == EVENTS["position"]
    ids = sorted(t["id"] if isinstance(t, dict) else t for t in instance["tasks"])
    assert ids == ["T2", "T3", "n1"]
    plan = client.get(f"/v1/plans/{job['id']}/plan.json").json()
    assert plan["path"][0] == EVENTS["position"]
    parent_plan = client.get(f"/v1/plans/{parent}/plan.json").json()
    expected, expected_instance = cli_replan(tmp_path, parent_plan, EVENTS)
    assert plan["length"] == pytest.approx(expected["length"], rel=1e-9)
    assert instance["tasks"] == expected_instance["tasks"]
    # Replans chain: a replan of the replan.
    again = client.post(f"/v1/plans/{job['id']}/replan", json={"done": ["n1"]})
    assert again.status_code == 202
    second = wait_for(client, again.json()["id"])
    assert second["status"] == "done", second
    tasks = client.get(f"/v1/plans/{second['id']}/instance.json").json()["tasks"]
    assert sorted(t["id"] for t in tasks) == ["T2", "T3"]


def test_bad_events(client: httpx.Client) -> None:
    parent = solved(client)
    assert client.post(f"/v1/plans/{parent}/replan", json={"keep": -1}).status_code == 422
    assert client.post(f"/v1/plans/{parent}/replan", json={"jump": 1}).status_code == 422
    answer = client.post(f"/v1/plans/{parent}/replan", json={"done": ["no-such-task"]})
    assert answer.status_code == 202
    job = wait_for(client, answer.json()["id"])
    assert job["status"] == "failed" and "no-such-task" in job["error"], job
    assert client.get(f"/v1/plans/{job['id']}/plan.json").status_code == 409


def test_the_page_replaces_the_route_after_a_replan(server: Server) -> None:
    with chromium() as page:
        page.get(server.url + "/")
        WebDriverWait(page, 20).until(lambda d: len(Select(hook(d, "solver")).options) > 3)
        hook(page, "instance-file").send_keys(str(PAPER))
        WebDriverWait(page, 10).until(lambda d: len(hooks(d, "task")) == 3)
        Select(hook(page, "solver")).select_by_value("held-karp")
        hook(page, "solve").click()
        assert wait_until_done(page).endswith("done")
        (old,) = route_points(page)
        click_at(page, 88.0, 12.0)  # after a plan, a click adds a task for the replan
        assert len(hooks(page, "added-task")) == 1
        hook(page, "mode-position").click()
        click_at(page, 20.0, 10.0)
        hook(page, "replan").click()
        WebDriverWait(page, 60).until(lambda d: route_points(d) and route_points(d)[0] != old)
        assert wait_until_done(page).endswith("done")
        (new,) = route_points(page)
        assert new[0] == pytest.approx([20.0, 10.0], abs=0.5)  # from where the robot stands
        assert len(hooks(page, "route")) == 1  # the new route replaced the old
        assert len(hooks(page, "task")) == 4 and hooks(page, "added-task") == []
