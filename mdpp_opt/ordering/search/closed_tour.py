"""Closed tours as open paths, for the searches that want every node exactly once.

A closed tour visits its start first and last. The region search
(:mod:`mdpp_opt.ordering.search.routing_lns`) numbers route positions by node, so the returning
start gets a node of its own: a copy of the start's row and column as node ``k``, zero apart from
the start. A path from the start to the copy is the closed tour, arc for arc and at the same length.
"""

from __future__ import annotations

import numpy as np

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import Route


def opened(problem: Problem) -> Problem:
    """The open-path problem of a closed tour: node ``k`` a copy of the start, and the end."""
    k, start = problem.size, problem.start
    cost = problem.cost
    grown = np.empty((k + 1, k + 1), dtype=cost.dtype)
    grown[:k, :k] = cost
    grown[k, :k] = cost[start]
    grown[:k, k] = cost[:, start]
    grown[k, k] = 0
    return Problem.single(grown, start, k)


def as_open(route: Route, k: int) -> Route:
    """A closed tour over ``k`` nodes as the path of :func:`opened` (its return at node ``k``)."""
    return (*route[:-1], k)


def as_closed(route: Route) -> Route:
    """A path of :func:`opened` as the closed tour (its last node back to the start)."""
    return (*route[:-1], route[0])
