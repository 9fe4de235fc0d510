"""The fleet CP-SAT model: optimal against a brute force, safe bounds, limits, hints, stops."""

from __future__ import annotations

import itertools
import os
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mdpp_opt.ordering.fleet.cp_sat as fleet_cp_sat_module
from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import FEASIBLE, OPTIMAL, Incumbent, Problem, Stop, StopRequest
from mdpp_opt.ordering.fleet.cp_sat import (
    allowed_tasks,
    arc_bound,
    canonical,
    fleet_cp_sat,
    interchangeable_classes,
)
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    check_routes,
    fleet_result,
    greedy_routes,
    metric_closure,
    single_task_bound,
)
from mdpp_opt.ordering.objective import Objective

TOLERANCE = 1e-9  # the limits' relative slack, restated here so the reference stays independent


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def brute_force(
    cost: np.ndarray,
    starts: list[int],
    ends: list[int],
    objective: str,
    limits: list[float] | None,
) -> tuple[tuple[float, ...], tuple[tuple[int, ...], ...]] | None:
    """Reference optimum written independently of every solver: every assignment of the tasks
    to the robots, every order of each robot's tasks. ``None`` when no assignment keeps the
    limits."""
    m = len(starts)
    tasks = [v for v in range(len(cost)) if v not in set(starts) | set(ends)]

    def length(route: tuple[int, ...]) -> float:
        return float(sum(cost[a, b] for a, b in itertools.pairwise(route)))

    # Per robot and set of tasks, its shortest route within its limit.
    best_route: list[dict[tuple[int, ...], tuple[float, tuple[int, ...]] | None]] = []
    for r in range(m):
        table: dict[tuple[int, ...], tuple[float, tuple[int, ...]] | None] = {}
        for size in range(len(tasks) + 1):
            for subset in itertools.combinations(tasks, size):
                routes = [(starts[r], *order, ends[r]) for order in itertools.permutations(subset)]
                shortest = min((length(route), route) for route in routes)
                if limits is not None and shortest[0] > limits[r] * (1 + TOLERANCE):
                    table[subset] = None
                else:
                    table[subset] = shortest
        best_route.append(table)
    found = []
    for owner in itertools.product(range(m), repeat=len(tasks)):
        chosen = [
            best_route[r][tuple(t for t, o in zip(tasks, owner, strict=True) if o == r)]
            for r in range(m)
        ]
        if any(c is None for c in chosen):
            continue
        lengths = [c[0] for c in chosen]
        found.append(((max(lengths), sum(lengths)), tuple(c[1] for c in chosen)))
    if not found:
        return None
    # The optimum as the objective rule defines it (the least total among the makespans that
    # tie with the least one).
    key, routes = found[Objective(objective).best([k for k, _ in found])]
    return (key if objective == "makespan" else (key[1],)), routes


def fleet_instance(
    seed: int,
    n: int,
    m: int,
    *,
    closed: tuple[bool, ...] | None = None,
    one_depot: bool = False,
    kind: str = "euclidean",
) -> tuple[np.ndarray, list[int], list[int]]:
    """``n`` tasks and ``m`` robots, starts first, then the open robots' ends, then the tasks.

    ``one_depot``: every robot starts (and ends) at copies of one point, so the robots are
    interchangeable. ``kind``: ``euclidean``, ``integer`` (rounded up, still metric) or
    ``asymmetric`` (random, not metric).
    """
    rng = np.random.default_rng(seed)
    closed = closed if closed is not None else tuple(bool(rng.integers(2)) for _ in range(m))
    ends = []
    size = m
    for r in range(m):
        if closed[r]:
            ends.append(r)
        else:
            ends.append(size)
            size += 1
    size += n
    points = rng.uniform(0, 100, (size, 2))
    if one_depot:
        points[: size - n] = points[0]
    if kind == "asymmetric":
        cost = rng.uniform(1, 100, (size, size))
        np.fill_diagonal(cost, 0)
    else:
        cost = euclidean(points)
        if kind == "integer":
            cost = np.ceil(cost)
    return cost, list(range(m)), ends


def assert_valid(problem: Problem, routes: tuple[tuple[int, ...], ...]) -> None:
    check_routes(problem, routes, "cp-sat")  # one per robot, every task once, within limits


