"""OR-Tools routing model: one vehicle from ``start`` to ``end`` visiting every task once.

The engine for long task lists (hundreds to thousands of tasks). It finds a good first route,
then improves it by guided local search on the whole route (short routes) or region by region
(:mod:`mdpp_opt.ordering.routing_lns`, long routes); from 50 nodes on (symmetric costs) the
second half of the time (70% up to 200 nodes) goes to an iterated local search on that route
(:mod:`mdpp_opt.ordering.polish`), in several runs merged into one
(:mod:`mdpp_opt.ordering.merge`) when there is time. It proves nothing by itself, so its result is
``"feasible"`` with a Held-Karp ``lower_bound`` that certifies the gap (``"optimal"`` only when
that bound meets the length). See ``models/routing.md``.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.base import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    check_problem,
    scaled_integer_costs,
    sequence_length,
    trivial_result,
)
from mdpp_opt.ordering.candidates import candidate_lists
from mdpp_opt.ordering.merge import merge_routes
from mdpp_opt.ordering.polish import is_symmetric
from mdpp_opt.ordering.polish import polish as polish_route
from mdpp_opt.ordering.worker import run_cancellable

COST_RESOLUTION = 10_000_000
"""The longest arc becomes this many integer units (see :func:`integer_costs`)."""

_FIRST_SOLUTION = routing_enums_pb2.FirstSolutionStrategy
_TIMEOUT = routing_enums_pb2.RoutingSearchStatus.ROUTING_FAIL_TIMEOUT
_METAHEURISTIC = routing_enums_pb2.LocalSearchMetaheuristic

LNS_MIN_NODES = 100
"""From this many nodes on (symmetric costs), the route is improved region by region
(:mod:`mdpp_opt.ordering.routing_lns`) instead of by guided local search on the whole route."""

WHOLE_ROUTE_MAX_NODES = 600
"""Below this many nodes the region search starts from a guided local search on the whole route
(which gets :data:`WHOLE_ROUTE_SHARE` of the search time) rather than from the first route."""

POLISH_MIN_NODES = 50
"""From this many nodes on (symmetric costs) the route is polished
(:mod:`mdpp_opt.ordering.polish`) for the second part of the search time."""

POLISH_SHARE = 0.5
"""Part of the search time the polish gets (OR-Tools the rest, first). Measured at 10 s on the
random 1,000-task open path: OR-Tools alone 23,746; OR-Tools 10/30/50/70% then polish 23,138,
23,166, 23,133, 23,170 (LKH-3 23,002); kroA200 (10 s) and pr439 (30 s) reach 29,368 and 107,289
at both 30% and 50% (optima 29,368, 107,217)."""

POLISH_SHARE_SMALL = 0.7
"""The polish's part up to :data:`POLISH_SMALL_MAX_NODES` nodes, where OR-Tools' route is soon
good and the merged polish runs need the time: TSPLIB d198 and rat195 under ``auto`` at 10 s,
seeds 0-3, missed the optimum in 5 of 8 runs with half the time and in 3 of 8 with 70% (d198
reached it with 2.5 s per polish run, not with 1 s). On 1,000 and 5,000 nodes 50% and 70%
measured alike within noise (23,111 / 23,160 and 51,194 / 51,145)."""

POLISH_SMALL_MAX_NODES = 200

POLISH_ITERATIONS_PER_SOLUTION = 10
"""With ``solution_limit`` (repeatable runs) the polish tries this many kicks per solution of
the limit instead of running to the deadline."""

MERGE_RUNS = 24
"""Most polish runs merged into one route (:mod:`mdpp_opt.ordering.merge`; see
``models/routing.md``): every run ends near one of a few deep local optima, and the chance that
one of them is the optimum grows with the number of runs (TSPLIB rat195 at 10 s: 12 runs of
0.45 s reached it once, 24 of 0.2 s three times)."""

MERGE_RUNS_BOUNDED = 4
"""Polish runs merged when they are bounded by a kick budget (``solution_limit``) instead of by
time: a budget split 24 ways leaves each run too few kicks, and the merge of 24 poor routes (a
far larger union of arcs) then needs seconds to minutes."""

RUN_SECONDS_PER_NODE = 0.002
"""Least polish time one of several merged runs gets, per node (0.4 s at 200 nodes, about 3,000
kicks; a run from a random order first needs its local search, 0.015 s at 200 nodes)."""

MERGE_SHARE = 0.08
"""Part of the polish time kept for the merge (0.05-0.3 s for 24 routes of 200 nodes)."""

WHOLE_ROUTE_SHARE = 0.1
"""Measured on TSPLIB rat99, pr144, eil101, bier127, kroA100, ch150 at 10 s: giving the whole-route
search half the time left 0.9-6.9% gaps; a tenth, with smaller regions, 0.1-2.7%."""


POLISH_LANES = 2
"""Most polish runs at a time, each in its own thread (the compiled kernel releases the GIL), as
far as the cores this process may use allow (:func:`polish_lanes`)."""


def polish_lanes() -> int:
    """Polish runs at a time: :data:`POLISH_LANES`, or fewer when fewer cores are available."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(POLISH_LANES, cores))


