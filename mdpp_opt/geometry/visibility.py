"""Reduced visibility graph over free-space corners and terminals (the paper's matrix E).

Nodes are the reflex corners of free space (convex corners of the merged obstacles, reflex
corners of the boundary), then the pinch points (where free space narrows to a point), then the
terminals. Two nodes are joined when the segment between them is free (it stays in the closed
free region, up to the tolerance) and, at every corner end, tangent to the obstacle there: both
ring neighbours of the corner lie on one closed side of the segment's line. Only such segments
can be part of a shortest path, so the others are never tested.

Candidates pass three filters, cheapest first, all vectorised with numpy:

1. *tangency* at each corner end (a few multiplications per pair);
2. *occluders*: each node knows the few merged obstacles nearest to it, and for each the arc
   of directions it covers and the distance of its farthest vertex. A segment whose direction
   lies strictly inside such an arc and that reaches beyond the farthest vertex must cross the
   obstacle's interior, so it is blocked without asking shapely. This rejects most of the
   blocked candidates of a dense field;
3. the exact test for the rest (:class:`_Walls`): the ring edges of the free region grown by the
   tolerance, binned in a uniform grid; a segment is blocked iff it meets one of them.

:mod:`mdpp_opt.geometry.reference` decides the same rule with ``shapely.covers`` instead, for
every pair and without the filters; the tests compare the two, so this fast path is checked
against code it does not share. Candidate pairs are produced and tested in blocks of rows, so
memory grows with the number of edges, not with the square of the number of corners.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from mdpp_opt.geometry.freespace import FreeSpace

TANGENT_TOLERANCE = 1e-9
"""Sine of the angle below which a ring neighbour counts as lying on the segment's line."""

BLOCK_PAIRS = 500_000
"""Node pairs generated and filtered at once (bounds the working memory)."""

OCCLUDERS_PER_NODE = 32
"""How many nearby merged obstacles each node uses to reject blocked candidates cheaply."""

NEAREST_VERTICES = 160
"""Obstacle vertices looked up around each node to find its nearest obstacles."""

WALL_CELLS_PER_EDGE = 2.0
"""Grid cells per free-space edge in the exact segment test (few edges per cell)."""

OCCLUDER_BLOCK = 20_000
"""(node, obstacle) pairs whose arcs are computed at once (bounds the working memory)."""

ANGLE_MARGIN = 1e-8
"""Radians by which a direction must lie inside an occluder's arc to count as blocked by it."""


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


