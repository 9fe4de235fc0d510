"""Compiled geodesic lengths between terminals, without a dense matrix (numba).

The arrays of a :class:`Geodesics` describe free space as the sparse distances keep it
(:mod:`mdpp_opt.geometry.sparse_distances`, ``models/sparse_distances.md``): each terminal's
visible corners with their distances, the shortest distances between corners, the walls of
free space binned in a grid, and each terminal's clear radius. :func:`arc` answers the length
of any pair from them, exactly as the dense F would: the straight segment when the two see
each other, else the best route through a corner the second one sees.

Everything here is a plain function of numpy arrays so that numba compiles it once
(``cache=True``) and the route polish can call :func:`arc` from its own compiled loops
(:mod:`mdpp_opt.ordering.polish_kernel`); the entry points release the GIL.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Geodesics(NamedTuple):
    """The arrays :func:`arc` reads (``k`` terminals, ``n`` corners, ``m`` candidates each)."""

    xy: np.ndarray
    """``(k, 2)`` terminal coordinates."""
    clear: np.ndarray
    """``(k,)`` radius around each terminal that no wall enters (a shorter segment from it is
    free), slightly shrunk against rounding."""
    seen_start: np.ndarray
    """``(k + 1,)`` CSR offsets: terminal ``i`` sees corners ``seen_corner[seen_start[i]:
    seen_start[i + 1]]``."""
    seen_corner: np.ndarray
    seen_length: np.ndarray
    """Euclidean length of each (terminal, visible corner) pair."""
    reach: np.ndarray
    """``(k, n)`` geodesic from each terminal to each corner, or ``(0, n)`` when it would not
    fit in memory (then every pair is decided through both terminals' corners)."""
    corner_dist: np.ndarray
    """``(n, n)`` geodesic between corners."""
    walls: np.ndarray
    """``(W, 4)`` wall pieces ``ax, ay, bx, by`` (ring edges of the tolerance-grown free
    region, cut to at most a grid cell)."""
    grid: np.ndarray
    """``(3,)`` grid origin ``x0, y0`` and cell side."""
    grid_size: np.ndarray
    """``(2,)`` cells ``nx, ny``."""
    cell_start: np.ndarray
    """``(nx * ny + 1,)`` CSR offsets of the walls in cell ``iy * nx + ix``."""
    members: np.ndarray
    near: np.ndarray
    """``(k, m)`` candidate lists (``-1`` padded), whose lengths are kept: :func:`arc` looks
    them up instead of computing them."""
    near_length: np.ndarray
    convex: np.ndarray
    """``(1,)`` ``1`` when free space is convex (every pair sees each other)."""


@njit(cache=True)
def _meets(px, py, qx, qy, ax, ay, bx, by):
    """Whether closed segments ``p q`` and ``a b`` share a point (orientation test, the same
    arithmetic as :func:`mdpp_opt.geometry.visibility._segments_meet`)."""
    ux, uy = qx - px, qy - py
    o1 = ux * (ay - py) - uy * (ax - px)
    o2 = ux * (by - py) - uy * (bx - px)
    if o1 * o2 > 0:
        return False
    vx, vy = bx - ax, by - ay
    o3 = vx * (py - ay) - vy * (px - ax)
    o4 = vx * (qy - ay) - vy * (qx - ax)
    if o3 * o4 > 0:
        return False
    if o1 == 0 and o2 == 0:
        return (
            min(px, qx) <= max(ax, bx)
            and min(ax, bx) <= max(px, qx)
            and min(py, qy) <= max(ay, by)
            and min(ay, by) <= max(py, qy)
        )
    return True


@njit(cache=True)
def _cell_range(lo, hi, origin, cell, count):
    """Cells ``[first, last]`` a coordinate interval overlaps, one cell wider where rounding
    could put a boundary point on either side (a wider range only tests more walls)."""
    first = math.floor((lo - origin) / cell - 1e-9)
    last = math.floor((hi - origin) / cell + 1e-9)
    return max(0, min(first, count - 1)), max(0, min(last, count - 1))


@njit(cache=True)
def _piece_blocked(g, px, py, qx, qy):
    x0, y0, cell = g.grid[0], g.grid[1], g.grid[2]
    nx, ny = g.grid_size[0], g.grid_size[1]
    ix0, ix1 = _cell_range(min(px, qx), max(px, qx), x0, cell, nx)
    iy0, iy1 = _cell_range(min(py, qy), max(py, qy), y0, cell, ny)
    walls = g.walls
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            c = iy * nx + ix
            for s in range(g.cell_start[c], g.cell_start[c + 1]):
                w = g.members[s]
                if _meets(px, py, qx, qy, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]):
                    return True
    return False


