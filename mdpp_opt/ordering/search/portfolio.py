"""The polish portfolio: several polish runs, two at a time on two cores, merged into one.

When there is time for several runs (:func:`merge_runs`), the routing solver's time for the
polish is split between runs, the first from the OR-Tools route and the others from random
orders, :func:`polish_lanes` of them at a time in threads (the compiled kernel releases the
GIL), and their routes are merged by :func:`~mdpp_opt.ordering.search.merge.merge_routes`; otherwise
one run takes it all. See ``models/routing.md`` ("Merging polished routes").
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.search import polish_kernel
from mdpp_opt.ordering.search.merge import merge_routes
from mdpp_opt.ordering.search.polish import polish
from mdpp_opt.ordering.stop import Stop, StopRequest

KICKS_PER_SOLUTION = 10
"""With a ``solution_limit`` (repeatable runs) the polish tries this many kicks per solution
of the limit instead of running to the deadline."""

MERGE_RUNS = 24
"""Most polish runs merged into one route: every run ends near one of a few deep local optima,
and the chance that one of them is the optimum grows with the number of runs (figures:
``benchmarks/results/constants.md``)."""

MERGE_RUNS_BOUNDED = 4
"""Polish runs merged when they are bounded by a kick budget (``solution_limit``) instead of by
time: a budget split 24 ways leaves each run too few kicks, and the merge of 24 poor routes (a
far larger union of arcs) then needs seconds to minutes."""

RUN_SECONDS_PER_NODE = 0.002
"""Least polish time one of several merged runs gets, per node: enough for a run from a random
order to finish its first local search and then make thousands of kicks."""

MERGE_SHARE = 0.08
"""Part of the polish time kept for the merge (the union of the runs' arcs is sparse, so CP-SAT
proves its optimum in a small fraction of the polish time)."""

POLISH_LANES = 2
"""Most polish runs at a time, each in its own thread, as far as the cores this process may
use allow (:func:`polish_lanes`)."""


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


def polish_portfolio(
    problem: Problem,
    sequence: Route,
    stop: Stop,
    *,
    seed: int = 0,
    on_improvement: Callable[[Route, float], None] | None = None,
    offer_interval: float = 0.25,
) -> Route:
    """Polish ``sequence`` until ``stop``, in several merged runs when there is time.

    Parameters
    ----------
    problem
        One route, symmetric costs.
    sequence
        The route to start from (the first run's start).
    stop
        Deadline and stop requests; with a ``solution_limit`` (repeatable runs) the runs are
        bounded by :data:`KICKS_PER_SOLUTION` kicks per solution of the limit, shared between
        :data:`MERGE_RUNS_BOUNDED` runs, instead of by time.
    seed
        Run ``r`` is seeded ``seed + r`` and starts, but for the first, from a random order
        drawn from ``seed``: neither depends on the lane that runs it.
    on_improvement
        Called with each better route and its length (from any lane's thread).

    Returns
    -------
    tuple of int
        Never longer than ``sequence``; ``sequence`` itself when the compiled kernel is not
        ready by the deadline (:func:`~mdpp_opt.ordering.search.polish_kernel.ready`).
    """
    if not polish_kernel.ready(stop.remaining() if stop.timed else None):
        return sequence  # a first run after installation, still compiling at the deadline
    k = problem.size
    lanes = polish_lanes()
    bounded = stop.solution_limit is not None
    runs = merge_runs(k, stop.remaining(), bounded, lanes)
    kicks = None if not bounded else max(1, KICKS_PER_SOLUTION * int(stop.solution_limit) // runs)
    abort = StopRequest()  # set when a lane fails, so the other lanes end too
    stop = stop | Stop(requests=(abort,))
    run_stop = stop.untimed().limited(kicks) if bounded else stop

    def run(route: Route, until: float, run_seed: int) -> Route:
        return polish(
            problem,
            route,
            run_stop if bounded else run_stop.until(until),
            seed=run_seed,
            on_improvement=on_improvement,
            offer_interval=offer_interval,
        )

    if runs == 1:
        return run(sequence, math.inf, seed)
    _ = problem.candidates  # computed once, here, before the lanes share them
    began = time.monotonic()
    merge_seconds = MERGE_SHARE * stop.remaining() if stop.timed else 0.0
    lanes = min(lanes, runs)
    slice_seconds = (stop.remaining() - merge_seconds) / math.ceil(runs / lanes)
    rng = np.random.default_rng(seed)
    start, end = sequence[0], sequence[-1]
    tasks = np.asarray(sequence[1:-1], dtype=np.intp)
    starts = [sequence] + [(start, *map(int, rng.permutation(tasks)), end) for _ in range(1, runs)]
    routes: list[Route | None] = [None] * runs
    failures: list[BaseException] = []

    def lane(first: int) -> None:
        # Runs first, first + lanes, ...: the j-th of them ends at slice j + 1.
        try:
            for j, r in enumerate(range(first, runs, lanes)):
                if stop.expired():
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
    if stop.requested or len(done) < 2:
        return min(done or [sequence], key=problem.length)
    # A bounded (repeatable) run merges without a deadline: whether the merge ran must not
    # depend on the machine's speed. Four routes' union is proven in well under a second.
    merged = merge_routes(problem, done, stop.untimed() if bounded else stop, seed=seed)
    if on_improvement is not None:
        on_improvement(merged, problem.length(merged))
    return merged