@settings(
    max_examples=int(os.environ.get("FLEET_EXAMPLES", 40)),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(0, 7),
    m=st.integers(1, 3),
    objective=st.sampled_from(["makespan", "total"]),
    limited=st.booleans(),
    one_depot=st.booleans(),
    kind=st.sampled_from(["euclidean", "integer", "asymmetric"]),
)
def test_cp_sat_optimum_equals_brute_force(
    seed: int, n: int, m: int, objective: str, limited: bool, one_depot: bool, kind: str
) -> None:
    if m * n > 15:  # the brute force's m^n assignments stay small
        n = 15 // m
    cost, starts, ends = fleet_instance(seed, n, m, one_depot=one_depot, kind=kind)
    limits = None
    if limited:
        rng = np.random.default_rng(seed + 1)
        limits = [float(rng.uniform(60, 300)) for _ in range(m)]
        if one_depot:  # one limit for all: the robots stay interchangeable
            limits = [limits[0]] * m
    problem = Problem(cost, starts, ends, objective=objective, max_lengths=limits)
    expected = brute_force(cost, starts, ends, objective, limits)
    if expected is None:
        with pytest.raises(InfeasibleLimits):
            fleet_cp_sat(problem, Stop.within(20))
        return
    result = fleet_cp_sat(problem, Stop.within(20))
    assert_valid(problem, result.routes)
    assert result.status == OPTIMAL
    assert result.key == pytest.approx(expected[0], rel=1e-6, abs=1e-9)
    assert result.lower_bound <= expected[0][0] + 1e-9
    assert arc_bound(problem, metric_closure(problem)) <= expected[0][0] * (1 + 1e-12)


@pytest.mark.parametrize("closed", [True, False])
def test_a_robot_may_do_nothing(closed: bool) -> None:
    """Every task beside robot 0: for the total, robot 1 stays at home (closed: its depot
    alone, every task skipped in its circuit) or goes straight to its end (open)."""
    tasks = [[1, 2], [2, 1], [2, 2], [1, 1]]
    if closed:  # depots 0 and 1, tasks 2..5
        points, ends = np.array([[0, 0], [90, 90], *tasks], dtype=float), [0, 1]
    else:  # starts 0 and 1, ends 2 and 3, tasks 4..7
        points, ends = np.array([[0, 0], [90, 90], [0, 3], [91, 91], *tasks], dtype=float), [2, 3]
    cost = euclidean(points)
    problem = Problem(cost, [0, 1], ends, objective="total")
    result = fleet_cp_sat(problem, Stop.within(10))
    assert_valid(problem, result.routes)
    assert result.routes[1] == (1, ends[1])
    expected = brute_force(cost, [0, 1], ends, "total", None)
    assert result.key == pytest.approx(expected[0])


def test_closed_robot_cannot_leave_its_tasks_circling_without_it() -> None:
    """Three tasks close together far from the only depot: a circuit of the tasks alone
    while the depot loops would be far shorter, and is no route."""
    points = np.array([[0, 0], [100, 0], [101, 0], [100, 1]], dtype=float)
    cost = euclidean(points)
    for objective in ("makespan", "total"):
        problem = Problem(cost, [0], [0], objective=objective)
        result = fleet_cp_sat(problem, Stop.within(10))
        assert_valid(problem, result.routes)
        assert result.value == pytest.approx(brute_force(cost, [0], [0], objective, None)[0][0])


@pytest.mark.parametrize("kind", ["euclidean", "integer"])
@pytest.mark.parametrize("objective", ["makespan", "total"])
def test_a_limit_equal_to_the_optimum_keeps_it(kind: str, objective: str) -> None:
    """The integer limits never cut a route of exactly its robot's float limit (integer costs:
    exactly; float costs: the relaxed limit of the module Notes)."""
    cost, starts, ends = fleet_instance(5, 6, 2, kind=kind)
    free = brute_force(cost, starts, ends, objective, None)
    lengths = [float(sum(cost[a, b] for a, b in itertools.pairwise(r))) for r in free[1]]
    problem = Problem(cost, starts, ends, objective=objective, max_lengths=lengths)
    result = fleet_cp_sat(problem, Stop.within(20))
    assert_valid(problem, result.routes)
    assert result.status == OPTIMAL
    assert result.key == pytest.approx(free[0], rel=1e-9)


