"""The routing solver for task lists too long for a dense matrix (``models/sparse_routing.md``).

OR-Tools' routing model needs every arc's cost up front, ``k^2`` integers, so on a
:class:`~mdpp_opt.ordering.sparse.sparse_problem.SparseProblem` the route comes from the parts that
need only the candidate arcs and lengths on demand:

1. the greedy route on the candidate arcs (:mod:`mdpp_opt.ordering.sparse.greedy`);
2. the polish (2-opt, Or-opt, Lin-Kernighan chains over the candidates, then local
   double-bridge kicks, :mod:`mdpp_opt.ordering.search.polish`);
3. meanwhile, on the second core, a lower bound valid without the matrix
   (:mod:`mdpp_opt.ordering.sparse.sparse_bound`), so every plan reports its gap.

A second polish run on the second core, merged with the first, was measured and left out: at
10,000 tasks the tour merge (CP-SAT over the union of the two routes' arcs) needs a minute to
gain 0.08%, and the better of two runs is 0.04% shorter than one.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

from mdpp_opt.ordering.bounds.lower_bound import checked_bound
from mdpp_opt.ordering.objective import proves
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
from mdpp_opt.ordering.search.polish import polish
from mdpp_opt.ordering.search.portfolio import polish_lanes
from mdpp_opt.ordering.sparse.greedy import greedy_route
from mdpp_opt.ordering.sparse.sparse_bound import sparse_bound_time, sparse_lower_bound
from mdpp_opt.ordering.sparse.sparse_problem import SparseProblem
from mdpp_opt.ordering.stop import Stop

SECONDS_PER_NODE = 0.002
"""Default search time per node (20 s at 10,000 tasks, 200 s at 100,000): on the
8-obstacle benchmark instances the route is then within 0.3% of one searched ten times
longer (``benchmarks/results/huge.txt``)."""

MIN_SECONDS = 10.0
"""Least default search time."""

MAX_SECONDS = 300.0
"""Most default search time (reached at 150,000 tasks)."""

BOUND_SHARE = 0.25
"""Most of a caller's time limit the lower bound may take when it cannot run beside the
search (one core)."""

_OFFER_INTERVAL = 1.0
"""Least seconds between two improving routes offered to the incumbent: each costs a pass
over the whole route."""


def default_time_limit(k: int) -> float:
    """Seconds the search gets when the caller gives no limit: :data:`SECONDS_PER_NODE` per
    node, from :data:`MIN_SECONDS` to :data:`MAX_SECONDS`."""
    return float(min(MAX_SECONDS, max(MIN_SECONDS, SECONDS_PER_NODE * k)))


def expected_seconds(k: int) -> float:
    """Seconds the ordering takes without a time limit (on one core the bound follows the
    search)."""
    if polish_lanes() > 1:
        return default_time_limit(k)
    return default_time_limit(k) + sparse_bound_time(k)


def sparse_routing(
    problem: SparseProblem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    bound: bool = True,
) -> OrderResult:
    """Near-shortest route of a long task list, with a lower bound.

    Parameters
    ----------
    problem
        One route over sparse geodesics.
    stop
        Deadline for the search and the bound together (without one the search gets
        :func:`default_time_limit`), and stop requests, which end the search within about
        0.1 s with the best route so far. The bound runs beside the search on a second core,
        for at most :func:`~mdpp_opt.ordering.sparse.sparse_bound.sparse_bound_time`; on one core
        after it, for at most :data:`BOUND_SHARE` of the limit. A ``solution_limit`` bounds
        the polish's kicks instead (repeatable for a seed).
    seed
        Seeds the polish's kicks.
    incumbent
        Receives improving routes (at most every :data:`_OFFER_INTERVAL` seconds).
    bound
        Compute the lower bound.

    Returns
    -------
    OrderResult
        Status ``"feasible"``, or ``"optimal"`` when the bound meets the length.
    """
    stop = stop or Stop()
    trivial = trivial_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    k = problem.size
    polish_kernel.warm_up(sparse=True)
    # The bound needs no route, so on a second core it runs beside the search (its time is
    # then the search's own, not added to it); on one core it follows the search.
    beside = bound and polish_lanes() > 1
    bound_seconds = sparse_bound_time(k) if bound else 0.0
    if not stop.timed:
        search = stop.or_within(default_time_limit(k))
    elif beside:
        search = stop
    else:
        bound_seconds = min(bound_seconds, BOUND_SHARE * stop.remaining())
        search = stop.until(stop.deadline - bound_seconds)

    def offer(route: Route, length: float) -> None:
        if incumbent is not None:  # thread-safe itself
            incumbent.offer(OrderResult.single(route, length))

    first = greedy_route(problem)
    first_length = problem.length(first)
    offer(first, first_length)
    lower: list[float] = []
    failures: list[BaseException] = []
    if beside:
        until = time.monotonic() + bound_seconds
        if search.timed:
            until = min(until, search.deadline)
        bound_stop = stop.until(until).limited(None)

        def bound_beside() -> None:
            try:
                lower.append(_bound(problem, bound_stop, first_length))
            except BaseException as exc:  # re-raised in the calling thread
                failures.append(exc)

        helper = threading.Thread(target=bound_beside, name="mdpp-bound", daemon=True)
        helper.start()
    try:
        route = polish(
            problem,
            first,
            search,
            seed=seed,
            on_improvement=offer,
            offer_interval=_OFFER_INTERVAL,
        )
    finally:
        if beside:
            helper.join()
    if failures:
        raise failures[0]
    length = problem.length(route)
    offer(route, length)
    if bound and not beside and not stop.requested:
        bound_stop = stop.until(time.monotonic() + bound_seconds).limited(None)
        lower.append(_bound(problem, bound_stop, length))
    best_bound = checked_bound(lower[0], length, "routing") if lower else None
    proven = proves(length, best_bound)
    status = OPTIMAL if proven else FEASIBLE
    result = replace(OrderResult.single(route, length, status, best_bound), solver="routing")
    return offered(result, incumbent)


def _bound(problem: SparseProblem, stop: Stop, upper: float) -> float:
    """The lower bound of :func:`~mdpp_opt.ordering.sparse.sparse_bound.sparse_lower_bound`, for the
    metric the lengths are rounded in."""
    cost = problem.cost
    return sparse_lower_bound(
        problem.points,
        problem.start,
        problem.end,
        lambda rows, cols: cost[rows, cols],
        stop,
        upper=upper,
        metric=problem.distances.metric,
    )
