"""A route exactly at its ``max_length`` (issue 22, item 12): OR-Tools' integer capacity must not
cut it, and a routing search that finds no plan is no proof of infeasible limits."""

from __future__ import annotations

import numpy as np
import pytest

import mdpp_opt.ordering.fleet.routing as fleet_routing_module
from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.fleet import auto as fleet_auto_module
from mdpp_opt.ordering.fleet.objective import InfeasibleLimits, check_routes, route_lengths
from mdpp_opt.ordering.fleet.routing import first_routes, fleet_routing


def line_problem(limit: float = 40.0, objective: str = "makespan") -> Problem:
    """Depots at 0 and 100 on a line, tasks at 10, 20 (near depot 0) and 80, 90; integer
    costs ``|x - y|``. The only plans within ``limit = 40`` give each depot its two tasks:
    both routes are exactly 40."""
    x = np.array([0.0, 100.0, 10.0, 20.0, 80.0, 90.0])
    cost = np.abs(x[:, None] - x[None, :])
    return Problem(cost, (0, 1), (0, 1), objective=objective, max_lengths=(limit, limit))


@pytest.mark.parametrize("objective", ["makespan", "total"])
def test_or_tools_keeps_a_route_exactly_at_its_limit(objective: str) -> None:
    problem = line_problem(objective=objective)
    routes = first_routes(problem, Stop.within(10).limited(50))
    assert routes is not None  # the capacity used to be 40 - ceil(6 / 2) = 37
    check_routes(problem, routes, "routing")
    assert sorted(route_lengths(problem, routes)) == [40.0, 40.0]


def test_routing_finds_the_plan_at_the_limit_without_the_greedy_plan(monkeypatch) -> None:
    monkeypatch.setattr(fleet_routing_module, "greedy_routes", lambda *args: None)
    problem = line_problem()
    result = fleet_routing(problem, Stop.within(10).limited(50), bound=False)
    check_routes(problem, result.routes, "routing")
    assert result.makespan == 40.0


def test_auto_asks_an_exact_solver_before_calling_limits_infeasible(monkeypatch) -> None:
    # Routing failing (as a cut capacity or an unlucky search makes it) is no proof: auto
    # falls back to an exact solver, which finds the plan at the limit.
    def no_plan(*args, **kwargs):
        raise InfeasibleLimits("no plan that keeps every robot within its max_length was found")

    monkeypatch.setattr(fleet_routing_module, "fleet_routing", no_plan)
    # Force the routing branch: a subset programme too slow for the time, enumeration too big.
    monkeypatch.setattr(fleet_auto_module, "ENUMERATE_MAX_CANDIDATES", 0)
    monkeypatch.setattr(fleet_auto_module, "SUBSET_SECONDS_PER_WORK", 1e9)
    problem = line_problem()
    result = fleet_auto_module.fleet_auto(problem, Stop.within(20))
    check_routes(problem, result.routes, result.solver or "auto")
    assert result.makespan == 40.0 and result.status == "optimal"
    # Limits no plan keeps are still proven infeasible (by the exact solver).
    with pytest.raises(InfeasibleLimits):
        fleet_auto_module.fleet_auto(line_problem(limit=39.0), Stop.within(20))
