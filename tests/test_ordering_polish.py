"""The route polish: never worse, keeps the ends, repairs bad routes, repeats for a seed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from mdpp_opt.ordering import Problem, Stop, StopRequest
from mdpp_opt.ordering.problem import sequence_length
from mdpp_opt.ordering.search import polish_kernel as kernel
from mdpp_opt.ordering.search.polish import polish
from mdpp_opt.ordering.search.routing import routing
from tests.test_ordering_exact import assert_valid, problem


def random_route(k: int, start: int, end: int, seed: int) -> tuple[int, ...]:
    tasks = np.random.default_rng(seed).permutation(np.setdiff1d(np.arange(k), [start, end]))
    return (start, *map(int, tasks), end)


class CountingRequest(StopRequest):
    """A stop request that counts how often a search reads it once it is set."""

    def __init__(self) -> None:
        super().__init__()
        self.reads_after_set = 0

    @property
    def is_set(self) -> bool:
        value = super().is_set
        self.reads_after_set += value
        return value


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_polish_returns_a_valid_route_never_worse(closed: bool, seed: int) -> None:
    cost, start, end = problem(seed, 60, closed)
    route = random_route(60, start, end, seed)
    out = polish(Problem.single(cost, start, end), route, Stop(solution_limit=200), seed=seed)
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) <= sequence_length(cost, route) + 1e-9


@pytest.mark.parametrize("closed", [False, True])
def test_polish_repairs_a_random_route(closed: bool) -> None:
    cost, start, end = problem(11, 150, closed)
    route = random_route(150, start, end, 3)
    out = polish(Problem.single(cost, start, end), route, Stop(solution_limit=300))
    assert_valid(cost, start, end, out)
    # A random order of 150 points is several times longer than a good one; close to
    # what routing finds in a second.
    good = routing(
        Problem.single(cost, start, end), Stop.within(1), bound=False, polish=False
    ).length
    assert sequence_length(cost, out) < 1.05 * good
    assert sequence_length(cost, out) < 0.3 * sequence_length(cost, route)


def test_polish_does_not_worsen_a_good_route() -> None:
    cost, start, end = problem(2, 120, closed=False)
    good = routing(Problem.single(cost, start, end), Stop.within(1), bound=False, polish=False)
    out = polish(Problem.single(cost, start, end), good.sequence, Stop(solution_limit=500))
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) <= good.length + 1e-9


@pytest.mark.parametrize("closed", [False, True])
def test_polish_is_repeatable_for_a_seed(closed: bool) -> None:
    cost, start, end = problem(5, 100, closed)
    route = random_route(100, start, end, 1)
    runs = [
        polish(Problem.single(cost, start, end), route, Stop(solution_limit=300), seed=7)
        for _ in range(2)
    ]
    assert runs[0] == runs[1]


def test_polish_keeps_the_closing_arc_of_an_open_path() -> None:
    # start and end are each other's nearest neighbours, far from every task: a closed tour
    # would take the arc between them, the open path must not drop either end.
    rng = np.random.default_rng(4)
    points = np.vstack([[[0.0, 0.0], [0.0, 1.0]], rng.uniform(500, 600, size=(60, 2))])
    cost = np.linalg.norm(points[:, None] - points[None], axis=-1)
    start, end = 0, 1
    route = random_route(62, start, end, 2)
    out = polish(Problem.single(cost, start, end), route, Stop(solution_limit=300))
    assert out[0] == start and out[-1] == end
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) < sequence_length(cost, route)


def test_polish_skips_asymmetric_matrices() -> None:
    cost, start, end = problem(3, 40, closed=False, symmetric=False)
    route = random_route(40, start, end, 0)
    assert polish(Problem.single(cost, start, end), route, Stop(solution_limit=50)) == route


def test_polish_honours_stop_and_offers_improvements() -> None:
    cost, start, end = problem(9, 400, closed=False)
    route = random_route(400, start, end, 0)
    request = CountingRequest()
    offered: list[float] = []

    def offer(seq: tuple[int, ...], length: float) -> None:
        offered.append(length)
        request.set()

    out = polish(
        Problem.single(cost, start, end),
        route,
        Stop(deadline=time.monotonic() + 30, requests=(request,)),
        on_improvement=offer,
        offer_interval=0.0,
    )
    # The first poll after the request ends the search (once inside a local search, once in
    # the kick loop): no kick is tried after it.
    assert 1 <= request.reads_after_set <= 2
    assert offered and sequence_length(cost, out) <= offered[0] + 1e-6
    assert_valid(cost, start, end, out)


def test_routing_with_polish_beats_routing_alone() -> None:
    cost, start, end = problem(8, 300, closed=False)
    # Compiled first: a first compile after installation (about 15 s) must not eat the 2 s.
    assert kernel.ready()
    plain = routing(Problem.single(cost, start, end), Stop.within(2), bound=False, polish=False)
    polished = routing(Problem.single(cost, start, end), Stop.within(2), bound=False)
    assert_valid(cost, start, end, polished.sequence)
    assert polished.length <= plain.length * 1.001


@pytest.mark.parametrize("closed", [False, True])
def test_chain_moves_shorten_routes_that_2opt_and_or_opt_leave(
    closed: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mdpp_opt.ordering.search.polish as polish_module

    gains = 0
    for seed in range(6):
        cost, start, end = problem(20 + seed, 120, closed)
        route = random_route(120, start, end, seed)
        with monkeypatch.context() as patch:
            patch.setattr(polish_module, "CHAIN_DEPTH", 0)  # 2-opt and Or-opt only
            plain = polish(Problem.single(cost, start, end), route, Stop(solution_limit=0))
        # one local search, chains on
        chained = polish(Problem.single(cost, start, end), plain, Stop(solution_limit=0))
        assert_valid(cost, start, end, chained)
        assert sequence_length(cost, chained) <= sequence_length(cost, plain) + 1e-9
        gains += sequence_length(cost, chained) < sequence_length(cost, plain) - 1e-9
    # A 2-opt / Or-opt local optimum of 120 random points almost always has improving
    # Lin-Kernighan chains left.
    assert gains >= 4
