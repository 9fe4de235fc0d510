"""Compiled geodesic lengths between terminals, without a dense matrix (numba).

The arrays of a :class:`Geodesics` describe free space as the sparse distances keep it
(:mod:`mdpp_opt.geometry.sparse_distances`, ``models/sparse_distances.md``): each terminal's
visible corners with their distances, the shortest distances between corners, the walls of
free space binned in a grid, and each terminal's clear radius. :func:`arc` answers the length
of any pair from them, exactly as the dense F would: the straight segment when the two see
each other, else the best route through a corner the second one sees.

The compiled code reads them packed into one flat float64 buffer (:func:`pack`; integers are
exact in a float64 up to ``2^53``): a compiled function takes an array argument at the cost of
a pointer, while a tuple of twenty arrays costs it a copy of all of them at every call, which
made each length ten times slower than the lookup in a matrix. The route polish
(:mod:`mdpp_opt.ordering.search.polish_kernel`) takes such a buffer where it would take the matrix.
The entry points release the GIL.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mdpp_opt import numba_cache  # noqa: F401 - before any kernel: sets numba's cache location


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
    convex: bool
    """Whether free space is convex (every pair sees each other)."""
    rounding: int
    """How lengths are rounded: ``0`` not, ``1`` TSPLIB ``EUC_2D`` (``nint``), ``2``
    ``CEIL_2D`` (as :func:`mdpp_opt.ordering.metric.metric_cost`)."""


# -- the packed layout: header slots, then the arrays one after another ----------------------
K, N, M, CONVEX, ROUNDING, SLOTS, NX, NY, X0, Y0, CELL = range(11)
(
    XY,
    CLEAR,
    SEEN_START,
    SEEN_CORNER,
    SEEN_LENGTH,
    REACH,
    CORNER_DIST,
    WALLS,
    CELL_START,
    MEMBERS,
    NEAR,
    NEAR_LENGTH,
    CACHE_KEYS,
    CACHE_VALUES,
) = range(11, 25)
HEADER = 25
"""Header slots: the sizes and grid, then the offset of each array (the cache last, so a
buffer with a cache is the one without it plus ``2 * slots`` at the end)."""

_ARRAYS = (
    (XY, "xy"),
    (CLEAR, "clear"),
    (SEEN_START, "seen_start"),
    (SEEN_CORNER, "seen_corner"),
    (SEEN_LENGTH, "seen_length"),
    (REACH, "reach"),
    (CORNER_DIST, "corner_dist"),
    (WALLS, "walls"),
    (CELL_START, "cell_start"),
    (MEMBERS, "members"),
    (NEAR, "near"),
    (NEAR_LENGTH, "near_length"),
)


def cache_slots(k: int, per_node: int = 64) -> int:
    """Slots of a polish run's cache for ``k`` terminals: ``per_node`` each, as a power of
    two from 2^16 to 2^23 (16 bytes a slot: 1 MiB to 128 MiB)."""
    return 1 << int(np.clip(np.ceil(np.log2(max(per_node * k, 1))), 16, 23))


def pack(g: Geodesics, slots: int = 0, *, run_slots: int = 0) -> np.ndarray:
    """``g`` as one flat float64 buffer, with an empty cache of ``slots`` computed lengths
    (a power of two, or ``0`` for none).

    The cache is direct-mapped, by pair ``lo * k + hi`` (``-1``: empty); it is written by
    :func:`arc`, so a buffer with a cache belongs to one thread (each polish run packs its
    own). It never changes a length, only how soon it is known.

    Every array is written straight into the buffer (no raveled copy of each first), so an
    array given as a broadcast placeholder (``np.broadcast_to``) costs nothing but its place:
    the terminal-to-corner table is then filled in the buffer itself
    (:func:`large_views` with ``writeable=True``).

    ``run_slots`` (a power of two) reserves, in the same allocation, a second header before
    this one and a cache after the arrays: :func:`reserved_run` hands that out once as a
    polish run's buffer, which then shares every array with this one instead of copying them
    (:func:`with_cache`).
    """
    for count, name in ((slots, "cache slots"), (run_slots, "run slots")):
        if count & (count - 1):
            raise ValueError(f"{name} must be a power of two, got {count}")
    header = np.zeros(HEADER)
    header[K], header[N], header[M] = len(g.xy), len(g.corner_dist), g.near.shape[1]
    header[CONVEX], header[ROUNDING], header[SLOTS] = float(g.convex), g.rounding, slots
    header[NX], header[NY] = g.grid_size
    header[X0], header[Y0], header[CELL] = g.grid
    offset = HEADER
    for slot, name in _ARRAYS:
        header[slot] = offset
        offset += int(np.size(getattr(g, name)))
    header[CACHE_KEYS] = offset
    header[CACHE_VALUES] = offset + slots
    if g.reach.shape[0] == 0:
        header[REACH] = -1.0
    lead = HEADER if run_slots else 0
    whole = np.empty(lead + offset + 2 * slots + 2 * run_slots)
    out = whole[lead:]
    out[:HEADER] = header
    for slot, name in _ARRAYS:
        part = getattr(g, name)
        start = int(header[slot])
        out[start : start + int(np.size(part))].reshape(np.shape(part))[...] = part
    out[offset : offset + slots] = -1.0
    out[offset + slots : offset + 2 * slots] = 0.0
    if run_slots:
        run = header.copy()
        for slot, _ in _ARRAYS:
            if run[slot] >= 0:
                run[slot] += HEADER
        run[SLOTS] = run_slots
        run[CACHE_KEYS] = HEADER + offset + 2 * slots
        run[CACHE_VALUES] = run[CACHE_KEYS] + run_slots
        whole[:HEADER] = run
        keys = int(run[CACHE_KEYS])
        whole[keys : keys + run_slots] = -1.0
        whole[keys + run_slots : keys + 2 * run_slots] = 0.0
    return out


def reserved_run(buffer: np.ndarray) -> np.ndarray | None:
    """The polish run's buffer that :func:`pack` reserved beside ``buffer`` (``run_slots``),
    or ``None`` when it reserved none. It shares ``buffer``'s arrays and has a cache of its
    own; the caller hands it to one thread only."""
    whole = buffer.base
    if not isinstance(whole, np.ndarray) or whole.ndim != 1 or whole.size != buffer.size + HEADER:
        return None
    if whole[SLOTS] <= 0 or whole[K] != buffer[K]:
        return None
    return whole


def large_views(g: Geodesics, buffer: np.ndarray, *, writeable: bool = False) -> Geodesics:
    """``g`` with its large float arrays (``reach``, ``corner_dist``, ``near_length``)
    replaced by views into its packed ``buffer``, so that they are held once, not twice
    (read-only unless ``writeable``, for filling them in place)."""

    def view(field: int, like: np.ndarray) -> np.ndarray:
        if np.size(like) == 0:
            return np.zeros(np.shape(like))
        offset = int(buffer[field])
        out = buffer[offset : offset + np.size(like)].reshape(np.shape(like)).view()
        out.flags.writeable = writeable
        return out

    return g._replace(
        reach=view(REACH, g.reach),
        corner_dist=view(CORNER_DIST, g.corner_dist),
        near_length=view(NEAR_LENGTH, g.near_length),
    )


def with_cache(buffer: np.ndarray, slots: int) -> np.ndarray:
    """A copy of a packed ``buffer`` (any cache dropped) with a new empty cache of ``slots``."""
    if slots & (slots - 1):
        raise ValueError(f"cache slots must be a power of two, got {slots}")
    body = buffer[: int(buffer[CACHE_KEYS])]
    out = np.concatenate([body, np.full(slots, -1.0), np.zeros(slots)])
    out[SLOTS] = slots
    out[CACHE_VALUES] = out[CACHE_KEYS] + slots
    return out


@njit(cache=True, inline="always")
def _at(G, field):
    # Inlined: as a call, numba compiled it once per header slot (each a literal argument).
    return int(G[field])


@njit(cache=True)
def _meets(px, py, qx, qy, ax, ay, bx, by):
    """Whether closed segments ``p q`` and ``a b`` share a point (orientation test, the same
    arithmetic as :func:`mdpp_opt.geometry.walls._segments_meet`)."""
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
def _piece_blocked(G, px, py, qx, qy):
    nx, ny = _at(G, NX), _at(G, NY)
    ix0, ix1 = _cell_range(min(px, qx), max(px, qx), G[X0], G[CELL], nx)
    iy0, iy1 = _cell_range(min(py, qy), max(py, qy), G[Y0], G[CELL], ny)
    walls, cell_start, members = _at(G, WALLS), _at(G, CELL_START), _at(G, MEMBERS)
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            c = cell_start + iy * nx + ix
            for s in range(int(G[c]), int(G[c + 1])):
                w = walls + 4 * int(G[members + s])
                if _meets(px, py, qx, qy, G[w], G[w + 1], G[w + 2], G[w + 3]):
                    return True
    return False


@njit(cache=True)
def blocked(G, ax, ay, bx, by):
    """Whether the segment ``a b`` meets a wall: the exact test of
    :meth:`mdpp_opt.geometry.walls.Walls.crossed`, one segment at a time.

    The segment is cut into pieces no longer than a cell (as there), tested from both ends
    inwards: a blocked segment usually meets its wall near one end.
    """
    ex, ey = bx - ax, by - ay
    parts = max(1, math.ceil(math.hypot(ex, ey) / G[CELL]))
    for rank in range(parts):
        k = rank // 2 if rank % 2 == 0 else parts - 1 - rank // 2
        f0 = k / parts
        f1 = (k + 1) / parts
        if _piece_blocked(G, ax + f0 * ex, ay + f0 * ey, ax + f1 * ex, ay + f1 * ey):
            return True
    return False


@njit(cache=True)
def _to_corner(G, i, c):
    """The geodesic from terminal ``i`` to corner ``c``."""
    if G[REACH] >= 0:
        return G[_at(G, REACH) + i * _at(G, N) + c]
    n, corner_dist = _at(G, N), _at(G, CORNER_DIST)
    seen_corner, seen_length = _at(G, SEEN_CORNER), _at(G, SEEN_LENGTH)
    first, last = int(G[_at(G, SEEN_START) + i]), int(G[_at(G, SEEN_START) + i + 1])
    best = math.inf
    for s in range(first, last):
        value = G[seen_length + s] + G[corner_dist + int(G[seen_corner + s]) * n + c]
        if value < best:
            best = value
    return best


@njit(cache=True)
def via_corners(G, i, j):
    """Shortest length from terminal ``i`` to terminal ``j`` through at least one corner
    (``inf`` when there is none): the last corner is one that ``j`` sees."""
    seen_corner, seen_length = _at(G, SEEN_CORNER), _at(G, SEEN_LENGTH)
    first, last = int(G[_at(G, SEEN_START) + j]), int(G[_at(G, SEEN_START) + j + 1])
    best = math.inf
    for t in range(first, last):
        value = _to_corner(G, i, int(G[seen_corner + t])) + G[seen_length + t]
        if value < best:
            best = value
    return best


@njit(cache=True)
def geodesic(G, i, j):
    """The length of the shortest free path between terminals ``i < j`` (not looked up, not
    rounded)."""
    xy, clear = _at(G, XY), _at(G, CLEAR)
    ax, ay = G[xy + 2 * i], G[xy + 2 * i + 1]
    bx, by = G[xy + 2 * j], G[xy + 2 * j + 1]
    dx, dy = bx - ax, by - ay
    if dx == 0.0 and dy == 0.0:
        return 0.0
    e = math.hypot(dx, dy)
    if e < G[clear + i] or e < G[clear + j] or G[CONVEX] == 1.0:
        return e
    best = via_corners(G, i, j)
    if best <= e:
        return best
    if not blocked(G, ax, ay, bx, by):
        return e
    return best


@njit(cache=True)
def _computed(G, lo, hi):
    """The length of pair ``lo < hi``: kept with the candidates, or computed and rounded."""
    m, near, near_length = _at(G, M), _at(G, NEAR), _at(G, NEAR_LENGTH)
    for r in range(m):
        if G[near + lo * m + r] == hi:
            return G[near_length + lo * m + r]
    for r in range(m):
        if G[near + hi * m + r] == lo:
            return G[near_length + hi * m + r]
    value = geodesic(G, lo, hi)
    if G[ROUNDING] == 1.0:
        return math.floor(value + 0.5)
    if G[ROUNDING] == 2.0:
        return math.ceil(value - 1e-9 * max(1.0, value))
    return value


@njit(cache=True, nogil=True)
def arc(G, a, b):
    """The geodesic between terminals ``a`` and ``b``: from the cache, or looked up when one
    is a candidate of the other, else computed. Symmetric exactly (always computed from the
    lower index), and the same whatever the cache holds."""
    if a == b:
        return 0.0
    lo, hi = (a, b) if a < b else (b, a)
    slots = _at(G, SLOTS)
    if slots == 0:
        return _computed(G, lo, hi)
    key = lo * _at(G, K) + hi
    mixed = (key ^ (key >> 29)) * -7046029254386353131  # a multiplicative mix (wraps)
    slot = (mixed ^ (mixed >> 32)) & (slots - 1)
    keys = _at(G, CACHE_KEYS) + slot
    if G[keys] == key:
        return G[_at(G, CACHE_VALUES) + slot]
    value = _computed(G, lo, hi)
    G[keys] = key
    G[_at(G, CACHE_VALUES) + slot] = value
    return value


@njit(cache=True, nogil=True)
def arcs(G, rows, cols, out):
    """``out[e] = arc(G, rows[e], cols[e])`` for every ``e``."""
    for e in range(rows.shape[0]):
        out[e] = arc(G, rows[e], cols[e])


@njit(cache=True, nogil=True)
def route_length(G, route):
    """Sum of :func:`arc` along consecutive nodes of ``route``."""
    total = 0.0
    for q in range(route.shape[0] - 1):
        total += arc(G, route[q], route[q + 1])
    return total


@njit(cache=True, nogil=True)
def leg_corners(G, i, j):
    """How the shortest path from ``i`` to ``j`` runs: ``(-2, -2)`` for coincident points,
    ``(-1, -1)`` for the straight segment, else its first and last corner ``(a, b)`` (the
    corners between them follow the corner graph's shortest-path tree)."""
    lo, hi = (i, j) if i < j else (j, i)
    xy = _at(G, XY)
    ax, ay = G[xy + 2 * lo], G[xy + 2 * lo + 1]
    bx, by = G[xy + 2 * hi], G[xy + 2 * hi + 1]
    if ax == bx and ay == by:
        return -2, -2
    if geodesic(G, lo, hi) == math.hypot(bx - ax, by - ay):
        return -1, -1
    n, corner_dist = _at(G, N), _at(G, CORNER_DIST)
    seen_start, seen_corner = _at(G, SEEN_START), _at(G, SEEN_CORNER)
    seen_length = _at(G, SEEN_LENGTH)
    # Through corners: the last corner is one j sees, the first one i sees.
    last, best = -1, math.inf
    for t in range(int(G[seen_start + j]), int(G[seen_start + j + 1])):
        c = int(G[seen_corner + t])
        value = _to_corner(G, i, c) + G[seen_length + t]
        if value < best:
            best, last = value, c
    if last < 0:
        return -3, -3
    first, best = -1, math.inf
    for s in range(int(G[seen_start + i]), int(G[seen_start + i + 1])):
        c = int(G[seen_corner + s])
        value = G[seen_length + s] + G[corner_dist + c * n + last]
        if value < best:
            best, first = value, c
    return first, last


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


def open_floor(points: np.ndarray) -> np.ndarray:
    """The packed geodesics of ``points`` on an open floor (no wall, every pair in sight),
    with a small cache: the smallest problem with the types of every real one, for compiling."""
    k = len(points)
    floor = Geodesics(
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
        convex=False,
        rounding=0,
    )
    return pack(floor, 16)
