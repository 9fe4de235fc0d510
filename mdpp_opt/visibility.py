"""Reduced visibility graph over free-space corners and terminals (the paper's matrix E).

Nodes are the reflex corners of free space (convex corners of the merged obstacles, reflex
corners of the boundary), followed by the terminals. Two nodes are joined when the segment
between them is free (it stays in the closed free region, up to the tolerance) and, at every
corner end, tangent to the obstacle there: both ring neighbours of the corner lie on one closed
side of the segment's line. Only such segments can be part of a shortest path, so the others
are never tested.

Candidate pairs are produced and tested in blocks of rows, so memory grows with the number of
edges, not with the square of the number of corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from mdpp_opt.freespace import FreeSpace

TANGENT_TOLERANCE = 1e-9
"""Sine of the angle below which a ring neighbour counts as lying on the segment's line."""

BLOCK_PAIRS = 400_000
"""Candidate pairs generated and tested at once (bounds the working memory)."""


@dataclass(frozen=True, eq=False)
class VisibilityGraph:
    """Edges of the reduced visibility graph.

    Attributes
    ----------
    nodes
        ``(N, 2)`` coordinates: the corners first, then the terminals.
    n_corners
        How many of ``nodes`` are corners.
    rows, cols, lengths
        One entry per undirected edge ``rows[e] < cols[e]`` with its Euclidean length.
    """

    nodes: np.ndarray
    n_corners: int
    rows: np.ndarray
    cols: np.ndarray
    lengths: np.ndarray

    @property
    def terminal_nodes(self) -> np.ndarray:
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
    nodes = np.concatenate([corners, np.asarray(terminals, dtype=float).reshape(-1, 2)])
    total = len(nodes)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    # Row i is paired with every node j > i; corners come first, so a pair (i, j) has a corner
    # at i iff i < n and at j iff j < n.
    block_rows = max(1, BLOCK_PAIRS // max(total, 1))
    for first in range(0, total, block_rows):
        last = min(total, first + block_rows)
        i, j = np.triu_indices(last - first, k=1, m=total - first)
        i += first
        j += first
        keep = np.ones(len(i), dtype=bool)
        at_i = i < n
        keep[at_i] &= _tangent(corners, free.corner_prev, free.corner_next, i[at_i], nodes[j[at_i]])
        at_j = keep & (j < n)
        keep[at_j] &= _tangent(corners, free.corner_prev, free.corner_next, j[at_j], nodes[i[at_j]])
        i, j = i[keep], j[keep]
        visible = segments_free(free, nodes[i], nodes[j])
        rows.append(i[visible])
        cols.append(j[visible])
    r = np.concatenate(rows) if rows else np.empty(0, dtype=np.intp)
    c = np.concatenate(cols) if cols else np.empty(0, dtype=np.intp)
    lengths = np.hypot(*(nodes[r] - nodes[c]).T)
    return VisibilityGraph(nodes, n, r, c, lengths)


def segments_free(free: FreeSpace, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment ``a[e]``–``b[e]`` stays in free space (bulk, vectorised).

    Zero-length segments are free: both ends were checked to lie in free space.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    result = np.ones(len(a), dtype=bool)
    proper = np.any(a != b, axis=1)
    if proper.any():
        lines = shapely.linestrings(np.stack([a[proper], b[proper]], axis=1))
        result[proper] = shapely.covers(free.tester, lines)
    return result


def _tangent(
    corners: np.ndarray,
    prev: np.ndarray,
    nxt: np.ndarray,
    at: np.ndarray,
    towards: np.ndarray,
) -> np.ndarray:
    """Whether the line from corner ``at`` to ``towards`` has both ring neighbours on one side."""
    origin = corners[at]
    d = towards - origin
    u, w = prev[at] - origin, nxt[at] - origin
    norm_d = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        side_u = (d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0]) / (norm_d * np.hypot(u[:, 0], u[:, 1]))
        side_w = (d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]) / (norm_d * np.hypot(w[:, 0], w[:, 1]))
    # towards == origin (a terminal on a corner) gives nan: keep it, zero-length pairs are free.
    split = ((side_u > TANGENT_TOLERANCE) & (side_w < -TANGENT_TOLERANCE)) | (
        (side_u < -TANGENT_TOLERANCE) & (side_w > TANGENT_TOLERANCE)
    )
    return ~split


def brute_force_visibility(free: FreeSpace, points: np.ndarray) -> np.ndarray:
    """Reference matrix E over ``points``: Euclidean length where the segment is free, else inf.

    Tests every pair with shapely, without the tangency filter; for tests and small maps only
    (it is ``O(n^2)`` in time and memory).
    """
    pts = np.asarray(points, dtype=float)
    i, j = np.triu_indices(len(pts), k=1)
    visible = segments_free(free, pts[i], pts[j])
    matrix = np.full((len(pts), len(pts)), np.inf)
    np.fill_diagonal(matrix, 0.0)
    length = np.hypot(*(pts[i] - pts[j]).T)
    matrix[i[visible], j[visible]] = length[visible]
    matrix[j[visible], i[visible]] = length[visible]
    return matrix
