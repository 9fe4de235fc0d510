"""The ordering core every solver shares: the problem, the stop, the registry, the circuit."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from ortools.sat.python import cp_model

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import OPTIMAL, Problem, Stop, StopRequest, get_solver
from mdpp_opt.ordering.exact.circuit import arcs_allowed, circuit_model
from mdpp_opt.ordering.problem import CP_SAT_RESOLUTION, is_symmetric
from mdpp_opt.ordering.registry import SOLVER_NAMES


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def random_cost(k: int, seed: int = 0) -> np.ndarray:
    return euclidean(np.random.default_rng(seed).uniform(0, 100, (k, 2)))


@pytest.mark.parametrize(
    ("cost", "starts", "ends", "message"),
    [
        (np.zeros((3, 2)), (0,), (2,), "square"),
        (np.full((3, 3), np.inf), (0,), (2,), "non-finite"),
        (-np.ones((3, 3)), (0,), (2,), "negative"),
        (np.zeros((3, 3)), (3,), (2,), "start index 3"),
        (np.zeros((3, 3)), (0,), (-1,), "end index -1"),
        (np.zeros((4, 4)), (0, 1), (2, 2), "share"),
        (np.zeros((4, 4)), (0, 1), (3,), "start and an end"),
        (np.zeros((4, 4)), (), (), "start and an end"),
    ],
)
def test_problem_refuses_bad_input(
    cost: np.ndarray, starts: tuple[int, ...], ends: tuple[int, ...], message: str
) -> None:
    with pytest.raises(SolverError, match=message):
        Problem(cost, starts, ends)


def test_problem_derives_tasks_and_keeps_costs_read_only() -> None:
    cost = random_cost(8)
    problem = Problem(cost, (0, 5), (7, 5))  # an open route and a closed tour
    assert problem.tasks.tolist() == [1, 2, 3, 4, 6]
    assert problem.route_count == 2
    with pytest.raises(ValueError):
        problem.cost[0, 1] = 3.0
    with pytest.raises(SolverError, match="one route"):
        _ = problem.start
    single = Problem.single(cost, 4, 4)
    assert single.closed and single.tasks.tolist() == [0, 1, 2, 3, 5, 6, 7]


def test_one_symmetry_rule_is_exact() -> None:
    cost = random_cost(600)  # more than one block of rows
    assert is_symmetric(cost) and Problem.single(cost, 0, 1).symmetric
    nudged = cost.copy()
    nudged[599, 3] += 1e-12  # allclose would call this symmetric; reversing it is not free
    assert not is_symmetric(nudged) and not Problem.single(nudged, 0, 1).symmetric


def test_integer_costs_are_computed_once_per_resolution() -> None:
    problem = Problem.single(random_cost(9), 0, 8)
    first = problem.integer_costs(CP_SAT_RESOLUTION)
    assert problem.integer_costs(CP_SAT_RESOLUTION) is first
    integers, scale = first
    assert integers.max() == CP_SAT_RESOLUTION
    assert np.abs(integers / scale - problem.cost).max() <= 0.5 / scale


def test_nearest_neighbour_breaks_ties_by_the_lowest_node() -> None:
    cost = np.array([[0, 1, 1, 5], [1, 0, 2, 1], [1, 2, 0, 1], [5, 1, 1, 0]], dtype=float)
    assert Problem.single(cost, 0, 3).nearest_neighbour() == (0, 1, 2, 3)


def test_stops_combine_to_the_first_that_would_stop() -> None:
    a, b = StopRequest(), StopRequest()
    soon, late = Stop.within(1, a), Stop.within(100, b)
    both = soon | late | Stop(solution_limit=7) | Stop(solution_limit=3)
    assert both.deadline == soon.deadline and both.solution_limit == 3
    assert both.requests == (a, b)
    assert not both.requested
    b.set()
    assert both.requested and both.expired() and not soon.requested
    assert Stop().remaining() == float("inf") and not Stop().expired()


def test_stop_shares_and_defaults() -> None:
    stop = Stop.within(10)
    half = stop.share(0.5)
    assert 4.9 < half.remaining() <= 5.0 + 1e-6
    assert stop.or_within(1) is stop  # a caller's limit wins over a solver's default
    assert 0.9 < Stop().or_within(1).remaining() <= 1.0
    assert stop.until(time.monotonic() + 100).deadline == stop.deadline
    assert Stop(solution_limit=4).untimed().limited(None) == Stop()
    past = Stop(deadline=time.monotonic() - 1)
    assert past.expired() and past.remaining() == 0.0
    for bad in (0, -1, "3", True):
        with pytest.raises(SolverError, match="time limit"):
            Stop.within(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("closed", [False, True])
def test_circuit_hint_is_a_feasible_assignment(closed: bool) -> None:
    """The hint must be the route itself: fixing every literal to its hinted value leaves
    exactly the hinted route. A closed tour visits its start twice, and a hint read from a
    position table (the start at its last position) lost the tour's first arc and was
    infeasible."""
    k = 9
    problem = Problem.single(random_cost(k, 3), 2, 2 if closed else 6)
    hint = problem.nearest_neighbour()
    pairs = arcs_allowed(((i, j) for i in range(k) for j in range(k)), problem.start, problem.end)
    rows, cols = zip(*pairs, strict=True)
    integers, _ = problem.integer_costs(CP_SAT_RESOLUTION)
    circuit = circuit_model(
        pairs, integers[list(rows), list(cols)], problem.start, problem.end, k, hint=hint
    )
    assert circuit is not None
    solver = cp_model.CpSolver()
    solver.parameters.fix_variables_to_their_hinted_value = True
    solver.parameters.num_workers = 1
    assert solver.solve(circuit.model) == cp_model.OPTIMAL
    assert circuit.route(solver.boolean_value) == hint


@pytest.mark.parametrize("closed", [False, True])
def test_cp_sat_from_a_hint_on_a_closed_or_open_route(closed: bool) -> None:
    from mdpp_opt.ordering.exact.cp_sat import cp_sat

    problem = Problem.single(random_cost(12, 5), 0, 0 if closed else 11)
    hint = problem.nearest_neighbour()
    result = cp_sat(problem, Stop.within(20), hint=hint)
    assert result.status == OPTIMAL
    assert result.length <= problem.length(hint) + 1e-9
    assert result.length == pytest.approx(get_solver("held-karp")(problem).length, rel=1e-9)


def test_registry_names_every_solver_and_refuses_others() -> None:
    assert set(SOLVER_NAMES) == {"auto", "enumerate", "held-karp", "cp-sat", "routing"}
    for name in SOLVER_NAMES:
        assert callable(get_solver(name))
    with pytest.raises(SolverError, match="unknown solver 'lkh'"):
        get_solver("lkh")


def _modules_after(code: str) -> set[str]:
    probe = f"{code}\nimport sys\nprint(' '.join(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    return set(out.split())


def test_small_work_imports_neither_or_tools_nor_numba() -> None:
    loaded = _modules_after(
        "import numpy as np\n"
        "from mdpp_opt.ordering import Problem, get_solver\n"
        "c = np.abs(np.subtract.outer(np.arange(6.0), np.arange(6.0)))\n"
        "assert get_solver('auto')(Problem.single(c, 0, 5)).length == 5"
    )
    assert "ortools" not in loaded and "numba" not in loaded


def test_no_solver_module_imports_another_solver() -> None:
    loaded = _modules_after("import mdpp_opt.ordering.exact.cp_sat, mdpp_opt.ordering.search.merge")
    assert "mdpp_opt.ordering.search.routing" not in loaded  # cp-sat's hint comes from its caller
    loaded = _modules_after("import mdpp_opt.ordering.search.routing")
    assert "mdpp_opt.ordering.exact.cp_sat" not in loaded and "mdpp_opt.ordering.auto" not in loaded


def test_problem_costs_are_c_ordered_as_the_compiled_polish_expects() -> None:
    """numba compiles each array layout apart: a Fortran-ordered F would cost a second compile
    inside the search's clock."""
    cost = np.asfortranarray(random_cost(9))
    problem = Problem.single(cost, 0, 8)
    assert problem.cost.flags.c_contiguous and not problem.cost.flags.writeable
    c_ordered = random_cost(9)
    assert np.shares_memory(Problem.single(c_ordered, 0, 8).cost, c_ordered)  # a view, no copy


def test_a_prepared_solver_imports_what_it_will_use_before_the_clock() -> None:
    small = _modules_after(
        "from mdpp_opt.ordering.registry import prepared_solver\nprepared_solver('auto', 12)"
    )
    assert "ortools" not in small and "numba" not in small
    large = _modules_after(
        "from mdpp_opt.ordering.registry import prepared_solver\nprepared_solver('auto', 60)"
    )
    assert {"mdpp_opt.ordering.search.routing", "mdpp_opt.ordering.exact.cp_sat", "numba"} <= large
