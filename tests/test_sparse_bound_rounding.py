"""Lower bounds on rounded costs (issue 21, fault 2): TSPLIB's ``nint`` can be 0.5 below the
straight line, so the sparse bound may not take the line as a floor; a bound above a found
route is an internal error, never a proof of optimality."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from mdpp_opt.errors import InternalError
from mdpp_opt.geometry.freespace import free_space_of
from mdpp_opt.geometry.sparse_distances import sparse_terminal_distances
from mdpp_opt.instance import Instance
from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.bounds.lower_bound import checked_bound, lower_bound
from mdpp_opt.ordering.metric import metric_cost
from mdpp_opt.ordering.result import OPTIMAL
from mdpp_opt.ordering.sparse import sparse_routing as sparse_routing_module
from mdpp_opt.ordering.sparse.sparse_bound import sparse_lower_bound
from mdpp_opt.ordering.sparse.sparse_problem import SparseProblem
from mdpp_opt.ordering.sparse.sparse_routing import sparse_routing

METRICS = ("EUC_2D", "CEIL_2D")


def lattice(sites: int, spacing: float, copies: int) -> np.ndarray:
    """``sites x sites`` lattice points ``spacing`` apart, each ``copies`` times."""
    grid = np.stack(np.meshgrid(np.arange(sites), np.arange(sites)), axis=-1).reshape(-1, 2)
    return np.repeat(grid * spacing, copies, axis=0).astype(float)


def sparse_problem_of(points: np.ndarray, metric: str) -> SparseProblem:
    """A closed tour from point 0 through ``points`` (an open floor), costs in ``metric``."""
    terminals = np.r_[points, points[:1]]
    instance = Instance(
        name="lattice", start=tuple(points[0]), end=tuple(points[0]), tasks=(), metric=metric
    )
    free = free_space_of(instance)
    distances = sparse_terminal_distances(free, terminals, metric=metric)
    return SparseProblem(distances, 0, len(terminals) - 1)


def test_the_issue_lattice_is_not_called_optimal_unless_it_is() -> None:
    # Issue 21: a 10 x 10 lattice of sites 1.49 apart, 11 coincident points each, EUC_2D.
    # Every lattice step rounds to 1, so a closed tour of 100 exists (a Hamiltonian cycle
    # of the even lattice); the bound said 147.5 and a route of 124 was reported optimal.
    problem = sparse_problem_of(lattice(10, 1.49, 11), "EUC_2D")
    result = sparse_routing(problem, Stop(solution_limit=2000).or_within(20.0), seed=0)
    assert result.lower_bound is not None
    assert result.lower_bound <= 100.0
    if result.status == OPTIMAL:
        assert result.length == pytest.approx(100.0)


@pytest.mark.parametrize("metric", METRICS)
@pytest.mark.parametrize("seed", range(40))
def test_the_sparse_bound_on_rounded_costs_never_exceeds_held_karp(metric: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(4, 14))
    spacing = rng.uniform(0.6, 2.6)
    # Lattice sites and coincident points (rounding bites hardest there), sometimes jittered.
    sites = rng.integers(0, 4, size=(k, 2)) * spacing
    points = sites + (rng.random((k, 2)) * 0.4 if seed % 3 == 0 else 0.0)
    start, end = 0, k - 1
    if seed % 2:
        points[end] = points[start]  # closed tour
    cost = metric_cost(cdist(points, points), metric)
    if seed % 2:
        cost[start, end] = cost[end, start] = 0.0
    neighbours = int(rng.integers(1, 4))
    optimum = get_solver("held-karp")(Problem.single(cost, start, end)).length
    value = sparse_lower_bound(
        points, start, end, lambda r, c: cost[r, c], Stop(solution_limit=300),
        neighbours=neighbours, metric=metric,
    )  # fmt: skip
    assert 0.0 <= value <= optimum + 1e-9
    dense = lower_bound(Problem.single(cost, start, end), Stop(solution_limit=300))
    assert dense <= optimum + 1e-9


def test_the_sparse_bound_on_rounded_costs_never_exceeds_cp_sat() -> None:
    # 30 nodes, beyond Held-Karp: CP-SAT's proven optimum of the rounded costs.
    rng = np.random.default_rng(5)
    points = lattice(5, 1.45, 1)
    points = np.r_[points, points[rng.integers(0, 25, 5)]]
    cost = metric_cost(cdist(points, points), "EUC_2D")
    result = get_solver("cp-sat")(Problem.single(cost, 0, len(points) - 1), Stop.within(60.0))
    assert result.status == OPTIMAL
    value = sparse_lower_bound(
        points, 0, len(points) - 1, lambda r, c: cost[r, c], Stop(solution_limit=300),
        neighbours=2, metric="EUC_2D",
    )  # fmt: skip
    assert value <= result.length + 1e-9


def test_a_bound_above_the_route_is_an_internal_error(monkeypatch: pytest.MonkeyPatch) -> None:
    problem = sparse_problem_of(lattice(3, 1.0, 1), "euclidean")
    monkeypatch.setattr(sparse_routing_module, "sparse_lower_bound", lambda *a, **k: 1e9)
    with pytest.raises(InternalError, match=r"lower bound 1000000000\.0 is above the length"):
        sparse_routing(problem, Stop(solution_limit=10), seed=0)


def test_checked_bound_takes_float_noise_as_the_length_and_refuses_more() -> None:
    assert checked_bound(5.0, 7.0, "x") == 5.0
    assert checked_bound(7.0 + 1e-12, 7.0, "x") == 7.0
    with pytest.raises(InternalError):
        checked_bound(7.001, 7.0, "x")


def test_the_cli_exits_70_with_details_under_v(
    tmp_path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from mdpp_opt import cli
    from mdpp_opt.ordering.search import routing

    path = tmp_path / "i.json"
    tasks = [[float(x), float(y)] for x in range(5) for y in range(4)]
    path.write_text(json.dumps({"start": [0, 0], "end": [0, 0], "tasks": tasks}))
    out = tmp_path / "plan.json"
    monkeypatch.setattr(routing, "lower_bound", lambda *a, **k: 1e6)
    args = ["solve", str(path), "--solver", "routing", "--time-limit", "1", "-o", str(out)]
    assert cli.main([*args, "-v"]) == 70
    err = capsys.readouterr().err
    assert "Traceback" in err and "InternalError" in err and "is above the length" in err
    assert not out.exists()
