"""The keep rule as a smaller problem, cheapest insertion, and the solvers' start hooks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mdpp_opt.ordering.exact.held_karp import held_karp
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.stop import Stop
from mdpp_opt.replan.warm_start import insert_cheapest, reduce_kept, route_value


def points_problem(k: int, seed: int, routes: int = 1) -> Problem:
    xy = np.random.default_rng(seed).uniform(0, 100, size=(k, 2))
    cost = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    if routes == 1:
        return Problem.single(cost, 0, k - 1)
    return Problem(cost, list(range(routes)), list(range(k - routes, k)))


def test_kept_tasks_stay_first_and_the_rest_is_optimal():
    problem = points_problem(9, seed=3)
    kept = [5, 2]
    reduced = reduce_kept(problem, [kept])
    assert reduced is not None
    result = reduced.full_result(held_karp(reduced.problem))
    route = result.sequence
    assert route[:3] == (0, 5, 2)
    assert result.length == pytest.approx(problem.length(route), rel=1e-12)
    free = [v for v in range(1, 8) if v not in kept]
    best = min(problem.length((0, *kept, *order, 8)) for order in itertools.permutations(free))
    assert result.length == pytest.approx(best, rel=1e-12)
    # The optimum without the rule is shorter here, so the rule did bind.
    assert held_karp(problem).length < best - 1e-9


def test_route_lengths_of_the_reduced_fleet_problem_are_the_full_ones():
    problem = points_problem(10, seed=5, routes=2)  # starts 0, 1; ends 8, 9
    reduced = reduce_kept(problem, [[4, 6], []])
    assert reduced is not None
    small = reduced.problem
    rng = np.random.default_rng(0)
    free = [int(v) for v in small.tasks]
    for _ in range(20):
        rng.shuffle(free)
        cut = int(rng.integers(0, len(free) + 1))
        routes = [
            (small.starts[0], *free[:cut], small.ends[0]),
            (small.starts[1], *free[cut:], small.ends[1]),
        ]
        full = [reduced.full_route(route, r) for r, route in enumerate(routes)]
        assert full[0][:3] == (0, 4, 6)
        for route, whole in zip(routes, full, strict=True):
            assert small.length(route) == pytest.approx(problem.length(whole), rel=1e-12)
        assert route_value(small, routes).makespan == pytest.approx(
            route_value(problem, full).makespan, rel=1e-12
        )


def test_cheapest_insertion_puts_a_task_where_it_costs_least_after_the_kept():
    cost = np.abs(np.subtract.outer(np.arange(6.0), np.arange(6.0)))  # points on a line
    routes = [[0, 1, 2, 4, 5]]
    insert_cheapest(cost, routes, [3], [0])
    assert routes == [[0, 1, 2, 3, 4, 5]]
    routes = [[0, 4, 1, 5]]
    insert_cheapest(cost, routes, [3], [2])  # 0, 4, 1 fixed: only between 1 and 5
    assert routes == [[0, 4, 1, 3, 5]]


def test_routing_starts_from_the_initial_route():
    from mdpp_opt.ordering.search.routing import routing

    problem = points_problem(40, seed=2)
    rng = np.random.default_rng(1)
    initial = (0, *map(int, rng.permutation(np.arange(1, 39))), 39)
    # One solution allowed: OR-Tools' first is the route it was given.
    result = routing(problem, Stop(solution_limit=1), initial=initial, bound=False, polish=False)
    assert result.sequence == initial
    free = routing(problem, Stop(solution_limit=1), bound=False, polish=False)
    assert free.sequence != initial


def test_hinted_cp_sat_and_auto_accept_the_initial_route():
    from mdpp_opt.ordering.auto import auto, hinted_cp_sat

    problem = points_problem(20, seed=4)  # 18 tasks: auto routes, Held-Karp proves
    best = held_karp(problem)
    for solver in (auto, hinted_cp_sat):
        result = solver(problem, Stop.within(5.0), initial=best.sequence)
        assert result.length == pytest.approx(best.length, rel=1e-9)


def test_the_single_run_rule_matches_the_portfolio():
    from mdpp_opt.ordering.search.portfolio import POLISH_LANES, RUN_SECONDS_PER_NODE, merge_runs
    from mdpp_opt.replan.api import SINGLE_RUN_SECONDS_PER_NODE, _single_run

    assert POLISH_LANES * RUN_SECONDS_PER_NODE == SINGLE_RUN_SECONDS_PER_NODE
    for k, seconds in [(152, 0.1), (1002, 0.4), (152, 0.7), (1002, 5.0)]:
        assert _single_run(seconds, k) == (merge_runs(k, seconds, False, POLISH_LANES) == 1)
