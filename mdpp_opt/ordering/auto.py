"""``auto``: pick the ordering solver by the number of tasks."""

from __future__ import annotations

import numpy as np

from mdpp_opt.ordering.base import Incumbent, OrderResult, check_problem, task_nodes
from mdpp_opt.ordering.enumeration import enumerate_orders
from mdpp_opt.ordering.routing import routing

ENUMERATE_MAX_TASKS = 8
"""Up to this many tasks enumeration is exact and instant; above it the routing heuristic."""


def auto(
    cost: np.ndarray,
    start: int,
    end: int,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Solve with the best solver for the size: ``enumerate`` for few tasks, else ``routing``.

    Parameters
    ----------
    cost, start, end, time_limit, seed, incumbent
        As for every solver (:mod:`mdpp_opt.ordering.base`).
    """
    matrix = check_problem(cost, start, end)
    t = len(task_nodes(matrix.shape[0], start, end))
    solver = enumerate_orders if t <= ENUMERATE_MAX_TASKS else routing
    return solver(matrix, start, end, time_limit=time_limit, seed=seed, incumbent=incumbent)
