"""Candidate lists for the route polish: the nearest nodes and the alpha-nearest ones.

A local search only joins a node to its candidates, so an arc of the optimal route that is in
no list can never be made. The few nearest nodes by cost miss the long arcs between clusters
(TSPLIB pr144, d198); Helsgaun's alpha-nearness (LKH) measures instead how much longer the
minimum spanning tree gets when it is forced to hold the arc, and ranks those arcs well. See
``models/routing.md`` ("Polishing the route").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

NEAREST = 8
"""Nearest nodes (by cost) in every list."""

ALPHA_NEAREST = 5
"""Alpha-nearest nodes added to every list."""

ALPHA_MAX_NODES = 2000
"""Above this many nodes the lists hold the nearest nodes only (alpha-nearness keeps an
``n x n`` array while it is computed)."""

_BLOCK = 512


def nearest(matrix: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` nearest other nodes of every node, nearest first, as ``(n, count)``."""
    n = len(matrix)
    count = min(count, n - 1)
    near = np.empty((n, count), dtype=np.intp)
    for lo in range(0, n, _BLOCK):  # in blocks: no second n x n array
        rows = matrix[lo : lo + _BLOCK].copy()
        rows[np.arange(len(rows)), np.arange(lo, lo + len(rows))] = np.inf
        part = np.argpartition(rows, count - 1, axis=1)[:, :count]
        order = np.argsort(np.take_along_axis(rows, part, axis=1), axis=1)
        near[lo : lo + _BLOCK] = np.take_along_axis(part, order, axis=1)
    return near


def alpha_values(matrix: np.ndarray) -> np.ndarray:
    """``alpha[i, j]``: how much the minimum spanning tree grows when it must hold ``i - j``.

    Parameters
    ----------
    matrix
        Symmetric ``(n, n)`` costs.

    Returns
    -------
    numpy.ndarray
        ``alpha = c - beta``, where ``beta[i, j]`` is the longest arc on the tree path from
        ``i`` to ``j``: adding ``i - j`` to the tree and dropping that arc gives the cheapest
        spanning tree with ``i - j``. Zero on the tree's own arcs, ``inf`` on the diagonal.

    Notes
    -----
    ``beta`` is filled in breadth-first order from the root: when ``v`` (parent ``p``) comes,
    every node ``u`` already seen lies outside ``v``'s subtree, so its path to ``v`` runs
    through ``p`` and ``beta[u, v] = max(beta[u, p], c[v, p])``. ``O(n^2)`` time and memory.
    """
    n = len(matrix)
    # A constant shift leaves the tree unchanged (every spanning tree has n - 1 arcs) and keeps
    # zero-cost arcs, which scipy would read as missing, in the graph.
    shifted = matrix - float(matrix.min()) + 1.0
    np.fill_diagonal(shifted, 0.0)
    tree = minimum_spanning_tree(shifted)
    order, parent = breadth_first_order(tree, 0, directed=False, return_predecessors=True)
    beta = np.zeros((n, n))
    for index in range(1, n):
        v = order[index]
        p = parent[v]
        seen = order[:index]
        column = np.maximum(beta[seen, p], matrix[v, p])
        beta[seen, v] = column
        beta[v, seen] = column
    alpha = matrix - beta
    np.fill_diagonal(alpha, np.inf)
    return alpha


def candidate_lists(matrix: np.ndarray) -> list[list[int]]:
    """Every node's candidates, nearest first by cost: :data:`NEAREST` nearest plus
    :data:`ALPHA_NEAREST` alpha-nearest (up to :data:`ALPHA_MAX_NODES` nodes)."""
    n = len(matrix)
    near = nearest(matrix, NEAREST).tolist()
    if n > ALPHA_MAX_NODES or n <= NEAREST + 1:
        return near
    alpha = alpha_values(matrix)
    # Ties in alpha (every tree arc has 0) go to the shorter arc.
    alpha += 1e-9 * (matrix / max(float(matrix.max()), 1e-300))
    count = min(ALPHA_NEAREST, n - 1)
    best = np.argpartition(alpha, count - 1, axis=1)[:, :count].tolist()
    lists = []
    for i in range(n):
        members = set(near[i]).union(best[i])
        members.discard(i)
        row = matrix[i]
        lists.append(sorted(members, key=row.__getitem__))
    return lists
