"""The fleet routing solver, its moves between routes and its lower bound.

Small cases are checked against a brute force written here (every assignment of the tasks to
the robots, every order of each route), so the checks do not lean on another solver.
"""

from __future__ import annotations

import itertools
import math
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mdpp_opt.ordering import Incumbent, Problem, Stop, StopRequest, get_solver
from mdpp_opt.ordering.fleet import moves, search
from mdpp_opt.ordering.fleet.lower_bound import (
    chained_costs,
    fleet_lower_bound,
    single_task_bound,
)
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    check_routes,
    metric_closure,
    reach,
    route_lengths,
    within_limits,
)
from mdpp_opt.ordering.fleet.routing import _capacity, fleet_routing
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE
from mdpp_opt.ordering.problem import MAKESPAN, ROUTING_RESOLUTION


def score(problem: Problem, lengths) -> tuple[float, ...]:
    """``(longest, total)`` or ``(total,)``, compared exactly (lexicographically): a move that
    the rule accepts never raises it."""
    total = float(np.sum(lengths))
    return (float(np.max(lengths)), total) if problem.objective == MAKESPAN else (total,)


def closure_bound(problem: Problem) -> float:
    """The single-task bound computed another way, over the whole metric closure."""
    closure = metric_closure(problem)
    direct = closure[list(problem.starts), list(problem.ends)]
    if problem.objective != MAKESPAN:
        return float(direct.sum())
    bound = float(direct.max(initial=0.0))
    if len(problem.tasks):
        r = reach(problem, closure)
        limits = np.array([problem.limit(k) for k in range(problem.route_count)])
        r = np.where(r <= limits[:, None] * (1 + LIMIT_TOLERANCE), r, np.inf)
        bound = max(bound, float(r.min(axis=0).max()))
    return bound


# Rounds of the search (and OR-Tools solutions) that small cases need to reach the optimum;
# bounding the search by them, not by time, makes the outcome independent of the load.
SMALL_SOLUTION_LIMIT = 300


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def fleet_problem(
    seed: int,
    tasks: int,
    robots: int,
    *,
    closed: bool = False,
    objective: str = "makespan",
    symmetric: bool = True,
    max_lengths: list[float | None] | None = None,
) -> Problem:
    """Random points; robot ``r`` starts at node ``r`` and ends there (closed) or at node
    ``robots + r``; the rest are tasks. Asymmetric: each arc scaled by a random factor."""
    ends = robots if closed else 2 * robots
    rng = np.random.default_rng(seed)
    cost = euclidean(rng.uniform(0, 100, size=(tasks + ends, 2)))
    if not symmetric:
        cost = cost * rng.uniform(1.0, 1.6, size=cost.shape)
        np.fill_diagonal(cost, 0.0)
    starts = tuple(range(robots))
    stops = starts if closed else tuple(range(robots, 2 * robots))
    return Problem(cost, starts, stops, objective=objective, max_lengths=max_lengths)


def brute_force(problem: Problem) -> tuple[float, ...] | None:
    """The best objective key over every feasible plan (``None`` when none keeps the limits)."""
    tasks = [int(t) for t in problem.tasks]
    m = problem.route_count
    cost = problem.cost

    def best_route(r: int, subset: tuple[int, ...]) -> float:
        s, e = problem.starts[r], problem.ends[r]
        return min(
            sum(cost[a, b] for a, b in itertools.pairwise((s, *order, e)))
            for order in itertools.permutations(subset)
        )

    cache: dict[tuple[int, tuple[int, ...]], float] = {}
    best = None
    for owners in itertools.product(range(m), repeat=len(tasks)):
        lengths = []
        for r in range(m):
            subset = tuple(t for t, owner in zip(tasks, owners, strict=True) if owner == r)
            if (r, subset) not in cache:
                cache[(r, subset)] = best_route(r, subset)
            lengths.append(cache[(r, subset)])
        if not within_limits(problem, lengths):
            continue
        key = score(problem, lengths)
        if best is None or key < best:
            best = key
    return best


