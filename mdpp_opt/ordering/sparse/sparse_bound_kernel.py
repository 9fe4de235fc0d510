"""The compiled inner loops of the sparse lower bound: star weights, hub tree, Kruskal.

:mod:`mdpp_opt.ordering.sparse.sparse_bound` drives these; the model is ``models/sparse_bound.md``.
The star edge of tree node ``i`` (every node but the 1-tree's special one) weighs
``pi_i + b_i``, where ``b_i`` must be at most ``|p_i - p_j| + pi_j`` for every tree node
``j != i`` that is not ``i``'s neighbour in ``G`` (for those, ``|p_i - p_j| >= max(R_i, R_j)``,
so ``R`` may enter every term). Where costs may fall below the straight line (TSPLIB's
``nint`` by up to 0.5), every distance and radius is first floored (:func:`floor_of`).
:func:`star_bounds` takes the minimum over three sets of such ``j``, each set through a term
no larger than any of its members' values:

* the tree nodes of the ``(2 INNER + 1)^2`` cells around ``i``'s own, one by one, with their
  true distance (``G``'s neighbours of ``i`` and ``i`` itself left out), or, when more than
  :data:`CROWDED` are there (coincident points), cell by cell as the ring;
* each cell of the ring out to ``OUTER`` cells, through its least ``pi`` and ``R + pi`` and
  the distance between the two squares;
* everything farther (at least ``OUTER`` cell widths away), through the least ``pi`` and
  ``R + pi`` over all tree nodes.

:func:`group_minima` and :func:`hub_tree` build the tree between the groups' hubs, and
:func:`kruskal` the spanning tree over ``G``, the star edges and that tree.

Nodes are numbered cell by cell over a grid of square cells of side ``width``: cell ``c``
holds nodes ``first[c]:first[c + 1]``, so a row of cells is one run of nodes. Compiled with
``cache=True`` (the cache location set as for :mod:`~mdpp_opt.ordering.search.polish_kernel`);
everything releases the GIL.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

# Imported for its side effect: it points numba's cache somewhere writable (also for a
# read-only install), so that ``cache=True`` below compiles once per installation.
from mdpp_opt.ordering.search import polish_kernel  # noqa: F401

INNER = 2
"""Cells each side of a node's own cell whose nodes :func:`star_bounds` takes one by one. With
1 (and the ring by cells from there) the bound fell 0.1% short of the dense one at 1,000
random points; with 2 it is within 0.03%."""

OUTER = 3
"""Cells each side of a node's own cell that :func:`star_bounds` looks at cell by cell (beyond
``INNER``); every farther cell is at least ``OUTER`` cell widths away. 4 gave the same bounds
on random points, 2 weaker ones."""


CROWDED = 1024
"""Most tree nodes in a cell's ``(2 INNER + 1)^2`` block that :func:`star_bounds` takes one by
one (each against every node of the cell); a more crowded block (coincident points) is taken
cell by cell, as the ring is, so that an iteration stays ``O(k CROWDED)``, not quadratic."""


class Layout(NamedTuple):
    """The fixed data of one instance, nodes numbered cell by cell."""

    points: np.ndarray
    """``(n, 2)`` coordinates."""
    cell: np.ndarray
    """Each node's cell, ``row * columns + column``."""
    first: np.ndarray
    """``(cells + 1,)``: cell ``c`` holds nodes ``first[c]:first[c + 1]``."""
    columns: int
    rows: int
    width: float
    radius: np.ndarray
    """``R_i``, floored (:func:`floor_of`): every arc from ``i`` outside ``G`` costs at least
    this much (every node outside ``G``'s neighbours of ``i`` is at least the unfloored one
    away)."""
    least_radius: np.ndarray
    """Per cell, the least ``R`` of its nodes (``inf`` for an empty cell)."""
    special: int
    """The 1-tree's special node, which is no tree node."""
    adjacency_start: np.ndarray
    adjacency: np.ndarray
    """``G``'s neighbours of ``i``: ``adjacency[adjacency_start[i]:adjacency_start[i + 1]]``."""
    crowded: int
    """Most tree nodes in a block taken one by one (:data:`CROWDED`)."""
    slack: float
    shrink: float
    """Every cost outside ``G`` is at least :func:`floor_of` its straight line: ``d (1 -
    shrink) - slack``, and 0 (0 and 0 for geodesics; 0.5 and 0 for TSPLIB's ``nint``)."""


