"""The routing solver: OR-Tools routing for the first route, then region search and polish.

The engine for long task lists (hundreds to thousands of tasks). OR-Tools' routing model (one
vehicle from ``start`` to ``end``, every task a mandatory node) finds a first route and improves
it by guided local search on the whole route (short routes) or region by region
(:mod:`mdpp_opt.ordering.search.routing_lns`, long routes); from
:data:`~mdpp_opt.ordering.problem.POLISH_MIN_NODES` nodes on
(symmetric costs) the second half of the time (70% up to 200 nodes) goes to the polish
portfolio (:mod:`mdpp_opt.ordering.search.portfolio`). It proves nothing by itself, so its result is
``"feasible"`` with a Held-Karp ``lower_bound`` that certifies the gap (``"optimal"`` only when
that bound meets the length). See ``models/routing.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.bounds.lower_bound import bound_time, checked_bound, lower_bound
from mdpp_opt.ordering.objective import proves
from mdpp_opt.ordering.problem import ROUTING_RESOLUTION, Problem
from mdpp_opt.ordering.result import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    Route,
    offered,
    trivial_result,
)
from mdpp_opt.ordering.search import polish_kernel
from mdpp_opt.ordering.search.closed_tour import as_closed, as_open, opened
from mdpp_opt.ordering.search.portfolio import polish_portfolio
from mdpp_opt.ordering.search.routing_lns import REGION_SIZE, improve_by_regions
from mdpp_opt.ordering.search.worker import run_cancellable
from mdpp_opt.ordering.stop import Stop

_FIRST_SOLUTION = routing_enums_pb2.FirstSolutionStrategy
_TIMEOUT = routing_enums_pb2.RoutingSearchStatus.ROUTING_FAIL_TIMEOUT
_METAHEURISTIC = routing_enums_pb2.LocalSearchMetaheuristic

LNS_MIN_NODES = 100
"""From this many nodes on (symmetric costs), the route is improved region by region
(:mod:`mdpp_opt.ordering.search.routing_lns`) instead of by guided local search on the whole
route."""

WHOLE_ROUTE_MAX_NODES = 600
"""Below this many nodes the region search starts from a guided local search on the whole route
(which gets :data:`WHOLE_ROUTE_SHARE` of the search time) rather than from the first route."""

WHOLE_ROUTE_SHARE = 0.1
"""Part of OR-Tools' time the whole-route search gets before the regions: a tenth, with smaller
regions, left smaller gaps than half on TSPLIB instances of 99-150 nodes."""

POLISH_SHARE = 0.5
"""Part of the search time the polish gets (OR-Tools the rest, first): from 10% to 70% the
results on 1,000 tasks were alike, and half keeps OR-Tools' region search its time on long
routes (figures: ``benchmarks/results/constants.md``)."""

POLISH_SHARE_SMALL = 0.7
"""The polish's part up to :data:`POLISH_SMALL_MAX_NODES` nodes, where OR-Tools' route is soon
good and the merged polish runs need the time to reach the optimum."""

POLISH_SMALL_MAX_NODES = 200

PAIR_POLISH_SHARE = 0.6
"""With precedence pairs, the pair-keeping polish's part of the search time (OR-Tools, whose
local search under the pairs' constraints is slow, the rest first)."""

KICKS_PER_SOLUTION = 10
"""Kicks of the pair-keeping polish per solution of a ``solution_limit`` (repeatable runs)."""

BOUND_SHARE = 0.25
"""Most of a caller's time limit the lower bound may take (so ``--time-limit`` bounds the whole
ordering phase); without a limit the bound gets
:func:`~mdpp_opt.ordering.bounds.lower_bound.bound_time`
on top of :func:`default_time_limit`."""

# Solutions of guided local search per region when the search must be repeatable.
_SUB_SOLUTIONS = 15
# Least time between two extractions of the full route inside the solution callback: reading k
# next-variables per improvement would otherwise dominate on thousands of nodes.
_OFFER_INTERVAL = 0.25


def default_time_limit(k: int) -> float:
    """Seconds the routing search gets when the caller gives no limit: 1 s per 100 nodes, 1-30."""
    return float(min(30.0, max(1.0, k / 100)))


