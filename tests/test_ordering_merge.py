"""Tour merging: the best route over the union of a few routes' arcs."""

from __future__ import annotations

import threading

import pytest

from mdpp_opt.ordering import Problem, Stop, StopRequest
from mdpp_opt.ordering.exact.held_karp import held_karp
from mdpp_opt.ordering.problem import sequence_length
from mdpp_opt.ordering.search.merge import merge_routes
from mdpp_opt.ordering.search.polish import polish
from tests.test_ordering_exact import assert_valid, problem
from tests.test_ordering_polish import random_route


def with_swap(route: tuple[int, ...], at: int) -> tuple[int, ...]:
    """``route`` with the tasks at positions ``at`` and ``at + 1`` swapped."""
    out = list(route)
    out[at], out[at + 1] = out[at + 1], out[at]
    return tuple(out)


class SetWhileMerging(StopRequest):
    """A stop request that holds once CP-SAT runs (its ``mdpp-merge`` thread is alive), and
    counts how often it was read then."""

    def __init__(self) -> None:
        super().__init__()
        self.polls_while_merging = 0

    @property
    def is_set(self) -> bool:
        merging = any(t.name == "mdpp-merge" for t in threading.enumerate())
        self.polls_while_merging += merging
        return merging


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_merge_of_two_damaged_copies_recovers_the_optimum(closed: bool, seed: int) -> None:
    # Each copy of the optimal route is damaged in a different place; the union of their arcs
    # holds every arc of the optimum, which the merge must find, shorter than both copies.
    cost, start, end = problem(40 + seed, 14, closed)
    optimum = held_karp(Problem.single(cost, start, end))
    first, second = with_swap(optimum.sequence, 2), with_swap(optimum.sequence, 8)
    assert min(sequence_length(cost, first), sequence_length(cost, second)) > optimum.length
    merged = merge_routes(Problem.single(cost, start, end), [first, second], Stop.within(10))
    assert_valid(cost, start, end, merged)
    assert sequence_length(cost, merged) == pytest.approx(optimum.length, rel=1e-9)


@pytest.mark.parametrize("closed", [False, True])
def test_merge_is_never_longer_than_the_best_route(closed: bool) -> None:
    shorter = 0
    for seed in range(4):
        cost, start, end = problem(7 + seed, 120, closed)
        ordering = Problem.single(cost, start, end)
        # Plain local searches from random orders end in different local optima.
        routes = [
            polish(ordering, random_route(120, start, end, r), Stop(solution_limit=0), seed=r)
            for r in range(4)
        ]
        merged = merge_routes(ordering, routes, Stop.within(10))
        assert_valid(cost, start, end, merged)
        best = min(sequence_length(cost, route) for route in routes)
        assert sequence_length(cost, merged) <= best + 1e-9
        shorter += sequence_length(cost, merged) < best - 1e-9
    # They differ in many places: the merge combines the better choices.
    assert shorter >= 2


def test_merge_of_one_route_returns_it() -> None:
    cost, start, end = problem(3, 30, closed=False)
    route = random_route(30, start, end, 1)
    assert merge_routes(Problem.single(cost, start, end), [route], Stop.within(1)) == route


def test_merge_stops_on_request() -> None:
    cost, start, end = problem(5, 200, closed=False)
    routes = [random_route(200, start, end, r) for r in range(6)]  # a dense union: slow
    request = SetWhileMerging()
    merged = merge_routes(
        Problem.single(cost, start, end), routes, Stop.within(30) | Stop(requests=(request,))
    )
    assert request.polls_while_merging  # polled while CP-SAT ran
    assert_valid(cost, start, end, merged)
    assert sequence_length(cost, merged) <= min(sequence_length(cost, r) for r in routes) + 1e-9
