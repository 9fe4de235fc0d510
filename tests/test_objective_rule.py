"""The one objective rule (issue 22 item 10, issue 23): every solver, the incumbent, compare and
the compiled fleet moves judge "better", "tied" and "proven" alike; CP-SAT's integer units
never let it call a plan optimal that an exact solver beats."""

from __future__ import annotations

import numpy as np
import pytest

from mdpp_opt.compare import CompareRow, disagreements
from mdpp_opt.ordering import Incumbent, Problem, Stop
from mdpp_opt.ordering.fleet import moves, warm
from mdpp_opt.ordering.fleet.cp_sat import fleet_cp_sat
from mdpp_opt.ordering.fleet.enumeration import enumerate_fleet
from mdpp_opt.ordering.fleet.objective import check_routes, fleet_result
from mdpp_opt.ordering.fleet.subsets import subset_dp
from mdpp_opt.ordering.objective import TIE, Objective, band, below, proves, ties
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, OrderResult


def near_tie_problem(seed: int, t: int = 6) -> Problem:
    """Two robots (closed tours at nodes 0 and 1), ``t`` tasks, arcs of 2 or 3 (a metric)
    plus noise below half of CP-SAT's integer unit; a third robot ``1e5`` away that can do no
    task makes the longest arc ``1e5`` and so the unit ``1e-3``. The integer model sees only
    the 2s and 3s: plans it ties, the floats tell apart by up to about ``1e-4`` relative, ten
    times the rule's tie."""
    rng = np.random.default_rng(seed)
    k = t + 3
    base = np.triu(rng.choice([2.0, 3.0], size=(k, k)), 1)
    noise = np.triu(rng.uniform(-0.45, 0.45, size=(k, k)) * 1e-3, 1)
    cost = base + base.T + noise + noise.T
    cost[2, :] = cost[:, 2] = 1e5
    np.fill_diagonal(cost, 0.0)
    return Problem(cost, (0, 1, 2), (0, 1, 2), max_lengths=(None, None, 1.0))


@pytest.mark.parametrize("seed", range(8))
def test_cp_sat_never_calls_optimal_a_plan_an_exact_solver_beats(seed: int) -> None:
    # Before the rule and phase 2's cap: 17 of 40 such cases had cp-sat's "optimal" plan beaten
    # by the subset programme's, 8 of them on both the makespan and the total.
    problem = near_tie_problem(seed)
    exact = subset_dp(problem, Stop.within(30))
    assert exact.status == OPTIMAL
    found = fleet_cp_sat(problem, Stop.within(30), num_workers=2)
    check_routes(problem, found.routes, "cp-sat")
    assert not found.better_than(exact)  # nothing beats a proven optimum
    if found.status == OPTIMAL:
        assert not exact.better_than(found)
    assert found.lower_bound is not None and not below(exact.value, found.lower_bound)


@pytest.mark.parametrize("seed", range(4))
def test_exact_fleet_solvers_agree_by_the_rule_on_near_ties(seed: int) -> None:
    problem = near_tie_problem(seed, t=5)
    by_dp = subset_dp(problem, Stop.within(30))
    by_enumeration = enumerate_fleet(problem, Stop.within(30))
    assert not by_dp.better_than(by_enumeration)
    assert not by_enumeration.better_than(by_dp)


def test_ties_and_band_agree() -> None:
    rng = np.random.default_rng(0)
    for value in rng.uniform(0.001, 1e6, size=200):
        edge = band(value)
        assert ties(value, edge) and not ties(value, edge * (1 + 4 * TIE))
        assert below(value, edge * (1 + 4 * TIE)) and not below(value, edge)
    assert ties(0.0, 0.0) and ties(np.inf, np.inf) and not ties(0.0, 1e-300)
    assert proves(10.0, 10.0 * (1 - TIE / 2)) and not proves(10.0, 10.0 * (1 - 2 * TIE))
    assert not proves(10.0, None)