@pytest.mark.parametrize("one_depot", [False, True])
@pytest.mark.parametrize("objective", ["makespan", "total"])
def test_tens_of_tasks_give_valid_routes_and_a_bound_below(objective: str, one_depot: bool) -> None:
    cost, starts, ends = fleet_instance(3, 25, 3, one_depot=one_depot)
    # Robots at one depot stay interchangeable (no limits), so the symmetry breaking is on.
    limits = None if one_depot else [250.0, 300.0, None]
    problem = Problem(cost, starts, ends, objective=objective, max_lengths=limits)
    incumbent = Incumbent()
    result = fleet_cp_sat(problem, Stop.within(3), incumbent=incumbent)
    assert_valid(problem, result.routes)
    assert result.status in (OPTIMAL, FEASIBLE)
    # At least the simple bound however little CP-SAT's LP got done in a short, shared run.
    assert single_task_bound(problem) <= result.lower_bound <= result.value
    assert incumbent.best is not None and incumbent.best.key == result.key
    greedy = greedy_routes(problem, allowed_tasks(problem))
    assert greedy is not None  # CP-SAT starts from the greedy insertion and never ends worse
    assert result.key <= fleet_result(problem, greedy).key


def test_proven_infeasible_limits_raise() -> None:
    """Each task alone is within the limit (20 of 30), both are not (40): only the model can
    tell."""
    points = np.array([[0, 0], [10, 0], [-10, 0]], dtype=float)
    problem = Problem(euclidean(points), [0], [0], max_lengths=[30.0])
    with pytest.raises(InfeasibleLimits, match="proven"):
        fleet_cp_sat(problem, Stop.within(10))


def test_a_task_out_of_every_reach_is_named() -> None:
    points = np.array([[0, 0], [50, 0], [30, 0], [25, 0]], dtype=float)
    problem = Problem(euclidean(points), [0, 1], [0, 1], max_lengths=[10.0, 10.0])
    with pytest.raises(InfeasibleLimits, match=r"\[2, 3\]"):
        fleet_cp_sat(problem, Stop.within(10))


@pytest.mark.parametrize("objective", ["makespan", "total"])
def test_an_optimal_hint_with_almost_no_time_is_kept(objective: str) -> None:
    cost, starts, ends = fleet_instance(8, 7, 2)
    expected, routes = brute_force(cost, starts, ends, objective, None)
    problem = Problem(cost, starts, ends, objective=objective)
    result = fleet_cp_sat(problem, Stop.within(0.01), hint=routes)
    assert_valid(problem, result.routes)
    assert result.key <= tuple(v * (1 + 1e-12) for v in expected)


def test_a_stop_before_the_search_returns_the_hint() -> None:
    cost, starts, ends = fleet_instance(9, 10, 2)
    problem = Problem(cost, starts, ends)
    hint = ((0, *map(int, problem.tasks), ends[0]), (1, ends[1]))
    request = StopRequest()
    request.set()
    incumbent = Incumbent()
    result = fleet_cp_sat(problem, Stop(requests=(request,)), hint=hint, incumbent=incumbent)
    assert result.status == FEASIBLE
    assert result.routes == hint
    assert incumbent.best.routes == hint


def test_a_hint_that_is_not_routes_of_the_problem_is_refused() -> None:
    cost, starts, ends = fleet_instance(9, 4, 2)
    problem = Problem(cost, starts, ends)
    with pytest.raises(SolverError, match="every task exactly once"):
        fleet_cp_sat(problem, hint=((0, ends[0]), (1, ends[1])))
    with pytest.raises(SolverError, match="one route per robot"):
        fleet_cp_sat(problem, hint=((0, *map(int, problem.tasks), ends[0]),))


def test_a_stop_request_ends_the_search_with_its_best() -> None:
    cost, starts, ends = fleet_instance(4, 30, 3, closed=(True, True, True))
    problem = Problem(cost, starts, ends)
    incumbent, request = Incumbent(), StopRequest()
    threading.Timer(0.5, request.set).start()
    stop = Stop.within(60) | Stop(requests=(request,))
    result = fleet_cp_sat(problem, stop, incumbent=incumbent)
    assert stop.requested and not Stop(deadline=stop.deadline).expired()
    assert result.status == FEASIBLE
    assert_valid(problem, result.routes)
    assert incumbent.best.key == result.key


