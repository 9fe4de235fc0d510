"""What the fleet search's compiled kernel (:mod:`~mdpp_opt.ordering.fleet.moves`) is given
besides the routes: neighbour lists, the tasks, the limits and the objective's code, built from
a :class:`~mdpp_opt.ordering.problem.Problem` the one way the search and the warm-up both use
(numba compiles read-only arrays apart from writable ones)."""

from __future__ import annotations

import numpy as np

from mdpp_opt.ordering.candidates import nearest
from mdpp_opt.ordering.fleet import moves
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE
from mdpp_opt.ordering.problem import MAKESPAN, Problem

NEAR_COUNT = 12
"""Candidates per node on asymmetric costs (symmetric costs use the polish's candidate lists,
nearest and alpha-nearest)."""

ADJ_COUNT = 64
"""Nearest tasks per task the ruin picks its strings around."""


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