@njit(cache=True)
def blocked(g, ax, ay, bx, by):
    """Whether the segment ``a b`` meets a wall: the exact test of
    :meth:`mdpp_opt.geometry.visibility.Walls.crossed`, one segment at a time.

    The segment is cut into pieces no longer than a cell (as there), tested from both ends
    inwards: a blocked segment usually meets its wall near one end.
    """
    ex, ey = bx - ax, by - ay
    parts = max(1, math.ceil(math.hypot(ex, ey) / g.grid[2]))
    for rank in range(parts):
        k = rank // 2 if rank % 2 == 0 else parts - 1 - rank // 2
        f0 = k / parts
        f1 = (k + 1) / parts
        if _piece_blocked(g, ax + f0 * ex, ay + f0 * ey, ax + f1 * ex, ay + f1 * ey):
            return True
    return False


@njit(cache=True)
def via_corners(g, i, j):
    """Shortest length from terminal ``i`` to terminal ``j`` through at least one corner
    (``inf`` when there is none): the last corner is one that ``j`` sees."""
    best = math.inf
    if g.reach.shape[0] > 0:
        for t in range(g.seen_start[j], g.seen_start[j + 1]):
            value = g.reach[i, g.seen_corner[t]] + g.seen_length[t]
            if value < best:
                best = value
        return best
    for s in range(g.seen_start[i], g.seen_start[i + 1]):
        first = g.seen_length[s]
        row = g.seen_corner[s]
        for t in range(g.seen_start[j], g.seen_start[j + 1]):
            value = first + g.corner_dist[row, g.seen_corner[t]] + g.seen_length[t]
            if value < best:
                best = value
    return best


@njit(cache=True)
def geodesic(g, i, j):
    """The length of the shortest free path between terminals ``i < j`` (not looked up)."""
    ax, ay = g.xy[i, 0], g.xy[i, 1]
    bx, by = g.xy[j, 0], g.xy[j, 1]
    dx, dy = bx - ax, by - ay
    if dx == 0.0 and dy == 0.0:
        return 0.0
    e = math.hypot(dx, dy)
    if e < g.clear[i] or e < g.clear[j] or g.convex[0] == 1:
        return e
    best = via_corners(g, i, j)
    if best <= e:
        return best
    if not blocked(g, ax, ay, bx, by):
        return e
    return best


@njit(cache=True, nogil=True)
def arc(g, a, b):
    """The geodesic between terminals ``a`` and ``b``: looked up when one is a candidate of
    the other, else computed. Symmetric exactly (always computed from the lower index)."""
    if a == b:
        return 0.0
    lo, hi = (a, b) if a < b else (b, a)
    near = g.near
    for r in range(near.shape[1]):
        if near[lo, r] == hi:
            return g.near_length[lo, r]
    for r in range(near.shape[1]):
        if near[hi, r] == lo:
            return g.near_length[hi, r]
    return geodesic(g, lo, hi)


@njit(cache=True, nogil=True)
def arcs(g, rows, cols, out):
    """``out[e] = arc(g, rows[e], cols[e])`` for every ``e``."""
    for e in range(rows.shape[0]):
        out[e] = arc(g, rows[e], cols[e])


