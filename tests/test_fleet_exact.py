"""The two exact fleet solvers: they agree with each other (Hypothesis) and with a brute force,
one robot is the single-route optimum, and their size guards, stops and limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

import mdpp_opt.ordering.fleet.enumeration as enumeration
import mdpp_opt.ordering.fleet.subsets as subsets
from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.exact.held_karp import held_karp
from mdpp_opt.ordering.fleet.enumeration import candidate_count, enumerate_fleet
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    check_routes,
    greedy_routes,
    route_lengths,
)
from mdpp_opt.ordering.fleet.subsets import subset_dp
from mdpp_opt.ordering.problem import MAKESPAN, OBJECTIVES, TOTAL, Problem
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, OrderResult
from mdpp_opt.ordering.stop import Stop, StopRequest
from tests.fleet_support import brute_force, euclidean, layout, random_problem

SOLVERS = {"enumerate": enumerate_fleet, "held-karp": subset_dp}

DECIMALS = (0.1, 0.2, 0.3, 0.4, 0.6, 0.7)
"""Arc costs whose sums depend on their order in the last bit (``0.1 + 0.2 + 0.3``): equal
makespans come out a few ulps apart, and only the tolerance on ties keeps the totals right."""


def outcome(solver, problem: Problem) -> OrderResult | None:
    """The solver's result, or ``None`` when it proves the limits infeasible."""
    try:
        return solver(problem)
    except InfeasibleLimits:
        return None


@st.composite
def fleets(draw: st.DrawFn) -> Problem:
    """1-3 robots, open or closed, 0-7 tasks; coarse grid points (ties and duplicate points
    common), uniform points or an asymmetric integer matrix; either objective; no limits or
    limits from generous to impossible."""
    closed = draw(st.lists(st.booleans(), min_size=1, max_size=3))
    t = draw(st.integers(0, 7))
    starts, ends, k = layout(closed, t)
    kind = draw(st.sampled_from(["grid", "points", "matrix", "decimals"]))
    if kind == "grid":
        coords = st.tuples(st.integers(0, 6), st.integers(0, 6))
        cost = euclidean(np.array(draw(st.lists(coords, min_size=k, max_size=k)), dtype=float))
    elif kind == "points":
        coords = st.tuples(st.floats(0, 100), st.floats(0, 100))
        cost = euclidean(np.array(draw(st.lists(coords, min_size=k, max_size=k)), dtype=float))
    else:
        values = st.integers(0, 50) if kind == "matrix" else st.sampled_from(DECIMALS)
        entries = draw(st.lists(values, min_size=k * k, max_size=k * k))
        cost = np.array(entries, dtype=float).reshape(k, k)
        np.fill_diagonal(cost, 0)
    limits = None
    if draw(st.sampled_from([True, True, False])):  # limits in two cases of three
        # About a route's length when the robots share the tasks: limits from a third of it
        # (infeasible) to three times it (loose).
        scale = max(float(cost.max()), 1.0) * (1 + t / len(closed)) / 2
        # A robot without a limit in about one case of four.
        factor = st.one_of(*[st.floats(0.3, 3.0)] * 3, st.none())
        limits = [
            None if f is None else f * scale
            for f in draw(st.lists(factor, min_size=len(closed), max_size=len(closed)))
        ]
    objective = draw(st.sampled_from(OBJECTIVES))
    return Problem(cost, starts, ends, objective=objective, max_lengths=limits)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fleets())
def test_enumeration_and_subset_dp_agree(problem: Problem) -> None:
    note(
        f"starts {problem.starts}, ends {problem.ends}, {problem.objective}, limits "
        f"{problem.max_lengths}, cost\n{np.array2string(problem.cost, precision=17)}"
    )
    by_enumeration = outcome(enumerate_fleet, problem)
    by_dp = outcome(subset_dp, problem)
    assert (by_enumeration is None) == (by_dp is None)  # both prove infeasibility, or neither
    if by_dp is None:
        return
    for name, result in (("enumerate", by_enumeration), ("held-karp", by_dp)):
        check_routes(problem, result.routes, name)
        assert result.status == OPTIMAL
        assert result.lower_bound == result.value
    # The whole key: the makespan and then the total, or the total (whose optima may differ
    # in their makespans).
    assert by_dp.key == pytest.approx(by_enumeration.key, rel=1e-9, abs=1e-9)
    assert by_dp.length == pytest.approx(by_enumeration.length, rel=1e-9, abs=1e-9)
    if problem.objective == MAKESPAN:
        assert by_dp.makespan == pytest.approx(by_enumeration.makespan, rel=1e-9, abs=1e-9)


