"""The fleet routing solver's own improvement: the compiled ruin-and-recreate search on the float
costs, in lanes on the available cores, then the single-route polish of every route.

:mod:`mdpp_opt.ordering.fleet.moves` holds the compiled moves; this module runs them in
batches of about :data:`BATCH_SECONDS`, between which it watches the deadline and the stop
requests and offers improvements. See ``models/fleet.md`` ("Routing, moves between routes, and
the lower bound").
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from mdpp_opt.ordering import polish_kernel
from mdpp_opt.ordering.candidates import nearest
from mdpp_opt.ordering.fleet import moves
from mdpp_opt.ordering.fleet.objective import LIMIT_TOLERANCE, route_lengths, score
from mdpp_opt.ordering.polish import polish
from mdpp_opt.ordering.portfolio import polish_lanes
from mdpp_opt.ordering.problem import MAKESPAN, Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.stop import Stop

BATCH_SECONDS = 0.05
"""Aimed-at length of one batch of rounds, between which the deadline and stop are checked."""

BOUNDED_BATCH = 32
"""Rounds per batch when the search is bounded by a ``solution_limit`` instead of a deadline."""

TEMPERATURE_START = 3e-2
"""Annealing temperature at the start, relative to the best score: a round that is worse by
this fraction is accepted with probability ``1/e``."""

TEMPERATURE_END = 3e-4
"""Annealing temperature at the deadline (relative): by then only about-equal rounds pass."""

RUIN_SHARE = 0.3
"""Most tasks one ruin takes out, as a part of all tasks (between :data:`RUIN_MIN`, or all
tasks when there are fewer, and :data:`RUIN_MAX`)."""

RUIN_MIN = 5
"""Least of the most tasks a ruin may take out: on a handful of tasks a third of them is one
or two, too few to move a whole group of tasks from one robot to another."""

RUIN_MAX = 40

STRING_MAX = 10
"""Longest string of consecutive tasks one ruin takes out of a route."""

BLINK = 0.01
"""Chance that the recreate skips a position (so that equal insertions do not always go to
the same place)."""

TOTAL_WEIGHT = 1e-3
"""Weight of the total in the score the acceptance compares under the makespan objective (the
longest route counts in full); the best plan is still kept by the exact lexicographic order."""

NEAR_COUNT = 12
"""Candidates per node on asymmetric costs (symmetric costs use the polish's candidate lists,
nearest and alpha-nearest)."""

ADJ_COUNT = 64
"""Nearest tasks per task the ruin picks its strings around."""

POLISH_SHARE = 0.1
"""Part of the improvement's time the final polish of each route gets (symmetric costs)."""

POLISH_KICKS = 200
"""Polish kicks per route when the search is bounded by a ``solution_limit``."""

_OFFER_INTERVAL = 0.25


