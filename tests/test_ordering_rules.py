"""Ordering rules (issue 27): every solver at the brute-force optimum with precedence pairs and
ends anywhere, one robot and fleets; the helpers; the problem's checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.problem import MAKESPAN, TOTAL, Problem
from mdpp_opt.ordering.registry import get_solver
from mdpp_opt.ordering.result import OPTIMAL
from mdpp_opt.ordering.rules import broken_pair, find_cycle, greedy_route, repair
from mdpp_opt.ordering.stop import Stop
from tests.rules_support import brute_force, keeps, random_pairs, rules_problem

EXACT = ("enumerate", "held-karp", "cp-sat")
ALL = (*EXACT, "routing", "auto")


def close(x: float, y: float) -> bool:
    return math.isclose(x, y, rel_tol=1e-6, abs_tol=1e-9)


SEARCH_SECONDS = {"routing": 1.0, "auto": 1.5}
"""The heuristics run to their limit; the exact solvers stop at their proof (cp-sat gets
10 s, far more than it needs, so a loaded machine cannot cut its proof short)."""


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    """Imports and first compiles (the Held-Karp bound) before any solver's clock runs, as
    ``solve`` does with :func:`~mdpp_opt.ordering.registry.prepared_solver`."""
    problem = rules_problem(0, 5, ("any",), 2)
    get_solver("cp-sat")(problem, Stop.within(20.0))
    get_solver("cp-sat", fleet=True)(rules_problem(0, 4, ("any", "closed"), 1), Stop.within(20.0))


def check_single(problem: Problem, name: str, time_limit: float | None = None) -> None:
    time_limit = time_limit or SEARCH_SECONDS.get(name, 10.0)
    result = get_solver(name)(problem, Stop.within(time_limit), seed=1)
    route = result.sequence
    assert route[0] == problem.start and route[-1] == problem.end
    assert sorted(route[1:-1]) == sorted(map(int, problem.tasks))
    assert keeps(route[1:-1], problem.precedence), (name, route, problem.precedence)
    optimum, _ = brute_force(problem)
    assert close(result.length, optimum), (name, result.length, optimum)
    if result.lower_bound is not None:
        assert result.lower_bound <= optimum * (1 + 1e-6) + 1e-9
    if name in EXACT or result.status == OPTIMAL:
        assert result.status == OPTIMAL


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize(
    ("seed", "t", "kind", "pairs"),
    [(1, 7, "any", 4), (2, 8, "open", 5), (3, 7, "closed", 3), (4, 6, "any", 0), (5, 8, "any", 7)],
)
def test_single_robot_at_the_brute_force_optimum(
    name: str, seed: int, t: int, kind: str, pairs: int
) -> None:
    check_single(rules_problem(seed, t, (kind,), pairs), name)


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("seed", range(10, 16))
def test_single_robot_nine_tasks(name: str, seed: int) -> None:
    kind = ("any", "open", "closed")[seed % 3]
    check_single(rules_problem(seed, 9, (kind,), 3 + seed % 5), name)


def check_fleet(problem: Problem, name: str, time_limit: float | None = None) -> None:
    time_limit = time_limit or SEARCH_SECONDS.get(name, 10.0)
    result = get_solver(name, fleet=True)(problem, Stop.within(time_limit), seed=1)
    assert broken_pair(result.routes, problem.precedence) is None, (name, result.routes)
    done = sorted(v for route in result.routes for v in route[1:-1])
    assert done == sorted(map(int, problem.tasks))
    makespan, total = brute_force(problem)
    lengths = [problem.length(route) for route in result.routes]
    if problem.objective == MAKESPAN:
        assert close(max(lengths), makespan), (name, lengths, makespan)
        assert close(sum(lengths), total), (name, lengths, total)
    else:
        assert close(sum(lengths), total), (name, lengths, total)
    if result.lower_bound is not None:
        value = makespan if problem.objective == MAKESPAN else total
        assert result.lower_bound <= value * (1 + 1e-6) + 1e-9
    if name in EXACT:
        assert result.status == OPTIMAL


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize(
    ("seed", "t", "robots", "pairs", "objective"),
    [
        (21, 6, ("any", "closed"), 3, MAKESPAN),
        (22, 6, ("open", "any"), 2, TOTAL),
        (23, 5, ("any", "any", "closed"), 2, MAKESPAN),
        (24, 6, ("closed", "closed"), 4, TOTAL),
    ],
)
def test_fleet_at_the_brute_force_optimum(
    name: str, seed: int, t: int, robots: tuple[str, ...], pairs: int, objective: str
) -> None:
    check_fleet(rules_problem(seed, t, robots, pairs, objective), name)


@pytest.mark.parametrize("name", ALL)
def test_fleet_limits_and_pairs_together(name: str) -> None:
    """A limit that forces the pairs' tasks apart from the long robot's route."""
    base = rules_problem(31, 6, ("any", "closed"), 3, MAKESPAN)
    free = brute_force(base)
    limited = Problem(
        base.cost,
        base.starts,
        base.ends,
        objective=MAKESPAN,
        max_lengths=[free[0] * 1.05, None],
        precedence=base.precedence,
    )
    check_fleet(limited, name)


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("seed", range(40, 44))
def test_fleet_eight_tasks(name: str, seed: int) -> None:
    robots = (("any", "closed"), ("open", "any"), ("closed", "closed"), ("any", "any"))[seed % 4]
    objective = (MAKESPAN, TOTAL)[seed % 2]
    check_fleet(rules_problem(seed, 8, robots, 4, objective), name, time_limit=None)


def test_end_any_is_the_best_open_path() -> None:
    """With the dummy end the optimum is the shortest path from the start through every task,
    ending at whichever task is best (checked against every order directly)."""
    import itertools

    problem = rules_problem(7, 6, ("any",), 0)
    cost, tasks = problem.cost, [int(v) for v in problem.tasks]
    best = min(
        sum(cost[a, b] for a, b in itertools.pairwise((problem.start, *order)))
        for order in itertools.permutations(tasks)
    )
    result = get_solver("held-karp")(problem)
    assert close(result.length, best)


def test_pairs_change_the_optimum() -> None:
    """Pairs against the free optimum's order: the solvers must pay for them (a test that
    ignored the pairs would pass on the free optimum)."""
    free = rules_problem(8, 7, ("open",), 0)
    route = get_solver("held-karp")(free).sequence
    reverse = [(route[i + 1], route[i]) for i in range(1, len(route) - 2, 2)]
    ruled = Problem.single(free.cost, free.start, free.end, reverse)
    result = get_solver("enumerate")(ruled)
    assert result.length > free.length(route) + 1e-9
    assert keeps(result.sequence[1:-1], reverse)
    for name in ("held-karp", "cp-sat", "routing"):
        seconds = SEARCH_SECONDS.get(name, 10.0)
        assert close(get_solver(name)(ruled, Stop.within(seconds)).length, result.length)


def test_repair_keeps_every_pair_and_a_kept_route() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        pairs = random_pairs(rng, range(1, 12), int(rng.integers(1, 15)))
        route = (0, *map(int, rng.permutation(range(1, 12))), 12)
        fixed = repair(route, pairs)
        assert fixed[0] == 0 and fixed[-1] == 12 and sorted(fixed) == sorted(route)
        assert broken_pair([fixed], pairs) is None
        assert repair(fixed, pairs) == fixed  # a route that keeps them comes back unchanged


def test_greedy_route_keeps_pairs() -> None:
    problem = rules_problem(9, 10, ("open",), 12)
    route = greedy_route(
        problem.cost, problem.start, problem.end, problem.tasks, problem.precedence
    )
    assert problem.respects(route) and route == problem.nearest_neighbour()


def test_find_cycle() -> None:
    assert find_cycle(4, [(0, 1), (1, 2), (2, 3)]) is None
    cycle = find_cycle(5, [(0, 1), (1, 2), (2, 3), (3, 1), (4, 0)])
    assert cycle is not None and sorted(cycle) == [1, 2, 3]
    assert find_cycle(100_000, [(i, i + 1) for i in range(99_999)]) is None  # no recursion


@pytest.mark.parametrize(
    ("pairs", "message"),
    [
        ([(2, 2)], "names one task twice"),
        ([(0, 2)], "is not a task"),
        ([(2, 3), (3, 4), (4, 2)], "cycle"),
        ([(2, 9)], "is not a task"),
    ],
)
def test_problem_refuses_bad_pairs(pairs: list[tuple[int, int]], message: str) -> None:
    cost = np.ones((6, 6))
    with pytest.raises(SolverError, match=message):
        Problem.single(cost, 0, 1, pairs)


@pytest.mark.parametrize("symmetric", [True, False])
def test_pair_polish_keeps_pairs_and_never_lengthens(symmetric: bool) -> None:
    from mdpp_opt.ordering.search.pair_polish import polish_keeping_pairs

    rng = np.random.default_rng(5)
    for seed in range(6):
        problem = rules_problem(seed, 30, ("open",), 25)
        cost = problem.cost if symmetric else problem.cost * rng.uniform(1, 2, problem.cost.shape)
        problem = Problem.single(cost, problem.start, problem.end, problem.precedence)
        start = repair(
            (problem.start, *map(int, rng.permutation(problem.tasks)), problem.end),
            problem.precedence,
        )
        polished = polish_keeping_pairs(problem, start, Stop().limited(30), seed=seed)
        assert polished[0] == start[0] and polished[-1] == start[-1]
        assert sorted(polished) == sorted(start)
        assert problem.respects(polished)
        # From a random order a local search always finds something (30 tasks).
        assert problem.length(polished) < problem.length(start) - 1e-9


def test_group_search_keeps_groups_on_one_route() -> None:
    from mdpp_opt.ordering.fleet.group_search import groups, improve_groups
    from mdpp_opt.ordering.fleet.objective import greedy_routes

    problem = rules_problem(6, 20, ("any", "closed", "open"), 12, TOTAL)
    start = greedy_routes(problem)
    assert start is not None and problem.respects(start)
    better = improve_groups(problem, start, Stop().limited(20), seed=1)
    assert problem.respects(better)
    assert sorted(v for r in better for v in r[1:-1]) == sorted(map(int, problem.tasks))
    total = sum(problem.length(r) for r in better)
    assert total <= sum(problem.length(r) for r in start) + 1e-9
    for group in groups(problem):
        assert len({next(i for i, r in enumerate(better) if v in r) for v in group}) == 1


def test_compare_flags_routes_that_break_a_pair() -> None:
    from dataclasses import replace

    from mdpp_opt.compare import compare, disagreements

    problem = rules_problem(12, 6, ("any",), 4)
    rows = compare(problem, 5.0, solvers=["enumerate", "held-karp"])
    assert [row.broken for row in rows] == ["", ""] and disagreements(rows) == []
    a, b = problem.precedence[0]
    faulty = replace(rows[0], solver="faulty", broken=f"precedence pair {(a, b)}")
    assert disagreements([*rows, faulty]) == [f"faulty breaks precedence pair {(a, b)}"]
    # What compare computes for a route that puts b before a.
    from mdpp_opt.compare import _broken

    route = rows[0].sequence
    swapped = tuple(b if v == a else a if v == b else v for v in route)
    assert _broken(problem, [swapped]) == f"precedence pair {(a, b)}"