def test_makespan_order_is_lexicographic_with_ties() -> None:
    rule = Objective("makespan")
    assert rule.better((10.0, 30.0), (10.1, 20.0))  # a shorter makespan wins
    assert rule.better((10.0 * (1 + TIE / 2), 20.0), (10.0, 30.0))  # tied: the total decides
    assert not rule.better((10.0, 30.0 * (1 - TIE / 2)), (10.0, 30.0))  # a tied total
    total = Objective("total")
    assert total.better((50.0, 20.0), (10.0, 30.0)) and not total.better((1, 30.0), (9, 30.0))
    keys = [(10.0, 40.0), (10.0 * (1 + TIE / 2), 30.0), (10.1, 20.0)]
    assert rule.best(keys) == 1 and total.best(keys) == 2


def test_the_compiled_moves_judge_as_the_rule() -> None:
    # moves.improves is the rule's compiled copy (and never raises the longest route).
    warm.ready()
    assert moves.TIE == TIE  # the kernel's copy (numba caches it with the kernel's file)
    rng = np.random.default_rng(1)
    for kind, code in (("makespan", moves.MAKESPAN), ("total", moves.TOTAL)):
        rule = Objective(kind)
        for _ in range(2000):
            mb, tb = rng.uniform(1, 100), rng.uniform(100, 200)
            scale = rng.choice([TIE / 4, TIE, 4 * TIE, 1e-3])
            ma = mb * (1 + rng.uniform(-1, 1) * scale)
            ta = tb * (1 + rng.uniform(-1, 1) * rng.choice([TIE / 4, 4 * TIE, 1e-3]))
            assert moves.ties(ma, mb) == ties(ma, mb)
            expected = rule.better((ma, ta), (mb, tb)) and (kind == "total" or ma <= mb)
            assert moves.improves(ma, ta, mb, tb, code) == expected


def test_the_incumbent_keeps_only_better_results_by_the_rule() -> None:
    incumbent = Incumbent()
    first = OrderResult.single((0, 1, 2), 100.0)
    incumbent.offer(first)
    incumbent.offer(OrderResult.single((0, 2, 1), 100.0 * (1 - TIE / 2)))  # a tie: kept out
    assert incumbent.best is first
    shorter = OrderResult.single((0, 2, 1), 100.0 * (1 - 2 * TIE))
    incumbent.offer(shorter)
    assert incumbent.best is shorter


def fleet_row(solver: str, makespan: float, total: float, status: str = OPTIMAL) -> CompareRow:
    return CompareRow(
        solver, status, total, makespan if status == OPTIMAL else None, 0.0, 0.1,
        makespan=makespan, objective="makespan",
    )  # fmt: skip


def test_compare_judges_by_the_rule() -> None:
    assert not disagreements([fleet_row("a", 10.0, 30.0), fleet_row("b", 10.0, 30.0 + 1e-9)])
    # Tied makespans, totals apart: two proofs contradict.
    assert disagreements([fleet_row("a", 10.0, 30.0), fleet_row("b", 10.0 * (1 + 1e-7), 31.0)])
    # A feasible plan better than a proven optimum contradicts it too.
    found = disagreements([fleet_row("a", 10.0, 30.0), fleet_row("r", 10.0, 29.0, FEASIBLE)])
    assert found and "better" in found[0]
    assert not disagreements([fleet_row("a", 10.0, 30.0), fleet_row("r", 10.0, 31.0, FEASIBLE)])


def test_fleet_result_and_the_rule_use_the_same_key() -> None:
    problem = near_tie_problem(0, t=4)
    routes = ((0, 3, 4, 0), (1, 5, 6, 1), (2, 2))
    result = fleet_result(problem, routes)
    rule = Objective("makespan")
    lengths = [problem.length(route) for route in routes]
    assert rule.key(lengths) == (result.makespan, result.length)