def build_visibility_graph(free: FreeSpace, terminals: np.ndarray) -> VisibilityGraph:
    """Test every candidate pair of nodes and keep the free, tangent ones.

    Parameters
    ----------
    free
        The free space, with its reflex corners.
    terminals
        ``(k, 2)`` start, tasks and end.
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
    occluders = _Occluders.build(free, nodes)
    walls = _Walls.build(free)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    stats = {"pairs": total * (total - 1) // 2, "tangent": 0, "exact_tests": 0}
    block_rows = max(1, BLOCK_PAIRS // max(total, 1))
    for first in range(0, total, block_rows):
        last = min(total, first + block_rows)
        i, j = _tangent_pairs(nodes, n, to_prev, to_next, slack, first, last)
        stats["tangent"] += len(i)
        keep = ~occluders.blocked(nodes, i, j)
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
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``first <= i < last``, ``i < j``, tangent at every corner end.

    The test at the row end runs on the dense ``rows x later nodes`` block (no index arrays),
    the test at the column end only on the pairs that survived it. Coordinates are kept in
    separate contiguous arrays: strided ``[..., 0]`` views cost more than the arithmetic.
    """
    x, y = nodes[:, 0], nodes[:, 1]
    rows = np.arange(first, last)
    cols = slice(first + 1, len(nodes))
    dx = x[None, cols] - x[rows, None]
    dy = y[None, cols] - y[rows, None]
    ok = np.arange(first + 1, len(nodes))[None, :] > rows[:, None]
    corner_rows = rows < n_corners
    if corner_rows.any():
        at = rows[corner_rows]
        ok[corner_rows] &= ~_splits(
            dx[corner_rows],
            dy[corner_rows],
            to_prev[at, 0, None],
            to_prev[at, 1, None],
            to_next[at, 0, None],
            to_next[at, 1, None],
            slack[at, None],
        )
    i, j = np.nonzero(ok)
    i += first
    j += first + 1
    at_j = np.flatnonzero(j < n_corners)
    if len(at_j):
        ii, jj = i[at_j], j[at_j]
        split = _splits(
            x[ii] - x[jj],
            y[ii] - y[jj],
            to_prev[jj, 0],
            to_prev[jj, 1],
            to_next[jj, 0],
            to_next[jj, 1],
            slack[jj],
        )
        keep = np.ones(len(i), dtype=bool)
        keep[at_j[split]] = False
        i, j = i[keep], j[keep]
    return i, j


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
class _Occluders:
    """For each node, arcs of directions in which a nearby obstacle blocks everything beyond it.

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
        """Occluders from the holes of free space (the merged obstacles inside the workspace).

        Why this is exact: a node ``s`` outside a simple polygon ``P`` sees ``P`` (and its
        interior) under one arc of directions, the range of the unwrapped angle along ``P``'s
        ring. Every direction strictly inside that arc meets ``P``'s interior, and a segment in
        that direction that ends farther from ``s`` than all of ``P``'s vertices must pass
        through it.
        """
        rings = [
            np.asarray(ring.coords, dtype=float)[:-1]
            for polygon in getattr(free.region, "geoms", [free.region])
            for ring in polygon.interiors
        ]
        empty = np.empty((0, 2))
        if not rings or len(nodes) == 0:
            return cls(np.full((len(nodes), 0), -1), empty, empty, np.empty(0, bool), np.empty(0))
        sizes = np.array([len(r) for r in rings])
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        vertices = np.concatenate(rings)
        ring_of = np.repeat(np.arange(len(rings)), sizes)
        following = np.arange(len(vertices)) + 1
        following[starts + sizes - 1] = starts
        table = _nearest_rings(nodes, vertices, ring_of, OCCLUDERS_PER_NODE)
        owner, rank = np.nonzero(table >= 0)
        ring = table[owner, rank]
        pieces = [
            _arcs(nodes[owner[s]], ring[s], vertices, following, starts, sizes, free.tolerance)
            for s in (
                slice(first, first + OCCLUDER_BLOCK)
                for first in range(0, len(ring), OCCLUDER_BLOCK)
            )
        ]
        lo = np.concatenate([p[0] for p in pieces])
        hi = np.concatenate([p[1] for p in pieces])
        reach2 = np.concatenate([p[2] for p in pieces])
        usable = np.concatenate([p[3] for p in pieces])
        table[owner, rank] = np.where(usable, np.arange(len(ring)), -1)
        # Keep each row's usable occluders first, so a row's list ends at its first -1.
        order = np.argsort(table < 0, axis=1, kind="stable")
        table = np.take_along_axis(table, order, axis=1)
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


def _arcs(
    origins: np.ndarray,
    ring: np.ndarray,
    vertices: np.ndarray,
    following: np.ndarray,
    starts: np.ndarray,
    sizes: np.ndarray,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arc of directions and padded reach of ring ``ring[p]`` seen from ``origins[p]``.

    Returns the arc's bounds ``lo <= hi`` (radians, shrunk by the margin), the squared reach and
    whether the pair is usable at all.
    """
    # One row per (pair, ring vertex): the pairs' rings laid out end to end.
    count = sizes[ring]
    pair_start = np.cumsum(count) - count
    pair_of = np.repeat(np.arange(len(ring)), count)
    vertex = starts[ring][pair_of] + np.arange(count.sum()) - pair_start[pair_of]
    ox, oy = origins[pair_of, 0], origins[pair_of, 1]
    ax, ay = vertices[vertex, 0] - ox, vertices[vertex, 1] - oy
    bx, by = vertices[following[vertex], 0] - ox, vertices[following[vertex], 1] - oy
    # Signed angle swept along each edge (each edge is seen under less than half a turn from a
    # point off it); cumulative sums unwrap the angle along the ring.
    step = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    unwrapped = np.cumsum(step)
    unwrapped -= np.repeat(unwrapped[pair_start] - step[pair_start], count) + step
    low = np.minimum.reduceat(unwrapped, pair_start)
    high = np.maximum.reduceat(unwrapped, pair_start)
    winding = np.add.reduceat(step, pair_start)
    reach2 = np.maximum.reduceat(ax * ax + ay * ay, pair_start)
    ex, ey = bx - ax, by - ay
    along = np.clip(-(ax * ex + ay * ey) / np.maximum(ex * ex + ey * ey, 1e-300), 0, 1)
    gap = np.minimum.reduceat(np.hypot(ax + along * ex, ay + along * ey), pair_start)
    first_angle = np.arctan2(ay[pair_start], ax[pair_start])
    # The margin covers rounding of the directions too: vertices at distance ``gap`` are known
    # to about the tolerance, that is to ``tolerance / gap`` radians.
    margin = np.maximum(ANGLE_MARGIN, 4 * tolerance / np.maximum(gap, tolerance))
    lo = first_angle + low + margin
    hi = first_angle + high - margin
    # Unusable: the node is enclosed by the ring (winding a full turn), touches it (its own
    # obstacle, or a terminal on an edge: the arc argument needs the node strictly outside), or
    # the arc is empty after the margin.
    usable = (np.abs(winding) < np.pi) & (gap > 8 * tolerance) & (hi > lo)
    # A small pad keeps a segment ending on (or within the tolerance of) the farthest vertex out
    # of the test.
    padded = (np.sqrt(reach2) * (1 + 1e-7) + 4 * tolerance) ** 2
    return lo, hi, padded, usable


