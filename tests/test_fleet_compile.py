"""The fleet kernels are compiled once, before the clock, for the argument types the search uses
(issue 22, item 9): the first search never compiles inside its time limit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.fleet import moves, warm
from mdpp_opt.ordering.fleet.routing import fleet_routing

ENTRY_POINTS = ("push", "local_search", "iterate", "recreate", "reindex", "copy_routes", "better")


def signatures() -> dict[str, int]:
    return {name: len(getattr(moves, name).signatures) for name in ENTRY_POINTS}


def test_the_search_uses_only_the_signatures_the_warm_up_compiled() -> None:
    warm.ready()
    warmed = signatures()
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 100, size=(14, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    for objective in ("makespan", "total"):
        problem = Problem(cost, (0, 1), (0, 1), objective=objective)
        fleet_routing(problem, Stop.within(30).limited(20), seed=1, bound=False)
    assert signatures() == warmed  # a new signature is a compile inside the search's clock


# A fleet solve in a fresh process with an empty compile cache: the ordering's clock must
# keep the limit (the compile happens before it starts), and the search must have compiled
# nothing beyond what the warm-up did.
PROBE = """
import json, sys
from mdpp_opt.ordering.fleet import moves, warm

names = sys.argv[3:]
def counts():
    return {name: len(getattr(moves, name).signatures) for name in names}

# What the warm-up compiled: the signatures once the CLI's wait for it is over.
warmed = {}
real_ready = warm.ready
def ready(timeout=None):
    done = real_ready(timeout)
    if done and not warmed:
        warmed.update(counts())
    return done
warm.ready = ready

from mdpp_opt.cli import main
code = main(["solve", sys.argv[1], "--solver", "routing", "--time-limit", "2", "-q",
             "-o", sys.argv[2]])
print(json.dumps({"warm": warmed, "after": counts()}))
sys.exit(code)
"""


@pytest.mark.slow
def test_first_search_on_an_empty_compile_cache_keeps_its_limit(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    instance = {
        "name": "compile-probe",
        "robots": [{"id": f"r{r}", "start": [float(10 * r), 0.0]} for r in range(3)],
        "tasks": rng.uniform(0, 100, size=(40, 2)).round(3).tolist(),
    }
    path = tmp_path / "fleet.json"
    path.write_text(json.dumps(instance))
    plan = tmp_path / "plan.json"
    root = str(Path(__file__).parents[1])
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"), "PYTHONPATH": root}
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(path), str(plan), *ENTRY_POINTS],
        capture_output=True, text=True, env=env, check=True, timeout=600,
    )  # fmt: skip
    compiled = json.loads(done.stdout.strip().splitlines()[-1])
    assert compiled["warm"] and compiled["after"] == compiled["warm"]  # none in the clock
    timings = json.loads(plan.read_text())["timings"]
    assert timings["ordering"] < 2.0 + 1.0, timings