def test_makespans_equal_up_to_rounding_are_ties() -> None:
    # Without the tolerance, the two solvers pick makespans an ulp apart and then totals
    # far apart in about one of these cases in thirty.
    rng = np.random.default_rng(0)
    for _ in range(300):
        m, t = int(rng.integers(2, 4)), int(rng.integers(3, 6))
        cost = rng.choice(DECIMALS, size=(m + t, m + t))
        np.fill_diagonal(cost, 0)
        problem = Problem(cost, range(m), range(m), objective=MAKESPAN)
        by_enumeration, by_dp = enumerate_fleet(problem), subset_dp(problem)
        assert by_dp.key == pytest.approx(by_enumeration.key, rel=1e-9)


FIXED = [
    (1, 4, (True, False, True), MAKESPAN, None),
    (2, 6, (False, True), MAKESPAN, None),
    (3, 6, (True, True, True), TOTAL, None),
    (4, 5, (False, False, False), TOTAL, None),
    (5, 6, (True, False), MAKESPAN, (160.0, None)),
    (6, 6, (False, True, False), TOTAL, (200.0, 150.0, 150.0)),
]


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize(("seed", "t", "closed", "objective", "limits"), FIXED)
def test_exact_fleet_solver_matches_brute_force(
    name: str,
    seed: int,
    t: int,
    closed: tuple[bool, ...],
    objective: str,
    limits: tuple[float | None, ...] | None,
) -> None:
    problem = random_problem(seed, t, closed, objective, limits)
    reference = brute_force(problem)
    assert reference is not None
    key, routes = reference
    result = SOLVERS[name](problem)
    assert result.key == pytest.approx(key, rel=1e-9)
    # Uniform random points have no ties: the optimal routes are the brute force's, except
    # that a closed tour may run either way round.
    for got, want in zip(result.routes, routes, strict=True):
        assert got in (want, want if want[0] != want[-1] else want[::-1])


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("t", [1, 5, 7])
def test_one_robot_is_the_single_route_optimum(name: str, closed: bool, t: int) -> None:
    problem = random_problem(t, t, (closed,))
    single = held_karp(Problem.single(problem.cost, problem.starts[0], problem.ends[0]))
    result = SOLVERS[name](problem)
    assert result.length == pytest.approx(single.length, rel=1e-12)
    assert result.makespan == pytest.approx(single.length, rel=1e-12)


@pytest.mark.parametrize("name", SOLVERS)
def test_a_limit_moves_tasks_to_another_robot(name: str) -> None:
    # Total objective: robot 0 sits amid the tasks, robot 1 is 30 away. Unlimited, robot 0
    # does everything; limited to 6 it can do only the nearest few and robot 1 takes the rest.
    points = np.array([[0, 0], [30, 0], [1, 0], [0, 1], [-1, 0], [0, -1], [2, 2]], dtype=float)
    cost = euclidean(points)
    free = SOLVERS[name](Problem(cost, (0, 1), (0, 1), objective=TOTAL))
    assert free.routes[1] == (1, 1)
    problem = Problem(cost, (0, 1), (0, 1), objective=TOTAL, max_lengths=(6.0, None))
    result = SOLVERS[name](problem)
    lengths = route_lengths(problem, result.routes)
    assert lengths[0] <= 6.0 * (1 + 1e-9)
    assert len(result.routes[1]) > 2
    assert result.length == pytest.approx(brute_force(problem)[0][0], rel=1e-9)


@pytest.mark.parametrize("name", SOLVERS)
def test_infeasible_limits_say_so(name: str) -> None:
    problem = random_problem(7, 4, (True, True), max_lengths=(1.0, 1.0))
    with pytest.raises(InfeasibleLimits, match="no assignment of the tasks keeps every robot"):
        SOLVERS[name](problem)


