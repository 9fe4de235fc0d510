"""Reduced visibility graph over free-space corners and terminals (the paper's matrix E).

Nodes are the reflex corners of free space (convex corners of the merged obstacles, reflex
corners of the boundary), then the pinch points (where free space narrows to a point), then the
terminals. Two nodes are joined when the segment between them is free (it stays in the closed
free region, up to the tolerance) and, at every corner end, tangent to the obstacle there: both
ring neighbours of the corner lie on one closed side of the segment's line. Only such segments
can be part of a shortest path, so the others are never tested.

Candidates pass three filters, cheapest first, all vectorised with numpy:

1. *tangency* at each corner end: a sufficient test for splitting (the direction lies well
   inside the corner's wedge or its opposite) on dense blocks, the exact cross-product test on
   the few pairs left;
2. a cheap proof that a segment is blocked, one of two kinds:

   - on a map from an occupancy grid, the *raster* (:class:`_Raster`): points sampled along
     the segment in rounds (spread evenly, and a few cells from each end), one of them deep
     inside a blocked cell proves it blocked, since free space lies inside the free cells;
   - otherwise the *occluders* (:class:`_Occluders`): each node knows a few polylines of free
     space's outline near it, each with the arc of directions it covers and the distance of
     its farthest vertex. A segment whose direction lies strictly inside such an arc and that
     reaches beyond the farthest vertex must pass through an obstacle. The polylines are the
     convex hulls of the nearest holes (a merged obstacle is seen under the arc of its hull)
     and *chains* of consecutive ring vertices among the node's nearest vertices, on any ring,
     so an exterior ring with many walls occludes too;

   either rejects most of the blocked candidates (``freiburg_intel`` at radius 0.2: the raster
   98%, the occluders 95%, holes alone 36%), the raster for less than the occluders cost to
   build;
3. the exact test for the rest (:class:`~mdpp_opt.geometry.walls.Walls`): the ring edges of
   the free region grown by the tolerance, binned in a uniform grid; a segment is blocked iff
   it meets one of them. Pieces are tested from both ends inwards, so a blocked segment stops
   at its first wall.

:mod:`mdpp_opt.geometry.reference` decides the same rule with ``shapely.covers`` instead, for
every pair and without the filters; the tests compare the two, so this fast path is checked
against code it does not share. Candidate pairs are produced and tested in blocks of rows, so
memory grows with the number of edges, not with the square of the number of corners.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.spatial import cKDTree

from mdpp_opt.geometry.freespace import FreeSpace
from mdpp_opt.geometry.walls import Walls

TANGENT_TOLERANCE = 1e-9
"""Sine of the angle below which a ring neighbour counts as lying on the segment's line."""

BLOCK_PAIRS = 500_000
"""Node pairs generated and filtered at once (bounds the working memory)."""

TANGENT_PAIRS = 50_000
"""Node pairs whose tangency is tested in one dense step (small enough to stay in cache)."""

NEAREST_VERTICES = 96
"""Outline vertices looked up around each node: the holes they belong to, and the chains among
the nearest of them, are the node's occluders."""

OCCLUDERS_PER_NODE = 32
"""Holes each node uses as occluders, at most (the nearest)."""

CHAIN_VERTICES = 64
"""How many of the nearest vertices make a node's chain occluders."""

CHAIN_LENGTH = 16
"""Vertices of one chain occluder, at most (a long chain's farthest vertex is far)."""

OCCLUDER_ROWS = 200_000
"""(occluder, vertex) rows whose arcs are computed at once (bounds the working memory)."""

ANGLE_MARGIN = 1e-8
"""Radians by which a direction must lie inside an occluder's arc to count as blocked by it."""

RASTER_SPREAD = 4
"""Points per round sampled evenly along each candidate in the raster test."""

RASTER_ROUNDS = 8
"""Rounds of evenly spread points in the raster test (each shifted along the segment)."""

RASTER_END_CELLS = (1.0, 1.6, 2.5, 4.0, 6.0, 9.0, 13.5, 20.0)
"""Distances from each end, in cells, sampled two by two between the first spread rounds: a
blocked tangent segment most often meets its wall a few cells from one of its ends."""

RASTER_MARGIN = 1e-3
"""Fraction of a cell by which a point must lie inside a blocked cell to count as blocked."""


