"""Make ``docs/service.png``: the service's page with a solved route over an uploaded map.

Starts ``mdpp serve`` and headless Chromium (the tests' helpers), uploads the TurtleBot3
world map, loads ``instances/turtlebot3-world.json`` (whose map path the page replaces with
the uploaded map's id), solves it and saves a screenshot::

    PYTHONPATH=. python docs/service_screenshot.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

from tests.browser_support import chromium  # noqa: E402
from tests.service_support import running  # noqa: E402
from tests.test_service_browser import hook, hooks, wait_until_done  # noqa: E402

MAP = ROOT / "instances" / "maps" / "turtlebot3_world"
INSTANCE = ROOT / "instances" / "turtlebot3-world.json"


def main() -> int:
    with (
        tempfile.TemporaryDirectory() as tmp,
        running(Path(tmp) / "data", "--workers", "2") as server,
        chromium(1280, 1000) as page,
    ):
        page.get(server.url + "/")
        WebDriverWait(page, 20).until(lambda d: len(Select(hook(d, "solver")).options) > 3)
        hook(page, "map-yaml").send_keys(str(MAP / "map.yaml"))
        hook(page, "map-image").send_keys(str(MAP / "map.pgm"))
        WebDriverWait(page, 60).until(lambda d: "uploaded" in hook(d, "status").text)
        hook(page, "instance-file").send_keys(str(INSTANCE))
        WebDriverWait(page, 20).until(lambda d: len(hooks(d, "task")) == 12)
        limit = hook(page, "time-limit")
        limit.clear()
        limit.send_keys("5")
        hook(page, "solve").click()
        status = wait_until_done(page, 120)
        print(status)
        page.save_screenshot(str(ROOT / "docs" / "service.png"))
    return 0 if status.endswith("done") else 1


if __name__ == "__main__":
    sys.exit(main())