def merge_runs(k: int, seconds: float, bounded: bool, lanes: int = 1) -> int:
    """How many polish runs to merge for ``k`` nodes and ``seconds`` of polish time.

    As many as get :data:`RUN_SECONDS_PER_NODE` ``* k`` seconds each on ``lanes`` cores, at
    most :data:`MERGE_RUNS`; with a kick budget instead of a deadline (``bounded``), always
    :data:`MERGE_RUNS_BOUNDED` (the budget is split between them).
    """
    if bounded:
        return MERGE_RUNS_BOUNDED
    return int(max(1, min(MERGE_RUNS, lanes * seconds // (RUN_SECONDS_PER_NODE * k))))


def region_size(k: int) -> int:
    """Nodes freed per region step: a quarter of the route, between 25 and
    :data:`~mdpp_opt.ordering.routing_lns.REGION_SIZE` (80) (regions of 30 beat 50 and 80 on
    100-150-node TSPLIB instances; on 1,000 nodes 30-80 are alike)."""
    from mdpp_opt.ordering.routing_lns import REGION_SIZE

    return int(min(REGION_SIZE, max(25, k // 4)))


# Solutions of guided local search per region when the search must be repeatable.
_SUB_SOLUTIONS = 15
# Least time between two extractions of the full route inside the solution callback: reading k
# next-variables per improvement would otherwise dominate on thousands of nodes.
_OFFER_INTERVAL = 0.25


def default_time_limit(k: int) -> float:
    """Seconds the routing search gets when the caller gives no limit: 1 s per 100 nodes, 1-30."""
    return float(min(30.0, max(1.0, k / 100)))


def integer_costs(matrix: np.ndarray) -> tuple[np.ndarray, float]:
    """The integer arc costs OR-Tools needs: :func:`~mdpp_opt.ordering.base.scaled_integer_costs`
    with the longest arc at :data:`COST_RESOLUTION` units (one arc's rounding error is below
    ``5e-8`` of the longest arc, and a route of even 10^5 such arcs sums to ``1e12``, far inside
    int64)."""
    return scaled_integer_costs(matrix, COST_RESOLUTION)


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
    polish: bool = True,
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
        Order in which the region search visits its regions (routes of
        :data:`LNS_MIN_NODES` nodes or more); OR-Tools' own local search has no random choices.
        A search bounded by ``solution_limit`` (not by wall time) is therefore repeatable; one
        bounded by wall time may stop at a different solution from run to run.
    incumbent
        Receives improving routes during the search; its stop request cancels the search
        within about ``0.1`` s, and the best route so far is returned.
    solution_limit
        For repeatable results: stop after this many solutions of the local search, or, for
        the region search, after this many regions (each bounded by a number of solutions, not
        by time). The time limit then does not cut the region search short.
    bound
        Compute a Held-Karp lower bound for the result (see :mod:`mdpp_opt.ordering.lower_bound`).
    polish
        On symmetric matrices of :data:`POLISH_MIN_NODES` nodes or more, give OR-Tools the first
        half of the search time and improve its route for the other half
        (:data:`POLISH_SHARE`, :data:`POLISH_SHARE_SMALL` up to 200 nodes) by iterated local
        search (:mod:`mdpp_opt.ordering.polish`).
        With ``solution_limit`` the polish is bounded by
        ``POLISH_ITERATIONS_PER_SOLUTION * solution_limit`` kicks instead of by time.

    Returns
    -------
    OrderResult
        Status ``"feasible"``, or ``"optimal"`` when the lower bound equals the length.

    Notes
    -----
    The model (``models/routing.md``): ``RoutingIndexManager(k, 1, [start], [end])``, every task a
    mandatory node, arc costs ``rint(f_ij * scale)`` registered with ``RegisterTransitMatrix``;
    first solution by path-cheapest-arc, then guided local search; from :data:`LNS_MIN_NODES`
    nodes on (symmetric costs) a Christofides first route improved region by region
    (:mod:`mdpp_opt.ordering.routing_lns`); then, with ``polish``, the route polish. The
    reported length is the sum
    of the float costs along the route, not the scaled integers.
    """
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
    # Long symmetric routes: OR-Tools' Christofides tour (about 10% above the optimum on random
    # points, 0.4 s at 1,000 nodes), then region-by-region search; see models/routing.md.
    regions = k >= LNS_MIN_NODES and bool(np.array_equal(matrix, matrix.T))
    params.first_solution_strategy = (
        _FIRST_SOLUTION.CHRISTOFIDES if regions else _FIRST_SOLUTION.PATH_CHEAPEST_ARC
    )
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
    # The symmetry check takes a while on thousands of nodes: before the clock is read.
    polishing = polish and k >= POLISH_MIN_NODES and is_symmetric(matrix)
    remaining = max(0.05, limit - reserved - (time.monotonic() - began))
    polish_deadline = time.monotonic() + remaining
    if polishing:
        remaining *= 1.0 - (POLISH_SHARE_SMALL if k <= POLISH_SMALL_MAX_NODES else POLISH_SHARE)
    params.time_limit.FromMilliseconds(int(remaining * 1000))
    search_deadline = time.monotonic() + remaining

    def polished(sequence: tuple[int, ...]) -> tuple[int, ...]:
        if not polishing or (incumbent is not None and incumbent.stop_requested):
            return sequence
        return _polish(matrix, sequence, polish_deadline, seed, solution_limit, incumbent)

    if regions and k < WHOLE_ROUTE_MAX_NODES:
        # Mid-sized routes: guided local search on the whole route is still quick per move, so
        # it gets the first part of the time and the region search refines its result.
        params.time_limit.FromMilliseconds(int(remaining * WHOLE_ROUTE_SHARE * 1000))
        if solution_limit is not None:
            params.solution_limit = int(solution_limit)
    elif regions:
        params.solution_limit = 1  # only the first route; the regions do the rest
    elif solution_limit is not None:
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
        # first route through (Christofides does not poll limits anyway, and its route beats
        # the nearest-neighbour fallback below).
        def stop_now() -> bool:
            return found[0] and incumbent.stop_requested

        model.AddSearchMonitor(model.solver().CustomLimit(stop_now))
    if incumbent is not None and incumbent.stop_requested:
        solution = None  # stopped while the model was built: answer now, without OR-Tools
    else:
        solution = _solve_interruptibly(model, params, incumbent, found)
    if (
        solution is None
        and regions
        and not (incumbent is not None and incumbent.stop_requested)
        and model.status() != _TIMEOUT  # out of time: a second search would only time out too
    ):
        # OR-Tools' Christofides fails (status FAIL) on some closed tours (start = end);
        # path-cheapest-arc always finds a route.
        params.first_solution_strategy = _FIRST_SOLUTION.PATH_CHEAPEST_ARC
        solution = _solve_interruptibly(model, params, incumbent, found)
    if solution is None:
        stopped = incumbent is not None and incumbent.stop_requested
        if not stopped and model.status() != _TIMEOUT:
            raise SolverError(f"OR-Tools routing found no route (status {model.status()})")
        # Stopped, or out of time before the first route (Christofides alone outlasts a short
        # limit on thousands of nodes): the greedy route is still a valid answer.
        sequence = polished(_nearest_neighbour(matrix, start, end))
        result = OrderResult(sequence, sequence_length(matrix, sequence), FEASIBLE)
        if incumbent is not None:
            incumbent.offer(result)
        return result
    sequence = _route(model, manager, solution.Value)
    if regions and not (incumbent is not None and incumbent.stop_requested):
        sequence = _improve_by_regions(
            matrix, integers, sequence, search_deadline, seed, solution_limit, incumbent
        )
    sequence = polished(sequence)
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


def _polish(
    matrix: np.ndarray,
    sequence: tuple[int, ...],
    deadline: float,
    seed: int,
    solution_limit: int | None,
    incumbent: Incumbent | None,
) -> tuple[int, ...]:
    """Polish the OR-Tools route until ``deadline`` (or, with ``solution_limit``, for a fixed
    number of kicks), offering improvements.

    When there is time for several (:func:`merge_runs`), the time is split between polish
    runs, the first from ``sequence`` and the others from random orders, :func:`polish_lanes`
    of them at a time, whose routes are then merged
    (:func:`~mdpp_opt.ordering.merge.merge_routes`); otherwise one run takes it all.
    """
    k = matrix.shape[0]
    lanes = polish_lanes()
    runs = merge_runs(k, deadline - time.monotonic(), solution_limit is not None, lanes)
    iterations = None
    if solution_limit is not None:
        iterations = max(1, POLISH_ITERATIONS_PER_SOLUTION * int(solution_limit) // runs)
    abort = threading.Event()  # set when this thread fails, so the other lanes end too

    def should_stop() -> bool:
        return abort.is_set() or (incumbent is not None and incumbent.stop_requested)

    def offer(route: tuple[int, ...], length: float) -> None:
        if incumbent is not None:
            incumbent.offer(OrderResult(route, length, FEASIBLE))

    candidates = candidate_lists(matrix) if runs > 1 else None  # once for all the runs

    def run(route: tuple[int, ...], until: float, run_seed: int) -> tuple[int, ...]:
        return polish_route(
            matrix,
            route,
            deadline=math.inf if solution_limit is not None else until,
            seed=run_seed,
            max_iterations=iterations,
            should_stop=should_stop,
            on_improvement=offer,
            offer_interval=_OFFER_INTERVAL,
            symmetric=True,
            candidates=candidates,
        )

    if runs == 1:
        return run(sequence, deadline, seed)
    began = time.monotonic()
    merge_seconds = MERGE_SHARE * max(0.0, deadline - began)
    lanes = min(lanes, runs)
    slice_seconds = (deadline - merge_seconds - began) / math.ceil(runs / lanes)
    rng = np.random.default_rng(seed)
    start, end = sequence[0], sequence[-1]
    tasks = np.asarray(sequence[1:-1], dtype=np.intp)
    starts = [sequence] + [(start, *map(int, rng.permutation(tasks)), end) for _ in range(1, runs)]
    routes: list[tuple[int, ...] | None] = [None] * runs
    failures: list[BaseException] = []

    def lane(first: int) -> None:
        # Runs first, first + lanes, ...: the j-th of them ends at slice j + 1.
        try:
            for j, r in enumerate(range(first, runs, lanes)):
                if should_stop():
                    return
                routes[r] = run(starts[r], began + (j + 1) * slice_seconds, seed + r)
        except BaseException as exc:  # re-raised in the calling thread
            failures.append(exc)
            abort.set()

    helpers = [
        threading.Thread(target=lane, args=(first,), name=f"mdpp-polish-{first}", daemon=True)
        for first in range(1, lanes)
    ]
    try:
        for helper in helpers:
            helper.start()
        lane(0)
        for helper in helpers:
            helper.join()
    except BaseException:  # Ctrl-C between the runs: end the other lanes before propagating
        abort.set()
        for helper in helpers:
            if helper.is_alive():
                helper.join()
        raise
    if failures:
        raise failures[0]
    done = [route for route in routes if route is not None]
    if should_stop() or len(done) < 2:
        return min(done or [sequence], key=lambda route: sequence_length(matrix, route))
    merged = merge_routes(
        matrix,
        done,
        time_limit=max(0.05, deadline - time.monotonic()),
        seed=seed,
        should_stop=should_stop,
    )
    offer(merged, sequence_length(matrix, merged))
    return merged


def _nearest_neighbour(matrix: np.ndarray, start: int, end: int) -> tuple[int, ...]:
    """Greedy route: the answer to a stop request that arrives before OR-Tools has one."""
    unvisited = np.ones(matrix.shape[0], dtype=bool)
    unvisited[[start, end]] = False
    sequence, here = [start], start
    for _ in range(int(unvisited.sum())):
        here = int(np.argmin(np.where(unvisited, matrix[here], np.inf)))
        unvisited[here] = False
        sequence.append(here)
    sequence.append(end)
    return tuple(sequence)


def _improve_by_regions(
    matrix: np.ndarray,
    integers: np.ndarray,
    sequence: tuple[int, ...],
    deadline: float,
    seed: int,
    solution_limit: int | None,
    incumbent: Incumbent | None,
) -> tuple[int, ...]:
    """Run :func:`~mdpp_opt.ordering.routing_lns.improve_by_regions` on a first route.

    With ``solution_limit`` the search takes that many region steps, each bounded by a fixed
    number of OR-Tools solutions rather than by time, so it repeats exactly for a given seed.
    """
    from mdpp_opt.ordering.routing_lns import improve_by_regions

    last_offer = [0.0]

    def offer(route: np.ndarray, length: float) -> None:
        now = time.monotonic()
        if incumbent is not None and now - last_offer[0] >= _OFFER_INTERVAL:
            last_offer[0] = now
            nodes = tuple(map(int, route))
            if closed:
                nodes = (*nodes[:-1], nodes[0])
            incumbent.offer(OrderResult(nodes, length, FEASIBLE))

    route = np.asarray(sequence, dtype=np.intp)
    closed = route[0] == route[-1]
    if closed:
        # The region search wants every node once: give the returning start its own index k.
        k = len(matrix)
        matrix = _with_copy_of(matrix, int(route[0]))
        integers = _with_copy_of(integers, int(route[0]))
        route = route.copy()
        route[-1] = k
    route = improve_by_regions(
        matrix,
        integers,
        route,
        deadline=math.inf if solution_limit is not None else deadline,
        seed=seed,
        max_steps=solution_limit,
        region_size=region_size(len(matrix)),
        sub_solution_limit=None if solution_limit is None else _SUB_SOLUTIONS,
        should_stop=(lambda: incumbent.stop_requested) if incumbent is not None else None,
        on_improvement=offer,
    )
    if closed:
        route[-1] = route[0]
    return tuple(map(int, route))


def _with_copy_of(matrix: np.ndarray, node: int) -> np.ndarray:
    """``matrix`` with one more row and column, copies of ``node``'s."""
    k = len(matrix)
    grown = np.empty((k + 1, k + 1), dtype=matrix.dtype)
    grown[:k, :k] = matrix
    grown[k, :k] = matrix[node]
    grown[:k, k] = matrix[:, node]
    grown[k, k] = 0
    return grown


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

    Without an incumbent too: Ctrl-C then raises KeyboardInterrupt in this thread (at the
    search's next solution, when the worker lets go of the GIL), which cancels the search and
    waits for the worker before propagating. In the searching thread it would land inside an
    OR-Tools callback and be lost.
    """
    return run_cancellable(
        lambda: model.SolveWithParameters(params),
        model.CancelSearch,
        lambda: incumbent is not None and incumbent.stop_requested and found[0],
        "mdpp-routing",
    )
