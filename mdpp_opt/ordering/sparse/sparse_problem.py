"""One route over a task list too long for a dense cost matrix.

A :class:`SparseProblem` is a :class:`~mdpp_opt.ordering.problem.Problem` whose costs are the
geodesics of :class:`~mdpp_opt.geometry.sparse_distances.SparseDistances`, computed on demand:
``problem.cost[i, j]`` and ``problem.cost[rows, cols]`` read like the matrix, the polish reads
them compiled (:attr:`kernel_costs`), and the candidate lists are the terminals' nearest by
geodesic length, kept with the distances. Only the routing solver, and ``auto`` through it,
take such a problem (:mod:`mdpp_opt.ordering.sparse.sparse_routing`); the others need the matrix.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.geometry.geodesic_kernel import cache_slots
from mdpp_opt.geometry.sparse_distances import GeodesicCost, SparseDistances
from mdpp_opt.ordering.problem import MAKESPAN, Problem

CACHE_SLOTS_PER_NODE = 64
"""Slots of each polish run's cache of computed lengths per node (a power of two, 2^16 to 2^23
slots of 16 bytes): the arcs the moves look at beside the candidates."""


class SparseProblem(Problem):
    """One route from ``start`` to ``end`` through every other terminal of ``distances``.

    Parameters
    ----------
    distances
        The sparse F (reachability checked).
    start, end
        Terminal indices of the route's ends (equal points for a closed tour).
    """

    def __init__(self, distances: SparseDistances, start: int, end: int) -> None:
        k = distances.size
        for name, index in (("start", start), ("end", end)):
            if not 0 <= index < k:
                raise SolverError(f"{name} index {index} is outside the {k} terminals")
        if start == end:
            raise SolverError("the route's start and end must be two nodes")
        self.distances = distances
        self.cost: GeodesicCost = distances.cost  # type: ignore[assignment]
        self.starts = (int(start),)
        self.ends = (int(end),)
        self.objective = MAKESPAN
        self.max_lengths = None
        self.precedence = ()  # the rules are refused above the dense size (mdpp_opt.rules)
        self._integer_costs = {}

    @property
    def size(self) -> int:
        return self.distances.size

    @property
    def symmetric(self) -> bool:  # type: ignore[override]
        """Always: every length is computed from the lower index of its pair."""
        return True

    @property
    def integral(self) -> bool:  # type: ignore[override]
        return False

    @property
    def kernel_costs(self) -> object:
        """What the compiled polish reads the costs from: the geodesics, with a cache of their
        own (each call a new one: one per polish run, so runs in threads never share one; the
        first shares the arrays, :meth:`SparseDistances.polish_buffer`)."""
        return self.distances.polish_buffer(cache_slots(self.size, CACHE_SLOTS_PER_NODE))

    @cached_property
    def candidates(self) -> np.ndarray:  # type: ignore[override]
        """``(k, m)`` every node's nearest by geodesic length, nearest first."""
        return self.distances.candidates

    @cached_property
    def points(self) -> np.ndarray:
        """``(k, 2)`` the terminals' coordinates (for the first route and the bound)."""
        return self.distances.terminals

    def integer_costs(self, resolution: int) -> tuple[np.ndarray, float]:
        raise SolverError(
            f"{self.size:,} nodes is too many for an integer cost matrix (the models that need"
            " one, OR-Tools routing and CP-SAT, take at most the dense sizes)"
        )

    def length(self, sequence: Sequence[int]) -> float:
        """Sum of the geodesics along ``sequence``."""
        if len(sequence) < 2:
            return 0.0
        return self.cost.route_length(np.asarray(sequence, dtype=np.int64))

    def nearest_neighbour(self) -> tuple[int, ...]:
        """The greedy route (:func:`~mdpp_opt.ordering.sparse.greedy.greedy_route`): what a stop
        before any search returns (a nearest-neighbour walk would need ``O(k^2)``)."""
        from mdpp_opt.ordering.sparse.greedy import greedy_route

        return greedy_route(self)
