"""The brute-force reference for the visibility rule: every pair tested by shapely.

:mod:`mdpp_opt.geometry.visibility` decides which segments are free with its own filters and
wall grid; this module decides the same rule with ``shapely.covers`` on the prepared, grown
free region, pair by pair in bulk and without any filter. The two share nothing beyond the
free-space model, so the tests compare them, and ``mdpp matrix --all-nodes`` builds the paper's
all-vertex matrix E here. For tests and small maps only: it is ``O(n^2)`` in time and memory.
"""

from __future__ import annotations

import numpy as np
import shapely

from mdpp_opt.geometry.freespace import FreeSpace


def segments_free(free: FreeSpace, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment ``a[e]`` to ``b[e]`` stays in free space (bulk, vectorised).

    This is the exact rule up to the tolerance: the segment may touch obstacles and run along
    their edges, but no point of it may lie farther than the tolerance inside one. Zero-length
    segments are free: both ends were checked to lie in free space.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    result = np.ones(len(a), dtype=bool)
    proper = np.any(a != b, axis=1)
    if proper.any():
        lines = shapely.linestrings(np.stack([a[proper], b[proper]], axis=1))
        result[proper] = shapely.covers(free.tester, lines)
    return result


def brute_force_visibility(free: FreeSpace, points: np.ndarray) -> np.ndarray:
    """Reference matrix E over ``points``: Euclidean length where the segment is free, else inf.

    Tests every pair with :func:`segments_free`, without the tangency filter.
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
