"""A first route without a dense matrix: greedy matching on the candidate arcs.

The greedy edge heuristic (shortest arcs first, each taken unless it gives a node a third arc
or closes a cycle) over the candidate lists only, so ``O(k m log(k m))`` for ``k`` nodes and
``m`` candidates each; it is the start that lets Lin-Kernighan style searches end shortest
(Johnson and McGeoch's experiments), typically 15-20% above the optimum on random points.
The arc ``end -> start`` of an open route is taken first, so the cycle holds it. Candidate
arcs leave some paths unjoined: they are chained nearest end first (straight-line distance,
a k-d tree over their ends), and the polish repairs those few joins.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from mdpp_opt.ordering.result import Route


@njit(cache=True, nogil=True)
def _root(parent, v):
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@njit(cache=True, nogil=True)
def greedy_links(k, rows, cols, order, fixed_a, fixed_b, links):
    """Take arcs ``(rows[e], cols[e])`` in ``order`` greedily into ``links`` (``(k, 2)``, the
    up to two neighbours of each node, ``-1`` for none), the arc ``fixed_a - fixed_b`` first
    (``-1``: none)."""
    parent = np.arange(k)
    degree = np.zeros(k, dtype=np.int64)
    if fixed_a >= 0:
        parent[fixed_b] = fixed_a
        links[fixed_a, 0] = fixed_b
        links[fixed_b, 0] = fixed_a
        degree[fixed_a] = 1
        degree[fixed_b] = 1
    for e in order:
        a, b = rows[e], cols[e]
        if a == b or degree[a] >= 2 or degree[b] >= 2:
            continue
        ra, rb = _root(parent, a), _root(parent, b)
        if ra == rb:
            continue
        parent[ra] = rb
        links[a, degree[a]] = b
        links[b, degree[b]] = a
        degree[a] += 1
        degree[b] += 1


@njit(cache=True, nogil=True)
def _walk(links, first, seen, out):
    """Write the path from end node ``first`` into ``out``; return its length in nodes."""
    count, previous, node = 0, -1, first
    while node >= 0:
        seen[node] = True
        out[count] = node
        count += 1
        a, b = links[node, 0], links[node, 1]
        following = a if a != previous else b
        if following >= 0 and seen[following]:
            following = -1
        previous, node = node, following
    return count


def greedy_route(problem: object) -> Route:
    """The greedy route of a single-route problem with candidate lists and coordinates.

    Parameters
    ----------
    problem
        A :class:`~mdpp_opt.ordering.sparse.sparse_problem.SparseProblem` (``candidates``,
        ``points``, ``cost``, ``start``, ``end``).
    """
    near = np.asarray(problem.candidates)
    k = len(near)
    start, end = problem.start, problem.end
    rows = np.repeat(np.arange(k, dtype=np.int64), near.shape[1])
    cols = near.ravel().astype(np.int64)
    keep = cols >= 0
    rows, cols = rows[keep], cols[keep]
    lengths = problem.cost[rows, cols]
    order = np.argsort(lengths, kind="stable").astype(np.int64)
    links = np.full((k, 2), -1, dtype=np.int64)
    greedy_links(k, rows, cols, order, end, start, links)
    paths = _paths(links)
    cycle = _chain(paths, np.asarray(problem.points), start)
    return _as_route(cycle, start, end)


def _paths(links: np.ndarray) -> list[np.ndarray]:
    """The paths the links make (every node on exactly one), each from one of its ends."""
    k = len(links)
    seen = np.zeros(k, dtype=np.bool_)
    buffer = np.empty(k, dtype=np.int64)
    ends = np.flatnonzero((links < 0).any(axis=1))
    paths = []
    for first in ends:
        if not seen[first]:
            count = _walk(links, int(first), seen, buffer)
            paths.append(buffer[:count].copy())
    return paths


def _chain(paths: list[np.ndarray], points: np.ndarray, start: int) -> np.ndarray:
    """Join the paths into one cycle: from the path holding ``start``, always on to the
    nearest free end of a path not yet taken (straight-line distance)."""
    if len(paths) == 1:
        return paths[0]
    heads = np.array([p[0] for p in paths])
    tails = np.array([p[-1] for p in paths])
    count = len(paths)
    ends = np.concatenate([heads, tails])
    owner = np.concatenate([np.arange(count), np.arange(count)])
    taken = np.zeros(count, dtype=bool)
    first = next(i for i, p in enumerate(paths) if start in p)
    order = [paths[first]]
    taken[first] = True
    tail = paths[first][-1]
    alive = np.flatnonzero(~taken[owner])
    tree = cKDTree(points[ends[alive]])
    for _ in range(count - 1):
        if len(alive) > 64 and taken[owner[alive]].mean() > 0.5:
            alive = alive[~taken[owner[alive]]]  # most ends taken: a smaller tree
            tree = cKDTree(points[ends[alive]])
        probe = 8
        while True:
            _, hits = tree.query(points[tail], k=min(probe, len(alive)))
            hits = np.atleast_1d(hits)
            free = [h for h in hits if h < len(alive) and not taken[owner[alive[h]]]]
            if free or probe >= len(alive):
                break
            probe *= 4
        slot = alive[free[0]]
        path = paths[owner[slot]]
        taken[owner[slot]] = True
        if slot >= count:  # entered at its tail: walk it backwards
            path = path[::-1]
        order.append(path)
        tail = path[-1]
    return np.concatenate(order)


def _as_route(cycle: np.ndarray, start: int, end: int) -> Route:
    """The cycle from ``start`` to ``end`` (they are neighbours on it)."""
    cycle = cycle.tolist()
    i = cycle.index(start)
    ordered = cycle[i:] + cycle[:i]
    if ordered[1] == end:
        ordered = [ordered[0], *ordered[:0:-1]]
    if ordered[-1] != end:
        raise AssertionError("the greedy route lost the arc end -> start")
    return tuple(int(v) for v in ordered)
