"""The ordering problem: validated costs and the fixed ends of every route, computed once.

Every solver takes a :class:`Problem`. It holds the cost matrix (checked once: square, finite,
non-negative), the start and end node of each route, and what several solvers derive from the
costs, each computed on first use and then kept: whether the matrix is symmetric (one rule for
every solver), the integer costs at a named resolution, the polish's candidate lists. Today's
single-robot problem is the case of one route; a fleet has one start and end per robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cached_property

import numpy as np

from mdpp_opt.errors import SolverError

ROUTING_RESOLUTION = 10_000_000
"""Integer units of the longest arc in OR-Tools routing models: one arc's rounding error is
below ``5e-8`` of the longest arc, and a route of even ``10^5`` such arcs sums to ``1e12``, far
inside int64."""

CP_SAT_RESOLUTION = 100_000_000
"""Integer units of the longest arc in CP-SAT models (the exact model and the tour merge): a
route of ``k`` arcs moves by at most ``k / 2`` units, below ``k * 5e-9`` of the longest arc,
far under the ``1e-6`` relative agreement the exact solvers are held to."""

POLISH_MIN_NODES = 50
"""From this many nodes on (symmetric costs) the routing solver polishes its route
(:attr:`Problem.polishable`); below it OR-Tools alone is as good, and small work never
compiles the polish kernel."""

MAKESPAN = "makespan"
TOTAL = "total"
OBJECTIVES: tuple[str, ...] = (MAKESPAN, TOTAL)
"""What the routes of a fleet minimise: the longest route (then the total), or their sum."""

_SYMMETRY_BLOCK = 512


def is_symmetric(matrix: np.ndarray) -> bool:
    """Whether ``matrix`` equals its transpose exactly, by blocks of rows (no full-size copy).

    Exact equality, not closeness: the solvers that need symmetry (region search, polish, tour
    merge) reverse stretches of a route and count the reversed stretch at its old length, which
    is only right when both directions cost exactly the same. F is made exactly symmetric when
    it is built, and TSPLIB costs are integers.
    """
    n = len(matrix)
    return all(
        np.array_equal(matrix[lo : lo + _SYMMETRY_BLOCK], matrix[:, lo : lo + _SYMMETRY_BLOCK].T)
        for lo in range(0, n, _SYMMETRY_BLOCK)
    )


def scaled_integer_costs(matrix: np.ndarray, resolution: int) -> tuple[np.ndarray, float]:
    """``rint(matrix * scale)`` as int64, and ``scale``, for the solvers that need integers.

    Parameters
    ----------
    matrix
        Non-negative finite costs (any shape).
    resolution
        Integer units the longest arc becomes.

    Returns
    -------
    costs, scale
        An integer-valued matrix no longer than ``resolution`` keeps ``scale = 1``, so a model
        over it is exact. Otherwise ``scale = resolution / longest``; the matrix is divided by
        its longest arc first, so the costs stay right even when every arc is so short (below
        about ``1e-300``) that ``scale`` itself overflows to infinity.
    """
    longest = float(matrix.max(initial=0.0))
    if longest == 0.0:
        return np.zeros(matrix.shape, dtype=np.int64), 1.0
    if longest <= resolution and np.array_equal(matrix, np.rint(matrix)):
        return matrix.astype(np.int64), 1.0
    costs = np.rint(matrix / longest * resolution).astype(np.int64)
    with np.errstate(over="ignore"):
        return costs, float(np.float64(resolution) / longest)


class Problem:
    """A cost matrix and the fixed start and end of each route through its nodes.

    Parameters
    ----------
    cost
        ``(k, k)`` costs, symmetric or not, finite and non-negative. Kept as a read-only view,
        not copied, when already C-ordered float64 (F of thousands of nodes is large); the
        caller must not change it.
    starts, ends
        One start and one end node per route; a route whose start equals its end is a closed
        tour. Every node that is no route's start or end is a task, visited by exactly one
        route.

    objective
        What several routes minimise (:data:`OBJECTIVES`): ``"makespan"``, the longest route
        and then the total, or ``"total"``, the sum of the routes. One route has no choice.
    max_lengths
        Per route, the longest it may be (a robot's battery range), or ``None`` for no limit;
        ``None`` altogether when no route has one.
    precedence
        ``(a, b)`` pairs of task nodes: ``a`` is visited before ``b``, by the same route
        (``models/ordering_rules.md``). Every solver keeps them.

    Raises
    ------
    SolverError
        If the matrix is not square, has negative or non-finite entries, an index is out of
        range, two routes share an end node, the objective is unknown, a limit is not a
        positive number, or a precedence pair is not two different tasks or closes a cycle.
    """

    def __init__(
        self,
        cost: np.ndarray,
        starts: Sequence[int],
        ends: Sequence[int],
        *,
        objective: str = MAKESPAN,
        max_lengths: Sequence[float | None] | None = None,
        precedence: Sequence[tuple[int, int]] = (),
    ) -> None:
        # C order, as the compiled polish was compiled for (another layout would compile anew).
        matrix = np.ascontiguousarray(cost, dtype=np.float64).view()
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
            raise SolverError(f"cost matrix must be square, got shape {matrix.shape}")
        k = matrix.shape[0]
        starts, ends = tuple(map(int, starts)), tuple(map(int, ends))
        if not starts or len(starts) != len(ends):
            raise SolverError(
                f"every route needs a start and an end (got {len(starts)} and {len(ends)})"
            )
        for name, nodes in (("start", starts), ("end", ends)):
            for index in nodes:
                if not 0 <= index < k:
                    raise SolverError(f"{name} index {index} is outside the {k}-node matrix")
        ends_of_routes = [{s, e} for s, e in zip(starts, ends, strict=True)]
        if sum(len(pair) for pair in ends_of_routes) != len(set().union(*ends_of_routes)):
            raise SolverError("two routes share a start or end node")
        if not np.all(np.isfinite(matrix)):
            raise SolverError("cost matrix has non-finite entries (unreachable nodes)")
        if np.any(matrix < 0):
            raise SolverError("cost matrix has negative entries")
        if objective not in OBJECTIVES:
            raise SolverError(
                f"unknown objective {objective!r} (choose from {', '.join(OBJECTIVES)})"
            )
        limits = _checked_limits(max_lengths, len(starts))
        matrix.flags.writeable = False
        self.cost = matrix
        self.starts = starts
        self.ends = ends
        self.objective = objective
        self.max_lengths = limits
        self.precedence = _checked_pairs(precedence, k, set(starts) | set(ends))
        self._integer_costs: dict[int, tuple[np.ndarray, float]] = {}

    @classmethod
    def single(
        cls,
        cost: np.ndarray,
        start: int,
        end: int,
        precedence: Sequence[tuple[int, int]] = (),
    ) -> Problem:
        """One route from ``start`` to ``end`` (equal for a closed tour) through every task,
        keeping ``precedence``."""
        return cls(cost, (start,), (end,), precedence=precedence)

    def respects(self, routes: Sequence[Sequence[int]]) -> bool:
        """Whether ``routes`` (one per route, or a single route's sequence) keep every
        precedence pair (:func:`~mdpp_opt.ordering.rules.respects`)."""
        if not self.precedence:
            return True
        from mdpp_opt.ordering.rules import respects

        if routes and not isinstance(routes[0], Sequence):
            routes = [routes]  # type: ignore[list-item]
        return respects(routes, self.precedence)  # type: ignore[arg-type]

    @property
    def size(self) -> int:
        """Nodes ``k`` of the matrix."""
        return self.cost.shape[0]

    @property
    def route_count(self) -> int:
        return len(self.starts)

    @property
    def limited(self) -> bool:
        """Whether any route has a length limit."""
        return self.max_lengths is not None

    def limit(self, route: int) -> float:
        """The longest route ``route`` may be (``inf`` without a limit)."""
        if self.max_lengths is None or self.max_lengths[route] is None:
            return math.inf
        return self.max_lengths[route]

    @property
    def start(self) -> int:
        """The start of the only route (single-route problems)."""
        return self._single()[0]

    @property
    def end(self) -> int:
        """The end of the only route (single-route problems)."""
        return self._single()[1]

    @property
    def closed(self) -> bool:
        """Whether the only route returns to its start."""
        start, end = self._single()
        return start == end

    def _single(self) -> tuple[int, int]:
        if len(self.starts) != 1:
            raise SolverError(f"this solver plans one route; the problem has {len(self.starts)}")
        return self.starts[0], self.ends[0]

    @cached_property
    def tasks(self) -> np.ndarray:
        """The nodes no route starts or ends at, in increasing order (read-only)."""
        mask = np.ones(self.size, dtype=bool)
        mask[list(self.starts)] = False
        mask[list(self.ends)] = False
        tasks = np.flatnonzero(mask)
        tasks.flags.writeable = False
        return tasks

    @cached_property
    def symmetric(self) -> bool:
        """:func:`is_symmetric` of the costs."""
        return is_symmetric(self.cost)

    @property
    def polishable(self) -> bool:
        """Whether the route polish applies: :data:`POLISH_MIN_NODES` nodes or more, and
        symmetric costs."""
        return self.size >= POLISH_MIN_NODES and self.symmetric

    @property
    def kernel_costs(self) -> object:
        """What the compiled polish reads the costs from
        (:mod:`~mdpp_opt.ordering.search.polish_kernel`): the matrix itself."""
        return self.cost

    @cached_property
    def integral(self) -> bool:
        """Whether every cost is an integer (then so is every route's length)."""
        return bool(np.array_equal(self.cost, np.rint(self.cost)))

    def integer_costs(self, resolution: int) -> tuple[np.ndarray, float]:
        """:func:`scaled_integer_costs` at ``resolution`` (:data:`ROUTING_RESOLUTION` or
        :data:`CP_SAT_RESOLUTION`), computed once per resolution."""
        if resolution not in self._integer_costs:
            self._integer_costs[resolution] = scaled_integer_costs(self.cost, resolution)
        return self._integer_costs[resolution]

    @cached_property
    def candidates(self) -> list[list[int]]:
        """Every node's polish candidates, nearest first
        (:func:`~mdpp_opt.ordering.candidates.candidate_lists`)."""
        from mdpp_opt.ordering.candidates import candidate_lists

        return candidate_lists(self.cost)

    def length(self, sequence: Sequence[int]) -> float:
        """Sum of the costs along consecutive pairs of ``sequence`` (float, from the matrix)."""
        return sequence_length(self.cost, sequence)

    def nearest_neighbour(self) -> tuple[int, ...]:
        """The greedy route of the only route: from the start always to the nearest unvisited
        task (ties to the lowest node), then to the end. Every solver's answer when a stop comes
        before it has a route of its own."""
        start, end = self._single()
        if self.precedence:
            from mdpp_opt.ordering.rules import greedy_route

            return greedy_route(self.cost, start, end, self.tasks, self.precedence)
        return nearest_neighbour(self.cost, start, end, self.tasks)

    def trivial(self) -> tuple[int, ...] | None:
        """The only route when there is at most one task (no choice to make), else ``None``."""
        start, end = self._single()
        if len(self.tasks) > 1:
            return None
        return (start, *map(int, self.tasks), end)


def _checked_pairs(
    pairs: Sequence[tuple[int, int]], k: int, terminals: set[int]
) -> tuple[tuple[int, int], ...]:
    """``pairs`` as a tuple of int pairs of distinct task nodes, repeats dropped, acyclic."""
    checked: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for pair in pairs:
        a, b = (int(v) for v in pair)
        for v in (a, b):
            if not 0 <= v < k or v in terminals:
                raise SolverError(f"precedence pair ({a}, {b}): node {v} is not a task")
        if a == b:
            raise SolverError(f"precedence pair ({a}, {b}) names one task twice")
        if (a, b) not in seen:
            seen.add((a, b))
            checked.append((a, b))
    if checked:
        from mdpp_opt.ordering.rules import find_cycle

        cycle = find_cycle(k, checked)
        if cycle is not None:
            raise SolverError(f"precedence pairs form a cycle through nodes {cycle}")
    return tuple(checked)


def _checked_limits(
    max_lengths: Sequence[float | None] | None, routes: int
) -> tuple[float | None, ...] | None:
    """``max_lengths`` as a tuple of floats and ``None`` (``None`` when no route has a limit)."""
    if max_lengths is None:
        return None
    limits = tuple(max_lengths)
    if len(limits) != routes:
        raise SolverError(f"{len(limits)} route length limits for {routes} routes")
    for route, value in enumerate(limits):
        if value is not None and (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not 0 < value < math.inf
        ):
            raise SolverError(
                f"route {route}'s max_length must be a positive number, got {value!r}"
            )
    if all(value is None for value in limits):
        return None
    return tuple(None if value is None else float(value) for value in limits)


def sequence_length(cost: np.ndarray, sequence: Sequence[int]) -> float:
    """Sum of ``cost`` along consecutive pairs of ``sequence``."""
    seq = np.asarray(sequence, dtype=np.intp)
    return float(cost[seq[:-1], seq[1:]].sum()) if len(seq) > 1 else 0.0


def nearest_neighbour(cost: np.ndarray, start: int, end: int, tasks: np.ndarray) -> tuple[int, ...]:
    """Greedy route ``start -> nearest unvisited task -> ... -> end`` (ties: lowest node)."""
    unvisited = np.zeros(cost.shape[0], dtype=bool)
    unvisited[tasks] = True
    sequence, here = [start], start
    for _ in range(len(tasks)):
        here = int(np.argmin(np.where(unvisited, cost[here], math.inf)))
        unvisited[here] = False
        sequence.append(here)
    sequence.append(end)
    return tuple(sequence)