def assert_plan(problem: Problem, routes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """Routes are one per robot from its start to its end, every task once, within limits."""
    check_routes(problem, routes, "routing")
    return route_lengths(problem, routes)


def small_cases() -> st.SearchStrategy[Problem]:
    @st.composite
    def build(draw: st.DrawFn) -> Problem:
        robots = draw(st.integers(1, 3))
        tasks = draw(st.integers(1, 6 if robots < 3 else 5))
        return fleet_problem(
            draw(st.integers(0, 10_000)),
            tasks,
            robots,
            closed=draw(st.booleans()),
            objective=draw(st.sampled_from(["makespan", "total"])),
            symmetric=draw(st.booleans()),
        )

    return build()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_cases())
def test_routing_matches_brute_force(problem: Problem) -> None:
    optimum = brute_force(problem)
    result = fleet_routing(problem, Stop.within(60).limited(SMALL_SOLUTION_LIMIT))
    lengths = assert_plan(problem, result.routes)
    key = score(problem, lengths)
    assert result.key == pytest.approx(key, rel=1e-12)
    assert key >= tuple(v - 1e-9 for v in optimum)
    assert key == pytest.approx(optimum, rel=1e-9, abs=1e-9)
    # The bound certifies the gap and never exceeds the optimum.
    assert result.lower_bound is not None
    assert result.lower_bound <= optimum[0] + 1e-9


@pytest.mark.parametrize("objective", ["makespan", "total"])
def test_limits_are_kept(objective: str) -> None:
    # Robot 0 gets 70% of the unlimited optimal makespan (robot 1 no limit, so a plan
    # exists): the limit binds, and the brute force finds the best plan that keeps it.
    unlimited = brute_force(fleet_problem(3, 5, 2))
    limits = [0.7 * unlimited[0], None]
    problem = fleet_problem(3, 5, 2, objective=objective, max_lengths=limits)
    optimum = brute_force(problem)
    assert optimum is not None
    result = fleet_routing(problem, Stop.within(60).limited(SMALL_SOLUTION_LIMIT))
    lengths = assert_plan(problem, result.routes)
    assert lengths[0] <= limits[0] * (1 + 1e-9)
    assert score(problem, lengths) == pytest.approx(optimum, rel=1e-9)


def test_unreachable_task_is_infeasible() -> None:
    problem = fleet_problem(4, 4, 2, max_lengths=[1.0, 1.0])
    with pytest.raises(InfeasibleLimits, match="beyond every robot's max_length"):
        fleet_routing(problem, Stop.within(10).limited(20))


def test_no_plan_within_limits_is_infeasible() -> None:
    # Two tasks, each within one robot's reach alone, never both: no plan keeps the limit.
    cost = euclidean(np.array([[0.0, 0.0], [10.0, 0.0], [-10.0, 0.0]]))
    problem = Problem(cost, (0,), (0,), max_lengths=[25.0])
    with pytest.raises(InfeasibleLimits, match="no plan"):
        fleet_routing(problem, Stop.within(10).limited(20))


