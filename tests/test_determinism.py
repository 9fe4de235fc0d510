"""Determinism: the same input and ``--seed`` give the same plan, byte for byte apart from
timings, for the exact solvers and for bounded searches.

The CLI runs happen in separate processes with different ``PYTHONHASHSEED`` values, so that an
order that leaks from iterating a ``set`` or ``dict`` of geometry (equal-length paths on a
symmetric map are common) shows up as a difference.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.search.routing import routing
from tests.big_maps import grid_instance

INSTANCES = Path(__file__).parents[1] / "instances"


def solve_in_processes(
    instance: Path, args: list[str], out_dir: Path, hash_seeds: tuple[int, ...] = (1, 2)
) -> list[dict[str, object]]:
    """Run ``mdpp solve`` once per hash seed, concurrently; return the plans without timings."""
    runs = []
    for seed in hash_seeds:
        target = out_dir / f"plan-{seed}.json"
        env = {**os.environ, "PYTHONHASHSEED": str(seed)}
        command = [sys.executable, "-m", "mdpp_opt", "solve", str(instance), "-o", str(target)]
        runs.append(
            (
                target,
                subprocess.Popen(
                    [*command, "--quiet", *args],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                    text=True,
                ),
            )
        )
    plans = []
    for target, process in runs:
        _, err = process.communicate(timeout=120)
        assert process.returncode == 0, err
        plan = json.loads(target.read_text())
        plan.pop("timings")
        plans.append(plan)
    return plans


@pytest.fixture(scope="module")
def symmetric_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A regular grid of identical obstacles: many shortest paths tie in length."""
    path = tmp_path_factory.mktemp("maps") / "grid.json"
    path.write_text(json.dumps(grid_instance(9, 4, seed=3)))
    return path


# Each case starts two processes (~2 s of imports each, run side by side): a few cases only;
# the in-process tests below cover the other solvers.
@pytest.mark.parametrize(
    "args",
    [
        ["--solver", "held-karp"],
        ["--solver", "routing", "--time-limit", "0.5", "--seed", "5"],
    ],
    ids=lambda args: args[1],
)
def test_same_input_and_seed_give_the_same_plan(
    args: list[str], symmetric_map: Path, tmp_path: Path
) -> None:
    first, second = solve_in_processes(symmetric_map, args, tmp_path)
    if args[1] in ("enumerate", "held-karp", "cp-sat"):
        assert first == second
        assert first["status"] == "optimal"
    else:
        assert same_route(first, second)


# The routing solver's lower bound (and with it ``gap`` and possibly ``status``) comes from a
# subgradient search bounded by seconds, not iterations, so it may differ between runs; the
# route itself must not on maps this small, where the search settles long before its limit.
ROUTE_KEYS = ("instance", "solver", "length", "order", "path", "legs")


def same_route(first: dict[str, object], second: dict[str, object]) -> bool:
    return all(first[key] == second[key] for key in ROUTE_KEYS)


@pytest.mark.parametrize("name", ["maze.json"])
def test_bundled_examples_plan_the_same_everywhere(name: str, tmp_path: Path) -> None:
    if not (INSTANCES / name).exists():
        pytest.skip(f"{name} not bundled")
    first, second = solve_in_processes(INSTANCES / name, ["--time-limit", "2"], tmp_path)
    if first["solver"] in ("enumerate", "held-karp", "cp-sat", "auto/enumerate"):
        assert first == second
    else:
        assert same_route(first, second)


def test_routing_bounded_by_solutions_is_repeatable() -> None:
    points = np.random.default_rng(9).uniform(0, 100, (60, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    problem = Problem.single(cost, 0, 59)
    runs = [routing(problem, Stop.within(60).limited(100), bound=False, seed=1) for _ in "ab"]
    assert runs[0].sequence == runs[1].sequence
    assert runs[0].length == runs[1].length


@pytest.mark.parametrize("name", ["enumerate", "held-karp", "cp-sat", "auto"])
def test_solvers_repeat_in_process(name: str) -> None:
    points = np.random.default_rng(4).uniform(0, 100, (10, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    solver = get_solver(name)
    problem = Problem.single(cost, 0, 9)
    first = solver(problem, Stop.within(20), seed=7)
    second = solver(problem, Stop.within(20), seed=7)
    assert first == second


@pytest.mark.parametrize("solver", ["enumerate", "cp-sat", "auto"])
def test_whole_plans_repeat_in_process(solver: str, symmetric_map: Path) -> None:
    from mdpp_opt.readers import load_instance
    from mdpp_opt.solve import solve
    from mdpp_opt.writers.plan_json import plan_to_dict

    instance = load_instance(symmetric_map)
    limit = 0.5 if solver == "auto" else 10
    plans = [plan_to_dict(solve(instance, solver=solver, time_limit=limit, seed=2)) for _ in "ab"]
    for plan in plans:
        plan.pop("timings")
    if solver == "auto":  # auto runs routing for 9 tasks: its bound is wall-time bounded
        assert same_route(plans[0], plans[1])
    else:
        assert plans[0] == plans[1]
