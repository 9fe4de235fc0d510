"""Held-Karp lower bound without a dense matrix: a 1-tree over near neighbours, made valid.

:mod:`mdpp_opt.ordering.bounds.lower_bound` needs all ``k x k`` costs. Here only the arcs between
Euclidean near neighbours are priced (their true costs, from the caller's arc-length oracle);
any other arc is bounded from below by its straight line, which no geodesic among obstacles
can beat. Memory is ``O(k * neighbours)``; a subgradient iteration is a Kruskal over
``O(k * neighbours)`` edges plus a scan of each node's surroundings. The model and its
validity argument, step by step, are in ``models/sparse_bound.md``; in short:

1. **Graph** ``G``: each node's ``neighbours`` Euclidean-nearest nodes (``cKDTree``), made
   symmetric, with their true costs ``c``. ``R_i`` is the distance from ``i`` to the farthest
   of its own neighbours, so a pair ``(i, j)`` outside ``G`` has
   ``c_ij >= |p_i - p_j| >= max(R_i, R_j)``.
2. **Relaxation**: the route ``start -> ... -> end`` plus the closing arc ``(end, start)`` of
   cost 0 is a Hamiltonian cycle, so a 1-tree with ``start`` as its special node: a spanning
   tree on the other nodes (the *tree nodes*), the closing arc, and one more edge at
   ``start``. With node penalties ``pi`` and ``c'_ij = c_ij + pi_i + pi_j``, the cheapest
   1-tree over the *complete* graph, minus ``2 sum(pi)``, is at most the optimum, for every
   ``pi``.
3. **Repair**: a spanning tree of ``G`` alone can be heavier than the complete graph's, so it
   is no bound. Let ``b_i`` be at most ``|p_i - p_j| + pi_j`` for every tree node ``j != i``
   that is not ``i``'s neighbour in ``G``
   (:func:`~mdpp_opt.ordering.sparse.sparse_bound_kernel.star_bounds`), so that every pair outside
   ``G`` has ``c'_ij >= max(a_i, a_j)`` with ``a_i = pi_i + b_i``. The tree nodes fall into
   groups (blocks of grid cells), each with a hub; add a star edge ``(i, hub)`` of weight
   ``a_i`` from every tree node to its group's hub, and a minimum spanning tree between the
   hubs under ``beta``, a lower bound on ``c'`` between two groups
   (:func:`~mdpp_opt.ordering.sparse.sparse_bound_kernel.hub_tree`). A pair outside ``G`` is then a
   heaviest edge of the cycle ``i - hub - ... - hub - j``, so the cycle property removes it
   from the complete graph plus those edges without changing the weight of a minimum
   spanning tree: ``MST(G + repair) <= MST(complete graph)``. The second edge at ``start``
   is its cheapest true arc in ``G`` other than the one to ``end`` (the closing arc takes
   that place), or ``pi_start + b_start`` if that is smaller.
4. **Ascent**: the subgradient ``deg(i) - 2`` of that 1-tree (a repair edge counts for the
   nodes whose penalties its weight depends on, not for the hubs) steers ``pi`` with the
   schedule of :mod:`~mdpp_opt.ordering.bounds.lower_bound` (Volgenant-Jonker smoothing, a
   multiplier that halves when the bound stalls), but with Polyak steps aimed 3% above the
   best bound so far (at most at a known route's length ``upper``). Every iterate is a valid
   bound; the best one is returned, less ``1e-9`` of itself for the float sums.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mdpp_opt.ordering.sparse.sparse_bound_kernel import (
    CROWDED,
    Layout,
    expand_neighbours,
    group_minima,
    hub_tree,
    kruskal,
    star_bounds,
)
from mdpp_opt.ordering.stop import Stop

ArcLengths = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``arc_lengths(rows, cols)``: the true cost of each arc ``(rows[e], cols[e])``."""

DEFAULT_NEIGHBOURS = 10
"""Euclidean neighbours per node in ``G``."""