def test_capacity_never_admits_a_float_infeasible_route() -> None:
    problem = fleet_problem(5, 30, 2)
    ints, scale = problem.integer_costs(ROUTING_RESOLUTION)
    k = problem.size
    rng = np.random.default_rng(0)
    for _ in range(200):
        route = rng.permutation(k)
        float_length = float(problem.cost[route[:-1], route[1:]].sum())
        int_length = int(ints[route[:-1], route[1:]].sum())
        limit = float_length * rng.uniform(0.999999, 1.000001)
        # Whatever the limit, a route the model admits is within it in floats.
        if int_length <= _capacity(limit, scale, k):
            assert float_length <= limit
    assert _capacity(math.inf, scale, k) > int(ints.sum())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 10_000),
    st.integers(2, 30),
    st.integers(1, 4),
    st.booleans(),
    st.sampled_from([moves.MAKESPAN, moves.TOTAL]),
    st.booleans(),
)
def test_moves_never_worsen_and_keep_plans_valid(
    seed: int, tasks: int, robots: int, closed: bool, objective: int, symmetric: bool
) -> None:
    problem = fleet_problem(
        seed,
        tasks,
        robots,
        closed=closed,
        symmetric=symmetric,
        objective="makespan" if objective == moves.MAKESPAN else "total",
    )
    rng = np.random.default_rng(seed)
    owners = rng.integers(robots, size=tasks)
    order = rng.permutation(problem.tasks)
    start = [
        (s, *(int(t) for t, owner in zip(order, owners, strict=True) if owner == r), e)
        for r, (s, e) in enumerate(zip(problem.starts, problem.ends, strict=True))
    ]
    before = route_lengths(problem, start)
    near, adj, task_array, _ = search.kernel_arrays(problem)
    # Limits a little above the start's routes: every move must keep them.
    limit = before * rng.uniform(1.0, 1.3, size=robots) + 1e-9
    state = moves.routes_arrays(problem.size, start, problem.cost)
    work = moves.workspace(problem.size, state.seq.shape[1], seed)
    for v in task_array:
        moves.push(state, work, v)
    moves.local_search(
        problem.cost, near, state, limit, objective, problem.symmetric, task_array, work, True
    )
    after_routes = tuple(moves.as_routes(state))
    after = assert_plan(problem, after_routes)
    np.testing.assert_allclose(state.length, after, rtol=1e-9, atol=1e-9)
    assert np.all(after <= limit * (1 + 1e-12))
    assert score(problem, after) <= score(problem, before)
    # Ruin and recreate rounds: the best never worse than the local optimum, always valid.
    best = moves.routes_arrays(problem.size, list(after_routes), problem.cost)
    trial = moves.routes_arrays(problem.size, list(after_routes), problem.cost)
    moves.iterate(
        problem.cost, near, adj, limit, objective, problem.symmetric, task_array,
        state, trial, best, 30, 0.05, 0.001, max(2, tasks // 3), 5, 0.01, 0.001, work,
    )  # fmt: skip
    for candidate in (state, best):
        lengths = assert_plan(problem, tuple(moves.as_routes(candidate)))
        np.testing.assert_allclose(candidate.length, lengths, rtol=1e-9, atol=1e-9)
        assert np.all(lengths <= limit * (1 + 1e-12))
    assert score(problem, route_lengths(problem, moves.as_routes(best))) <= score(problem, after)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_cases())
def test_bound_never_exceeds_the_optimum(problem: Problem) -> None:
    optimum = brute_force(problem)
    bound = fleet_lower_bound(problem, Stop.within(5))
    assert 0.0 <= bound <= optimum[0] + 1e-9
    # The single-task bound (2m shortest-path runs) equals the same over the whole closure.
    assert single_task_bound(problem) == pytest.approx(closure_bound(problem), rel=1e-12)
    assert bound >= closure_bound(problem) - 1e-12


def test_single_task_bound_keeps_zero_cost_arcs() -> None:
    # Robot 0's start is a copy of node 2 (a task) at distance 0: the task costs robot 0
    # nothing to reach, which a graph that dropped zero-cost arcs would miss (and then bound
    # robot 0's reach of the task by the long way round, above the optimum).
    points = np.array([[0.0, 0.0], [50.0, 0.0], [0.0, 0.0], [0.0, 10.0]])
    cost = euclidean(points)
    problem = Problem(cost, (0, 1), (0, 1))
    optimum = brute_force(problem)
    assert single_task_bound(problem) <= optimum[0] + 1e-12
    assert closure_bound(problem) <= optimum[0] + 1e-12
    assert fleet_lower_bound(problem) <= optimum[0] + 1e-9