def test_too_large_models_are_refused_before_any_work(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_work(*args: object) -> None:
        raise AssertionError("the model was built")

    monkeypatch.setattr(fleet_cp_sat_module, "_units", no_work)
    cost = euclidean(np.random.default_rng(0).uniform(0, 100, (303, 2)))
    problem = Problem(cost, [0, 1, 2], [0, 1, 2])
    with pytest.raises(SolverError, match=r"3 robots x 301\^2 = 271,803"):
        fleet_cp_sat(problem)


def test_no_task_is_the_direct_routes() -> None:
    cost = euclidean(np.array([[0, 0], [3, 4], [6, 8]], dtype=float))
    result = fleet_cp_sat(Problem(cost, [0, 1], [0, 2]))
    assert result.routes == ((0, 0), (1, 2))
    assert result.status == OPTIMAL


def test_robots_at_one_depot_are_interchangeable_and_others_not() -> None:
    cost, starts, ends = fleet_instance(2, 6, 3, closed=(True, True, False), one_depot=True)
    assert interchangeable_classes(Problem(cost, starts, ends)) == [[0, 1]]
    assert interchangeable_classes(Problem(cost, starts, ends, max_lengths=[90, 80, 90])) == []
    cost, starts, ends = fleet_instance(2, 6, 3, closed=(True, True, False))
    assert interchangeable_classes(Problem(cost, starts, ends)) == []


def test_canonical_routes_order_the_class_and_keep_the_lengths() -> None:
    cost, starts, ends = fleet_instance(2, 6, 3, closed=(True, True, True), one_depot=True)
    problem = Problem(cost, starts, ends)
    tasks = [int(t) for t in problem.tasks]
    routes = ((0, 0), (1, *tasks[3:], *tasks[:1], 1), (2, *tasks[1:3], 2))
    ordered = canonical(problem, routes, interchangeable_classes(problem))
    assert ordered == ((0, *tasks[3:], *tasks[:1], 0), (1, *tasks[1:3], 1), (2, 2))
    before = sorted(problem.length(r) for r in routes)
    assert sorted(problem.length(r) for r in ordered) == before  # the same floats, exactly


def test_the_bound_sees_copies_of_one_depot_at_distance_zero() -> None:
    """Robots at one depot are copies of a point, joined at cost 0; a closure that dropped the
    zero arcs put them apart and lifted the bound above the optimum."""
    cost, starts, ends = fleet_instance(111, 1, 2, closed=(False, False), one_depot=True)
    problem = Problem(cost, starts, ends, objective="total")
    expected = brute_force(cost, starts, ends, "total", None)[0][0]
    assert single_task_bound(problem) <= expected
    result = fleet_cp_sat(problem, Stop.within(10))
    assert result.status == OPTIMAL
    assert result.lower_bound <= expected


def test_a_stop_between_the_phases_proves_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """Phase 1 proves the makespan, the stop comes before phase 2: the total is not proven."""
    cost, starts, ends = fleet_instance(6, 6, 2)
    problem = Problem(cost, starts, ends)
    request = StopRequest()
    solve = fleet_cp_sat_module._solve
    phases = []

    def solve_then_stop(*args: object) -> object:
        status, solver = solve(*args)
        phases.append(solver.status_name(status))
        request.set()
        return status, solver

    monkeypatch.setattr(fleet_cp_sat_module, "_solve", solve_then_stop)
    result = fleet_cp_sat(problem, Stop.within(20) | Stop(requests=(request,)))
    assert phases == ["OPTIMAL"]
    assert result.status == FEASIBLE
    assert result.lower_bound == pytest.approx(result.makespan, rel=1e-7)


def test_no_routes_before_the_stop_and_none_proven_says_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without a hint, and with no greedy routes within the limits (forced here), a stop
    before CP-SAT's first solution leaves nothing: the error says nothing was proven."""
    monkeypatch.setattr(fleet_cp_sat_module, "greedy_routes", lambda *args: None)
    cost, starts, ends = fleet_instance(9, 10, 2)
    problem = Problem(cost, starts, ends, max_lengths=[500.0, 500.0])
    request = StopRequest()
    request.set()
    with pytest.raises(InfeasibleLimits, match="none is proven"):
        fleet_cp_sat(problem, Stop(requests=(request,)))