def region_size(k: int) -> int:
    """Nodes freed per region step: a quarter of the route, between 25 and
    :data:`~mdpp_opt.ordering.search.routing_lns.REGION_SIZE` (regions of 30 beat 50 and 80 on
    100-150-node TSPLIB instances; on 1,000 nodes 30-80 are alike)."""
    return int(min(REGION_SIZE, max(25, k // 4)))


def routing(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    bound: bool = True,
    polish: bool = True,
    initial: Route | None = None,
) -> OrderResult:
    """Near-shortest order of the tasks by OR-Tools routing, region search and the polish.

    Parameters
    ----------
    problem
        One route.
    stop
        Deadline for the search and the lower bound together (the bound gets at most
        :data:`BOUND_SHARE`; without a deadline the search gets :func:`default_time_limit` and
        the bound :func:`~mdpp_opt.ordering.bounds.lower_bound.bound_time` on top) and stop
        requests, which end the search within about ``0.1`` s with the best route so far. With a
        ``solution_limit``, for repeatable results: OR-Tools' local search stops after that
        many solutions, the region search after that many regions (each bounded by a number of
        solutions, not by time), and the polish after a number of kicks; the time limit then
        does not cut them short.
    seed
        Order in which the region search visits its regions, and the polish's kicks and random
        starts; OR-Tools' own local search has no random choices.
    incumbent
        Receives improving routes during the search.
    bound
        Compute a Held-Karp lower bound for the result
        (:mod:`mdpp_opt.ordering.bounds.lower_bound`).
    polish
        On :attr:`~mdpp_opt.ordering.problem.Problem.polishable` problems, give OR-Tools the first
        part of the search time and the polish portfolio the rest (:data:`POLISH_SHARE`,
        :data:`POLISH_SHARE_SMALL` up to 200 nodes).
    initial
        A route (``start .. end``) to start from, e.g. the old order of a re-plan
        (:mod:`mdpp_opt.replan`): OR-Tools' search begins at it instead of its own first
        solution, and the region search and the polish follow from there.

    Returns
    -------
    OrderResult
        Status ``"feasible"``, or ``"optimal"`` when the lower bound equals the length.

    Notes
    -----
    The model (``models/routing.md``): ``RoutingIndexManager(k, 1, [start], [end])``, every task a
    mandatory node, arc costs ``rint(f_ij * scale)`` registered with ``RegisterTransitMatrix``;
    first solution by path-cheapest-arc, then guided local search; from :data:`LNS_MIN_NODES`
    nodes on (symmetric costs) a Christofides first route improved region by region; then,
    with ``polish``, the polish portfolio. The reported length is the sum of the float costs
    along the route, not the scaled integers.
    """
    stop = stop or Stop()
    trivial = trivial_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    k = problem.size
    # Precedence: the pair-keeping polish (any costs, any size) instead of the compiled one.
    pair_polishing = polish and bool(problem.precedence) and len(problem.tasks) > 2
    polishing = polish and problem.polishable and not problem.precedence
    if polishing:
        polish_kernel.warm_up()  # compiles (first run) or loads while OR-Tools searches
    bound_seconds = bound_time(k) if bound else 0.0
    if stop.timed:
        bound_seconds = min(bound_seconds, BOUND_SHARE * stop.remaining())
        search = stop.until(stop.deadline - bound_seconds)
    else:
        search = stop.or_within(default_time_limit(k))
    # Precedence: the region search and the merged polish move tasks anywhere, so they are
    # left out; OR-Tools keeps the pairs itself, and the pair-keeping polish
    # (:func:`_polish_keeping_pairs`) takes the rest of the time.
    regions = k >= LNS_MIN_NODES and problem.symmetric and not problem.precedence
    share = POLISH_SHARE_SMALL if k <= POLISH_SMALL_MAX_NODES else POLISH_SHARE
    if pair_polishing:
        share = PAIR_POLISH_SHARE
    or_tools = search.share(1.0 - share) if polishing or pair_polishing else search

    def offer(route: Route, length: float) -> None:
        if incumbent is not None:
            incumbent.offer(OrderResult.single(route, length))

    sequence = first_route(problem, or_tools, regions=regions, incumbent=incumbent, initial=initial)
    if regions and not stop.requested:
        sequence = _improve_by_regions(problem, sequence, or_tools, seed, offer)
    if pair_polishing and not stop.requested:
        sequence = _polish_keeping_pairs(problem, sequence, search, seed, offer)
    elif polishing and not stop.requested:
        sequence = polish_portfolio(
            problem,
            sequence,
            search,
            seed=seed,
            on_improvement=offer,
            offer_interval=_OFFER_INTERVAL,
        )
    length = problem.length(sequence)
    lower: float | None = None
    if bound and not stop.requested:  # after a stop request the caller wants the route now
        bound_stop = stop.until(time.monotonic() + bound_seconds)
        lower = checked_bound(
            lower_bound(problem, bound_stop.limited(None), upper=length), length, "routing"
        )
    proven = proves(length, lower)
    status = OPTIMAL if proven else FEASIBLE
    return offered(OrderResult.single(sequence, length, status, lower), incumbent)


def first_route(
    problem: Problem,
    stop: Stop,
    *,
    regions: bool,
    incumbent: Incumbent | None = None,
    initial: Route | None = None,
) -> Route:
    """OR-Tools' route: the first solution, then guided local search on the whole route.

    Parameters
    ----------
    problem
        One route.
    stop
        Deadline and requests; ``solution_limit`` bounds the local search's solutions.
    regions
        The region search follows: take a Christofides first route, and give the whole-route
        search only :data:`WHOLE_ROUTE_SHARE` of the time (below :data:`WHOLE_ROUTE_MAX_NODES`
        nodes; above, only the first route).
    incumbent
        Receives improving routes (at most every :data:`_OFFER_INTERVAL` seconds).
    initial
        A route to start the local search from (OR-Tools' ``ReadAssignmentFromRoutes``)
        instead of a first-solution strategy.

    Returns
    -------
    tuple of int
        The route; the nearest-neighbour route when stopped, or out of time, before OR-Tools
        had one (Christofides alone outlasts a short limit on thousands of nodes).
    """
    k, start, end = problem.size, problem.start, problem.end
    integers, _ = problem.integer_costs(ROUTING_RESOLUTION)
    manager = pywrapcp.RoutingIndexManager(k, 1, [start], [end])
    model = pywrapcp.RoutingModel(manager)
    transit = model.RegisterTransitMatrix(integers.tolist())
    model.SetArcCostEvaluatorOfAllVehicles(transit)
    add_precedence_dimension(model, manager, problem.precedence, k)

    params = pywrapcp.DefaultRoutingSearchParameters()
    # Long symmetric routes: OR-Tools' Christofides tour (about 10% above the optimum on random
    # points, 0.4 s at 1,000 nodes), then region-by-region search; see models/routing.md.
    params.first_solution_strategy = (
        _FIRST_SOLUTION.CHRISTOFIDES if regions else _FIRST_SOLUTION.PATH_CHEAPEST_ARC
    )
    params.local_search_metaheuristic = _METAHEURISTIC.GUIDED_LOCAL_SEARCH

    def set_time_limit() -> None:
        seconds = stop.remaining()  # after building the model: that counts against the limit
        if regions and k < WHOLE_ROUTE_MAX_NODES:
            seconds *= WHOLE_ROUTE_SHARE
        params.time_limit.FromMilliseconds(max(1, int(min(seconds, 1e7) * 1000)))

    set_time_limit()
    if regions and k >= WHOLE_ROUTE_MAX_NODES:
        params.solution_limit = 1  # only the first route; the regions do the rest
    elif stop.solution_limit is not None:
        params.solution_limit = int(stop.solution_limit)

    found = [False]
    best_cost = [None]
    last_offer = [0.0]

    def on_solution() -> None:
        # Runs in the searching thread (which takes the GIL for it) at each accepted solution.
        found[0] = True
        if incumbent is None:
            return
        value = model.CostVar().Value()
        now = time.monotonic()
        better = best_cost[0] is None or value < best_cost[0]
        if better and now - last_offer[0] >= _OFFER_INTERVAL:
            best_cost[0] = value
            last_offer[0] = now
            route = _route(model, manager, lambda var: var.Value())
            incumbent.offer(OrderResult.single(route, problem.length(route)))

    model.AddAtSolutionCallback(on_solution)

    def search() -> pywrapcp.Assignment | None:
        if stop.requested:
            return None
        # OR-Tools releases the GIL while it searches (and takes it back for the callback
        # above), so the search runs in a worker thread while this one watches the stop
        # requests and stays free for Python's Ctrl-C handler. CancelSearch is OR-Tools'
        # thread-safe way to end a search early; it still returns the best solution found.
        # It waits for the first solution, so a stopped search still returns a route.
        start = _assignment(model, manager, initial) if initial is not None else None
        return run_cancellable(
            lambda: (
                model.SolveWithParameters(params)
                if start is None
                else model.SolveFromAssignmentWithParameters(start, params)
            ),
            model.CancelSearch,
            lambda: stop.requested and found[0],
            "mdpp-routing",
        )

    solution = search()
    if solution is None and regions and not stop.requested and model.status() != _TIMEOUT:
        # OR-Tools' Christofides fails (status FAIL) on some closed tours (start = end);
        # path-cheapest-arc always finds a route. (Out of time, a second search would only
        # time out too.)
        params.first_solution_strategy = _FIRST_SOLUTION.PATH_CHEAPEST_ARC
        set_time_limit()
        solution = search()
    if solution is None:
        if not stop.requested and model.status() != _TIMEOUT:
            raise SolverError(f"OR-Tools routing found no route (status {model.status()})")
        route = problem.nearest_neighbour()
    else:
        route = _route(model, manager, solution.Value)
    if incumbent is not None:
        incumbent.offer(OrderResult.single(route, problem.length(route)))
    return route


def _assignment(
    model: pywrapcp.RoutingModel, manager: pywrapcp.RoutingIndexManager, route: Route
) -> pywrapcp.Assignment:
    """The assignment of vehicle 0 driving ``route`` (its tasks; the ends are fixed)."""
    tasks = [manager.NodeToIndex(int(node)) for node in route[1:-1]]
    assignment = model.ReadAssignmentFromRoutes([tasks], True)
    if assignment is None:
        raise SolverError("the initial route is not a route of this problem")
    return assignment


def add_precedence_dimension(
    model: pywrapcp.RoutingModel,
    manager: pywrapcp.RoutingIndexManager,
    pairs: tuple[tuple[int, int], ...],
    k: int,
) -> None:
    """Keep precedence pairs in an OR-Tools routing model: a counting dimension ``rank``
    (every arc adds 1, so a node's cumul is its position on its route) with
    ``rank(a) < rank(b)``, and ``a`` and ``b`` on the same vehicle (one vehicle: always).

    Plain constraints rather than ``AddPickupAndDelivery``: a task may be in many pairs (a
    drop-off after several pickups), which OR-Tools' pickup-and-delivery pairs do not take.
    See ``models/ordering_rules.md``.
    """
    if not pairs:
        return
    model.AddConstantDimension(1, k + 1, True, "rank")
    rank = model.GetDimensionOrDie("rank")
    solver = model.solver()
    for a, b in pairs:
        ia, ib = manager.NodeToIndex(a), manager.NodeToIndex(b)
        solver.Add(rank.CumulVar(ia) < rank.CumulVar(ib))
        if manager.GetNumberOfVehicles() > 1:
            solver.Add(model.VehicleVar(ia) == model.VehicleVar(ib))


def _polish_keeping_pairs(
    problem: Problem,
    sequence: Route,
    stop: Stop,
    seed: int,
    offer: Callable[[Route, float], None],
) -> Route:
    """The pair-keeping polish (:mod:`~mdpp_opt.ordering.search.pair_polish`) from OR-Tools' route,
    until ``stop``; with a ``solution_limit``, :data:`KICKS_PER_SOLUTION` kicks per solution."""
    from mdpp_opt.ordering.search.pair_polish import polish_keeping_pairs

    if stop.solution_limit is not None:
        stop = stop.untimed().limited(KICKS_PER_SOLUTION * stop.solution_limit)
    polished = polish_keeping_pairs(problem, sequence, stop, seed=seed)
    if problem.length(polished) < problem.length(sequence):
        offer(polished, problem.length(polished))
        return polished
    return sequence


def _route(
    model: pywrapcp.RoutingModel, manager: pywrapcp.RoutingIndexManager, value: object
) -> Route:
    """Node sequence of vehicle 0; ``value(var)`` reads a next-variable."""
    index = model.Start(0)
    nodes = [manager.IndexToNode(index)]
    while not model.IsEnd(index):
        index = value(model.NextVar(index))
        nodes.append(manager.IndexToNode(index))
    return tuple(nodes)


def _improve_by_regions(
    problem: Problem,
    sequence: Route,
    stop: Stop,
    seed: int,
    offer: Callable[[Route, float], None],
) -> Route:
    """Run :func:`~mdpp_opt.ordering.search.routing_lns.improve_by_regions` on a first route.

    With a ``solution_limit`` the search takes that many region steps, each bounded by a fixed
    number of OR-Tools solutions rather than by time, so it repeats exactly for a given seed.
    A closed tour is searched as the open path of
    :func:`~mdpp_opt.ordering.search.closed_tour.opened`.
    """
    closed = problem.closed
    searched = opened(problem) if closed else problem
    route = as_open(sequence, problem.size) if closed else sequence
    last_offer = [0.0]

    def offered_route(improved: Route, length: float) -> None:
        now = time.monotonic()
        if now - last_offer[0] >= _OFFER_INTERVAL:
            last_offer[0] = now
            offer(as_closed(improved) if closed else improved, length)

    bounded = stop.solution_limit is not None
    improved = improve_by_regions(
        searched,
        route,
        stop.untimed() if bounded else stop,
        seed=seed,
        region_size=region_size(searched.size),
        sub_solution_limit=_SUB_SOLUTIONS if bounded else None,
        on_improvement=offered_route,
    )
    return as_closed(improved) if closed else improved
