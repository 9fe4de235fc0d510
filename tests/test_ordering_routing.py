"""The routing heuristic: never better than the optimum, reaches it on small instances."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import mdpp_opt.ordering.search.portfolio as portfolio
import mdpp_opt.ordering.search.routing as routing_module
from mdpp_opt.ordering import Incumbent, Problem, Stop, StopRequest, get_solver
from mdpp_opt.ordering.problem import ROUTING_RESOLUTION
from tests.test_ordering_exact import assert_valid, instances, problem

# Solutions of OR-Tools' local search that small instances (at most 7 tasks) need to reach the
# optimum; bounding the search by them, not by time, makes the outcome independent of load.
SMALL_SOLUTION_LIMIT = 200


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_routing_matches_enumeration(case: tuple[np.ndarray, int, int]) -> None:
    cost, start, end = case
    optimum = get_solver("enumerate")(Problem.single(cost, start, end)).length
    result = get_solver("routing")(
        Problem.single(cost, start, end),
        Stop.within(60).limited(SMALL_SOLUTION_LIMIT),  # the limit decides, not the time
        bound=False,
    )
    assert_valid(cost, start, end, result.sequence)
    assert result.length >= optimum - 1e-9
    assert result.length == pytest.approx(optimum, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("closed", [False, True])
def test_routing_reports_float_length_and_bound(closed: bool) -> None:
    cost, start, end = problem(5, 40, closed)
    result = get_solver("routing")(Problem.single(cost, start, end), Stop.within(1))
    assert_valid(cost, start, end, result.sequence)
    seq = np.array(result.sequence)
    assert result.length == pytest.approx(cost[seq[:-1], seq[1:]].sum(), rel=1e-12)
    assert result.lower_bound is not None
    assert 0.9 * result.length <= result.lower_bound <= result.length


def test_routing_solution_limit_is_repeatable() -> None:
    cost, start, end = problem(6, 80, closed=False)
    runs = [
        get_solver("routing")(
            Problem.single(cost, start, end), Stop.within(30).limited(100), bound=False
        )
        for _ in range(2)
    ]
    assert runs[0].sequence == runs[1].sequence


def test_integer_costs_scale() -> None:
    ints, scale = Problem.single(np.array([[0.0, 3.0], [3.0, 0.0]]), 0, 1).integer_costs(
        ROUTING_RESOLUTION
    )
    assert scale == 1.0 and ints[0, 1] == 3
    ints, scale = Problem.single(np.array([[0.0, 0.5], [2.5, 0.0]]), 0, 1).integer_costs(
        ROUTING_RESOLUTION
    )
    assert ints.max() == 10_000_000 and ints[0, 1] == 2_000_000


def test_routing_stops_on_request_and_offers_incumbent() -> None:
    cost, start, end = problem(7, 300, closed=True)
    incumbent, request = Incumbent(), StopRequest()
    threading.Timer(0.7, request.set).start()
    # How quickly the stop is honoured is the contract of tests/test_interrupt.py.
    result = get_solver("routing")(
        Problem.single(cost, start, end),
        Stop.within(30) | Stop(requests=(request,)),
        incumbent=incumbent,
        bound=False,
    )
    assert_valid(cost, start, end, result.sequence)
    assert incumbent.best is not None
    assert incumbent.best.length <= result.length + 1e-9


def test_subproblem_contracts_outside_stretches_into_chains() -> None:
    from mdpp_opt.ordering.search.routing_lns import subproblem

    sub = subproblem(10, np.array([2, 3, 7]))
    # fixed start 1, free 2 3, chain 4..6 as its two ends, free 7, fixed end 8
    assert sub.positions.tolist() == [1, 2, 3, 4, 6, 7, 8]
    assert sub.chains == ((3, 4),)
    assert (sub.first, sub.last) == (1, 8)
    single = subproblem(6, np.array([0, 2, 5]))  # a one-node gap is an ordinary node
    assert single.positions.tolist() == [0, 1, 2, 3, 4, 5]
    assert single.chains == ((3, 4),)


@pytest.mark.parametrize("closed", [False, True])
def test_region_search_on_long_route(closed: bool) -> None:
    from mdpp_opt.ordering.search.routing import routing as routing_solver

    cost, start, end = problem(8, 160, closed)
    first = routing_solver(
        Problem.single(cost, start, end), Stop.within(30).limited(1), bound=False, polish=False
    )
    result = routing_solver(
        Problem.single(cost, start, end), Stop.within(1.5), bound=False, polish=False
    )
    assert_valid(cost, start, end, result.sequence)
    assert result.length < first.length  # the regions improved the Christofides route
    again = [
        routing_solver(
            Problem.single(cost, start, end), Stop.within(60).limited(6), seed=4, bound=False
        )
        for _ in range(2)
    ]
    assert again[0].sequence == again[1].sequence
    assert_valid(cost, start, end, again[0].sequence)


def test_polish_lanes_change_nothing_but_the_speed(monkeypatch: pytest.MonkeyPatch) -> None:
    cost, start, end = problem(3, 120, closed=False)
    results = []
    for lanes in (1, 2):
        monkeypatch.setattr(portfolio, "POLISH_LANES", lanes)
        results.append(
            routing_module.routing(
                Problem.single(cost, start, end), Stop.within(60).limited(5), bound=False
            )
        )
        # Every lane has ended when routing returns.
        assert not [t for t in threading.enumerate() if t.name.startswith("mdpp-polish")]
    assert results[0].sequence == results[1].sequence
    assert_valid(cost, start, end, results[1].sequence)


@pytest.mark.parametrize("solver", ["routing", "cp-sat"])
def test_costs_below_1e_300_still_give_the_best_route(solver: str) -> None:
    # Found by hypothesis: tasks 5e-324 apart made routing's scale overflow to infinity (NaN
    # costs, "found no route") and would have made CP-SAT's bound floor raise.
    tiny = 5e-324
    points = np.array([0.0, 0.0, 1.0, 3.0, 2.0]) * tiny
    cost = np.abs(points[:, None] - points[None, :])
    best = get_solver("enumerate")(Problem.single(cost, 0, 4)).length
    result = get_solver(solver)(Problem.single(cost, 0, 4), Stop.within(5))
    assert sorted(result.sequence) == list(range(5))
    assert result.length == best