@dataclass(frozen=True, eq=False)
class VisibilityGraph:
    """Edges of the reduced visibility graph.

    Attributes
    ----------
    nodes
        ``(N, 2)`` coordinates: the corners first, then the pinch points, then the terminals.
    n_corners
        How many of ``nodes`` are corners or pinch points (not terminals).
    rows, cols, lengths
        One entry per undirected edge ``rows[e] < cols[e]`` with its Euclidean length.
    stats
        Candidate counts after each filter (``pairs``, ``tangent``, ``exact_tests``), for
        benchmarks and profiling.
    """

    nodes: np.ndarray
    n_corners: int
    rows: np.ndarray
    cols: np.ndarray
    lengths: np.ndarray
    stats: dict[str, int] = field(default_factory=dict)

    @property
    def terminal_nodes(self) -> np.ndarray:
        """Graph node of each terminal (they follow the corners)."""
        return np.arange(self.n_corners, len(self.nodes))


def build_visibility_graph(
    free: FreeSpace,
    terminals: np.ndarray,
    *,
    between_terminals: bool = True,
    among_corners: bool = True,
    corner_graph: VisibilityGraph | None = None,
) -> VisibilityGraph:
    """Test every candidate pair of nodes and keep the free, tangent ones.

    Parameters
    ----------
    free
        The free space, with its reflex corners.
    terminals
        ``(k, 2)`` start, tasks and end.
    between_terminals
        Whether to test pairs of two terminals too. Without them the graph holds the corner
        pairs and each terminal's corners only (``O(k n)`` pairs instead of ``O(k^2)``): what
        the sparse distances need (:mod:`mdpp_opt.geometry.sparse_distances`), which decide
        a pair of terminals only when it is asked for.
    among_corners
        Whether to test pairs of two corners (or pinch points) too. Without them the graph
        holds only the pairs with a terminal: what a re-plan needs when the corner graph of
        the same free space is cached (:mod:`mdpp_opt.replan.geometry`).
    corner_graph
        The graph of ``free`` without terminals (this function with none), e.g. from a
        geometry cache: its corner pairs are taken as they are and only the pairs with a
        terminal are tested. The edges are the same as without it (the corner pairs do not
        depend on the terminals); only their order in the arrays differs.
    """
    corners = free.corners
    n = len(corners)
    # Corners (tangency-filtered), then pinch points (not filtered), then terminals.
    nodes = np.concatenate(
        [corners, free.pinches, np.asarray(terminals, dtype=float).reshape(-1, 2)]
    )
    total = len(nodes)
    # Unit vectors from each corner to its ring neighbours: the tangency test compares signs
    # of cross products with them.
    to_prev = _unit(free.corner_prev - corners)
    to_next = _unit(free.corner_next - corners)
    # A neighbour within the tolerance of the segment's line counts as on it. For short ring
    # edges far from the origin that angle exceeds TANGENT_TOLERANCE: coordinates there carry
    # absolute rounding errors that a purely angular threshold would mistake for a side.
    shortest = np.minimum(
        np.hypot(*(free.corner_prev - corners).T), np.hypot(*(free.corner_next - corners).T)
    )
    slack = np.maximum(TANGENT_TOLERANCE, free.tolerance / np.maximum(shortest, free.tolerance))
    # On a map from an occupancy grid, sampling its blocked cells rejects blocked candidates
    # for less than building the occluders costs; elsewhere the occluders do.
    raster = _Raster.build(free, nodes)
    prefilter = raster if raster is not None else _Occluders.build(free, nodes)
    walls = Walls.build(free)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    stats = {"pairs": total * (total - 1) // 2, "tangent": 0, "exact_tests": 0}
    block_rows = max(1, BLOCK_PAIRS // max(total if among_corners else total - n, 1))
    # Nodes are ordered corners, pinches, terminals and pairs run from a row to later nodes:
    # rows over the corners and pinches alone leave out exactly the pairs of two terminals.
    rows_end = total if between_terminals else n + len(free.pinches)
    # Without pairs of two corners, the columns start at the terminals.
    columns_from = 0 if among_corners else n + len(free.pinches)
    if not between_terminals:
        stats["pairs"] = rows_end * (rows_end - 1) // 2 + rows_end * (total - rows_end)
    inner = n + len(free.pinches)  # corners and pinch points: the nodes before the terminals
    if corner_graph is not None:
        if corner_graph.n_corners != inner or len(corner_graph.nodes) != inner:
            raise ValueError("corner_graph is not the terminal-free graph of this free space")
        rows.append(corner_graph.rows)
        cols.append(corner_graph.cols)
    for first in range(0, rows_end, block_rows):
        last = min(rows_end, first + block_rows)
        i, j = _tangent_pairs(nodes, n, to_prev, to_next, slack, first, last, columns_from)
        if corner_graph is not None:
            with_terminal = j >= inner
            i, j = i[with_terminal], j[with_terminal]
        stats["tangent"] += len(i)
        keep = ~prefilter.blocked(nodes, i, j)
        i, j = i[keep], j[keep]
        stats["exact_tests"] += len(i)
        visible = ~walls.crossed(nodes[i], nodes[j])
        rows.append(i[visible])
        cols.append(j[visible])
    r = np.concatenate(rows) if rows else np.empty(0, dtype=np.intp)
    c = np.concatenate(cols) if cols else np.empty(0, dtype=np.intp)
    lengths = np.hypot(*(nodes[r] - nodes[c]).T)
    return VisibilityGraph(nodes, n + len(free.pinches), r, c, lengths, stats)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.hypot(v[:, 0], v[:, 1])[:, None]


def _tangent_pairs(
    nodes: np.ndarray,
    n_corners: int,
    to_prev: np.ndarray,
    to_next: np.ndarray,
    slack: np.ndarray,
    first: int,
    last: int,
    columns_from: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``first <= i < last``, ``i < j``, ``columns_from <= j``, tangent at
    every corner end.

    A cheap sufficient test for splitting (:func:`_wedges`) runs at both ends on dense
    ``rows x later nodes`` blocks (no index arrays) of about :data:`TANGENT_PAIRS` pairs, which
    stay in the processor's cache: the row's corner broadcast along the rows, the column's
    along the columns. The exact test (:func:`_splits`) then decides the few pairs left, so
    the result is the exact test's. Coordinates are kept in separate contiguous arrays: strided
    ``[..., 0]`` views cost more than the arithmetic.
    """
    total = len(nodes)
    x, y = np.ascontiguousarray(nodes[:, 0]), np.ascontiguousarray(nodes[:, 1])
    bx, by, inside = _wedges(to_prev, to_next, slack, total)
    step = max(1, TANGENT_PAIRS // max(1, total - max(first, columns_from)))
    found_i: list[np.ndarray] = []
    found_j: list[np.ndarray] = []
    for top in range(first, last, step):
        bottom = min(last, top + step)
        column = max(top + 1, columns_from)
        rows, later = slice(top, bottom), slice(column, total)
        dx = x[None, later] - x[rows, None]
        dy = y[None, later] - y[rows, None]
        length2 = dx * dx + dy * dy
        along = dx * bx[None, later] + dy * by[None, later]
        keep = along * along <= inside[None, later] * length2
        np.multiply(dx, bx[rows, None], out=along)
        along += dy * by[rows, None]
        length2 *= inside[rows, None]
        keep &= along * along <= length2
        i, j = np.nonzero(keep)
        i += top
        j += column
        ahead = j > i
        found_i.append(i[ahead])
        found_j.append(j[ahead])
    if not found_i:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    i, j = np.concatenate(found_i), np.concatenate(found_j)
    # The exact test at the row end, then at the column end (the direction from the corner).
    for row_end in (True, False):
        end, other = (i, j) if row_end else (j, i)
        at = np.flatnonzero(end < n_corners)
        e, o = end[at], other[at]
        split = _splits(
            x[o] - x[e],
            y[o] - y[e],
            to_prev[e, 0],
            to_prev[e, 1],
            to_next[e, 0],
            to_next[e, 1],
            slack[e],
        )
        keep = np.ones(len(i), dtype=bool)
        keep[at[split]] = False
        i, j = i[keep], j[keep]
    return i, j


def _wedges(
    to_prev: np.ndarray, to_next: np.ndarray, slack: np.ndarray, total: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per node, a test that a direction ``d`` surely splits the corner's neighbours.

    The directions that split ``u`` and ``w`` (see :func:`_splits`) fill the wedge between
    them, of half-angle ``phi`` about the bisector ``b = (u + w) / |u + w|``, and the opposite
    wedge: ``|d . b| > cos(phi) |d|``. Returned are ``b`` and ``c = cos^2(phi - margin)``:
    ``(d . b)^2 > c |d|^2`` puts ``d`` inside a wedge by more than ``margin`` radians, so at
    least ``sin(margin) >= 2 * slack`` from either neighbour's line, where the exact test
    (with slack ``slack * |d|_1 <= 1.42 * slack * |d|``) splits too; the extra 1e-7 radians
    cover rounding. Where rounding could matter (a nearly straight or needle-sharp corner)
    and for nodes that are not corners, ``b = 0`` and ``c = 2``: never sure, decided exactly.
    """
    n = len(to_prev)
    middle = to_prev + to_next
    norm = np.hypot(middle[:, 0], middle[:, 1])
    half = np.arccos(np.clip(norm / 2, 0.0, 1.0))
    inner = half - (np.arcsin(np.minimum(1.0, 2 * slack)) + 1e-7)
    sure = (norm > 1e-6) & (inner > 0) & (np.sin(2 * np.maximum(inner, 0)) > 1e-6)
    bx, by, inside = np.zeros(total), np.zeros(total), np.full(total, 2.0)
    scale = np.where(sure, 1 / np.maximum(norm, 1e-300), 0.0)
    bx[:n], by[:n] = middle[:, 0] * scale, middle[:, 1] * scale
    inside[:n] = np.where(sure, np.cos(np.where(sure, inner, 0.0)) ** 2, 2.0)
    return bx, by, inside


def _splits(
    dx: np.ndarray,
    dy: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    wx: np.ndarray,
    wy: np.ndarray,
    slack: np.ndarray,
) -> np.ndarray:
    """Whether direction ``d`` leaves the corner with its neighbours ``u``, ``w`` on both sides.

    Such a segment enters the obstacle (or leaves through its opposite wedge) at the corner and
    can never be part of a shortest path. ``d = 0`` (a terminal on a corner) never splits.
    ``u`` and ``w`` are unit vectors, so the cross products are ``|d|`` times the sines.
    """
    cu = dx * uy - dy * ux
    cw = dx * wy - dy * wx
    # Strict sides beyond a tiny angle: a neighbour on the line itself (running along an edge)
    # keeps the pair. The L1 norm stands in for |d| (within a factor 1.41, no square root).
    limit = slack * (np.abs(dx) + np.abs(dy))
    return ((cu > limit) & (cw < -limit)) | ((cu < -limit) & (cw > limit))


@dataclass(frozen=True, eq=False)
class _Raster:
    """The blocked cells of a grid map, sampled along candidates to prove them blocked.

    A point of a segment that lies inside a blocked cell, more than the tolerance from the
    cell's sides, lies outside free space grown by the tolerance (see
    :class:`~mdpp_opt.geometry.freespace.Raster`), so the segment is not free. Points are
    sampled in rounds, and a candidate leaves at its first blocked point: evenly spread points
    (each round shifted by the golden ratio) find thick walls anywhere, points a few cells from
    each end find the thin walls near the corners. Both ends of every candidate are nodes,
    which lie in the grid, so every point sampled between them does too.

    Attributes
    ----------
    cells
        ``(N, 2)`` fractional cell coordinates (row, column) of the nodes.
    flat
        The raster's blocked cells, flattened row by row.
    columns
        Cells per row.
    inside
        A point counts when both its fractional offsets lie within ``inside`` of the cell's
        middle (half a cell less the margin).
    """

    cells: np.ndarray
    flat: np.ndarray
    columns: int
    inside: float

    @classmethod
    def build(cls, free: FreeSpace, nodes: np.ndarray) -> _Raster | None:
        """The raster test of ``free``, or ``None`` without a raster (or with a node off it)."""
        raster = free.raster
        if raster is None:
            return None
        cells = nodes @ raster.transform[:, :2].T + raster.transform[:, 2]
        rows, columns = raster.blocked.shape
        if len(cells) and not (
            (cells >= 0).all() and (cells[:, 0] < rows).all() and (cells[:, 1] < columns).all()
        ):
            return None
        # The margin covers the tolerance (free space is tested grown by it) and rounding.
        margin = RASTER_MARGIN + 4 * free.tolerance / raster.cell
        return cls(cells, raster.blocked.ravel(), columns, 0.5 - margin)

    def blocked(self, nodes: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Pairs ``(i, j)`` proven blocked by a sampled point (others: unknown)."""
        del nodes  # the cell coordinates stand in for them
        hit = np.zeros(len(i), dtype=bool)
        start = self.cells[i]
        step = self.cells[j] - start
        length = np.maximum(np.hypot(step[:, 0], step[:, 1]), 1e-300)
        alive = np.arange(len(i))
        pairs = len(RASTER_END_CELLS) // 2
        for spread in range(RASTER_ROUNDS):
            shift = (0.5 + spread * 0.6180339887498949) % 1.0
            even = (np.arange(RASTER_SPREAD) + shift)[None, :] / RASTER_SPREAD
            alive = self._drop_blocked(alive, hit, start, step, even)
            if spread < pairs and len(alive):
                # Two distances from each end (the middle, for a shorter segment).
                near = np.asarray(RASTER_END_CELLS[2 * spread : 2 * spread + 2])[None, :]
                t = np.minimum(near / length[alive, None], 0.5)
                alive = self._drop_blocked(alive, hit, start, step, np.hstack([t, 1 - t]))
        return hit

    def _drop_blocked(
        self,
        alive: np.ndarray,
        hit: np.ndarray,
        start: np.ndarray,
        step: np.ndarray,
        t: np.ndarray,
    ) -> np.ndarray:
        """Mark in ``hit`` the ``alive`` segments with a point ``start + t * step`` well inside
        a blocked cell (``t``: one row per alive segment, or one row for all); return the
        others."""
        if len(alive) == 0:
            return alive
        r = start[alive, 0, None] + step[alive, 0, None] * t
        c = start[alive, 1, None] + step[alive, 1, None] * t
        row, column = np.floor(r), np.floor(c)
        inside = (np.abs(r - row - 0.5) < self.inside) & (np.abs(c - column - 0.5) < self.inside)
        cell = row.astype(np.intp) * self.columns + column.astype(np.intp)
        found = (self.flat[cell] & inside).any(axis=1)
        hit[alive[found]] = True
        return alive[~found]


@dataclass(frozen=True, eq=False)
class _Occluders:
    """For each node, arcs of directions in which nearby walls block everything beyond them.

    An occluder is a polyline of free space's outline seen from one node: a whole hole (its
    convex hull), or a *chain* of consecutive ring vertices near the node.

    Attributes
    ----------
    table
        ``(N, K)`` occluder ids of each node, nearest first, ``-1`` where there are no more.
    lo, hi
        ``(P, 2)`` unit vectors bounding each occluder's arc (counter-clockwise from ``lo`` to
        ``hi``), already shrunk by :data:`ANGLE_MARGIN`.
    wide
        ``(P,)`` arcs of at least half a turn (the test differs).
    reach2
        ``(P,)`` squared distance from the node to the occluder's farthest vertex, padded.
    """

    table: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    wide: np.ndarray
    reach2: np.ndarray

    @classmethod
    def build(cls, free: FreeSpace, nodes: np.ndarray) -> _Occluders:
        """Occluders from the holes of free space and from chains of every ring near each node.

        Why this is exact. *Holes*: a node ``s`` outside a simple polygon ``P`` sees ``P`` (and
        its interior) under one arc of directions, the range of the unwrapped angle along
        ``P``'s ring; every direction strictly inside that arc meets ``P``'s interior, and a
        segment in that direction that ends farther from ``s`` than all of ``P``'s vertices
        must pass through it. From outside its convex hull, ``P`` and the hull are seen under
        the same arc and have the same farthest vertex, so the hull (a few vertices, where a
        hole of a map has hundreds) stands in for ``P``; nodes inside the hull do without it.

        *Chains*: the outline of free space seen from a free point ``s`` along a chain of
        consecutive ring vertices sweeps the range of its unwrapped angle; every direction
        strictly inside it meets the chain, within the distance of its farthest vertex. Where
        a ray from ``s`` crosses the outline, it passes into an obstacle just after the
        crossing, or it was in one just before (``s`` itself is free): a segment in that
        direction that reaches beyond the farthest vertex is blocked. Chains need no closed
        ring, so the walls of the exterior ring (on a map from an occupancy grid, one ring
        carries nearly all of them) block as well as holes do.
        """
        n = len(nodes)
        empty = np.empty((0, 2))
        polygons = list(getattr(free.region, "geoms", [free.region]))
        holes = np.asarray([ring for p in polygons for ring in p.interiors], dtype=object)
        if not polygons or n == 0:
            return cls(np.full((n, 0), -1), empty, empty, np.empty(0, bool), np.empty(0))
        rings = [np.asarray(p.exterior.coords, dtype=float)[:-1] for p in polygons]
        rings += [np.asarray(ring.coords, dtype=float)[:-1] for ring in holes]
        sizes = np.array([len(r) for r in rings])
        vertices = np.concatenate(rings)
        # Ring of each vertex, and its hole's number (-1 on an exterior ring).
        ring_of = np.repeat(np.arange(len(rings)), sizes)
        hole_of = ring_of - len(polygons)
        k = min(NEAREST_VERTICES, len(vertices))
        distance, near = cKDTree(vertices).query(nodes, k=k)
        distance, near = distance.reshape(n, k), near.reshape(n, k)
        hole_parts, covered, convex = _hole_pieces(nodes, holes, hole_of[near], free.tolerance)
        chain_parts = _chain_pieces(
            nodes, vertices, ring_of, hole_of, convex, covered, distance, near, free
        )
        owner, lo, hi, reach2, near = (
            np.concatenate(v) for v in zip(hole_parts, chain_parts, strict=True)
        )
        # Nearest occluders first: most blocked pairs leave after the first ranks.
        order = np.lexsort((near, owner))
        owner, lo, hi, reach2 = owner[order], lo[order], hi[order], reach2[order]
        count = np.bincount(owner, minlength=n)
        rank = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
        width = int(count.max(initial=0))
        kept = rank < width
        owner, rank, lo, hi, reach2 = (v[kept] for v in (owner, rank, lo, hi, reach2))
        table = np.full((n, width), -1, dtype=np.intp)
        table[owner, rank] = np.arange(len(owner))
        return cls(
            table,
            np.column_stack([np.cos(lo), np.sin(lo)]),
            np.column_stack([np.cos(hi), np.sin(hi)]),
            hi - lo >= np.pi,
            reach2,
        )

    def blocked(self, nodes: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Pairs ``(i, j)`` proven blocked by an occluder of either end (others: unknown)."""
        blocked = np.zeros(len(i), dtype=bool)
        x, y = nodes[:, 0], nodes[:, 1]
        lo_x, lo_y, hi_x, hi_y = self.lo[:, 0], self.lo[:, 1], self.hi[:, 0], self.hi[:, 1]
        for src, dst in ((i, j), (j, i)):
            alive = np.flatnonzero(~blocked)
            s, t = src[alive], dst[alive]
            dx, dy = x[t] - x[s], y[t] - y[s]
            length2 = dx * dx + dy * dy
            # Nearest occluders first: most blocked pairs leave after the first ranks.
            for rank in range(self.table.shape[1]):
                if len(alive) == 0:
                    break
                p = self.table[s, rank]
                has = p >= 0
                if not has.all():
                    alive, s, dx, dy, length2, p = (v[has] for v in (alive, s, dx, dy, length2, p))
                c1 = lo_x[p] * dy - lo_y[p] * dx
                c2 = dx * hi_y[p] - dy * hi_x[p]
                inside = np.where(self.wide[p], (c1 > 0) | (c2 > 0), (c1 > 0) & (c2 > 0))
                hit = inside & (length2 > self.reach2[p])
                blocked[alive[hit]] = True
                miss = ~hit
                alive, s, dx, dy, length2 = (v[miss] for v in (alive, s, dx, dy, length2))
        return blocked


_Pieces = tuple[np.ndarray, ...]
"""Usable occluders: owner node, ``lo``, ``hi``, ``reach2``, distance of the nearest vertex."""


def _hole_pieces(
    nodes: np.ndarray, holes: np.ndarray, near: np.ndarray, tolerance: float
) -> tuple[_Pieces, np.ndarray, np.ndarray]:
    """The convex hulls of the holes owning the vertices nearest each node.

    ``near`` holds the hole of each node's nearest vertices, nearest first (``-1``: not a
    hole); the first :data:`OCCLUDERS_PER_NODE` distinct ones are used. Returns the usable
    pieces, the pairs they cover as sorted keys ``node * len(holes) + hole``, and whether each
    hole is convex (its hull's area is its own).
    """
    if not len(holes):
        return _no_pieces(), np.empty(0, dtype=np.intp), np.empty(0, dtype=bool)
    hulls = shapely.convex_hull(holes)
    convex = shapely.area(hulls) <= shapely.area(shapely.polygons(holes)) * (1 + 1e-9)
    coords, which = shapely.get_coordinates(hulls, return_index=True)
    # Closed rings: drop each hull's repeated first vertex.
    closing = np.r_[which[1:] != which[:-1], True]
    vertices, hull_of = coords[~closing], which[~closing]
    sizes = np.bincount(hull_of, minlength=len(holes))
    starts = np.cumsum(sizes) - sizes
    table = _first_distinct(near, OCCLUDERS_PER_NODE)
    owner, rank = np.nonzero(table >= 0)
    ring = table[owner, rank]
    arcs = _arcs(nodes[owner], vertices, None, starts[ring], sizes[ring], True, tolerance)
    usable = arcs[-1]
    pieces = (owner[usable], *(a[usable] for a in arcs[:-1]))
    return pieces, np.sort(owner[usable] * len(holes) + ring[usable]), convex


def _chain_pieces(
    nodes: np.ndarray,
    vertices: np.ndarray,
    ring_of: np.ndarray,
    hole_of: np.ndarray,
    convex: np.ndarray,
    covered: np.ndarray,
    distance: np.ndarray,
    near: np.ndarray,
    free: FreeSpace,
) -> _Pieces:
    """Chains of consecutive ring vertices among the :data:`CHAIN_VERTICES` nearest each node.

    ``distance`` and ``near`` are each node's nearest vertices, nearest first. Chains run along
    the exterior rings and the holes that are not convex and not already an occluder of the
    node whole (``covered``, sorted keys ``node * len(convex) + hole``): a tangent segment
    never meets its own convex obstacle again. A node's own vertex (and any within the
    tolerance of it) splits the chain it lies on; long chains are cut into pieces of at most
    :data:`CHAIN_LENGTH` vertices (one shared at each cut), which keeps each piece's farthest
    vertex near.
    """
    k = min(CHAIN_VERTICES, near.shape[1])
    vertex = near[:, :k].ravel()
    hole = hole_of[vertex]
    use = distance[:, :k].ravel() > 8 * free.tolerance
    if len(convex):
        use &= (hole < 0) | ~convex[np.maximum(hole, 0)]
    entry = np.flatnonzero(use)
    node, vertex, hole = entry // k, vertex[entry], hole[entry]
    if len(covered):
        key = node * len(convex) + hole
        at = np.minimum(np.searchsorted(covered, key), len(covered) - 1)
        alone = (hole < 0) | (covered[at] != key)
        node, vertex = node[alone], vertex[alone]
    # Each node's vertices in ring order: a chain is a run of consecutive indices.
    order = np.argsort(node * len(vertices) + vertex)
    node, vertex = node[order], vertex[order]
    joined = (
        (vertex[1:] == vertex[:-1] + 1)
        & (node[1:] == node[:-1])
        & (ring_of[vertex[1:]] == ring_of[vertex[:-1]])
    )
    run_start = np.flatnonzero(np.r_[True, ~joined]) if len(node) else np.empty(0, np.intp)
    run_size = np.diff(np.r_[run_start, len(node)])
    # Pieces of at most CHAIN_LENGTH vertices, consecutive pieces sharing one.
    step = CHAIN_LENGTH - 1
    pieces = np.where(run_size >= 2, -(-(run_size - 1) // step), 0)
    run = np.repeat(np.arange(len(run_start)), pieces)
    index = np.arange(len(run)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    first = run_start[run] + index * step
    count = np.minimum(CHAIN_LENGTH, run_size[run] - index * step)
    owner = node[first]
    arcs = _arcs(nodes[owner], vertices, vertex, first, count, False, free.tolerance)
    usable = arcs[-1]
    return owner[usable], *(a[usable] for a in arcs[:-1])


def _no_pieces() -> _Pieces:
    empty = np.empty(0)
    return np.empty(0, dtype=np.intp), empty, empty, empty, empty


def _arcs(
    origins: np.ndarray,
    vertices: np.ndarray,
    ids: np.ndarray | None,
    first: np.ndarray,
    count: np.ndarray,
    closed: bool,
    tolerance: float,
) -> tuple[np.ndarray, ...]:
    """Arc of directions and padded reach of each polyline seen from ``origins[p]``.

    Polyline ``p`` has the vertices ``vertices[ids[first[p]:first[p] + count[p]]]`` (``ids``
    ``None``: the identity), and is a ring when ``closed``. Returns the arc's bounds
    ``lo <= hi`` (radians, shrunk by the margin), the squared reach, the distance of the
    nearest vertex and whether the piece is usable at all. Works through the pieces in blocks
    of :data:`OCCLUDER_ROWS` vertices.
    """
    results = []
    ends = np.cumsum(count)
    cut = 0
    while cut < len(count):
        stop = max(cut + 1, int(np.searchsorted(ends, ends[cut] - count[cut] + OCCLUDER_ROWS)))
        s = slice(cut, stop)
        results.append(
            _block_arcs(origins[s], vertices, ids, first[s], count[s], closed, tolerance)
        )
        cut = stop
    if not results:
        empty = np.empty(0)
        return empty, empty, empty, empty, np.empty(0, dtype=bool)
    return tuple(np.concatenate(v) for v in zip(*results, strict=True))


def _block_arcs(
    origins: np.ndarray,
    vertices: np.ndarray,
    ids: np.ndarray | None,
    first: np.ndarray,
    count: np.ndarray,
    closed: bool,
    tolerance: float,
) -> tuple[np.ndarray, ...]:
    """:func:`_arcs` for one block of pieces."""
    # One row per (piece, vertex): the pieces laid out end to end.
    start = np.cumsum(count) - count
    piece = np.repeat(np.arange(len(count)), count)
    row = np.repeat(first - start, count) + np.arange(int(count.sum()))
    vertex = row if ids is None else ids[row]
    ax, ay = vertices[vertex, 0] - origins[piece, 0], vertices[vertex, 1] - origins[piece, 1]
    following = np.arange(len(row)) + 1
    last = start + count - 1
    # A ring closes back to its first vertex; a chain's last vertex has no edge (a
    # zero-length one sweeps no angle and adds no nearer point).
    following[last] = start if closed else last
    bx, by = ax[following], ay[following]
    # Signed angle swept along each edge (each edge is seen under less than half a turn from a
    # point off it); cumulative sums unwrap the angle along the polyline.
    step = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    unwrapped = np.cumsum(step)
    unwrapped -= np.repeat(unwrapped[start] - step[start], count) + step
    low = np.minimum.reduceat(unwrapped, start)
    high = np.maximum.reduceat(unwrapped, start)
    square = ax * ax + ay * ay
    reach2 = np.maximum.reduceat(square, start)
    nearest = np.sqrt(np.minimum.reduceat(square, start))
    ex, ey = bx - ax, by - ay
    along = np.clip(-(ax * ex + ay * ey) / np.maximum(ex * ex + ey * ey, 1e-300), 0, 1)
    gap = np.minimum.reduceat(np.hypot(ax + along * ex, ay + along * ey), start)
    first_angle = np.arctan2(ay[start], ax[start])
    # The margin covers rounding of the directions too: vertices at distance ``gap`` are known
    # to about the tolerance, that is to ``tolerance / gap`` radians.
    margin = np.maximum(ANGLE_MARGIN, 4 * tolerance / np.maximum(gap, tolerance))
    lo = first_angle + low + margin
    hi = first_angle + high - margin
    # Unusable: the node touches the polyline (its own obstacle, or a terminal on an edge: the
    # arc argument needs the node strictly off it), the arc is empty after the margin, or, for
    # a ring, the node is enclosed by it (winding a full turn).
    usable = (gap > 8 * tolerance) & (hi > lo)
    if closed:
        usable &= np.abs(np.add.reduceat(step, start)) < np.pi
    # A small pad keeps a segment ending on (or within the tolerance of) the farthest vertex out
    # of the test.
    padded = (np.sqrt(reach2) * (1 + 1e-7) + 4 * tolerance) ** 2
    return lo, hi, padded, nearest, usable


def _first_distinct(labels: np.ndarray, limit: int) -> np.ndarray:
    """``(N, limit)``: the first ``limit`` distinct non-negative labels of each row, in order."""
    order = np.argsort(labels, axis=1, kind="stable")
    ordered = np.take_along_axis(labels, order, axis=1)
    first = ordered >= 0
    first[:, 1:] &= ordered[:, 1:] != ordered[:, :-1]
    # Back in the row's order: mark first occurrences where they stood, then rank them.
    mark = np.zeros_like(first)
    np.put_along_axis(mark, order, first, axis=1)
    rank = np.cumsum(mark, axis=1) - 1
    keep = mark & (rank < limit)
    table = np.full((len(labels), limit), -1, dtype=np.intp)
    r, c = np.nonzero(keep)
    table[r, rank[r, c]] = labels[r, c]
    return table
