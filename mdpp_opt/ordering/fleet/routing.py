"""The fleet routing solver: OR-Tools multi-vehicle routing for the first plan, then our own
search on the float costs, and a lower bound for every plan.

OR-Tools' routing model (one vehicle per robot from its start to its end, every task a
mandatory node, a distance dimension that holds each robot's limit and, under the makespan
objective, prices the longest route) finds a first plan and improves it by guided local
search for :data:`OR_TOOLS_SHARE` of the time. The rest goes to
:func:`~mdpp_opt.ordering.fleet.search.improve`: ruin and recreate with moves within and
between routes (relocate, exchange, 2-opt, 2-opt*) on the float costs, compiled, in lanes on
the available cores, then the single-route polish of each route. The plan's ``lower_bound`` is
:func:`~mdpp_opt.ordering.fleet.lower_bound.fleet_lower_bound`; the status is ``"optimal"``
only when it meets the plan's value. See ``models/fleet.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from mdpp_opt.ordering.bounds.lower_bound import bound_time
from mdpp_opt.ordering.fleet import warm
from mdpp_opt.ordering.fleet.lower_bound import fleet_lower_bound
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    fleet_result,
    greedy_routes,
    route_lengths,
    routes_key,
    rule,
    trivial_fleet_result,
    unreachable_tasks,
    within_limits,
)
from mdpp_opt.ordering.fleet.search import improve
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, proves
from mdpp_opt.ordering.problem import MAKESPAN, ROUTING_RESOLUTION, Problem
from mdpp_opt.ordering.result import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    Route,
    offered,
)
from mdpp_opt.ordering.search import polish_kernel
from mdpp_opt.ordering.search.routing import (
    add_precedence_dimension,
    default_time_limit,
    routing,
)
from mdpp_opt.ordering.search.worker import run_cancellable
from mdpp_opt.ordering.stop import Stop

_FIRST_SOLUTION = routing_enums_pb2.FirstSolutionStrategy
_METAHEURISTIC = routing_enums_pb2.LocalSearchMetaheuristic
_TIMEOUT = routing_enums_pb2.RoutingSearchStatus.ROUTING_FAIL_TIMEOUT

OR_TOOLS_SHARE = 0.15
"""Part of the search time OR-Tools gets for the first plan; our own search the rest. Its
guided local search levels off early on a fleet (``benchmarks/results/fleet.txt``)."""

PRECEDENCE_OR_TOOLS_SHARE = 0.4
"""OR-Tools' part of the search time when there are precedence pairs: its local search keeps
them and the fleet search does not run; the per-route polish gets the rest."""

GROUP_SHARE = 0.6
"""With precedence pairs, the part of the time after OR-Tools that the group moves
(:mod:`~mdpp_opt.ordering.fleet.group_search`) may take before the per-route polish."""

SPAN_COST = 100
"""Coefficient of the longest route (the distance dimension's global span) in OR-Tools' cost
under the makespan objective; the arc costs, the total, break ties."""

BOUND_SHARE = 0.25
"""Most of a caller's time limit the lower bound may take; without a limit it gets
:func:`~mdpp_opt.ordering.bounds.lower_bound.bound_time` on top of :func:`default_time_limit`."""

# Least time between two extractions of the plan inside OR-Tools' solution callback.
_OFFER_INTERVAL = 0.25
# Largest dimension capacity: OR-Tools' cumulative variables are int64.
_CAPACITY_MAX = 2**62


def fleet_routing(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    bound: bool = True,
) -> OrderResult:
    """Near-best routes for a fleet: OR-Tools, then ruin and recreate, polish and a bound.

    Parameters
    ----------
    problem
        One route or several, either objective, with or without length limits, symmetric
        costs or not.
    stop
        Deadline for the search and the lower bound together (the bound, computed right after
        OR-Tools' first plan, gets at most :data:`BOUND_SHARE`, and the search whatever it
        leaves; without a deadline the search gets :func:`default_time_limit` and the bound
        its own time on top) and stop requests, which end the search within
        about ``0.1`` s with the best plan so far. With a ``solution_limit``, for repeatable
        results: OR-Tools stops after that many solutions, each search lane after that many
        ruin-and-recreate rounds and the polish after a fixed number of kicks per route; the
        time limit then does not cut them short.
    seed
        Seeds the search lanes and the polish; OR-Tools has no random choices.
    incumbent
        Receives every improving plan.
    bound
        Compute the lower bound (:func:`~mdpp_opt.ordering.fleet.lower_bound.fleet_lower_bound`).

    Returns
    -------
    OrderResult
        Status ``"feasible"`` (``"optimal"`` when the bound meets the plan's value).

    Raises
    ------
    InfeasibleLimits
        If some task is out of every robot's reach within its limit (proven), or no plan within
        the limits was found in the time.

    Notes
    -----
    One robot without a limit is the single-route problem: :func:`~mdpp_opt.ordering.search.routing.
    routing` plans it. Otherwise the OR-Tools model is ``RoutingIndexManager(k, m, starts,
    ends)``, arc costs ``rint(c_ij * scale)`` registered with ``RegisterTransitMatrix``, and a
    distance dimension over the same transit with each robot's capacity
    ``floor(limit * scale) - ceil(k / 2)``: a route of at most ``k`` arcs, each rounded by at
    most half a unit, then never exceeds its float limit, and a float-feasible route is cut
    only when it is within ``k / 2`` units (``k / 2 * 1e-7`` of the longest arc) of the limit.
    Integer costs are not rounded: the capacity is the limit itself, and nothing is cut.
    Every plan is checked in floats before it is kept.
    """
    stop = stop or Stop()
    trivial = trivial_fleet_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    unreachable = unreachable_tasks(problem)
    if unreachable:
        raise InfeasibleLimits(
            f"task node {unreachable[0]} is beyond every robot's max_length"
            + (f" (and {len(unreachable) - 1} more)" if len(unreachable) > 1 else "")
        )
    if problem.route_count == 1 and not problem.limited:
        return _single_route(problem, stop, seed, incumbent, bound)
    warm.warm_up()  # compiles (first run) or loads while OR-Tools searches
    if problem.symmetric:
        polish_kernel.warm_up()
    k = problem.size
    bound_seconds = bound_time(len(problem.tasks) + 2 * problem.route_count) if bound else 0.0
    if stop.timed:
        bound_seconds = min(bound_seconds, BOUND_SHARE * stop.remaining())
    # The bound runs right after OR-Tools' plan, and the search has all the time it leaves: a
    # bound that settles early (most do) leaves its time to the search.
    search = stop.or_within(default_time_limit(k) + bound_seconds)
    best: list[list[Route] | None] = [None]

    def keep(routes: list[Route]) -> None:
        """Offer ``routes`` if they are feasible in floats (and keep every precedence pair)
        and better than the best so far."""
        lengths = route_lengths(problem, routes)
        if not within_limits(problem, lengths) or not problem.respects(routes):
            return
        if best[0] is None or rule(problem).better(
            rule(problem).key(lengths), routes_key(problem, best[0])
        ):
            best[0] = routes
        if incumbent is not None:
            incumbent.offer(fleet_result(problem, routes))

    # Precedence: the compiled fleet search's moves do not keep pairs; OR-Tools (which does),
    # then group moves and the pair-keeping polish of each route (models/ordering_rules.md).
    share = PRECEDENCE_OR_TOOLS_SHARE if problem.precedence else OR_TOOLS_SHARE
    first = first_routes(problem, search.share(share), keep)
    if first is not None:
        keep(first)
    if best[0] is None:  # OR-Tools found none, or was stopped first: the greedy plan
        greedy = greedy_routes(problem)
        if greedy is not None:
            keep(greedy)
    if best[0] is None:
        raise InfeasibleLimits(
            "no plan that keeps every robot within its max_length was found in the time"
        )
    lower: float | None = None
    if bound and not stop.requested:  # after a stop request the caller wants the plan now
        bound_stop = stop.until(time.monotonic() + bound_seconds).limited(None)
        total = float(route_lengths(problem, best[0]).sum())
        lower = fleet_lower_bound(problem, bound_stop, upper_total=total)
    if not stop.requested and problem.precedence:
        from mdpp_opt.ordering.fleet.group_search import improve_groups

        keep(improve_groups(problem, best[0], search.share(GROUP_SHARE), seed=seed))
        if not stop.requested:
            keep(_polish_keeping_pairs(problem, best[0], search.share(0.5), seed))
        if not stop.requested:
            keep(improve_groups(problem, best[0], search, seed=seed + 1))
    elif not stop.requested:
        keep(improve(problem, best[0], search, seed=seed, on_improvement=keep))
    routes = best[0]
    value = rule(problem).value(routes_key(problem, routes))
    proven = proves(value, lower)
    result = fleet_result(problem, routes, OPTIMAL if proven else FEASIBLE, lower_bound=lower)
    return offered(result, incumbent)


def _polish_keeping_pairs(
    problem: Problem, routes: list[Route], stop: Stop, seed: int
) -> list[Route]:
    """Each route shortened by the pair-keeping polish (:mod:`~mdpp_opt.ordering.
    pair_polish`), the routes sharing the time; a shorter route keeps its limit and lowers
    neither objective."""
    from mdpp_opt.ordering.search.pair_polish import polish_keeping_pairs

    out = list(routes)
    order = [r for r in range(len(out)) if len(out[r]) > 4]
    for position, r in enumerate(order):
        if stop.requested:
            break
        route_stop = stop.share(1.0 / (len(order) - position))
        if stop.solution_limit is not None:
            route_stop = stop.untimed().limited(stop.solution_limit)
        out[r] = polish_keeping_pairs(problem, out[r], route_stop, seed=seed + r)
    return out


def first_routes(
    problem: Problem,
    stop: Stop,
    on_solution: Callable[[list[Route]], None] | None = None,
) -> list[Route] | None:
    """OR-Tools' plan: path-cheapest-arc, then guided local search until ``stop``.

    Parameters
    ----------
    problem
        Several routes (or one with a limit).
    stop
        Deadline and requests; ``solution_limit`` bounds the local search's solutions.
    on_solution
        Called with improving plans during the search (at most every 0.25 s).

    Returns
    -------
    list of tuple of int, or None
        The best plan, or ``None`` when OR-Tools found none (limits too tight for it, or
        stopped before its first plan).
    """
    k, m = problem.size, problem.route_count
    integers, scale = problem.integer_costs(ROUTING_RESOLUTION)
    manager = pywrapcp.RoutingIndexManager(k, m, list(problem.starts), list(problem.ends))
    model = pywrapcp.RoutingModel(manager)
    transit = model.RegisterTransitMatrix(integers.tolist())
    model.SetArcCostEvaluatorOfAllVehicles(transit)
    exact = scale == 1.0 and problem.integral  # the integers are the costs themselves
    capacities = [_capacity(problem.limit(r), scale, k, exact) for r in range(m)]
    model.AddDimensionWithVehicleCapacity(transit, 0, capacities, True, "distance")
    add_precedence_dimension(model, manager, problem.precedence, k)
    if problem.objective == MAKESPAN and m > 1:
        model.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(SPAN_COST)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = _FIRST_SOLUTION.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = _METAHEURISTIC.GUIDED_LOCAL_SEARCH
    seconds = stop.remaining()  # after building the model: that counts against the limit
    params.time_limit.FromMilliseconds(max(1, int(min(seconds, 1e7) * 1000)))
    if stop.solution_limit is not None:
        params.solution_limit = int(stop.solution_limit)
    found = [False]
    best_cost: list[int | None] = [None]
    last_offer = [0.0]

    def callback() -> None:
        # Runs in the searching thread (which takes the GIL for it) at each accepted solution.
        found[0] = True
        if on_solution is None:
            return
        value = model.CostVar().Value()
        now = time.monotonic()
        better = best_cost[0] is None or value < best_cost[0]
        if better and now - last_offer[0] >= _OFFER_INTERVAL:
            best_cost[0] = value
            last_offer[0] = now
            on_solution(_routes(model, manager, m, lambda var: var.Value()))

    model.AddAtSolutionCallback(callback)
    if stop.requested:
        return None
    # As in the single-route solver: the search runs in a worker thread, cancelled on a stop
    # request once it has a plan (mdpp_opt.ordering.search.worker).
    solution = run_cancellable(
        lambda: model.SolveWithParameters(params),
        model.CancelSearch,
        lambda: stop.requested and found[0],
        "mdpp-fleet-routing",
    )
    if solution is None:
        return None
    return _routes(model, manager, m, solution.Value)


def _capacity(limit: float, scale: float, k: int, exact: bool = False) -> int:
    """A robot's limit in the model's integer units.

    With ``exact`` costs (integers kept as they are, ``scale = 1``) nothing is rounded: the
    capacity is the limit itself (with its tolerance), and a route exactly at its limit fits.
    Otherwise it is lowered by the rounding of ``k`` arcs (half a unit each), so that the model
    never admits a route over its float limit; a feasible route within ``k / 2`` units of the
    limit may then be cut, which is why a failed search is not a proof
    (:func:`~mdpp_opt.ordering.fleet.auto.fleet_auto` asks an exact solver before it calls
    the limits infeasible).
    """
    if math.isinf(limit):
        return _CAPACITY_MAX
    if exact:
        return int(max(0, min(_CAPACITY_MAX, math.floor(limit * (1 + LIMIT_TOLERANCE)))))
    return int(max(0, min(_CAPACITY_MAX, math.floor(limit * scale) - math.ceil(k / 2))))


def _routes(
    model: pywrapcp.RoutingModel,
    manager: pywrapcp.RoutingIndexManager,
    m: int,
    value: object,
) -> list[Route]:
    """Every vehicle's node sequence; ``value(var)`` reads a next-variable."""
    routes = []
    for vehicle in range(m):
        index = model.Start(vehicle)
        nodes = [manager.IndexToNode(index)]
        while not model.IsEnd(index):
            index = value(model.NextVar(index))
            nodes.append(manager.IndexToNode(index))
        routes.append(tuple(nodes))
    return routes


def _single_route(
    problem: Problem, stop: Stop, seed: int, incumbent: Incumbent | None, bound: bool
) -> OrderResult:
    """One robot without a limit: the single-route solver, its results as fleet results."""
    single = Problem.single(problem.cost, problem.starts[0], problem.ends[0], problem.precedence)

    class _AsFleet(Incumbent):
        def offer(self, result: OrderResult) -> None:
            if incumbent is not None:
                incumbent.offer(fleet_result(problem, result.routes))

    found = routing(single, stop, seed=seed, incumbent=_AsFleet(), bound=bound)
    result = fleet_result(problem, found.routes, found.status, lower_bound=found.lower_bound)
    return offered(result, incumbent)
