"""Limits: ``--time-limit`` bounds the ordering phase of every solver, and exact solvers refuse
sizes they cannot finish at once instead of running out of memory.

These are behaviour tests, not speed targets: the margins are generous (a 1 s limit must end
within 3 s) so that a loaded machine does not make them flaky.
"""

from __future__ import annotations

import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.cli import main
from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import SOLVER_NAMES, Problem, Stop, get_solver
from mdpp_opt.readers import load_instance
from mdpp_opt.solve import solve
from tests.big_maps import grid_instance

INSTANCES = Path(__file__).parents[1] / "instances"


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def random_cost(k: int, seed: int = 0) -> np.ndarray:
    return euclidean(np.random.default_rng(seed).uniform(0, 100, (k, 2)))


# solver -> (nodes, time limit): sizes that would run well past the limit without it
BUSY = {
    "routing": (400, 0.5),
    "auto": (400, 0.5),
    "cp-sat": (150, 0.5),
    "held-karp": (23, 0.5),
    "enumerate": (12, 0.2),
}


def test_every_registered_solver_has_a_limit_case() -> None:
    assert set(SOLVER_NAMES) <= set(BUSY)


@pytest.mark.parametrize("name", sorted(set(SOLVER_NAMES) & set(BUSY)))
def test_time_limit_bounds_every_solver(name: str) -> None:
    k, limit = BUSY[name]
    cost = random_cost(k, seed=k)
    started = time.monotonic()
    result = get_solver(name)(Problem.single(cost, 0, k - 1), Stop.within(limit))
    elapsed = time.monotonic() - started
    assert elapsed < limit + 2.0, f"{name}: {elapsed:.2f} s for a {limit} s limit"
    assert result.sequence[0] == 0 and result.sequence[-1] == k - 1
    assert sorted(result.sequence[1:-1]) == list(range(1, k - 1))


def test_cli_time_limit_bounds_the_ordering_phase(tmp_path: Path) -> None:
    (tmp_path / "big.json").write_text(json.dumps(grid_instance(300, 5)))
    plan_file = tmp_path / "plan.json"
    code = main(
        ["solve", str(tmp_path / "big.json"), "--solver", "routing", "--time-limit", "1",
         "-o", str(plan_file), "--quiet"]
    )  # fmt: skip
    assert code == 0
    plan = json.loads(plan_file.read_text())
    assert plan["timings"]["ordering"] < 3.0
    assert sorted(plan["order"]) == list(range(300))


@pytest.mark.parametrize(
    ("name", "k", "fragment"),
    [
        ("enumerate", 13, "refuses more than 10 tasks"),
        ("held-karp", 24, "held-karp needs"),
        ("held-karp", 1202, "held-karp needs"),  # the byte count overflows a float
        ("cp-sat", 1002, "refuses more than"),
    ],
)
def test_exact_solvers_refuse_at_once_without_allocating(name: str, k: int, fragment: str) -> None:
    cost = random_cost(k)
    tracemalloc.start()
    try:
        with pytest.raises(SolverError, match=fragment):
            get_solver(name)(Problem.single(cost, 0, k - 1), Stop.within(60))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, f"{name} allocated {peak / 2**20:.0f} MiB before refusing"


@pytest.mark.parametrize("limit", [0, -1, float("nan"), float("inf"), "1", True])
def test_solve_refuses_a_bad_time_limit(limit: object) -> None:
    instance = load_instance(INSTANCES / "paper.json")
    with pytest.raises(SolverError, match="time limit"):
        solve(instance, time_limit=limit)  # type: ignore[arg-type]


def test_routing_with_a_limit_shorter_than_its_first_route_still_answers() -> None:
    """Christofides on 1,500 nodes outlasts 0.2 s: the greedy route, not "found no route"."""
    k = 1500
    cost = random_cost(k, seed=3)
    started = time.monotonic()
    result = get_solver("routing")(Problem.single(cost, 0, k - 1), Stop.within(0.2))
    assert time.monotonic() - started < 0.2 + 3.0
    assert result.status == "feasible"
    assert sorted(result.sequence[1:-1]) == list(range(1, k - 1))
