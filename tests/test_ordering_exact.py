"""Every exact ordering solver: a permutation from start to end, optimal against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import EXACT_SOLVERS, OPTIMAL, Problem, Stop, get_solver
from mdpp_opt.ordering.problem import sequence_length


def brute_force(cost: np.ndarray, start: int, end: int) -> float:
    """Reference optimum written independently of every solver: a plain loop over orders."""
    tasks = Problem.single(cost, start, end).tasks.tolist()
    best = np.inf
    for order in itertools.permutations(tasks):
        seq = (start, *order, end)
        best = min(best, sum(cost[a, b] for a, b in itertools.pairwise(seq)))
    return float(best)


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def assert_valid(cost: np.ndarray, start: int, end: int, sequence: tuple[int, ...]) -> None:
    assert sequence[0] == start
    assert sequence[-1] == end
    inner = sorted(sequence[1:-1])
    assert inner == Problem.single(cost, start, end).tasks.tolist()


def problem(seed: int, k: int, closed: bool, symmetric: bool = True) -> tuple[np.ndarray, int, int]:
    rng = np.random.default_rng(seed)
    if symmetric:
        cost = euclidean(rng.uniform(0, 100, size=(k, 2)))
    else:
        cost = rng.uniform(1, 100, size=(k, k))
        np.fill_diagonal(cost, 0)
    start = int(rng.integers(k))
    end = start if closed else int((start + 1 + rng.integers(k - 1)) % k)
    return cost, start, end


@pytest.mark.parametrize("name", EXACT_SOLVERS)
@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("symmetric", [True, False])
@pytest.mark.parametrize("k", [2, 3, 4, 6, 9])
def test_exact_solver_is_optimal(name: str, k: int, closed: bool, symmetric: bool) -> None:
    if closed and k < 2:
        pytest.skip("needs a start")
    cost, start, end = problem(k * 31 + closed * 7 + symmetric, k, closed, symmetric)
    result = get_solver(name)(Problem.single(cost, start, end), Stop.within(20))
    assert_valid(cost, start, end, result.sequence)
    assert result.status == OPTIMAL
    assert result.length == pytest.approx(sequence_length(cost, result.sequence), rel=1e-12)
    assert result.length == pytest.approx(brute_force(cost, start, end), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name", EXACT_SOLVERS)
def test_exact_solver_on_single_node_closed_tour(name: str) -> None:
    result = get_solver(name)(Problem.single(np.zeros((1, 1)), 0, 0))
    assert result.sequence == (0, 0)
    assert result.length == 0


@pytest.mark.parametrize("name", EXACT_SOLVERS)
def test_exact_solver_with_duplicate_points(name: str) -> None:
    points = np.array([[0, 0], [5, 5], [5, 5], [0, 0], [9, 1], [5, 5], [9, 1]], dtype=float)
    cost = euclidean(points)
    result = get_solver(name)(Problem.single(cost, 0, 6), Stop.within(20))
    assert_valid(cost, 0, 6, result.sequence)
    assert result.length == pytest.approx(brute_force(cost, 0, 6), abs=1e-9)


@st.composite
def instances(draw: st.DrawFn) -> tuple[np.ndarray, int, int]:
    k = draw(st.integers(3, 9))
    # Coarse integer grid coordinates make ties and duplicate points (zero distances) common.
    coords = draw(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=k, max_size=k))
    cost = euclidean(np.array(coords, dtype=float))
    start = draw(st.integers(0, k - 1))
    end = draw(st.one_of(st.just(start), st.integers(0, k - 1)))
    return cost, start, end


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_exact_solvers_agree(case: tuple[np.ndarray, int, int]) -> None:
    cost, start, end = case
    reference = get_solver("enumerate")(Problem.single(cost, start, end)).length
    for name in EXACT_SOLVERS:
        result = get_solver(name)(Problem.single(cost, start, end), Stop.within(20))
        assert_valid(cost, start, end, result.sequence)
        assert result.length == pytest.approx(reference, rel=1e-9, abs=1e-9), name


def test_enumerate_refuses_eleven_tasks() -> None:
    cost, start, end = problem(0, 13, closed=False)
    with pytest.raises(SolverError, match="refuses more than 10 tasks"):
        get_solver("enumerate")(Problem.single(cost, start, end))


def test_enumerate_accepts_ten_tasks() -> None:
    cost, start, end = problem(1, 12, closed=False)
    result = get_solver("enumerate")(Problem.single(cost, start, end))
    assert_valid(cost, start, end, result.sequence)


def test_unknown_solver_name() -> None:
    with pytest.raises(SolverError, match=r"unknown solver 'fastest' \(choose from auto, "):
        get_solver("fastest")


@pytest.mark.parametrize("bad", [np.ones((2, 3)), -np.ones((3, 3)), np.full((3, 3), np.inf)])
def test_bad_matrix_is_refused(bad: np.ndarray) -> None:
    with pytest.raises(SolverError):  # by the Problem, before any solver runs
        get_solver("enumerate")(Problem.single(bad, 0, 1))


def test_held_karp_memory_guard_refuses_before_allocating(monkeypatch: pytest.MonkeyPatch) -> None:
    import mdpp_opt.ordering.exact.held_karp as module

    assert module.max_tasks() >= 18
    cost, start, end = problem(2, module.max_tasks() + 3, closed=False)
    with pytest.raises(SolverError, match=r"held-karp needs .* GiB for \d+ tasks"):
        module.held_karp(Problem.single(cost, start, end))
    # A tighter limit refuses a size that would otherwise run: the guard is what decides.
    monkeypatch.setattr(module, "MAX_TABLE_BYTES", module.table_bytes(8))
    cost, start, end = problem(3, 11, closed=False)
    with pytest.raises(SolverError, match="at most 8 tasks"):
        module.held_karp(Problem.single(cost, start, end))


def test_held_karp_beyond_enumeration() -> None:
    cost, start, end = problem(4, 16, closed=True)
    result = get_solver("held-karp")(Problem.single(cost, start, end))
    assert_valid(cost, start, end, result.sequence)
    routed = get_solver("routing")(Problem.single(cost, start, end), Stop.within(0.5), bound=False)
    assert result.length <= routed.length + 1e-9


@pytest.mark.parametrize(("tasks", "chosen"), [(5, "enumerate"), (12, "held-karp"), (19, "cp-sat")])
def test_auto_picks_by_size_and_is_optimal(tasks: int, chosen: str) -> None:
    cost, start, end = problem(tasks, tasks + 2, closed=False)
    result = get_solver("auto")(Problem.single(cost, start, end), Stop.within(30))
    assert result.solver == chosen
    assert result.status == OPTIMAL
    reference = get_solver("held-karp")(Problem.single(cost, start, end))
    assert result.length == pytest.approx(reference.length, rel=1e-9)


def test_auto_uses_routing_for_long_lists() -> None:
    cost, start, end = problem(9, 230, closed=True)
    result = get_solver("auto")(Problem.single(cost, start, end), Stop.within(2))
    assert result.solver == "routing"
    assert_valid(cost, start, end, result.sequence)
    assert result.lower_bound is not None and result.lower_bound <= result.length
