"""The web page in a real browser: headless Chromium through Selenium, by its data-testid hooks.

Against a real ``mdpp serve`` on a free loopback port; the plan the page gets is compared
with ``mdpp solve`` of the same instance.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver
from selenium.webdriver.support.ui import Select, WebDriverWait

from tests.browser_support import chromium
from tests.service_support import PAPER, ROOMS, ROOMS_IMAGE, Server, cli_error, cli_plan, running

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with running(tmp_path_factory.mktemp("page") / "data", "--workers", "2") as started:
        yield started


@pytest.fixture()
def page(server: Server) -> Iterator[WebDriver]:
    with chromium() as driver:
        driver.get(server.url + "/")
        yield driver


def hook(driver: WebDriver, name: str):
    return driver.find_element(By.CSS_SELECTOR, f'[data-testid="{name}"]')


def hooks(driver: WebDriver, name: str) -> list:
    return driver.find_elements(By.CSS_SELECTOR, f'[data-testid="{name}"]')


def click_at(driver: WebDriver, x: float, y: float) -> None:
    """Click the drawing at world point (x, y) (the page maps the click back to the world)."""
    driver.execute_script(
        """
        const [x, y] = arguments;
        const svg = document.querySelector('[data-testid="canvas"]');
        const world = document.getElementById('world');
        const m = world.getScreenCTM();
        const p = svg.createSVGPoint(); p.x = x; p.y = y;
        const q = p.matrixTransform(m);
        svg.dispatchEvent(new MouseEvent('click', {clientX: q.x, clientY: q.y, bubbles: true}));
        """,
        x,
        y,
    )


def wait_until_done(driver: WebDriver, timeout: float = 90) -> str:
    WebDriverWait(driver, timeout).until(
        lambda d: (
            hook(d, "status").text.split(" ")[-1] in ("done", "failed", "cancelled", "interrupted")
        )
    )
    return hook(driver, "status").text


def solve_on_page(driver: WebDriver, solver: str, time_limit: str) -> str:
    Select(hook(driver, "solver")).select_by_value(solver)
    limit = hook(driver, "time-limit")
    limit.clear()
    limit.send_keys(time_limit)
    hook(driver, "solve").click()
    return wait_until_done(driver)


def flat(path: list[list[float]]) -> list[float]:
    return [v for point in path for v in point]


def route_points(driver: WebDriver) -> list[list[list[float]]]:
    return [
        [[float(v) for v in p.split(",")] for p in route.get_attribute("points").split()]
        for route in hooks(driver, "route")
    ]


def test_load_an_instance_add_a_task_solve_and_download(
    page: WebDriver, server: Server, tmp_path: Path
) -> None:
    WebDriverWait(page, 20).until(lambda d: len(Select(hook(d, "solver")).options) > 3)
    hook(page, "instance-file").send_keys(str(PAPER))
    WebDriverWait(page, 10).until(lambda d: len(hooks(d, "task")) == 3)
    assert hooks(page, "route") == []
    click_at(page, 88.0, 12.0)  # a fourth task, in free space
    assert len(hooks(page, "task")) == 4
    status = solve_on_page(page, "held-karp", "5")
    assert status.endswith("done"), status
    assert "(optimal)" in status
    # The route drawn is the plan's path, and the plan is mdpp solve's for the same instance.
    added = hooks(page, "task")[3]  # where the click landed (a pixel is about 0.15 here)
    xy = [float(added.get_attribute("cx")), float(added.get_attribute("cy"))]
    assert xy == pytest.approx([88.0, 12.0], abs=0.5)
    instance = json.loads(PAPER.read_text())
    instance["tasks"].append(xy)
    local = tmp_path / "paper-plus-one.json"
    local.write_text(json.dumps(instance))
    expected = cli_plan(local, "--solver", "held-karp")
    drawn = route_points(page)
    assert len(drawn) == 1
    assert flat(drawn[0]) == pytest.approx(flat(expected["path"]))
    assert f"{expected['length']:.2f}" in status
    links = {
        name: hook(page, name).get_attribute("href")
        for name in ("download-plan", "download-geojson", "download-nav2")
    }
    assert all(links.values()), links
    plan = httpx.get(links["download-plan"]).json()
    assert plan["order"] == expected["order"] and plan["length"] == expected["length"]
    assert httpx.get(links["download-geojson"]).json()["type"] == "FeatureCollection"
    assert "waypoints:" in httpx.get(links["download-nav2"]).text


def test_upload_a_map_place_start_and_tasks_solve(page: WebDriver) -> None:
    hook(page, "map-yaml").send_keys(str(ROOMS))
    hook(page, "map-image").send_keys(str(ROOMS_IMAGE))
    WebDriverWait(page, 20).until(lambda d: "uploaded" in hook(d, "status").text)
    assert hooks(page, "map"), "the map image is drawn"
    hook(page, "mode-start").click()
    click_at(page, 0.25, 5.25)
    hook(page, "mode-task").click()
    click_at(page, -0.25, 4.25)
    click_at(page, 1.75, 5.75)
    assert len(hooks(page, "task")) == 2 and len(hooks(page, "start")) == 1
    status = solve_on_page(page, "held-karp", "5")
    assert status.endswith("done"), status
    (path,) = route_points(page)
    assert path[0] == path[-1]  # a closed tour from the start placed (to a pixel, 0.02 m)
    assert path[0] == pytest.approx([0.25, 5.25], abs=0.05)


def test_a_refused_instance_shows_the_cli_line(page: WebDriver, tmp_path: Path) -> None:
    hook(page, "instance-file").send_keys(str(PAPER))
    WebDriverWait(page, 10).until(lambda d: len(hooks(d, "task")) == 3)
    click_at(page, 50.0, 15.0)  # inside obstacle 1
    hook(page, "solve").click()
    WebDriverWait(page, 30).until(lambda d: hook(d, "status").text.startswith("error:"))
    added = hooks(page, "task")[3]
    instance = json.loads(PAPER.read_text())
    instance["tasks"].append([float(added.get_attribute(k)) for k in ("cx", "cy")])
    local = tmp_path / "refused.json"
    local.write_text(json.dumps(instance))
    assert hook(page, "status").text == "error: " + cli_error(local)
    assert hook(page, "status").text.endswith("lies inside obstacle 1")


def test_progress_and_cancel_from_the_page(page: WebDriver, tmp_path: Path) -> None:
    from tests.service_support import long_instance

    path = tmp_path / "long.json"
    path.write_text(json.dumps(long_instance()))
    hook(page, "instance-file").send_keys(str(path))
    WebDriverWait(page, 10).until(lambda d: len(hooks(d, "task")) > 300)
    Select(hook(page, "solver")).select_by_value("routing")
    limit = hook(page, "time-limit")
    limit.clear()
    limit.send_keys("40")
    hook(page, "solve").click()
    WebDriverWait(page, 60).until(lambda d: "best" in hook(d, "progress").text)
    assert hook(page, "status").text.endswith("running")
    asked = time.monotonic()
    hook(page, "cancel").click()
    status = wait_until_done(page, 15)
    assert status.endswith("cancelled"), status
    assert time.monotonic() - asked < 4
    assert len(hooks(page, "route")) == 1  # the best plan so far is kept and drawn


def test_a_geojson_instance_for_two_robots_draws_a_route_per_robot(page: WebDriver) -> None:
    WebDriverWait(page, 20).until(lambda d: len(Select(hook(d, "solver")).options) > 3)
    hook(page, "instance-file").send_keys(str(PAPER.with_suffix(".geojson")))
    WebDriverWait(page, 10).until(lambda d: len(hooks(d, "task")) == 3)
    hook(page, "robots").send_keys("2")
    status = solve_on_page(page, "auto", "3")
    assert status.endswith("done"), status
    routes = route_points(page)
    assert len(routes) == 2
    assert all(route[0] == routes[0][0] for route in routes)  # both from the one start
    nav2 = hook(page, "download-nav2").get_attribute("href")
    assert nav2.endswith("/route.0.yaml") and "waypoints:" in httpx.get(nav2).text