# The subgradient schedule of lower_bound.py (Held, Wolfe & Crowder 1974; Volgenant & Jonker
# 1982): the multiplier starts at 2 and halves after _PATIENCE iterations without a better
# bound; the direction is 0.7 g_k + 0.3 g_(k-1).
_PATIENCE = 20
_MIN_MULTIPLIER = 1e-4
_MOMENTUM = 0.3
# Polyak's step aims this much above the best bound so far (see the ascent in run).
_LEAD = 0.03
# Given back for float arithmetic: the rounding of the 1-tree's sum (100,000 additions of
# terms adding up to a few times the bound: at most about 3e-11 of it) and of the distances
# in the bounds (ulps against the oracle's own) is far below this.
_MARGIN = 1e-9
# At most this many hub groups: the tree between their hubs is a dense Prim, O(groups^2).
_MAX_GROUPS = 2048
# At most this many grid cells per node (points far apart in a large box would otherwise ask
# for a huge grid of empty cells).
_CELLS_PER_NODE = 4


METRIC_SLACK: dict[str, tuple[float, float]] = {
    "euclidean": (0.0, 0.0),
    "EUC_2D": (0.5, 0.0),
    "CEIL_2D": (1e-9, 1e-9),
}
"""Per metric, ``(slack, shrink)``: every cost is at least ``d (1 - shrink) - slack`` for a
straight line ``d`` (and at least 0). Geodesics are never shorter than the line; TSPLIB's
``nint`` (``floor(d + 0.5)``) is more than ``d - 0.5``; ``CEIL_2D`` is ``ceil`` of ``d`` less
``1e-9`` of it (:func:`~mdpp_opt.ordering.metric.metric_cost` forgives float noise), so at
least ``d - 1e-9 max(1, d)``."""


def sparse_bound_time(k: int) -> float:
    """Default seconds for ``k`` nodes, when ``stop`` has no deadline: 1.1 s at 1,000, 6.5 s at
    10,000, 60.5 s at 100,000.

    Measured on random uniform points (``benchmarks/sparse_bound.py``): at 1,000 and 10,000
    nodes the ascent has converged (its multiplier run down) within that, in about 800
    iterations, to the dense bound's value; at 100,000 an iteration takes 0.12-0.17 s and 60 s
    come within 0.02% of running until the multiplier runs down (140 s).
    """
    return float(0.5 + 6e-4 * k)