@njit(cache=True, nogil=True)
def route_length(g, route):
    """Sum of :func:`arc` along consecutive nodes of ``route``."""
    total = 0.0
    for q in range(route.shape[0] - 1):
        total += arc(g, route[q], route[q + 1])
    return total


@njit(cache=True, nogil=True)
def leg_corners(g, i, j):
    """How the shortest path from ``i`` to ``j`` runs: ``(-2, -2)`` for coincident points,
    ``(-1, -1)`` for the straight segment, else its first and last corner ``(a, b)``
    (the corners between them follow the corner graph's shortest-path tree)."""
    lo, hi = (i, j) if i < j else (j, i)
    ax, ay = g.xy[lo, 0], g.xy[lo, 1]
    bx, by = g.xy[hi, 0], g.xy[hi, 1]
    if ax == bx and ay == by:
        return -2, -2
    if geodesic(g, lo, hi) == math.hypot(bx - ax, by - ay):
        return -1, -1
    # Through corners: the last corner is one j sees, the first one i sees.
    last, best = -1, math.inf
    for t in range(g.seen_start[j], g.seen_start[j + 1]):
        c = g.seen_corner[t]
        value = _to_corner(g, i, c) + g.seen_length[t]
        if value < best:
            best, last = value, c
    first, best = -1, math.inf
    for s in range(g.seen_start[i], g.seen_start[i + 1]):
        value = g.seen_length[s] + g.corner_dist[g.seen_corner[s], last]
        if value < best:
            best, first = value, g.seen_corner[s]
    return first, last


@njit(cache=True)
def _to_corner(g, i, c):
    if g.reach.shape[0] > 0:
        return g.reach[i, c]
    best = math.inf
    for s in range(g.seen_start[i], g.seen_start[i + 1]):
        value = g.seen_length[s] + g.corner_dist[g.seen_corner[s], c]
        if value < best:
            best = value
    return best


@njit(cache=True, nogil=True)
def reach_table(seen_start, seen_corner, seen_length, corner_dist, out):
    """``out[i, c]``: the geodesic from terminal ``i`` to corner ``c``, through the corner
    it sees first."""
    k, n = out.shape
    for i in range(k):
        for c in range(n):
            out[i, c] = math.inf
        for s in range(seen_start[i], seen_start[i + 1]):
            first = seen_length[s]
            row = seen_corner[s]
            for c in range(n):
                value = first + corner_dist[row, c]
                if value < out[i, c]:
                    out[i, c] = value


_FLOAT_FIELDS = frozenset(
    {"xy", "clear", "seen_length", "reach", "corner_dist", "walls", "grid", "near_length"}
)


def geodesics(**arrays: np.ndarray) -> Geodesics:
    """A :class:`Geodesics` of C-ordered, read-only float64 and int64 arrays: always the same
    array types, so the compiled code is compiled (or loaded) once for all of them."""
    fields = {}
    for name in Geodesics._fields:
        dtype = np.float64 if name in _FLOAT_FIELDS else np.int64
        array = np.array(arrays[name], dtype=dtype, order="C", copy=True)
        array.flags.writeable = False
        fields[name] = array
    return Geodesics(**fields)


def open_floor(points: np.ndarray) -> Geodesics:
    """The geodesics of ``points`` on an open floor (no wall, every pair in sight): the
    smallest problem with the types of every real one, for compiling."""
    k = len(points)
    return geodesics(
        xy=points,
        clear=np.zeros(k),
        seen_start=np.zeros(k + 1),
        seen_corner=np.zeros(0),
        seen_length=np.zeros(0),
        reach=np.zeros((k, 0)),
        corner_dist=np.zeros((0, 0)),
        walls=np.zeros((0, 4)),
        grid=np.array([0.0, 0.0, 1.0]),
        grid_size=np.array([1, 1]),
        cell_start=np.zeros(2),
        members=np.zeros(0),
        near=np.full((k, 1), -1),
        near_length=np.zeros((k, 1)),
        convex=np.zeros(1),
    )