def kernel_arrays(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The candidate lists, the ruin's neighbour lists, the tasks and the limits (with their
    tolerance) the kernel works with."""
    k = problem.size
    if problem.symmetric and k > 9:
        rows = [[int(c) for c in row if c != i] for i, row in enumerate(problem.candidates)]
    else:
        rows = nearest(problem.cost, min(NEAR_COUNT, k - 1)).tolist() if k > 1 else [[]]
    width = max((len(row) for row in rows), default=1) or 1
    near = np.full((k, width), -1, dtype=np.int64)
    for i, row in enumerate(rows):
        near[i, : len(row)] = row
    tasks = np.asarray(problem.tasks, dtype=np.int64)
    adj = np.full((k, max(1, min(ADJ_COUNT, len(tasks) - 1))), -1, dtype=np.int64)
    if len(tasks) > 1:
        sub = problem.cost[np.ix_(tasks, tasks)]
        order = nearest(sub, adj.shape[1])
        adj[tasks, :] = tasks[order]
    limit = np.array(
        [problem.limit(r) * (1 + LIMIT_TOLERANCE) for r in range(problem.route_count)],
        dtype=np.float64,
    )
    return near, adj, tasks, limit


def objective_code(problem: Problem) -> int:
    return moves.MAKESPAN if problem.objective == MAKESPAN else moves.TOTAL


def greedy_routes(problem: Problem, seed: int = 0) -> list[Route] | None:
    """Every task inserted where it keeps the limits and serves the objective best (the
    recreate of an empty plan), or ``None`` when some task finds no place.

    When the objective's own criterion fails (under the total, cheapest insertions fill one
    route up to its limit first), the makespan's criterion, which keeps the routes level, is
    tried too.
    """
    if not moves.ready():
        return None
    tasks = np.asarray(problem.tasks, dtype=np.int64)
    limit = np.array([problem.limit(r) * (1 + LIMIT_TOLERANCE) for r in range(problem.route_count)])
    empty = [(s, e) for s, e in zip(problem.starts, problem.ends, strict=True)]
    for objective in dict.fromkeys((objective_code(problem), moves.MAKESPAN)):
        state = moves.routes_arrays(problem.size, empty, problem.cost)
        work = moves.workspace(problem.size, state.seq.shape[1], seed)
        work.removed[: len(tasks)] = tasks
        if moves.recreate(problem.cost, state, limit, objective, len(tasks), 0.0, work):
            return moves.as_routes(state)
    return None


class _Lane:
    """One search: its current, trial and best solution and its scratch arrays."""

    def __init__(self, problem: Problem, routes: Sequence[Route], seed: int) -> None:
        k = problem.size
        self.current = moves.routes_arrays(k, list(routes), problem.cost)
        self.trial = moves.routes_arrays(k, list(routes), problem.cost)
        self.best = moves.routes_arrays(k, list(routes), problem.cost)
        self.work = moves.workspace(k, self.current.seq.shape[1], seed)


def improve(
    problem: Problem,
    routes: Sequence[Route],
    stop: Stop,
    *,
    seed: int = 0,
    on_improvement: Callable[[list[Route]], None] | None = None,
) -> list[Route]:
    """Improve feasible ``routes`` by ruin and recreate with local search until ``stop``.

    Parameters
    ----------
    problem
        Any fleet problem (asymmetric costs too).
    routes
        A feasible start (every route within its limit).
    stop
        Deadline and requests; with a ``solution_limit`` each lane makes that many rounds and
        the polish :data:`POLISH_KICKS` kicks per route, whatever the time, so the result
        repeats for a seed.
    seed
        Lane ``j`` draws from ``seed`` and ``j``.
    on_improvement
        Called with better routes (from any lane's thread, at most every 0.25 s a lane).

    Returns
    -------
    list of tuple of int
        Routes never worse than ``routes`` in the objective's order, within every limit.
    """
    start = [tuple(int(v) for v in route) for route in routes]
    if len(problem.tasks) == 0 or not moves.ready(stop.remaining() if stop.timed else None):
        return start
    bounded = stop.solution_limit is not None
    polishing = problem.symmetric
    if polishing:
        polish_kernel.warm_up()
    # A bounded (repeatable) search runs its rounds whatever the time; requests still end it.
    if bounded:
        search_stop = stop.untimed()
    else:
        search_stop = stop if not polishing else stop.share(1.0 - POLISH_SHARE)
    near, adj, tasks, limit = kernel_arrays(problem)
    d = problem.cost
    objective = objective_code(problem)
    lanes = [_Lane(problem, start, _lane_seed(seed, j)) for j in range(polish_lanes())]
    # Every lane starts from a local optimum of the start.
    for lane in lanes:
        for v in tasks:
            moves.push(lane.current, lane.work, v)
        moves.local_search(
            d, near, lane.current, limit, objective, problem.symmetric, tasks, lane.work, True
        )
        moves.copy_routes(lane.current, lane.best)
    least = min(len(tasks), RUIN_MIN)
    max_remove = int(min(RUIN_MAX, max(least, round(RUIN_SHARE * len(tasks)))))
    rounds = int(stop.solution_limit) if bounded else None
    began = time.monotonic()
    total_seconds = max(1e-9, search_stop.remaining()) if search_stop.timed else math.inf
    failures: list[BaseException] = []

    def run(lane: _Lane) -> None:
        done = 0
        batch = 4
        last_offer = 0.0
        try:
            while not search_stop.expired():
                if rounds is not None:
                    if done >= rounds:
                        return
                    size = min(BOUNDED_BATCH, rounds - done)
                    p0, p1 = done / rounds, (done + size) / rounds
                elif not search_stop.timed:
                    size = batch
                    p0 = p1 = 0.5  # no deadline: a constant temperature until a stop request
                else:
                    size = batch
                    elapsed = time.monotonic() - began
                    p0 = min(1.0, elapsed / total_seconds)
                    p1 = min(1.0, (elapsed + BATCH_SECONDS) / total_seconds)
                t0 = TEMPERATURE_START * (TEMPERATURE_END / TEMPERATURE_START) ** p0
                t1 = TEMPERATURE_START * (TEMPERATURE_END / TEMPERATURE_START) ** p1
                tick = time.monotonic()
                improved = moves.iterate(
                    d, near, adj, limit, objective, problem.symmetric, tasks,
                    lane.current, lane.trial, lane.best, size, t0, t1,
                    max_remove, STRING_MAX, BLINK, TOTAL_WEIGHT, lane.work,
                )  # fmt: skip
                done += size
                took = time.monotonic() - tick
                if rounds is None:
                    # Aim each batch at BATCH_SECONDS: double while well under, halve when over.
                    if took < 0.5 * BATCH_SECONDS:
                        batch = min(2 * batch, 1 << 16)
                    elif took > 2 * BATCH_SECONDS:
                        batch = max(1, batch // 2)
                now = time.monotonic()
                if improved and on_improvement is not None and now - last_offer >= _OFFER_INTERVAL:
                    last_offer = now
                    on_improvement(moves.as_routes(lane.best))
        except BaseException as exc:  # re-raised in the calling thread
            failures.append(exc)

    helpers = [
        threading.Thread(target=run, args=(lane,), name=f"mdpp-fleet-{j}", daemon=True)
        for j, lane in enumerate(lanes[1:], start=1)
    ]
    for helper in helpers:
        helper.start()
    run(lanes[0])
    for helper in helpers:
        helper.join()
    if failures:
        raise failures[0]
    best = lanes[0].best
    for lane in lanes[1:]:
        if moves.better(lane.best, best, objective):
            best = lane.best
    result = moves.as_routes(best)
    if polishing and not stop.requested:
        result = polish_routes(problem, result, stop, seed=seed)
    if _key(problem, result) > _key(problem, start):  # never worse than the start
        return start
    return result


def polish_routes(
    problem: Problem, routes: Sequence[Route], stop: Stop, *, seed: int
) -> list[Route]:
    """Each route through its own nodes shortened by the single-route polish
    (:func:`~mdpp_opt.ordering.polish.polish`; symmetric costs, routes of 8 nodes or more).

    A shorter route never raises the makespan or the total and keeps its limit. With a
    ``solution_limit`` each route gets :data:`POLISH_KICKS` kicks; else the routes share the
    time left, the longest first.
    """
    polished = [tuple(route) for route in routes]

    def nodes_of(route: Route) -> list[int]:
        return list(route[:-1]) if route[0] == route[-1] else list(route)

    # The routes the polish can take, longest first; they share the time between them.
    order = sorted(
        (r for r, route in enumerate(polished) if len(nodes_of(route)) >= 8),
        key=lambda r: -len(polished[r]),
    )
    bounded = stop.solution_limit is not None
    for position, r in enumerate(order):
        if stop.requested:
            break
        route = polished[r]
        closed = route[0] == route[-1]
        nodes = nodes_of(route)
        sub = Problem.single(problem.cost[np.ix_(nodes, nodes)], 0, 0 if closed else len(nodes) - 1)
        local = (*range(len(nodes)), 0) if closed else tuple(range(len(nodes)))
        if bounded:
            route_stop = stop.untimed().limited(POLISH_KICKS)
        else:
            route_stop = stop.share(1.0 / (len(order) - position)).limited(None)
        better = polish(sub, local, route_stop, seed=seed + r)
        polished[r] = tuple(nodes[i] for i in better)
    return polished


def _key(problem: Problem, routes: Sequence[Route]) -> tuple[float, ...]:
    return score(problem, route_lengths(problem, routes))


def _lane_seed(seed: int, lane: int) -> int:
    return int(np.random.SeedSequence([seed, lane]).generate_state(1)[0])