@njit(cache=True, nogil=True)
def floor_of(d: float, slack: float, shrink: float) -> float:
    """The least cost an arc of straight-line length ``d`` can have: ``max(d (1 - shrink) -
    slack, 0)``. Non-decreasing in ``d``, so it commutes with every ``max`` of distances."""
    return max(d - shrink * d - slack, 0.0)


@njit(cache=True, nogil=True)
def cell_minima(layout: Layout, pi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (and, at index ``cells``, over all): the two least ``pi`` and ``R + pi`` of its
    tree nodes, and those nodes (``-1`` where there are fewer than two).

    Returns ``value[c] = (p1, p2, q1, q2)`` and ``node[c]``, the nodes of those four: a query
    for a node of the cell leaves itself out by taking the second where it is the first.
    """
    cells = len(layout.first) - 1
    value = np.full((cells + 1, 4), np.inf)
    node = np.full((cells + 1, 4), -1)
    for j in range(len(pi)):
        if j == layout.special:
            continue
        for c in (layout.cell[j], cells):
            for slot, x in ((0, pi[j]), (2, layout.radius[j] + pi[j])):
                if x < value[c, slot]:
                    value[c, slot + 1], node[c, slot + 1] = value[c, slot], node[c, slot]
                    value[c, slot], node[c, slot] = x, j
                elif x < value[c, slot + 1]:
                    value[c, slot + 1], node[c, slot + 1] = x, j
    return value, node


@njit(cache=True, nogil=True)
def _cell_term(
    value: np.ndarray, node: np.ndarray, d: int, r: float, gap: float, leave_out: int
) -> tuple[float, int]:
    """Lower bound on ``max(r, R_j, gap) + pi_j`` over the tree nodes ``j`` of cell ``d``
    (all at least ``gap`` away) but ``leave_out``, and the ``j`` it came from (``-1``: none).

    ``max(r, R_j, gap) + pi_j`` is at least ``max(r, gap) + min pi`` and at least
    ``min (R + pi)``.
    """
    if node[d, 0] == leave_out:
        p, pj = value[d, 1], node[d, 1]
    else:
        p, pj = value[d, 0], node[d, 0]
    if node[d, 2] == leave_out:
        q, qj = value[d, 3], node[d, 3]
    else:
        q, qj = value[d, 2], node[d, 2]
    here = max(r, gap) + p
    if q > here:
        return q, qj
    return here, pj


@njit(cache=True, nogil=True)
def star_bounds(layout: Layout, pi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per node ``i`` (the special node too): ``b_i`` and the tree node it came from.

    Cell by cell: the tree nodes of the cells up to ``INNER`` cells around are gathered once
    and taken one by one (their true distance to each node of the cell); the ring of cells
    out to ``OUTER`` gives one term per cell (:func:`_cell_term`, with the cell's least
    ``R`` and the distance between the squares); everything farther, at least ``OUTER``
    widths away, the minima over all tree nodes.
    """
    points, radius, first = layout.points, layout.radius, layout.first
    columns, rows, width = layout.columns, layout.rows, layout.width
    adjacency_start, adjacency, special = layout.adjacency_start, layout.adjacency, layout.special
    slack, shrink = layout.slack, layout.shrink
    far = floor_of(OUTER * width, slack, shrink)
    cells = columns * rows
    n = len(pi)
    value, node = cell_minima(layout, pi)
    bound = np.empty(n)
    partner = np.empty(n, dtype=np.int64)
    mark = np.zeros(n, dtype=np.bool_)
    side = 2 * INNER + 1
    most = min(side * side * int(np.max(np.diff(first))), layout.crowded + 1)
    near = np.empty(most, dtype=np.int64)
    for c in range(cells):
        if first[c] == first[c + 1]:
            continue
        ci, ri = c % columns, c // columns
        # The ring, for the least R of the cell (valid for each of its nodes).
        r = layout.least_radius[c]
        ring, ring_at = np.inf, -1
        for dr in range(-OUTER, OUTER + 1):
            rr = ri + dr
            if rr < 0 or rr >= rows:
                continue
            gy = max(abs(dr) - 1, 0) * width
            for dc in range(-OUTER, OUTER + 1):
                cc = ci + dc
                if cc < 0 or cc >= columns or (abs(dr) <= INNER and abs(dc) <= INNER):
                    continue
                gx = max(abs(dc) - 1, 0) * width
                d = rr * columns + cc
                gap = floor_of(math.sqrt(gx * gx + gy * gy), slack, shrink)
                here, there = _cell_term(value, node, d, r, gap, -1)
                if here < ring:
                    ring, ring_at = here, there
        # The tree nodes near by (rows of cells are contiguous runs of nodes).
        count = 0
        low, high = max(ci - INNER, 0), min(ci + INNER, columns - 1)
        for rr in range(max(ri - INNER, 0), min(ri + INNER, rows - 1) + 1):
            count += first[rr * columns + high + 1] - first[rr * columns + low]
        crowded = count > layout.crowded
        if not crowded:
            count = 0
            for rr in range(max(ri - INNER, 0), min(ri + INNER, rows - 1) + 1):
                for j in range(first[rr * columns + low], first[rr * columns + high + 1]):
                    if j != special:
                        near[count] = j
                        count += 1
        for i in range(first[c], first[c + 1]):
            r = radius[i]
            best, at = _cell_term(value, node, cells, r, far, i)
            if ring < best:
                best, at = ring, ring_at
            if crowded:
                # Too many to take one by one (coincident points): each inner cell through
                # its minima, as the ring's cells (G's neighbours of i stay in: only weaker).
                for rr in range(max(ri - INNER, 0), min(ri + INNER, rows - 1) + 1):
                    gy = max(abs(rr - ri) - 1, 0) * width
                    for cc in range(low, high + 1):
                        gx = max(abs(cc - ci) - 1, 0) * width
                        gap = floor_of(math.sqrt(gx * gx + gy * gy), slack, shrink)
                        here, there = _cell_term(value, node, rr * columns + cc, r, gap, i)
                        if here < best:
                            best, at = here, there
                bound[i], partner[i] = best, at
                continue
            for t in range(adjacency_start[i], adjacency_start[i + 1]):
                mark[adjacency[t]] = True
            mark[i] = True
            xi, yi = points[i, 0], points[i, 1]
            for t in range(count):
                j = near[t]
                if mark[j]:
                    continue
                dx, dy = points[j, 0] - xi, points[j, 1] - yi
                d = floor_of(math.sqrt(dx * dx + dy * dy), slack, shrink)
                here = max(d, r, radius[j]) + pi[j]
                if here < best:
                    best, at = here, j
            for t in range(adjacency_start[i], adjacency_start[i + 1]):
                mark[adjacency[t]] = False
            mark[i] = False
            bound[i], partner[i] = best, at
    return bound, partner


@njit(cache=True, nogil=True)
def group_minima(
    group: np.ndarray, groups: int, pi: np.ndarray, star: np.ndarray, special: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per group, over its tree nodes: the least ``pi`` and the least star weight ``star``, and
    the nodes of both (``inf`` and ``-1`` for a group without tree nodes)."""
    low_pi = np.full(groups, np.inf)
    low_pi_at = np.full(groups, -1)
    low_star = np.full(groups, np.inf)
    low_star_at = np.full(groups, -1)
    for i in range(len(pi)):
        if i == special:
            continue
        g = group[i]
        if pi[i] < low_pi[g]:
            low_pi[g], low_pi_at[g] = pi[i], i
        if star[i] < low_star[g] or low_star_at[g] < 0:
            low_star[g], low_star_at[g] = star[i], i
    return low_pi, low_pi_at, low_star, low_star_at


@njit(cache=True, nogil=True)
def hub_tree(
    box: np.ndarray,
    least_radius: np.ndarray,
    low_pi: np.ndarray,
    low_pi_at: np.ndarray,
    low_star: np.ndarray,
    low_star_at: np.ndarray,
    partner: np.ndarray,
    slack: float = 0.0,
    shrink: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimum spanning tree (dense Prim) of the groups that have tree nodes, under
    ``beta_ab = max(separation_ab + low_pi_a + low_pi_b, max(low_star_a, low_star_b))``.

    ``separation_ab``, the larger of the distance between the groups' bounding boxes
    (``box[g] = (x_low, y_low, x_high, y_high)``, floored by :func:`floor_of` with ``slack``
    and ``shrink``) and their least floored ``R``, is at most
    ``max(floor(|p_i - p_j|), R_i, R_j)`` for every node ``i`` of ``a`` and ``j`` of ``b``; a star
    weight is at most every ``c'`` outside ``G`` at its node. So ``beta_ab <= c'_ij`` for every
    such pair outside ``G``. Returns the tree's group pairs and weights, and for each the two
    nodes whose penalties the weight depends on (for the subgradient).
    """
    present = np.flatnonzero(low_star_at >= 0)
    g = len(present)
    size = max(g - 1, 0)
    first = np.empty(size, dtype=np.int64)
    second = np.empty(size, dtype=np.int64)
    weight = np.empty(size)
    owner_a = np.empty(size, dtype=np.int64)
    owner_b = np.empty(size, dtype=np.int64)
    key = np.full(g, np.inf)
    parent = np.full(g, -1)
    done = np.zeros(g, dtype=np.bool_)
    current = 0
    for t in range(size):
        done[current] = True
        a = present[current]
        best, nxt = np.inf, -1
        for y in range(g):
            if done[y]:
                continue
            b = present[y]
            gx = max(box[b, 0] - box[a, 2], box[a, 0] - box[b, 2], 0.0)
            gy = max(box[b, 1] - box[a, 3], box[a, 1] - box[b, 3], 0.0)
            apart = floor_of(math.sqrt(gx * gx + gy * gy), slack, shrink)
            separation = max(apart, least_radius[a], least_radius[b])
            beta = max(separation + low_pi[a] + low_pi[b], max(low_star[a], low_star[b]))
            if beta < key[y]:
                key[y], parent[y] = beta, current
            if nxt < 0 or key[y] < best:
                best, nxt = key[y], y
        a, b = present[parent[nxt]], present[nxt]
        first[t], second[t], weight[t] = a, b, key[nxt]
        gx = max(box[b, 0] - box[a, 2], box[a, 0] - box[b, 2], 0.0)
        gy = max(box[b, 1] - box[a, 3], box[a, 1] - box[b, 3], 0.0)
        apart = floor_of(math.sqrt(gx * gx + gy * gy), slack, shrink)
        separation = max(apart, least_radius[a], least_radius[b])
        if separation + low_pi[a] + low_pi[b] >= max(low_star[a], low_star[b]):
            owner_a[t], owner_b[t] = low_pi_at[a], low_pi_at[b]
        else:
            side = a if low_star[a] >= low_star[b] else b
            owner_a[t], owner_b[t] = low_star_at[side], partner[low_star_at[side]]
        current = nxt
    return first, second, weight, owner_a, owner_b


@njit(cache=True, nogil=True)
def kruskal(
    n: int, u: np.ndarray, v: np.ndarray, w: np.ndarray, order: np.ndarray
) -> tuple[float, np.ndarray]:
    """Minimum spanning forest over edges ``(u[e], v[e], w[e])`` taken in ``order``, stopped
    once it is a tree on ``n - 1`` nodes (every node but the special one).

    Returns its weight and the chosen edges.
    """
    needed = n - 2
    root = np.arange(n)
    size = np.ones(n, dtype=np.int64)
    chosen = np.empty(needed, dtype=np.int64)
    total = 0.0
    count = 0
    for e in order:
        if count == needed:
            break
        a = u[e]
        while root[a] != a:  # path halving
            root[a] = root[root[a]]
            a = root[a]
        b = v[e]
        while root[b] != b:
            root[b] = root[root[b]]
            b = root[b]
        if a == b:
            continue
        if size[a] < size[b]:
            a, b = b, a
        root[b] = a
        size[a] += size[b]
        total += w[e]
        chosen[count] = e
        count += 1
    return total, chosen[:count]


@njit(cache=True, nogil=True)
def expand_neighbours(
    site: np.ndarray,
    block_start: np.ndarray,
    members: np.ndarray,
    near_sites: np.ndarray,
    near_distance: np.ndarray,
    m: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Each point's ``m`` nearest other points, from the nearest *distinct* sites.

    Parameters
    ----------
    site
        Each point's site (its coordinates' index among the distinct ones).
    block_start, members
        The points at site ``u``: ``members[block_start[u]:block_start[u + 1]]``.
    near_sites, near_distance
        Per site, the nearest sites (itself first, at distance 0), sorted by distance, enough
        of them to hold ``m`` other points.
    m
        Neighbours per point.

    Returns
    -------
    near, radius
        ``(k, m)`` neighbours: first the other points at the same site, then those of the
        next sites in order; and the distance to the site of the last one taken, which no
        point left out is nearer than. A query per distinct site instead of per point keeps
        many coincident points from making the k-d tree scan all of them for each.
    """
    k = len(site)
    near = np.empty((k, m), dtype=np.int64)
    radius = np.zeros(k)
    for i in range(k):
        u = site[i]
        count = 0
        for s in range(near_sites.shape[1]):
            v = near_sites[u, s]
            if v < 0:
                break
            for t in range(block_start[v], block_start[v + 1]):
                j = members[t]
                if j == i:
                    continue
                near[i, count] = j
                count += 1
                if count == m:
                    break
            if count == m:
                radius[i] = near_distance[u, s] if v != u else 0.0
                break
    return near, radius