def _nearest_rings(
    nodes: np.ndarray, vertices: np.ndarray, ring_of: np.ndarray, limit: int
) -> np.ndarray:
    """``(N, limit)`` distinct rings owning the vertices nearest each node, nearest first."""
    k = min(NEAREST_VERTICES, len(vertices))
    _, near = cKDTree(vertices).query(nodes, k=k)
    near = np.asarray(near).reshape(len(nodes), k)
    rings = ring_of[near]
    order = np.argsort(rings, axis=1, kind="stable")
    ordered = np.take_along_axis(rings, order, axis=1)
    first = np.ones_like(ordered, dtype=bool)
    first[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    # Back in distance order: mark first occurrences where they stood, then rank them.
    mark = np.zeros_like(first)
    np.put_along_axis(mark, order, first, axis=1)
    rank = np.cumsum(mark, axis=1) - 1
    keep = mark & (rank < limit)
    table = np.full((len(nodes), limit), -1, dtype=np.intp)
    r, c = np.nonzero(keep)
    table[r, rank[r, c]] = rings[r, c]
    return table


@dataclass(frozen=True, eq=False)
class _Walls:
    """The edges of the tolerance-grown free region, binned in a uniform grid.

    A segment between two points of free space leaves the grown region iff it meets one of its
    ring edges: both ends lie at least the tolerance inside it. Testing only the edges in the
    grid cells a segment passes through makes that an exact test whose cost grows with the
    segment's length, not with the size of the map.

    Attributes
    ----------
    ax, ay, bx, by
        Edge end coordinates.
    x0, y0, cell
        Grid origin and cell side.
    nx, ny
        Grid size in cells.
    start, members
        Compressed lists: the edges of cell ``c`` are ``members[start[c]:start[c + 1]]``,
        with cell ``c = iy * nx + ix``.
    """

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    x0: float
    y0: float
    cell: float
    nx: int
    ny: int
    start: np.ndarray
    members: np.ndarray

    @classmethod
    def build(cls, free: FreeSpace) -> _Walls:
        """Bin the ring edges of ``free.tester``, cut into pieces no longer than a cell, into
        the cells their bounding boxes overlap."""
        rings = [
            np.asarray(ring.coords, dtype=float)
            for polygon in getattr(free.tester, "geoms", [free.tester])
            for ring in (polygon.exterior, *polygon.interiors)
        ]
        a = np.concatenate([r[:-1] for r in rings])
        b = np.concatenate([r[1:] for r in rings])
        lo = np.minimum(a, b).min(axis=0)
        hi = np.maximum(a, b).max(axis=0)
        width = float(max(hi[0] - lo[0], hi[1] - lo[1], free.tolerance))
        # Few edges per cell, and segments cut into few pieces.
        cell = max(width / max(1.0, np.sqrt(WALL_CELLS_PER_EDGE * len(a))), free.tolerance)
        nx = int((hi[0] - lo[0]) // cell) + 1
        ny = int((hi[1] - lo[1]) // cell) + 1
        x0, y0 = float(lo[0]), float(lo[1])
        # Long edges (boundary walls, long diagonals) are cut into cell-long pieces: binned
        # whole, a diagonal would sit in every cell of its bounding box.
        parts = np.maximum(1, np.ceil(np.hypot(*(b - a).T) / cell)).astype(np.intp)
        if parts.max() > 1:
            edge = np.repeat(np.arange(len(a)), parts)
            k = np.arange(len(edge)) - np.repeat(np.cumsum(parts) - parts, parts)
            span = b[edge] - a[edge]
            head = a[edge] + (k / parts[edge])[:, None] * span
            tail = np.where(
                (k + 1 == parts[edge])[:, None],
                b[edge],
                a[edge] + ((k + 1) / parts[edge])[:, None] * span,
            )
            a, b = head, tail
        emin = np.minimum(a, b)
        emax = np.maximum(a, b)
        ix0 = np.clip(((emin[:, 0] - x0) // cell).astype(np.intp), 0, nx - 1)
        ix1 = np.clip(((emax[:, 0] - x0) // cell).astype(np.intp), 0, nx - 1)
        iy0 = np.clip(((emin[:, 1] - y0) // cell).astype(np.intp), 0, ny - 1)
        iy1 = np.clip(((emax[:, 1] - y0) // cell).astype(np.intp), 0, ny - 1)
        wide, tall = ix1 - ix0 + 1, iy1 - iy0 + 1
        count = wide * tall
        edge = np.repeat(np.arange(len(a)), count)
        k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        cx = ix0[edge] + k % wide[edge]
        cy = iy0[edge] + k // wide[edge]
        cells = cy * nx + cx
        order = np.argsort(cells, kind="stable")
        start = np.searchsorted(cells[order], np.arange(nx * ny + 1))
        return cls(
            a[:, 0].copy(),
            a[:, 1].copy(),
            b[:, 0].copy(),
            b[:, 1].copy(),
            x0,
            y0,
            float(cell),
            nx,
            ny,
            start,
            edge[order],
        )

    def crossed(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each segment ``a[e]`` to ``b[e]`` meets a wall (closed segments)."""
        hit = np.zeros(len(a), dtype=bool)
        if len(a) == 0:
            return hit
        # Pieces no longer than a cell: each lies in at most 2 x 2 cells.
        length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        parts = np.maximum(1, np.ceil(length / self.cell)).astype(np.intp)
        seg = np.repeat(np.arange(len(a)), parts)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(parts) - parts, parts)
        f0 = k / parts[seg]
        f1 = (k + 1) / parts[seg]
        ex, ey = b[seg, 0] - a[seg, 0], b[seg, 1] - a[seg, 1]
        px, py = a[seg, 0] + f0 * ex, a[seg, 1] + f0 * ey
        qx, qy = a[seg, 0] + f1 * ex, a[seg, 1] + f1 * ey
        ix0 = np.clip(((np.minimum(px, qx) - self.x0) // self.cell).astype(np.intp), 0, self.nx - 1)
        ix1 = np.clip(((np.maximum(px, qx) - self.x0) // self.cell).astype(np.intp), 0, self.nx - 1)
        iy0 = np.clip(((np.minimum(py, qy) - self.y0) // self.cell).astype(np.intp), 0, self.ny - 1)
        iy1 = np.clip(((np.maximum(py, qy) - self.y0) // self.cell).astype(np.intp), 0, self.ny - 1)
        for cx, cy in ((ix0, iy0), (ix1, iy0), (ix0, iy1), (ix1, iy1)):
            # The same cell twice (a piece inside one column or row) is tested once.
            fresh = np.ones(len(seg), dtype=bool)
            if cx is ix1:
                fresh &= ix1 != ix0
            if cy is iy1:
                fresh &= iy1 != iy0
            fresh &= ~hit[seg]
            piece = np.flatnonzero(fresh)
            cells = cy[piece] * self.nx + cx[piece]
            first, count = self.start[cells], self.start[cells + 1] - self.start[cells]
            piece_of = np.repeat(piece, count)
            edge = self.members[
                np.repeat(first, count)
                + np.arange(count.sum())
                - np.repeat(np.cumsum(count) - count, count)
            ]
            meets = _segments_meet(
                px[piece_of],
                py[piece_of],
                qx[piece_of],
                qy[piece_of],
                self.ax[edge],
                self.ay[edge],
                self.bx[edge],
                self.by[edge],
            )
            hit[seg[piece_of[meets]]] = True
        return hit


def _segments_meet(
    px: np.ndarray,
    py: np.ndarray,
    qx: np.ndarray,
    qy: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
) -> np.ndarray:
    """Whether closed segments ``p q`` and ``a b`` share a point (orientation test)."""
    ux, uy = qx - px, qy - py
    o1 = ux * (ay - py) - uy * (ax - px)
    o2 = ux * (by - py) - uy * (bx - px)
    # Most pairs fail the first half of the test: finish it only on the others.
    meets = o1 * o2 <= 0
    k = np.flatnonzero(meets)
    px, py, qx, qy, ax, ay, bx, by = (v[k] for v in (px, py, qx, qy, ax, ay, bx, by))
    vx, vy = bx - ax, by - ay
    o3 = vx * (py - ay) - vy * (px - ax)
    o4 = vx * (qy - ay) - vy * (qx - ax)
    ok = o3 * o4 <= 0
    # All four orientations zero: collinear, and they meet iff their bounding boxes overlap.
    flat = ok & (o1[k] == 0) & (o2[k] == 0)
    if flat.any():
        f = np.flatnonzero(flat)
        ok[f] = (
            (np.minimum(px[f], qx[f]) <= np.maximum(ax[f], bx[f]))
            & (np.minimum(ax[f], bx[f]) <= np.maximum(px[f], qx[f]))
            & (np.minimum(py[f], qy[f]) <= np.maximum(ay[f], by[f]))
            & (np.minimum(ay[f], by[f]) <= np.maximum(py[f], qy[f]))
        )
    meets[k] = ok
    return meets