def test_enumeration_refuses_too_many_candidates_before_any_work(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert candidate_count(8, 3) == math.factorial(8) * math.comb(10, 2)
    assert candidate_count(9, 3) <= enumeration.MAX_CANDIDATES < candidate_count(10, 2)

    def no_work(*args: object) -> None:
        raise AssertionError("scored candidates before refusing")

    monkeypatch.setattr(enumeration, "_segment_lengths", no_work)
    with pytest.raises(SolverError, match=r"refuses more than 20,000,000 \(got 10 tasks and 2 "):
        enumerate_fleet(random_problem(0, 10, (True, False)))
    with pytest.raises(SolverError, match=r"got 40 tasks and 3 robots: about \d\.\de50\)"):
        enumerate_fleet(random_problem(0, 40, (True, False, True)))
    with pytest.raises(SolverError, match="refuses 2000 robots for 2 tasks"):
        enumerate_fleet(random_problem(0, 2, (True,) * 2000))


def test_subset_dp_refuses_large_tables_before_allocating(monkeypatch: pytest.MonkeyPatch) -> None:
    assert subsets.max_tasks(3) >= 18

    def no_work(*args: object) -> None:
        raise AssertionError("filled a table before refusing")

    monkeypatch.setattr(subsets, "_paths", no_work)
    too_many = subsets.max_tasks(3) + 1
    with pytest.raises(SolverError, match=rf"held-karp needs [\d,]+ MiB for {too_many} tasks"):
        subset_dp(random_problem(0, too_many, (True, False, True)))
    # A tighter bound refuses a size that would otherwise run: the guard is what decides.
    monkeypatch.setattr(subsets, "MAX_TABLE_BYTES", subsets.table_bytes(8, 3))
    with pytest.raises(SolverError, match="at most 8 tasks"):
        subset_dp(random_problem(0, 9, (True, False, True)))


@pytest.mark.parametrize("name", SOLVERS)
@pytest.mark.parametrize("objective", OBJECTIVES)
def test_stop_before_start_returns_feasible_routes(name: str, objective: str) -> None:
    request = StopRequest()
    request.set()
    problem = random_problem(9, 7, (True, False, True), objective, (300.0, 300.0, 300.0))
    result = SOLVERS[name](problem, Stop.within(None, request))
    check_routes(problem, result.routes, name)
    assert result.status == FEASIBLE
    assert result.lower_bound is not None
    assert result.lower_bound <= SOLVERS[name](problem).value * (1 + 1e-9)
    # Without routes within the limits there is nothing to return.
    tight = random_problem(9, 7, (True, False, True), objective, (1.0, 1.0, 1.0))
    with pytest.raises(InfeasibleLimits, match="stopped before it found routes"):
        SOLVERS[name](tight, Stop.within(None, request))


def test_subset_dp_stopped_in_phase_two_keeps_the_optimal_makespan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    problem = random_problem(13, 7, (True, False, True))
    optimum = subset_dp(problem)
    phases = []

    def first_phase_only(costs, combine, t, stop):
        phases.append(combine)
        return split(costs, combine, t, stop) if len(phases) == 1 else None

    split = subsets._split
    monkeypatch.setattr(subsets, "_split", first_phase_only)
    result = subset_dp(problem)
    assert phases == [np.maximum, np.add]
    check_routes(problem, result.routes, "held-karp")
    assert result.status == FEASIBLE
    assert result.makespan == pytest.approx(optimum.makespan, rel=1e-9)
    assert result.lower_bound == pytest.approx(optimum.makespan, rel=1e-9)
    assert result.length >= optimum.length * (1 - 1e-9)


def test_enumeration_stopped_midway_keeps_its_best() -> None:
    problem = random_problem(10, 9, (True, False, True))
    optimum = subset_dp(problem)
    result = enumerate_fleet(problem, Stop.within(0.05))
    check_routes(problem, result.routes, "enumerate")
    assert result.status == FEASIBLE
    assert result.key >= tuple(v * (1 - 1e-9) for v in optimum.key)


def test_greedy_routes_are_valid_and_respect_limits() -> None:
    problem = random_problem(12, 7, (True, False, True), max_lengths=(250.0, 250.0, 250.0))
    routes = greedy_routes(problem)
    assert routes is not None
    check_routes(problem, routes, "greedy")
    assert greedy_routes(random_problem(12, 7, (True, False, True), max_lengths=(1.0,) * 3)) is None
