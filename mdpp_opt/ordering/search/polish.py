"""Polishing a route: iterated 2-opt / Or-opt / Lin-Kernighan local search on a symmetric matrix.

OR-Tools' local search pays ``O(k)`` per move on one long route; here a move costs ``O(1)`` to
evaluate (neighbour lists, position array) and ``O(min(L, k - L))`` to apply (the shorter side
of the cycle is reversed), so the rest of the time budget goes much further. See
``models/routing.md`` ("Polishing the route"). The moves and kicks are compiled
(:mod:`mdpp_opt.ordering.search.polish_kernel`); this module drives them in batches, between which
it watches the deadline and the stop request and offers improvements.

The route is handled as a cycle: an open path ``start ... end`` is closed by the arc
``end -> start``, which no move may remove (so the path's ends never change); a closed tour is
the cycle itself. Reversing a stretch of a cycle or the rest of it gives the same cycle, which
is why the shorter side will do; on a symmetric matrix neither changes the length.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.search import polish_kernel as kernel
from mdpp_opt.ordering.stop import Stop

CHAIN_DEPTH = 5
"""Most 2-opt steps in one Lin-Kernighan chain (``0``: 2-opt and Or-opt only)."""

KICK_SPAN = 30
"""Most positions in each of the two segments a double-bridge kick swaps above
:data:`GLOBAL_KICK_MAX_NODES` nodes (kept local, so the repair by local search stays local and
cheap)."""

GLOBAL_KICK_MAX_NODES = 1000
"""Up to this many nodes a kick's segments may be up to a third of the route each. Local kicks
cannot undo a bad order of far-apart clusters (TSPLIB pr144: ``benchmarks/results/constants.md``);
on long routes whole-route kicks gain nothing and their repair is no longer local."""

BATCH_SECONDS = 0.01
"""Aimed-at length of one batch of kicks, between which the deadline and stop are checked."""

LOCAL_SEARCH_STEPS = 2000
"""Nodes the first local search looks at between checks of the deadline and stop."""

DRAW_BLOCK = 256
"""Kicks drawn from the random generator at a time: the draws, and so the result of a run with
a ``solution_limit``, do not depend on how the kicks are batched."""

_EPS = kernel.EPS


def polish(
    problem: Problem,
    sequence: Route | list[int],
    stop: Stop | None = None,
    *,
    seed: int = 0,
    on_improvement: Callable[[Route, float], None] | None = None,
    offer_interval: float = 0.25,
) -> Route:
    """Shorten ``sequence`` by iterated local search until ``stop``.

    Parameters
    ----------
    problem
        One route, symmetric costs (an asymmetric problem returns ``sequence`` unchanged).
    sequence
        Every node once from start to end; for a closed tour the start appears first and last.
    stop
        Deadline and stop requests (checked between batches of about :data:`BATCH_SECONDS`);
        ``solution_limit``: kicks to try after the first local search (then, with no deadline
        reached, the result repeats for a seed). Without a deadline or a limit it never ends
        but on a request.
    seed
        Seeds the kicks.
    on_improvement
        Called with a better route and its length, at most every ``offer_interval`` seconds.

    Returns
    -------
    tuple of int
        A route with the same ends, never longer than ``sequence``. When the compiled kernel
        is not ready by the deadline (a first run after installation,
        :func:`~mdpp_opt.ordering.search.polish_kernel.ready`), ``sequence`` itself.
    """
    stop = stop or Stop()
    original = tuple(int(v) for v in sequence)
    d = problem.kernel_costs  # C-ordered matrix, or the geodesics of a long task list
    closed = len(original) > 1 and original[0] == original[-1]
    cycle = list(original[:-1]) if closed else list(original)
    n = len(cycle)
    if n < 8 or not problem.symmetric:
        return original
    if sorted(cycle) != list(range(n)):
        raise ValueError("the route must visit every node of the matrix once")
    sparse = not isinstance(d, np.ndarray)
    if not kernel.ready(None if not stop.timed else stop.remaining(), sparse=sparse):
        return original
    start, end = original[0], original[-1]
    fa, fb = (-1, -1) if closed else (end, start)  # the arc no move may remove
    near = _candidate_array(problem.candidates)
    tour = np.asarray(cycle, dtype=np.int64)
    pos = np.empty(n, dtype=np.int64)
    pos[tour] = np.arange(n)
    work = kernel.workspace(n, near.shape[1], CHAIN_DEPTH)
    original_length = problem.length(original)

    stopping = stop.expired

    work.queue[:] = np.arange(n)
    work.queue_state[:] = (0, n)
    work.queued[:] = True
    done = False
    while not done:
        _, done = kernel.local_search(
            d, near, tour, pos, fa, fb, CHAIN_DEPTH, work, LOCAL_SEARCH_STEPS
        )
        if not done and stopping():
            return _best_of(problem, original, original_length, tour, start, end, closed)
    best = tour.copy()
    current = kernel.cycle_length(d, tour)
    state = np.array([current, current])
    last_offer = [time.monotonic()]
    offered = [original_length]

    def report() -> None:
        if on_improvement is None or state[1] >= offered[0] - _EPS:
            return
        now = time.monotonic()
        if now - last_offer[0] >= offer_interval:
            last_offer[0] = now
            offered[0] = state[1]
            route = _route(best.tolist(), start, end, closed)
            on_improvement(route, problem.length(route))

    report()
    span = max(1, (n - 2) // 3 if n <= GLOBAL_KICK_MAX_NODES else min(KICK_SPAN, (n - 2) // 3))
    draws = _KickDraws(np.random.default_rng(seed), n, span)
    batch = 8
    left = math.inf if stop.solution_limit is None else int(stop.solution_limit)
    while left > 0 and not stopping():
        size = int(min(batch, left))
        began = time.monotonic()
        kernel.kicks(d, near, tour, pos, fa, fb, CHAIN_DEPTH, work, draws.take(size), best, state)
        left -= size
        report()
        took = time.monotonic() - began
        # Aim each batch at BATCH_SECONDS: double while well under, halve when over.
        if took < 0.5 * BATCH_SECONDS:
            batch = min(2 * batch, 1 << 16)
        elif took > 2 * BATCH_SECONDS:
            batch = max(1, batch // 2)
    return _best_of(problem, original, original_length, best, start, end, closed)


def _candidate_array(candidates: list[list[int]] | np.ndarray) -> np.ndarray:
    """Candidate lists as an ``(n, m)`` array padded with ``-1``, without any node in its own
    list (a move from a node to itself would report a gain it does not make); an array (a
    sparse problem's, built so) is taken as it is."""
    if isinstance(candidates, np.ndarray):
        return np.ascontiguousarray(candidates, dtype=np.int64)
    rows = [[int(c) for c in row if c != i] for i, row in enumerate(candidates)]
    width = max((len(row) for row in rows), default=0)
    near = np.full((len(rows), max(width, 1)), -1, dtype=np.int64)
    for i, row in enumerate(rows):
        near[i, : len(row)] = row
    return near


class _KickDraws:
    """The kicks' random ``(position, first length, second length)``, drawn in blocks of
    :data:`DRAW_BLOCK` and handed out in any batch sizes."""

    def __init__(self, rng: np.random.Generator, n: int, span: int):
        self._rng, self._n, self._span = rng, n, span
        self._block = np.empty((0, 3), dtype=np.int64)

    def take(self, size: int) -> np.ndarray:
        while len(self._block) < size:
            block = np.empty((DRAW_BLOCK, 3), dtype=np.int64)
            block[:, 0] = self._rng.integers(self._n, size=DRAW_BLOCK)
            block[:, 1:] = self._rng.integers(1, self._span + 1, size=(DRAW_BLOCK, 2))
            self._block = np.concatenate([self._block, block])
        taken, self._block = self._block[:size], self._block[size:]
        return taken


def _best_of(
    problem: Problem,
    original: tuple[int, ...],
    original_length: float,
    cycle: np.ndarray,
    start: int,
    end: int,
    closed: bool,
) -> tuple[int, ...]:
    """The polished cycle as a route, unless it came out longer than ``original``."""
    route = _route(cycle.tolist(), start, end, closed)
    return original if problem.length(route) > original_length else route


def _route(cycle: list[int], start: int, end: int, closed: bool) -> tuple[int, ...]:
    """The cycle as a sequence from ``start`` (open: away from ``end``, ending at it)."""
    n = len(cycle)
    i = cycle.index(start)
    ordered = cycle[i:] + cycle[:i]
    if closed:
        return (*ordered, start)
    if ordered[1] == end:  # the fixed arc end -> start is then the first arc: walk the other way
        ordered = [ordered[0], *ordered[:0:-1]]
    if ordered[-1] != end or len(ordered) != n:
        raise AssertionError("polish lost the fixed arc")
    return tuple(ordered)