def neighbour_graph(
    points: np.ndarray, neighbours: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The symmetric near-neighbour pairs of ``points`` and each point's neighbour radius.

    Parameters
    ----------
    points
        ``(k, 2)`` coordinates, ``k >= 2``.
    neighbours
        How many nearest other points each point is joined to (at most ``k - 1``).

    Returns
    -------
    rows, cols, radius
        The pairs ``rows[e] < cols[e]``, each once, joining every point to its ``neighbours``
        nearest others (coincident points count as others, and come first; ties broken by
        the k-d tree), and
        ``radius[i]``, the distance from ``i`` to the farthest of its own. Every pair not
        listed is at least ``max(radius[i], radius[j])`` apart.
    """
    k = len(points)
    # One k-d tree query per distinct site: thousands of coincident points would make the
    # tree scan all of them for each of them (a leaf it cannot split), quadratic time.
    sites, site = np.unique(points, axis=0, return_inverse=True)
    site = site.reshape(-1).astype(np.int64)
    members = np.argsort(site, kind="stable").astype(np.int64)
    block_start = np.zeros(len(sites) + 1, dtype=np.int64)
    np.cumsum(np.bincount(site, minlength=len(sites)), out=block_start[1:])
    # Itself and ``neighbours`` more sites always hold ``neighbours`` other points.
    probe = min(neighbours + 1, len(sites))
    distance, index = cKDTree(sites).query(sites, probe)
    index = np.asarray(index, dtype=np.int64).reshape(len(sites), probe)
    distance = np.asarray(distance, dtype=np.float64).reshape(len(sites), probe)
    # The site itself first (a tie at distance 0 could only be a -0.0 twin of it).
    rank = np.where(index == np.arange(len(sites))[:, None], -1.0, distance)
    order = np.argsort(rank, axis=1, kind="stable")
    index = np.take_along_axis(index, order, axis=1)
    distance = np.take_along_axis(distance, order, axis=1)
    near, radius = expand_neighbours(site, block_start, members, index, distance, neighbours)
    first = np.repeat(np.arange(k, dtype=np.int64), neighbours)
    second = near.ravel().astype(np.int64)
    low, high = np.minimum(first, second), np.maximum(first, second)
    pairs = np.unique(low * k + high)
    return pairs // k, pairs % k, radius


@dataclass(frozen=True)
class _Grid:
    """Square cells of side ``width`` over the points; ``column``, ``row`` per node."""

    width: float
    columns: int
    rows: int
    column: np.ndarray
    row: np.ndarray

    @classmethod
    def over(cls, points: np.ndarray, radius: np.ndarray) -> _Grid:
        """Cells about as wide as the median neighbour radius (a few points each)."""
        k = len(points)
        low = points.min(axis=0)
        extent = points.max(axis=0) - low
        width = float(np.median(radius))
        if not width > 0.0:  # most points coincide with others
            width = float(extent.max()) / math.sqrt(k) or 1.0
        while math.prod(int(e // width) + 1 for e in extent) > _CELLS_PER_NODE * k:
            width *= 2.0
        cell = np.floor((points - low) / width).astype(np.int64)
        columns, rows = (int(e // width) + 1 for e in extent)
        cell[:, 0] = np.clip(cell[:, 0], 0, columns - 1)
        cell[:, 1] = np.clip(cell[:, 1], 0, rows - 1)
        return cls(width, columns, rows, cell[:, 0].copy(), cell[:, 1].copy())

    @property
    def cell(self) -> np.ndarray:
        return self.row * self.columns + self.column


def _groups(
    points: np.ndarray, column: np.ndarray, row: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Groups of nodes for the hubs: blocks of ``block`` x ``block`` grid cells, the smallest
    power of 2 that makes at most ``_MAX_GROUPS`` groups with nodes.

    Returns each node's group, each group's bounding box ``(x_low, y_low, x_high, y_high)`` and
    least ``R``.
    """
    block = 1
    while True:
        key = (row // block) * (int(column.max()) // block + 1) + column // block
        labels, group = np.unique(key, return_inverse=True)
        if len(labels) <= _MAX_GROUPS:
            break
        block *= 2
    groups = len(labels)
    box = np.empty((groups, 4))
    box[:, :2], box[:, 2:] = np.inf, -np.inf
    np.minimum.at(box[:, :2], group, points)
    np.maximum.at(box[:, 2:], group, points)
    least = np.full(groups, np.inf)
    np.minimum.at(least, group, radius)
    return group.astype(np.int64), box, least


def sparse_lower_bound(
    points: np.ndarray,
    start: int,
    end: int,
    arc_lengths: ArcLengths,
    stop: Stop,
    *,
    upper: float | None = None,
    neighbours: int = DEFAULT_NEIGHBOURS,
    metric: str = "euclidean",
) -> float:
    """A proven lower bound on the shortest path ``start -> every node once -> end``.

    Parameters
    ----------
    points
        ``(k, 2)`` coordinates of the nodes.
    start, end
        The two ends of the path (different nodes; the same coordinates for a closed tour,
        whose closing arc then costs 0).
    arc_lengths
        ``arc_lengths(rows, cols)`` gives the true costs of arcs ``(rows[e], cols[e])``:
        symmetric, and never below the straight-line distance (geodesics among obstacles)
        less what ``metric`` allows. Called once, for the ``O(k * neighbours)`` arcs of the
        sparse graph.
    stop
        Deadline of the ascent (:func:`sparse_bound_time` when it has none), stop requests,
        and a solution limit counted in subgradient iterations (for repeatable runs). Every
        stopping point is valid; at least one 1-tree is always computed.
    upper
        Length of a known route: the steps never aim above it, and the ascent ends when the
        bound meets it (the route is then optimal).
    neighbours
        Euclidean neighbours per node in the sparse graph (memory ``O(k * neighbours)``).
    metric
        How the costs were rounded from lengths (:data:`METRIC_SLACK`): ``"euclidean"``
        (unrounded), or TSPLIB's ``"EUC_2D"`` (``nint``, which can be up to 0.5 below the
        straight line) or ``"CEIL_2D"``. Every arc outside the sparse graph is bounded by its
        straight line less that slack.

    Returns
    -------
    float
        The best 1-tree bound over the iterations, less ``1e-9`` of itself for float sums.

    Raises
    ------
    ValueError
        If ``start`` or ``end`` is no node, they are equal, ``neighbours < 1``, or the
        metric is unknown.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    k = len(points)
    if not (0 <= start < k and 0 <= end < k) or start == end:
        raise ValueError(f"start {start} and end {end} must be two different nodes of {k}")
    if neighbours < 1:
        raise ValueError(f"neighbours must be at least 1, got {neighbours}")
    if metric not in METRIC_SLACK:
        raise ValueError(f"unknown metric {metric!r} (choose from {', '.join(METRIC_SLACK)})")
    stop = stop.or_within(sparse_bound_time(k))
    if k == 2:  # the only route
        return float(np.asarray(arc_lengths(np.array([start]), np.array([end])))[0])
    slack, shrink = METRIC_SLACK[metric]
    ascent = _Ascent(points, start, end, min(neighbours, k - 1), arc_lengths, slack, shrink)
    return ascent.run(stop, upper)


class _Ascent:
    """The sparse 1-tree of one instance, and the subgradient ascent over its penalties.

    Nodes are renumbered cell by cell (``label`` maps back to the caller's), which the
    compiled bounds need and which keeps Kruskal's memory accesses close together.
    """

    def __init__(
        self,
        points: np.ndarray,
        start: int,
        end: int,
        m: int,
        arc_lengths: ArcLengths,
        slack: float = 0.0,
        shrink: float = 0.0,
        crowded: int = CROWDED,
    ) -> None:
        k = len(points)
        rows, cols, radius = neighbour_graph(points, m)
        cost = np.asarray(arc_lengths(rows, cols), dtype=np.float64)
        grid = _Grid.over(points, radius)
        # From here on R is the least cost of an arc outside G (the straight line's floor).
        radius = np.maximum(radius * (1.0 - shrink) - slack, 0.0)
        self.slack, self.shrink = slack, shrink
        self.label = np.argsort(grid.cell, kind="stable")
        where = np.empty(k, dtype=np.int64)
        where[self.label] = np.arange(k)
        rows, cols, radius = where[rows], where[cols], radius[self.label]
        cell = grid.cell[self.label]
        cells = grid.columns * grid.rows
        first = np.zeros(cells + 1, dtype=np.int64)
        np.cumsum(np.bincount(cell, minlength=cells), out=first[1:])
        least_radius = np.full(cells, np.inf)
        np.minimum.at(least_radius, cell, radius)
        # G's adjacency lists, for star_bounds to leave each node's neighbours out.
        ends = np.concatenate([rows, cols])
        adjacency = np.concatenate([cols, rows])[np.argsort(ends, kind="stable")]
        adjacency_start = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(np.bincount(ends, minlength=k), out=adjacency_start[1:])
        self.k, self.start, self.end = k, int(where[start]), int(where[end])
        self.layout = Layout(
            np.ascontiguousarray(points[self.label]), cell, first, grid.columns, grid.rows,
            grid.width, radius, least_radius, self.start, adjacency_start, adjacency,
            crowded, slack, shrink,
        )  # fmt: skip
        self.arc_lengths = arc_lengths
        # No pair outside G (tiny instances): then there is nothing to repair.
        self.complete = len(rows) == k * (k - 1) // 2
        at_start = (rows == self.start) | (cols == self.start)
        # The special node's arcs in G; its arc to ``end`` is the closing arc instead.
        near = np.where(rows[at_start] == self.start, cols[at_start], rows[at_start])
        usable = near != self.end
        self.start_near, self.start_cost = near[usable], cost[at_start][usable]
        self.others = np.flatnonzero(np.arange(k) != self.start)
        # The edges: G without start; then, when some pair is outside G, one star edge per
        # tree node (to its group's hub; the hub's own is a loop, which Kruskal skips) and
        # room for the tree between the groups' hubs. ``du``, ``dv``: the nodes an edge
        # counts for in the subgradient (its ends, but for the star and hub edges).
        self.edges = int(np.count_nonzero(~at_start))
        self.c = cost[~at_start]
        stars = 0 if self.complete else len(self.others)
        self.group, self.box, self.least = _groups(
            self.layout.points, grid.column[self.label], grid.row[self.label], radius
        )
        groups = len(self.box) if stars else 1
        total = self.edges + stars + groups - 1
        self.u = np.zeros(total, dtype=np.int64)
        self.v = np.zeros(total, dtype=np.int64)
        self.u[: self.edges], self.v[: self.edges] = rows[~at_start], cols[~at_start]
        self.u[self.edges : self.edges + stars] = self.others[:stars]
        self.du, self.dv = self.u.copy(), self.v.copy()

    def one_tree(self, pi: np.ndarray) -> tuple[float, np.ndarray]:
        """Weight of the repaired 1-tree under ``pi`` (less ``2 sum(pi)``: a lower bound on
        the optimum), and each node's degree for the subgradient."""
        edges, start, end, others = self.edges, self.start, self.end, self.others
        u, v, du, dv = self.u, self.v, self.du, self.dv
        w = np.empty(len(u))
        np.add(pi[u[:edges]], pi[v[:edges]], out=w[:edges])
        w[:edges] += self.c
        used = edges
        if not self.complete:
            bound, partner = star_bounds(self.layout, pi)
            star = pi + bound
            low_pi, low_pi_at, low_star, hub = group_minima(
                self.group, len(self.box), pi, star, start
            )
            # Any tree node of a group may be its hub; the one of the lightest star edge
            # gave the best bounds on random instances.
            stars = slice(edges, edges + len(others))
            w[stars] = star[others]
            v[stars] = hub[self.group[others]]
            # A star edge's weight depends on pi of its node and of the node its bound came
            # from, not on the hub's: they get the degree.
            dv[stars] = np.where(partner[others] >= 0, partner[others], v[stars])
            first, second, weight, owner_a, owner_b = hub_tree(
                self.box, self.least, low_pi, low_pi_at, low_star, hub, partner,
                self.slack, self.shrink,
            )  # fmt: skip
            used = stars.stop + len(first)
            tree = slice(stars.stop, used)
            u[tree], v[tree], w[tree] = hub[first], hub[second], weight
            du[tree], dv[tree] = owner_a, owner_b
        weight, chosen = kruskal(self.k, u[:used], v[:used], w[:used], np.argsort(w[:used]))
        if len(chosen) != self.k - 2:  # pragma: no cover - the star or a complete G spans
            raise AssertionError("the repaired graph does not span the tree nodes")
        degree = np.bincount(du[chosen], minlength=self.k) + np.bincount(
            dv[chosen], minlength=self.k
        )
        # The second edge at start: its cheapest true arc in G, or the bound on the others.
        second_cost, neighbour = math.inf, -1
        if len(self.start_near):
            arcs = self.start_cost + pi[self.start_near]
            best = int(np.argmin(arcs))
            second_cost, neighbour = float(arcs[best]), int(self.start_near[best])
        if not self.complete and bound[start] < second_cost:
            second_cost, neighbour = float(bound[start]), -1
            degree[partner[start]] += 1
        else:
            degree[neighbour] += 1
        # The closing arc costs 0 + pi_start + pi_end, the second edge its arc + pi_start.
        weight += second_cost + 2.0 * pi[start] + pi[end]
        degree[end] += 1
        degree[start] = 2
        return weight - 2.0 * float(pi.sum()), degree

    def run(self, stop: Stop, upper: float | None) -> float:
        """The best bound of the subgradient ascent until ``stop``."""
        pi = np.zeros(self.k)
        previous = np.zeros(self.k)
        best = -math.inf
        multiplier = 2.0
        stale = 0
        iterations = 0
        while True:
            weight, degree = self.one_tree(pi)
            iterations += 1
            gradient = (degree - 2).astype(np.float64)
            if best == -math.inf or weight > best + 1e-12 * max(1.0, abs(best)):
                best, stale = weight, 0
            else:
                stale += 1
                if stale >= _PATIENCE:
                    multiplier, stale = multiplier / 2, 0
            if multiplier < _MIN_MULTIPLIER or stop.expired():
                break
            if stop.solution_limit is not None and iterations >= stop.solution_limit:
                break
            # Not ``gradient @ gradient``: BLAS's threads would spin on the core the polish
            # runs on, beside this thread (measured: the bound's CPU time doubled).
            norm = float(np.sum(gradient * gradient))
            if norm == 0.0 or (upper is not None and best >= upper - 1e-12 * max(1.0, upper)):
                break  # every degree is 2 (no way up), or the bound meets a route
            # Polyak's step aims a little above the best bound so far, not at the route:
            # a route 1.5-2 times the optimum makes every step too long, and once the
            # halvings have made up for that, the multiplier is too small to climb.
            target = (1 + _LEAD) * best
            if upper is not None:
                target = min(target, upper)
            direction = (1 - _MOMENTUM) * gradient + _MOMENTUM * previous
            step = multiplier * max(target - weight, 1e-9 * max(1.0, target)) / norm
            pi += step * direction
            previous = gradient
        best = max(best, 0.0)
        return best - _MARGIN * best
