"""The Held-Karp 1-tree lower bound: never above the optimum, and close to it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.bounds.lower_bound import lower_bound, one_tree
from tests.test_ordering_exact import instances, problem


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_bound_never_above_optimum(case: tuple[np.ndarray, int, int]) -> None:
    cost, start, end = case
    optimum = get_solver("enumerate")(Problem.single(cost, start, end)).length
    assert lower_bound(Problem.single(cost, start, end), Stop.within(1)) <= optimum + 1e-9


@pytest.mark.parametrize("closed", [False, True])
def test_bound_valid_for_asymmetric_costs(closed: bool) -> None:
    for seed in range(5):
        cost, start, end = problem(100 + seed, 9, closed, symmetric=False)
        optimum = get_solver("held-karp")(Problem.single(cost, start, end)).length
        assert lower_bound(Problem.single(cost, start, end), Stop.within(1)) <= optimum + 1e-9


@pytest.mark.parametrize(("seed", "closed"), [(1, False), (2, True), (3, False)])
def test_bound_within_two_percent_on_euclidean(seed: int, closed: bool) -> None:
    cost, start, end = problem(seed, 19, closed)
    optimum = get_solver("held-karp")(Problem.single(cost, start, end)).length
    bound = lower_bound(Problem.single(cost, start, end), Stop.within(5))
    assert 0.98 * optimum <= bound <= optimum + 1e-9


def test_integer_costs_give_integer_bound() -> None:
    cost, start, end = problem(4, 15, closed=True)
    cost = np.rint(cost)
    bound = lower_bound(Problem.single(cost, start, end), Stop.within(2))
    assert bound == int(bound)
    assert bound <= get_solver("held-karp")(Problem.single(cost, start, end)).length


def test_bound_is_exact_when_the_one_tree_is_a_path() -> None:
    # Points on a line, start and end at the two extremes: the MST is the optimal path.
    points = np.array([[0.0, 0.0], [3.0, 0.0], [1.0, 0.0], [2.0, 0.0], [5.0, 0.0]])
    cost = np.abs(points[:, None, 0] - points[None, :, 0])
    assert lower_bound(Problem.single(cost, 0, 4)) == pytest.approx(5.0)


def test_one_tree_degrees_and_weight() -> None:
    cost, start, end = problem(5, 7, closed=False)
    weight, degree = one_tree(cost, start, end, np.zeros(7))
    assert degree.sum() == 2 * 7  # a 1-tree on n nodes has n edges
    assert degree[start] == 2
    assert weight <= get_solver("enumerate")(Problem.single(cost, start, end)).length + 1e-9