def test_chained_graph_holds_every_plan_at_its_length() -> None:
    # A plan's routes, chained robot after robot, are a cycle of the chained graph of the
    # same total: what makes its cheapest cycle (and so the Held-Karp bound) a bound.
    problem = fleet_problem(8, 6, 3, closed=True, objective="total")
    chained = chained_costs(problem)
    t = len(problem.tasks)
    where = {int(task): i for i, task in enumerate(problem.tasks)}
    routes = [(0, 3, 4, 0), (1, 5, 1), (2, 6, 7, 8, 2)]
    cycle = []
    for r, route in enumerate(routes):
        cycle += [t + 2 * r, *(where[v] for v in route[1:-1]), t + 2 * r + 1]
    cycle.append(cycle[0])
    length = sum(chained[a, b] for a, b in itertools.pairwise(cycle))
    assert length == pytest.approx(route_lengths(problem, routes).sum(), rel=1e-12)


def test_total_bound_is_close_on_a_larger_case() -> None:
    problem = fleet_problem(9, 60, 3, objective="total")
    result = fleet_routing(problem, Stop.within(30).limited(200))
    assert result.lower_bound is not None
    # The chained Held-Karp bound is a few percent below the plan (the simple bound, every
    # robot's own start-to-end distance, is far below it).
    assert 0.9 * result.length <= result.lower_bound <= result.length
    assert single_task_bound(problem) < 0.5 * result.lower_bound


def test_single_robot_without_limit_is_the_single_route_solver() -> None:
    problem = fleet_problem(10, 12, 1)
    result = fleet_routing(problem, Stop.within(30).limited(100))
    single = get_solver("routing")(
        Problem.single(problem.cost, problem.starts[0], problem.ends[0]),
        Stop.within(30).limited(100),
    )
    assert result.routes == single.routes
    assert result.makespan == pytest.approx(single.length)
    assert result.objective == "makespan"


def test_single_robot_with_limit() -> None:
    free = fleet_problem(11, 6, 1)
    optimum = brute_force(free)
    problem = fleet_problem(11, 6, 1, max_lengths=[optimum[0] * 1.01])
    result = fleet_routing(problem, Stop.within(60).limited(SMALL_SOLUTION_LIMIT))
    lengths = assert_plan(problem, result.routes)
    assert lengths[0] == pytest.approx(optimum[0], rel=1e-9)


def test_solution_limit_is_repeatable() -> None:
    problem = fleet_problem(12, 40, 3)
    runs = [fleet_routing(problem, Stop.within(60).limited(60), seed=5) for _ in range(2)]
    assert runs[0].routes == runs[1].routes


def test_incumbent_receives_the_result() -> None:
    problem = fleet_problem(13, 40, 3, objective="total")
    incumbent = Incumbent()
    result = fleet_routing(problem, Stop.within(30).limited(60), incumbent=incumbent)
    assert incumbent.best is not None
    assert incumbent.best.key == result.key
    assert incumbent.best.objective == "total"


def test_stop_request_ends_the_search() -> None:
    problem = fleet_problem(14, 150, 4, closed=True)
    request = StopRequest()
    timer = threading.Timer(1.0, request.set)
    timer.start()
    try:
        # Without the request this would search for ten minutes.
        result = fleet_routing(problem, Stop.within(600, request))
    finally:
        timer.cancel()
    assert_plan(problem, result.routes)
    assert result.lower_bound is None  # after a stop request the plan comes at once


def test_requested_before_the_start_still_gives_a_plan() -> None:
    problem = fleet_problem(15, 20, 2)
    request = StopRequest()
    request.set()
    result = fleet_routing(problem, Stop.within(600, request))
    assert_plan(problem, result.routes)


def test_registry_names_the_fleet_routing_solver() -> None:
    assert get_solver("routing", fleet=True) is fleet_routing
