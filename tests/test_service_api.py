"""The planning service's HTTP API against a real ``mdpp serve`` on a free loopback port.

Every server is started and stopped by the test (``tests/service_support.py``). Results are
compared with ``mdpp solve`` in a separate process: an exact solver, so equality is exact.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.service_support import (
    PAPER,
    ROOMS,
    ROOMS_IMAGE,
    ROOT,
    Server,
    cli_error,
    cli_plan,
    long_instance,
    running,
    wait_for,
)

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    data = tmp_path_factory.mktemp("service") / "data"
    with running(data, "--workers", "2", "--max-time-limit", "60") as started:
        yield started


@pytest.fixture()
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


def paper() -> dict:
    return json.loads(PAPER.read_text())


def submit(client: httpx.Client, instance: dict, **fields: object) -> str:
    answer = client.post("/v1/plans", json={"instance": instance, **fields})
    assert answer.status_code == 202, answer.text
    assert answer.json()["status"] == "queued"
    return answer.json()["id"]


def test_health_and_schema(client: httpx.Client) -> None:
    health = client.get("/v1/health")
    assert health.status_code == 200 and health.json()["status"] == "ok"
    assert health.json()["version"]
    schema = client.get("/openapi.json").json()
    for model in ("PlanRequest", "JobStatus", "JobCreated", "MapInfo", "ReplanRequest", "Progress"):
        assert model in schema["components"]["schemas"], model
    assert "/v1/plans/{job_id}/replan" in schema["paths"]
    docs = client.get("/docs")
    assert docs.status_code == 200 and "/openapi.json" in client.get("/static/docs.js").text
    # Nothing of the page or the API reference comes from elsewhere (no CDN).
    from mdpp_opt.service.app import STATIC

    for path in STATIC.iterdir():
        text = path.read_text().replace("http://www.w3.org/2000/svg", "")  # a name, not a URL
        assert "http://" not in text and "https://" not in text and 'src="//' not in text, path
    page = client.get("/")
    assert page.status_code == 200 and 'data-testid="canvas"' in page.text
    assert client.get("/static/app.js").status_code == 200


def test_a_job_plans_what_mdpp_solve_plans(client: httpx.Client, tmp_path: Path) -> None:
    job_id = submit(client, paper(), solver="held-karp", time_limit=10, seed=3)
    job = wait_for(client, job_id)
    assert job["status"] == "done", job
    expected = cli_plan(PAPER, "--solver", "held-karp", "--seed", "3", "--time-limit", "10")
    plan = client.get(f"/v1/plans/{job_id}/plan.json").json()
    assert plan["order"] == expected["order"]
    assert plan["length"] == expected["length"]
    assert plan["path"] == expected["path"]
    assert job["length"] == expected["length"] and job["plan_status"] == "optimal"
    assert job["progress"]["stage"] == "done" and job["progress"]["best_length"] == job["length"]
    # The other files are those mdpp solve writes for the same plan.
    route = client.get(f"/v1/plans/{job_id}/route.yaml")
    local = tmp_path / "route.yaml"
    cli_plan(PAPER, "--solver", "held-karp", "--seed", "3", "-o", str(local))
    assert route.status_code == 200 and route.text == local.read_text()
    geojson = client.get(f"/v1/plans/{job_id}/plan.geojson").json()
    assert geojson["type"] == "FeatureCollection"
    svg = client.get(f"/v1/plans/{job_id}/plot.svg")
    assert svg.status_code == 200 and b"<svg" in svg.content[:500]
    png = client.get(f"/v1/plans/{job_id}/plot.png")
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    assert set(job["files"]) >= {"plan.json", "plan.geojson", "route.yaml", "plot.svg"}


def test_route_mcap_is_404_until_its_writer_exists(client: httpx.Client) -> None:
    from mdpp_opt.service.jobs import mcap_writer

    job_id = submit(client, paper(), solver="held-karp")
    assert wait_for(client, job_id)["status"] == "done"
    answer = client.get(f"/v1/plans/{job_id}/route.mcap")
    if mcap_writer() is None:
        assert answer.status_code == 404
        assert answer.json() == {"error": "this installation has no route.mcap writer"}
    else:
        assert answer.status_code == 200 and answer.content.startswith(b"\x89MCAP")


def test_a_bad_instance_is_422_with_the_cli_line(client: httpx.Client, tmp_path: Path) -> None:
    instance = paper()
    instance["tasks"].append([50, 15])  # inside obstacle 1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(instance))
    answer = client.post("/v1/plans", json={"instance": instance})
    assert answer.status_code == 422
    assert answer.json() == {"error": cli_error(path)}
    assert "obstacle 1" in answer.json()["error"]


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ({"instance": {}, "time_limit": 61}, "time_limit 61 s is above this server's maximum"),
        ({"instance": {}, "time_limit": 0}, "time_limit: Input should be greater than 0"),
        ({"instance": {}, "solver": "magic"}, "solver: Input should be"),
        ({"instance": {}, "seed": -1}, "seed: Input should be greater than or equal to 0"),
        ({"instance": {}, "colour": "red"}, "colour: Extra inputs are not permitted"),
        ({"instance": [1, 2]}, "instance: Input should be a valid dictionary"),
        ({"instance": {"start": [0, 0], "tasks": []}, "robots": 0}, "robots: Input should be"),
    ],
)
def test_bad_fields_are_422_one_line(client: httpx.Client, body: dict, expected: str) -> None:
    answer = client.post("/v1/plans", json=body)
    assert answer.status_code == 422, answer.text
    message = answer.json()["error"]
    assert message.startswith(expected), message
    assert "\n" not in message


def test_unknown_ids_are_404(client: httpx.Client) -> None:
    for path in ("/v1/plans/0123456789abcdef", "/v1/plans/nope", "/v1/maps/0123456789abcdef"):
        answer = client.get(path)
        assert answer.status_code == 404 and "error" in answer.json(), path
    assert client.delete("/v1/plans/0123456789abcdef").status_code == 404
    assert client.post("/v1/plans/0123456789abcdef/replan", json={}).status_code == 404


def test_no_request_path_reaches_the_file_system(client: httpx.Client, server: Server) -> None:
    job_id = submit(client, paper(), solver="held-karp")
    wait_for(client, job_id)
    for path in (
        f"/v1/plans/{job_id}/..%2F..%2Fjobs.sqlite",
        f"/v1/plans/{job_id}/jobs.sqlite",
        f"/v1/plans/{job_id}/result.json",
        "/static/..%2F..%2Fapp.py",
        "/v1/maps/..%2F..%2Fjobs.sqlite/image.png",
    ):
        answer = client.get(path)
        assert answer.status_code == 404, path
        assert b"SQLite" not in answer.content
    for reference in ("/etc/hostname", "map:../../jobs", "map:0123456789abcdef", 5):
        instance = {"map": reference, "start": [0, 0], "tasks": [[1, 1]]}
        answer = client.post("/v1/plans", json={"instance": instance})
        assert answer.status_code == 422, reference
    graph = {"graph": "/etc/hostname", "start": [0, 0], "tasks": [[1, 1]]}
    assert client.post("/v1/plans", json={"instance": graph}).status_code == 422


def test_a_failed_job_is_409_for_its_files(client: httpx.Client) -> None:
    instance = json.loads(
        (ROOT / "tests" / "data" / "bad" / "enumerate_eleven_tasks.json").read_text()
    )
    job_id = submit(client, instance, solver="enumerate")
    job = wait_for(client, job_id)
    assert job["status"] == "failed"
    assert "enumerate" in job["error"] and "\n" not in job["error"]
    answer = client.get(f"/v1/plans/{job_id}/plan.json")
    assert answer.status_code == 409 and job["error"] in answer.json()["error"]
    assert client.post(f"/v1/plans/{job_id}/replan", json={}).status_code == 409


def test_progress_then_cancel_keeps_the_best_plan(client: httpx.Client) -> None:
    job_id = submit(client, long_instance(), solver="routing", time_limit=50)
    deadline = time.monotonic() + 60
    while True:  # progress: the stage, then a best length during the search
        job = client.get(f"/v1/plans/{job_id}").json()
        if job["status"] == "running" and job["progress"]["best_length"] is not None:
            break
        assert job["status"] in ("queued", "running"), job
        assert time.monotonic() < deadline, job
        time.sleep(0.1)
    assert job["progress"]["stage"] == "ordering"
    assert job["progress"]["elapsed"] > 0
    asked = time.monotonic()
    assert client.delete(f"/v1/plans/{job_id}").status_code == 200
    job = wait_for(client, job_id, timeout=10)
    took = time.monotonic() - asked
    assert job["status"] == "cancelled", job
    assert took < 2.5, took
    assert job["length"] is not None and job["plan_status"] == "feasible"
    plan = client.get(f"/v1/plans/{job_id}/plan.json").json()
    assert sorted(plan["order"]) == list(range(len(long_instance()["tasks"])))
    assert client.delete(f"/v1/plans/{job_id}").status_code == 409  # it has ended


def test_the_time_limit_is_honoured(client: httpx.Client) -> None:
    job_id = submit(client, long_instance(300, seed=2), solver="routing", time_limit=2)
    job = wait_for(client, job_id, timeout=60)
    assert job["status"] == "done"
    assert job["progress"]["elapsed"] < 2 + 8  # the geometry and the files on top, shared cores


def test_listing_is_newest_first_and_filters(client: httpx.Client) -> None:
    first = submit(client, paper(), solver="held-karp")
    second = submit(client, paper(), solver="held-karp")
    wait_for(client, first)
    wait_for(client, second)
    jobs = client.get("/v1/plans").json()["jobs"]
    ids = [job["id"] for job in jobs]
    assert ids.index(second) < ids.index(first)
    done = client.get("/v1/plans", params={"status": "done"}).json()["jobs"]
    assert done and all(job["status"] == "done" for job in done)
    assert client.get("/v1/plans", params={"status": "lost"}).status_code == 422


def test_an_uploaded_map_is_planned_as_mdpp_solve_plans_it(
    client: httpx.Client, tmp_path: Path
) -> None:
    files = {
        "yaml": ("rooms.yaml", ROOMS.read_bytes(), "application/yaml"),
        "image": ("rooms.pgm", ROOMS_IMAGE.read_bytes(), "image/x-portable-graymap"),
    }
    answer = client.post("/v1/maps", files=files)
    assert answer.status_code == 201, answer.text
    info = answer.json()
    assert info["reference"] == f"map:{info['id']}" and info["name"] == "rooms.yaml"
    assert (info["width"], info["height"], info["resolution"]) == (12, 9, 0.5)
    assert client.post("/v1/maps", files=files).json()["id"] == info["id"]  # same map, same id
    image = client.get(f"/v1/maps/{info['id']}/image.png")
    assert image.status_code == 200 and image.content.startswith(b"\x89PNG")
    tasks = [[-0.25, 4.25], [1.75, 5.75]]
    instance = {"name": "rooms", "map": info["reference"], "start": [0.25, 5.25], "tasks": tasks}
    job = wait_for(client, submit(client, {**instance, "robot_radius": 0.2}, solver="held-karp"))
    assert job["status"] == "done", job
    local = tmp_path / "rooms-instance.json"
    local.write_text(json.dumps({**instance, "robot_radius": 0.2, "map": str(ROOMS)}))
    expected = cli_plan(local, "--solver", "held-karp")
    plan = client.get(f"/v1/plans/{job['id']}/plan.json").json()
    assert (plan["order"], plan["length"]) == (expected["order"], expected["length"])
    # A terminal the CLI refuses on this map: its message, naming the map as the CLI does.
    bad = {**instance, "tasks": [[0.75, 6.25]]}
    refused = client.post("/v1/plans", json={"instance": bad})
    local.write_text(json.dumps({**bad, "map": str(ROOMS)}))
    assert refused.status_code == 422
    assert refused.json()["error"] == cli_error(local)


def test_bad_maps_are_refused_as_the_cli_refuses_them(client: httpx.Client) -> None:
    from tests.test_bad_inputs import png_header_only

    tag = b'image: !!python/object/apply:os.system ["touch /tmp/pwned-by-mdpp"]\n'
    tag += b"resolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
    tag += b"occupied_thresh: 0.65\nfree_thresh: 0.2\n"
    answer = client.post(
        "/v1/maps", files={"yaml": ("evil.yaml", tag), "image": ("x.pgm", ROOMS_IMAGE.read_bytes())}
    )
    assert answer.status_code == 422
    assert answer.json()["error"].startswith(
        "map evil.yaml: YAML tag '!!python/object/apply:os.system'"
    )
    assert not Path("/tmp/pwned-by-mdpp").exists()
    yaml = ROOMS.read_bytes().replace(b"rooms.pgm", b"bomb.png")
    bomb = png_header_only(100_000, 100_000)
    answer = client.post(
        "/v1/maps", files={"yaml": ("bomb.yaml", yaml), "image": ("bomb.png", bomb)}
    )
    assert answer.status_code == 422
    assert "too large" in answer.json()["error"] and answer.json()["error"].startswith(
        "map bomb.yaml"
    )
    escape = ROOMS.read_bytes().replace(b"rooms.pgm", b"../../../../etc/hostname")
    answer = client.post(
        "/v1/maps", files={"yaml": ("x.yaml", escape), "image": ("x.png", b"not an image")}
    )
    assert answer.status_code == 422  # the upload's own bytes are read, never the path
    assert client.post("/v1/maps", files={"yaml": ("x.yaml", escape)}).status_code == 422
    assert client.post("/v1/maps", content=b"{}").status_code == 422


def test_limits_body_queue_and_wall(tmp_path: Path) -> None:
    args = ("--workers", "1", "--max-upload", "0.05", "--max-queue", "1", "--wall-margin", "0.2")
    with running(tmp_path / "data", *args) as server, server.client() as client:
        big = {"instance": {"name": "x" * 60_000, "start": [0, 0], "tasks": []}}
        answer = client.post("/v1/plans", json=big)
        assert answer.status_code == 413 and "larger than" in answer.json()["error"]
        chunks = (b"x" * 1000 for _ in range(80))  # no Content-Length: counted as it comes
        answer = client.post("/v1/maps", content=chunks, headers={"content-type": "text/plain"})
        assert answer.status_code == 413
        # The queue: one job runs, one waits, the next is refused.
        busy = submit(client, long_instance(), solver="routing", time_limit=30)
        wait_for(client, busy, ("running", "done", "failed"), timeout=60)
        waiting = submit(client, paper(), solver="held-karp")
        full = client.post("/v1/plans", json={"instance": paper()})
        assert full.status_code == 429 and "queue is full" in full.json()["error"]
        assert client.delete(f"/v1/plans/{waiting}").json()["status"] == "cancelled"
        client.delete(f"/v1/plans/{busy}")
        assert wait_for(client, busy, timeout=15)["status"] == "cancelled"
        # A job of 0.1 s has a wall limit of 0.35 s (1.5 x 0.1 + 0.2): the geometry of 2,000
        # tasks alone (not bounded by the time limit) takes longer, so its worker is killed.
        stuck = submit(client, long_instance(2000, seed=4), solver="routing", time_limit=0.1)
        job = wait_for(client, stuck, timeout=60)
        assert job["status"] == "failed" and "wall limit" in job["error"], job
        after = submit(client, paper(), solver="held-karp")
        assert wait_for(client, after, timeout=60)["status"] == "done"  # on a new worker


def test_token(tmp_path: Path) -> None:
    with running(tmp_path / "data", "--workers", "1", env={"MDPP_TOKEN": "s3cret"}) as server:
        with server.client() as anonymous:
            assert anonymous.get("/v1/health").status_code == 200
            for method, path in (("GET", "/v1/plans"), ("POST", "/v1/plans"), ("POST", "/v1/maps")):
                answer = anonymous.request(method, path)
                assert answer.status_code == 401, path
                assert answer.headers["www-authenticate"] == "Bearer"
                assert "Authorization: Bearer" in answer.json()["error"]
        with server.client("wrong") as wrong:
            assert wrong.get("/v1/plans").status_code == 401
        with server.client("s3cret") as client:
            assert client.get("/v1/plans").status_code == 200
            job_id = submit(client, paper(), solver="held-karp")
            assert wait_for(client, job_id)["status"] == "done"


def test_a_public_address_needs_a_token(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "serve", "--host", "0.0.0.0", "--data", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)},
        check=False,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --host 0.0.0.0 is not a loopback")


def test_multipart_parts_are_read_byte_for_byte() -> None:
    from mdpp_opt.service.app import _multipart

    image = bytes(range(256)) * 40 + b"\r\n\r\n--x\r\n\n\r" + b"\x89PNG\r\n\x1a\n" * 30 + b"\r\n"
    request = httpx.Request(
        "POST", "http://x/", files={"yaml": ("a.yaml", b"a: 1\r\n"), "image": ("i.png", image)}
    )
    parts = _multipart(request.headers["content-type"], request.read())
    assert parts == {"yaml": ("a.yaml", b"a: 1\r\n"), "image": ("i.png", image)}
