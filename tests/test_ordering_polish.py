"""The route polish: never worse, keeps the ends, repairs bad routes, repeats for a seed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from mdpp_opt.ordering import Incumbent
from mdpp_opt.ordering.base import sequence_length, task_nodes
from mdpp_opt.ordering.polish import polish
from mdpp_opt.ordering.routing import routing
from tests.test_ordering_exact import assert_valid, problem


def random_route(k: int, start: int, end: int, seed: int) -> tuple[int, ...]:
    tasks = np.random.default_rng(seed).permutation(task_nodes(k, start, end))
    return (start, *map(int, tasks), end)


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_polish_returns_a_valid_route_never_worse(closed: bool, seed: int) -> None:
    cost, start, end = problem(seed, 60, closed)
    route = random_route(60, start, end, seed)
    out = polish(cost, route, seed=seed, max_iterations=200)
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) <= sequence_length(cost, route) + 1e-9


@pytest.mark.parametrize("closed", [False, True])
def test_polish_repairs_a_random_route(closed: bool) -> None:
    cost, start, end = problem(11, 150, closed)
    route = random_route(150, start, end, 3)
    out = polish(cost, route, max_iterations=300)
    assert_valid(cost, start, end, out)
    # A random order of 150 points is several times longer than a good one; close to
    # what routing finds in a second.
    good = routing(cost, start, end, time_limit=1, bound=False, polish=False).length
    assert sequence_length(cost, out) < 1.05 * good
    assert sequence_length(cost, out) < 0.3 * sequence_length(cost, route)


def test_polish_does_not_worsen_a_good_route() -> None:
    cost, start, end = problem(2, 120, closed=False)
    good = routing(cost, start, end, time_limit=1, bound=False, polish=False)
    out = polish(cost, good.sequence, max_iterations=500)
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) <= good.length + 1e-9


@pytest.mark.parametrize("closed", [False, True])
def test_polish_is_repeatable_for_a_seed(closed: bool) -> None:
    cost, start, end = problem(5, 100, closed)
    route = random_route(100, start, end, 1)
    runs = [polish(cost, route, seed=7, max_iterations=300) for _ in range(2)]
    assert runs[0] == runs[1]


def test_polish_keeps_the_closing_arc_of_an_open_path() -> None:
    # start and end are each other's nearest neighbours, far from every task: a closed tour
    # would take the arc between them, the open path must not drop either end.
    rng = np.random.default_rng(4)
    points = np.vstack([[[0.0, 0.0], [0.0, 1.0]], rng.uniform(500, 600, size=(60, 2))])
    cost = np.linalg.norm(points[:, None] - points[None], axis=-1)
    start, end = 0, 1
    route = random_route(62, start, end, 2)
    out = polish(cost, route, max_iterations=300)
    assert out[0] == start and out[-1] == end
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) < sequence_length(cost, route)


def test_polish_skips_asymmetric_matrices() -> None:
    cost, start, end = problem(3, 40, closed=False, symmetric=False)
    route = random_route(40, start, end, 0)
    assert polish(cost, route, max_iterations=50) == route


def test_polish_honours_stop_and_offers_improvements() -> None:
    cost, start, end = problem(9, 400, closed=False)
    route = random_route(400, start, end, 0)
    incumbent = Incumbent()
    offered: list[float] = []
    polls_after_stop = [0]

    def offer(seq: tuple[int, ...], length: float) -> None:
        offered.append(length)
        incumbent.request_stop()

    def should_stop() -> bool:
        polls_after_stop[0] += incumbent.stop_requested
        return incumbent.stop_requested

    out = polish(
        cost,
        route,
        deadline=time.monotonic() + 30,
        should_stop=should_stop,
        on_improvement=offer,
        offer_interval=0.0,
    )
    # The first poll after the request ends the search (once inside a local search, once in
    # the kick loop): no kick is tried after it.
    assert 1 <= polls_after_stop[0] <= 2
    assert offered and sequence_length(cost, out) <= offered[0] + 1e-6
    assert_valid(cost, start, end, out)


def test_routing_with_polish_beats_routing_alone() -> None:
    cost, start, end = problem(8, 300, closed=False)
    plain = routing(cost, start, end, time_limit=2, bound=False, polish=False)
    polished = routing(cost, start, end, time_limit=2, bound=False)
    assert_valid(cost, start, end, polished.sequence)
    assert polished.length <= plain.length * 1.001


@pytest.mark.parametrize("closed", [False, True])
def test_chain_moves_shorten_routes_that_2opt_and_or_opt_leave(
    closed: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mdpp_opt.ordering.polish as polish_module

    gains = 0
    for seed in range(6):
        cost, start, end = problem(20 + seed, 120, closed)
        route = random_route(120, start, end, seed)
        with monkeypatch.context() as patch:
            patch.setattr(polish_module, "CHAIN_DEPTH", 0)  # 2-opt and Or-opt only
            plain = polish(cost, route, max_iterations=0)
        chained = polish(cost, plain, max_iterations=0)  # one local search, chains on
        assert_valid(cost, start, end, chained)
        assert sequence_length(cost, chained) <= sequence_length(cost, plain) + 1e-9
        gains += sequence_length(cost, chained) < sequence_length(cost, plain) - 1e-9
    # A 2-opt / Or-opt local optimum of 120 random points almost always has improving
    # Lin-Kernighan chains left.
    assert gains >= 4
