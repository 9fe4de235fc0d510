"""Ordering over a sparse F: the greedy first route, the sparse routing solver and its bound.

Each is compared with what the dense F gives on the same instance: the exact optimum on small
ones (Held-Karp), the dense routing solver on larger ones.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mdpp_opt.generate import generate_instance
from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.geometry.sparse_distances import sparse_distances
from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.result import Incumbent
from mdpp_opt.ordering.sparse.greedy import greedy_route
from mdpp_opt.ordering.sparse.sparse_problem import SparseProblem
from mdpp_opt.ordering.sparse.sparse_routing import default_time_limit, sparse_routing


def both(instance):
    dense = distance_matrix(instance)
    sparse = sparse_distances(instance)
    k = sparse.size
    return Problem.single(dense.distances, 0, k - 1), SparseProblem(sparse, 0, k - 1)


def is_route(route: tuple[int, ...], k: int) -> bool:
    return route[0] == 0 and route[-1] == k - 1 and sorted(route) == list(range(k))


# One map per end (open and closed) by default; more seeds with -m slow.
@pytest.mark.parametrize(
    "seed", [1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)]
)
@pytest.mark.parametrize("closed", [False, True])
def test_the_greedy_route_visits_every_node_once_between_the_ends(seed: int, closed: bool) -> None:
    instance = generate_instance(8, 500, seed=seed, kind="nonconvex")
    if closed:
        instance = dataclasses.replace(instance, end=instance.start)
    dense, sparse = both(instance)
    route = greedy_route(sparse)
    assert is_route(route, sparse.size)
    # Greedy is a reasonable start: never far above what the dense routing solver finds.
    good = get_solver("routing")(dense, Stop.within(2.0), bound=False)
    assert sparse.length(route) == pytest.approx(dense.length(route), rel=1e-9)
    assert sparse.length(route) <= 1.4 * good.length


def test_sparse_problem_lengths_are_the_dense_ones() -> None:
    dense, sparse = both(generate_instance(6, 300, seed=4, kind="warehouse"))
    rng = np.random.default_rng(0)
    for _ in range(5):
        route = (0, *map(int, 1 + rng.permutation(300)), 301)
        assert sparse.length(route) == pytest.approx(dense.length(route), rel=1e-9)
    assert sparse.symmetric and not sparse.integral
    assert sparse.tasks.tolist() == list(range(1, 301))


@pytest.mark.parametrize("seed", range(6))
def test_on_small_instances_routing_and_its_bound_bracket_the_optimum(seed: int) -> None:
    instance = generate_instance(4, 12, seed=seed, kind="nonconvex")
    dense, sparse = both(instance)
    optimum = get_solver("held-karp")(dense).length
    result = sparse_routing(sparse, Stop.within(0.5), seed=seed)
    assert is_route(result.sequence, sparse.size)
    assert result.length == pytest.approx(dense.length(result.sequence), rel=1e-9)
    assert result.length >= optimum * (1 - 1e-9)
    assert result.length <= optimum * 1.001  # twelve tasks: the polish finds the optimum
    assert result.lower_bound is not None
    assert result.lower_bound <= optimum * (1 + 1e-9)


def test_on_hundreds_of_tasks_it_matches_the_dense_routing_solver() -> None:
    instance = generate_instance(8, 400, seed=8, kind="nonconvex")
    dense, sparse = both(instance)
    reference = get_solver("routing")(dense, Stop.within(4.0))
    incumbent = Incumbent()
    result = sparse_routing(sparse, Stop.within(4.0), incumbent=incumbent)
    assert is_route(result.sequence, sparse.size)
    assert result.length <= 1.01 * reference.length
    assert result.lower_bound is not None and result.lower_bound <= reference.length
    assert incumbent.best is not None and incumbent.best.length == pytest.approx(result.length)


def test_a_solution_limit_makes_a_run_repeat() -> None:
    _, sparse = both(generate_instance(6, 300, seed=9, kind="convex"))
    first = sparse_routing(sparse, Stop(solution_limit=200), seed=3, bound=False)
    again = sparse_routing(sparse, Stop(solution_limit=200), seed=3, bound=False)
    assert first.sequence == again.sequence


def test_the_default_time_grows_with_the_size_within_its_limits() -> None:
    assert default_time_limit(1_000) == 10.0
    assert default_time_limit(10_002) == pytest.approx(20.004)
    assert default_time_limit(100_002) == pytest.approx(200.004)
    assert default_time_limit(10**7) == 300.0
