"""Held-Karp dynamic programming over subsets of tasks: exact, ``O(2^t t^2)`` time."""

from __future__ import annotations

import logging

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    offered,
    trivial_result,
)
from mdpp_opt.ordering.stop import Stop

logger = logging.getLogger(__name__)

MAX_TABLE_BYTES = 2**30
"""The DP table (and its largest temporary) may take at most this much memory (1 GiB: 21
tasks, see :func:`max_tasks`)."""


def table_bytes(t: int) -> int:
    """Bytes of the DP table for ``t`` tasks (``2^t x t`` float64) plus the largest temporary."""
    return (1 << t) * t * 8 * 2


def max_tasks(limit: int | None = None) -> int:
    """Most tasks whose DP table fits in ``limit`` bytes (default :data:`MAX_TABLE_BYTES`)."""
    limit = MAX_TABLE_BYTES if limit is None else limit
    t = 1
    while table_bytes(t + 1) <= limit:
        t += 1
    return t


def held_karp(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Shortest order of the tasks by dynamic programming over subsets.

    Parameters
    ----------
    problem
        One route (the costs need not be symmetric).
    stop
        Deadline (none by default) and stop requests: either abandons the fill between
        blocks of one subset size and returns the nearest-neighbour order as ``"feasible"``.
    seed
        Ignored: the method is deterministic.
    incumbent
        Receives the result.

    Returns
    -------
    OrderResult
        An optimal order, status ``"optimal"``.

    Raises
    ------
    SolverError
        If the table would exceed :data:`MAX_TABLE_BYTES` (checked before allocating).

    Notes
    -----
    Number the tasks ``0 .. t-1``; for a subset ``S`` of tasks and ``j`` in ``S`` let
    ``D(S, j)`` be the length of the shortest path that leaves ``start``, visits exactly ``S``
    and ends at ``j``. Then

    .. math::

        D(\\{j\\}, j) &= c(\\text{start}, j) \\\\
        D(S, j) &= \\min_{i \\in S \\setminus \\{j\\}} D(S \\setminus \\{j\\}, i) + c(i, j) \\\\
        L &= \\min_{j} D(T, j) + c(j, \\text{end})

    with ``T`` all tasks. ``S`` is a bit mask; the table is filled one subset size at a time,
    each size as a single numpy expression per ``j``. The order is recovered backwards by
    re-evaluating the minimum, so no predecessor table is stored. See ``models/held_karp.md``.

    Precedence pairs ``(a, b)``: ``D(S, b)`` is defined only when ``a`` is in ``S``, so the
    programme runs over the subsets closed under predecessors (``models/ordering_rules.md``).
    """
    del seed
    stop = stop or Stop()
    trivial = trivial_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    matrix, start, end = problem.cost, problem.start, problem.end
    tasks = problem.tasks
    t = len(tasks)
    if table_bytes(t) > MAX_TABLE_BYTES:
        need = table_bytes(t)
        # Past ~1,000 tasks the byte count no longer fits a float: give its power of two.
        size = (
            f"{need / 2**30:.1f} GiB"
            if need.bit_length() < 1000
            else f"2^{need.bit_length() - 31} GiB"
        )
        raise SolverError(
            f"held-karp needs {size} for {t} tasks "
            f"(limit {MAX_TABLE_BYTES / 2**30:.0f} GiB, at most {max_tasks()} tasks); "
            "use cp-sat or routing"
        )
    c = matrix[np.ix_(tasks, tasks)]
    from_start = matrix[start, tasks]
    to_end = matrix[tasks, end]

    size = 1 << t
    table = np.full((size, t), np.inf)
    singles = 1 << np.arange(t)
    # Precedence: D(S, j) exists only when every predecessor of j is in S (so every subset
    # reached is closed under predecessors); the other entries stay infinite.
    local = {int(v): i for i, v in enumerate(tasks)}
    needs = np.zeros(t, dtype=np.int64)
    for a, b in problem.precedence:
        needs[local[b]] |= 1 << local[a]
    table[singles, np.arange(t)] = np.where(needs == 0, from_start, np.inf)
    masks = np.arange(size, dtype=np.int64)
    popcount = np.zeros(size, dtype=np.int8)
    for bit in range(t):
        popcount += ((masks >> bit) & 1).astype(np.int8)
    for layer in range(2, t + 1):
        logger.debug("held-karp: paths through %d of %d tasks", layer, t)
        in_layer = masks[popcount == layer]
        for j in range(t):
            # Checked per (layer, j) block, each well under a second even at the size limit.
            if stop.expired():
                route = problem.nearest_neighbour()
                return offered(
                    OrderResult.single(route, problem.length(route), FEASIBLE), incumbent
                )
            with_j = in_layer[((in_layer >> j) & 1 == 1) & (in_layer & needs[j] == needs[j])]
            previous = table[with_j ^ (1 << j)]  # (len, t): D(S \ {j}, i) for every i
            table[with_j, j] = (previous + c[:, j]).min(axis=1)
    final = table[size - 1] + to_end
    last = int(np.argmin(final))
    length_dp = float(final[last])
    order = [last]
    mask = size - 1
    while mask != 1 << order[-1]:
        j = order[-1]
        mask ^= 1 << j
        i = int(np.argmin(table[mask] + c[:, j]))
        order.append(i)
    sequence = (start, *(int(tasks[i]) for i in reversed(order)), end)
    length = problem.length(sequence)
    assert abs(length - length_dp) <= 1e-9 * max(1.0, length)  # the walk-back is consistent
    return offered(OrderResult.single(sequence, length, OPTIMAL, lower_bound=length), incumbent)
