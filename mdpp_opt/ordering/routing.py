"""OR-Tools routing model: one vehicle from ``start`` to ``end`` visiting every task once.

The engine for long task lists (hundreds to thousands of tasks). It finds a good first route,
then improves it by guided local search until the time or solution limit; it proves nothing by
itself, so its result is ``"feasible"`` with a Held-Karp ``lower_bound`` that certifies the gap
(``"optimal"`` only when that bound meets the length).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from mdpp_opt.errors import SearchInterrupted, SolverError
from mdpp_opt.ordering.base import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    check_problem,
    sequence_length,
    trivial_result,
)

COST_RESOLUTION = 10_000_000
"""The longest arc becomes this many integer units (see :func:`integer_costs`)."""

_FIRST_SOLUTION = routing_enums_pb2.FirstSolutionStrategy
_METAHEURISTIC = routing_enums_pb2.LocalSearchMetaheuristic

# How often the waiting thread looks at the stop request while the search runs in the worker.
_POLL_SECONDS = 0.05
# Least time between two extractions of the full route inside the solution callback: reading k
# next-variables per improvement would otherwise dominate on thousands of nodes.
_OFFER_INTERVAL = 0.25


def default_time_limit(k: int) -> float:
    """Seconds the routing search gets when the caller gives no limit: 1 s per 100 nodes, 1-30."""
    return float(min(30.0, max(1.0, k / 100)))


def integer_costs(matrix: np.ndarray) -> tuple[np.ndarray, float]:
    """Scale a float cost matrix to the integers OR-Tools needs.

    Parameters
    ----------
    matrix
        Non-negative finite ``(k, k)`` costs.

    Returns
    -------
    costs, scale
        ``costs = rint(matrix * scale)`` as int64. An integer-valued matrix (TSPLIB after
        rounding) keeps ``scale = 1``, so the model is exact. Otherwise ``scale`` maps the
        longest arc to :data:`COST_RESOLUTION` units: the relative rounding error of one arc is
        then below ``5e-8`` of the longest arc, and a route of even 10^5 such arcs sums to
        ``1e12``, far inside int64.
    """
    longest = float(matrix.max(initial=0.0))
    if longest == 0.0:
        return np.zeros(matrix.shape, dtype=np.int64), 1.0
    if np.array_equal(matrix, np.rint(matrix)) and longest <= COST_RESOLUTION:
        return matrix.astype(np.int64), 1.0
    scale = COST_RESOLUTION / longest
    return np.rint(matrix * scale).astype(np.int64), scale


def _route(
    routing: pywrapcp.RoutingModel,
    manager: pywrapcp.RoutingIndexManager,
    value: object,
) -> tuple[int, ...]:
    """Node sequence of vehicle 0; ``value(var)`` reads a next-variable."""
    index = routing.Start(0)
    nodes = [manager.IndexToNode(index)]
    while not routing.IsEnd(index):
        index = value(routing.NextVar(index))
        nodes.append(manager.IndexToNode(index))
    return tuple(nodes)


def routing(
    cost: np.ndarray,
    start: int,
    end: int,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    solution_limit: int | None = None,
    bound: bool = True,
) -> OrderResult:
    """Near-shortest order of the tasks by the OR-Tools routing solver.

    Parameters
    ----------
    cost
        ``(k, k)`` distance matrix F.
    start, end
        Fixed first and last nodes; equal for a closed tour.
    time_limit
        Wall-clock seconds for the search and the lower bound together (the bound gets at most
        a quarter); ``None`` gives the search :func:`default_time_limit` and the bound
        :func:`~mdpp_opt.ordering.lower_bound.routing_bound_time` on top.
    seed
        Unused: OR-Tools' local search has no random choices. A search bounded by
        ``solution_limit`` (not by wall time) is therefore repeatable; one bounded by wall time
        may stop at a different solution from run to run.
    incumbent
        Receives improving routes during the search; its stop request cancels the search
        within about ``0.1`` s, and the best route so far is returned.
    solution_limit
        Stop after this many solutions of the local search (for repeatable results); the time
        limit still applies.
    bound
        Compute a Held-Karp lower bound for the result (see :mod:`mdpp_opt.ordering.lower_bound`).

    Returns
    -------
    OrderResult
        Status ``"feasible"``, or ``"optimal"`` when the lower bound equals the length.

    Notes
    -----
    The model (``models/routing.md``): ``RoutingIndexManager(k, 1, [start], [end])``, every task a
    mandatory node, arc costs ``rint(f_ij * scale)`` registered with ``RegisterTransitMatrix``;
    first solution by path-cheapest-arc, then guided local search. The reported length is the sum
    of the float costs along the route, not the scaled integers.
    """
    del seed  # see the docstring: the search is deterministic for a fixed solution count
    matrix = check_problem(cost, start, end)
    trivial = trivial_result(matrix, start, end)
    if trivial is not None:
        if incumbent is not None:
            incumbent.offer(trivial)
        return trivial
    k = matrix.shape[0]
    limit = default_time_limit(k) if time_limit is None else float(time_limit)
    if limit <= 0:
        raise SolverError(f"time limit must be positive, got {limit:g}")
    began = time.monotonic()
    integers, _scale = integer_costs(matrix)

    manager = pywrapcp.RoutingIndexManager(k, 1, [start], [end])
    model = pywrapcp.RoutingModel(manager)
    transit = model.RegisterTransitMatrix(integers.tolist())
    model.SetArcCostEvaluatorOfAllVehicles(transit)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = _FIRST_SOLUTION.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = _METAHEURISTIC.GUIDED_LOCAL_SEARCH
    # Building the model above counts against the caller's limit; so does the lower bound
    # computed after the search when the caller set the limit (so ``--time-limit`` bounds the
    # whole ordering phase): it gets at most a quarter of it.
    bound_seconds = 0.0
    if bound:
        from mdpp_opt.ordering.lower_bound import routing_bound_time

        bound_seconds = routing_bound_time(k)
        if time_limit is not None:
            bound_seconds = min(bound_seconds, 0.25 * limit)
    reserved = bound_seconds if time_limit is not None else 0.0
    remaining = max(0.05, limit - reserved - (time.monotonic() - began))
    params.time_limit.FromMilliseconds(int(remaining * 1000))
    if solution_limit is not None:
        params.solution_limit = int(solution_limit)

    best_cost = [np.iinfo(np.int64).max]
    last_offer = [0.0]

    found = [False]

    def on_solution() -> None:
        # Runs inside the search (worker thread) each time local search accepts a solution.
        found[0] = True
        if incumbent is None:
            return
        if incumbent.stop_requested:
            model.solver().FinishCurrentSearch()
            return
        value = model.CostVar().Value()
        now = time.monotonic()
        if value < best_cost[0] and now - last_offer[0] >= _OFFER_INTERVAL:
            best_cost[0] = value
            last_offer[0] = now
            sequence = _route(model, manager, lambda var: var.Value())
            incumbent.offer(OrderResult(sequence, sequence_length(matrix, sequence), FEASIBLE))

    model.AddAtSolutionCallback(on_solution)
    if incumbent is not None:
        # OR-Tools holds the GIL for the whole search and calls back into Python only at
        # solutions, which guided local search finds ever more rarely: the waiting thread (and
        # with it the Ctrl-C handler) could starve for seconds. A custom limit is polled by the
        # search continuously; each poll runs a little Python, so the GIL changes hands every
        # few milliseconds, and it ends the search as soon as a stop is asked for. It lets the
        # first route through, so a stopped search always has one.
        def stop_now() -> bool:
            return found[0] and incumbent.stop_requested

        model.AddSearchMonitor(model.solver().CustomLimit(stop_now))
    solution = _solve_interruptibly(model, params, incumbent, found)
    if solution is None:
        if incumbent is not None and incumbent.stop_requested:
            raise SearchInterrupted("stopped before the first route was found; nothing written")
        raise SolverError(f"OR-Tools routing found no route (status {model.status()})")
    sequence = _route(model, manager, solution.Value)
    length = sequence_length(matrix, sequence)
    lower: float | None = None
    stopped = incumbent is not None and incumbent.stop_requested
    if bound and not stopped:  # after a stop request the caller wants the route now
        from mdpp_opt.ordering.lower_bound import lower_bound

        if time_limit is not None:
            bound_seconds = max(0.05, min(bound_seconds, limit - (time.monotonic() - began)))
        should_stop = (lambda: incumbent.stop_requested) if incumbent is not None else None
        lower = min(
            length,
            lower_bound(matrix, start, end, time_limit=bound_seconds, should_stop=should_stop),
        )
    proven = lower is not None and length - lower <= 1e-9 * max(1.0, abs(length))
    result = OrderResult(sequence, length, OPTIMAL if proven else FEASIBLE, lower_bound=lower)
    if incumbent is not None:
        incumbent.offer(result)
    return result


def _solve_interruptibly(
    model: pywrapcp.RoutingModel,
    params: object,
    incumbent: Incumbent | None,
    found: list[bool],
) -> pywrapcp.Assignment | None:
    """Run the search, cancelling it promptly when ``incumbent`` asks to stop.

    The search runs in a worker thread (OR-Tools releases the GIL while it searches) so that
    this thread stays free to run Python signal handlers (Ctrl-C) and to watch the stop
    request; ``RoutingModel.CancelSearch`` is OR-Tools' thread-safe way to end a search early,
    and it still returns the best solution found. It is not called before the first solution
    (``found[0]``), so a stopped search still returns a route.
    """
    if incumbent is None:
        return model.SolveWithParameters(params)
    outcome: list[pywrapcp.Assignment | None] = [None]
    failure: list[BaseException] = []

    def work() -> None:
        try:
            outcome[0] = model.SolveWithParameters(params)
        except BaseException as exc:  # re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=work, name="mdpp-routing", daemon=True)
    worker.start()
    cancelled = False
    while worker.is_alive():
        worker.join(_POLL_SECONDS)
        if not cancelled and incumbent.stop_requested and found[0]:
            model.CancelSearch()
            cancelled = True
    if failure:
        raise failure[0]
    return outcome[0]
