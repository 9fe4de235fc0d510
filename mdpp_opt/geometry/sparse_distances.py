"""Geodesic distances between many terminals without a dense F (``models/sparse_distances.md``).

For a long task list F would be ``k x k`` (0.8 GB at 10,000 tasks, 80 GB at 100,000). Instead
each terminal keeps the corners it sees and its distances to them, and the corners keep the
shortest distances among themselves (``n x n`` for ``n`` corners, a few hundred on a floor
plan). A shortest path between two terminals is either the straight segment, when they see
each other, or runs through corners, the last of which the second terminal sees; so every
length is exact and any pair's is found on demand (:mod:`mdpp_opt.geometry.geodesic_kernel`).
The pairs the search looks at most, each terminal's nearest by geodesic length, are computed
once and kept (:attr:`SparseDistances.candidates`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import coo_array
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from mdpp_opt.errors import SolverError, UnreachableError
from mdpp_opt.geometry import geodesic_kernel as kernel
from mdpp_opt.geometry.distances import check_reachable
from mdpp_opt.geometry.freespace import FreeSpace, free_space_of
from mdpp_opt.geometry.visibility import Walls, build_visibility_graph
from mdpp_opt.instance import Instance

NEIGHBOURS = 10
"""Each terminal's nearest terminals by geodesic length whose lengths are kept (the polish's
candidate lists)."""

REACH_BUDGET = 2**30
"""Bytes the terminal-to-corner table may take (``8 k n``); above it every pair is decided
through both terminals' visible corners instead, slower but in ``O(k)`` memory."""

CORNER_BUDGET = 2 * 2**30
"""Bytes the corner-to-corner distances and paths may take (``12 n^2``); more is refused."""

_ROUNDING = {"euclidean": 0, "EUC_2D": 1, "CEIL_2D": 2}

CLEAR_MARGIN = 1e-9
"""Relative shrink of each terminal's clear radius, against rounding in the distance."""


@dataclass(frozen=True, eq=False)
class SparseDistances:
    """Terminal-to-terminal geodesics, computed on demand, and the paths behind them.

    The sparse counterpart of :class:`~mdpp_opt.geometry.distances.DistanceMatrix`: the same
    ``labels``, ``terminals``, ``size`` and :meth:`path`, with :attr:`cost` in place of the
    dense ``distances``.

    Attributes
    ----------
    labels
        Row names of F, as in the dense matrix.
    geodesics
        The arrays (:class:`~mdpp_opt.geometry.geodesic_kernel.Geodesics`).
    buffer
        The same, packed for the compiled code (:func:`~mdpp_opt.geometry.geodesic_kernel.pack`),
        without a cache: shared by every thread, never written.
    corners
        ``(n, 2)`` corner (and pinch point) coordinates.
    corner_predecessors
        ``(n, n)`` shortest-path trees between corners (``-9999`` where none).
    edges
        Edges of the visibility graph among corners and from terminals to corners.
    """

    labels: tuple[str, ...]
    geodesics: kernel.Geodesics
    buffer: np.ndarray
    corners: np.ndarray
    corner_predecessors: np.ndarray
    edges: int = 0
    _chains: dict[int, list[int]] = field(default_factory=dict, init=False, repr=False)
    _runs: list[np.ndarray] = field(default_factory=list, init=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    @property
    def size(self) -> int:
        return len(self.geodesics.xy)

    @property
    def terminals(self) -> np.ndarray:
        return self.geodesics.xy

    @property
    def cost(self) -> GeodesicCost:
        """F as a read-only, matrix-like view: ``cost[i, j]`` and ``cost[rows, cols]``."""
        return GeodesicCost(self.buffer)

    @property
    def candidates(self) -> np.ndarray:
        """``(k, m)`` each terminal's nearest terminals by geodesic length, nearest first."""
        return self.geodesics.near

    @property
    def metric(self) -> str:
        """How the lengths are rounded: ``"euclidean"`` (not at all), ``"EUC_2D"``,
        ``"CEIL_2D"`` (:func:`~mdpp_opt.ordering.metric.metric_cost`)."""
        rounding = int(self.geodesics.rounding)
        return next(name for name, code in _ROUNDING.items() if code == rounding)

    def polish_buffer(self, slots: int) -> np.ndarray:
        """A buffer of these geodesics with a cache of ``slots`` of its own, for one polish run
        (one thread). The first call with the slots reserved by packing gets that reserved
        run, which shares every array with :attr:`buffer`; any other call a copy."""
        with self._lock:
            if not self._runs:
                run = kernel.reserved_run(self.buffer)
                self._runs.append(run if run is not None else np.zeros(0))
                if run is not None and int(run[kernel.SLOTS]) == slots:
                    return run
        return kernel.with_cache(self.buffer, slots)

    def path(self, i: int, j: int) -> np.ndarray:
        """The shortest polyline from terminal ``i`` to terminal ``j``, as ``(m, 2)`` points."""
        a, b = self.terminals[i], self.terminals[j]
        first, last = kernel.leg_corners(self.buffer, int(i), int(j))
        if first == -2:
            return np.array([a])
        if first == -1:
            return np.array([a, b])
        if first < 0:
            raise UnreachableError(f"{self.labels[j]} cannot be reached from {self.labels[i]}")
        tree = self._chains.get(first)
        if tree is None:
            tree = self._chains[first] = self.corner_predecessors[first].tolist()
        node, chain = int(last), [int(last)]
        while node != first:
            node = tree[node]
            chain.append(node)
        chain.reverse()
        return np.concatenate([[a], self.corners[chain], [b]])


class GeodesicCost:
    """The geodesics of :class:`SparseDistances` read like a ``(k, k)`` matrix.

    ``cost[i, j]`` is one length, ``cost[rows, cols]`` (integer arrays of one shape) as many;
    each is computed on demand, or looked up when the pair is a candidate.
    """

    ndim = 2
    dtype = np.dtype(np.float64)

    def __init__(self, buffer: np.ndarray) -> None:
        self.buffer = buffer
        k = int(buffer[kernel.K])
        self.shape = (k, k)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key: tuple[object, object]) -> float | np.ndarray:
        rows, cols = key
        if np.isscalar(rows) and np.isscalar(cols):
            return float(kernel.arc(self.buffer, int(rows), int(cols)))
        rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        out = np.empty(rows.shape)
        kernel.arcs(
            self.buffer,
            np.ascontiguousarray(rows.ravel(), dtype=np.int64),
            np.ascontiguousarray(cols.ravel(), dtype=np.int64),
            out.reshape(-1),
        )
        return out

    def route_length(self, route: np.ndarray) -> float:
        """The length of a node sequence."""
        return float(kernel.route_length(self.buffer, np.asarray(route, dtype=np.int64)))


def sparse_distances(
    instance: Instance,
    free: FreeSpace | None = None,
    timings: dict[str, float] | None = None,
) -> SparseDistances:
    """The sparse F of ``instance``: free space, corner visibility, corner distances, candidates.

    As :func:`~mdpp_opt.geometry.distances.distance_matrix`, with the same checks.

    Raises
    ------
    UnreachableError
        Naming the first terminal that cannot be reached from the start.
    SolverError
        When even the sparse structure would not fit (the figure of memory in the message).
    """
    started = time.perf_counter()
    free = free if free is not None else free_space_of(instance)
    free_done = time.perf_counter()
    terminals = np.asarray(instance.terminals, dtype=float)
    labels = tuple(instance.terminal_label(i) for i in range(len(terminals)))
    distances = sparse_terminal_distances(
        free,
        terminals,
        labels,
        timings,
        metric=instance.metric,
        check=lambda from_first: check_reachable(instance, from_first, labels),
    )
    if timings is not None:
        timings["graph"] += free_done - started
    return distances


def sparse_terminal_distances(
    free: FreeSpace,
    terminals: np.ndarray,
    labels: tuple[str, ...] | None = None,
    timings: dict[str, float] | None = None,
    neighbours: int = NEIGHBOURS,
    metric: str = "euclidean",
    check: Callable[[np.ndarray], None] | None = None,
) -> SparseDistances:
    """The sparse F over ``terminals`` in ``free`` (reachability checked only by ``check``).

    Parameters
    ----------
    free
        The free space the terminals lie in.
    terminals
        ``(k, 2)`` points, in the order of F's rows.
    labels
        Row names; ``"terminal i"`` when not given.
    timings
        If given, receives ``"graph"`` (visibility from terminals and among corners) and
        ``"distances"`` (corner distances, the candidates) seconds.
    neighbours
        Candidates kept per terminal.
    metric
        How lengths are rounded (:func:`mdpp_opt.ordering.metric.metric_cost`): the costs of
        a TSPLIB file are rounded per arc.
    check
        Called with the geodesics from terminal 0 to every terminal before the candidates are
        searched, to refuse unreachable terminals (raising) before that search: it would
        measure an unreachable terminal against every other one.
    """
    started = time.perf_counter()
    terminals = np.asarray(terminals, dtype=float).reshape(-1, 2)
    k = len(terminals)
    labels = labels if labels is not None else tuple(f"terminal {i}" for i in range(k))
    n = len(free.corners) + len(free.pinches)
    _check_corner_memory(n)
    convex = n == 0 and isinstance(free.region, shapely.Polygon)
    if convex:
        corners = np.zeros((0, 2))
        rows = cols = np.zeros(0, dtype=np.intp)
        lengths = np.zeros(0)
    else:
        graph = build_visibility_graph(free, terminals, between_terminals=False)
        corners, rows, cols, lengths = graph.nodes[:n], graph.rows, graph.cols, graph.lengths
    graph_done = time.perf_counter()
    inner = cols < n
    corner_dist, corner_pred = _corner_distances(n, rows[inner], cols[inner], lengths[inner])
    seen = ~inner  # a corner (the row) and a terminal (the column)
    owner = cols[seen] - n
    order = np.argsort(owner, kind="stable")
    seen_start = np.searchsorted(owner[order], np.arange(k + 1))
    seen_corner, seen_length = rows[seen][order], lengths[seen][order]
    walls = Walls.build(free)
    m = max(min(neighbours, k - 1), 0)
    base = kernel.Geodesics(
        xy=terminals,
        clear=_clear_radii(free, terminals),
        seen_start=seen_start,
        seen_corner=seen_corner,
        seen_length=seen_length,
        # Placeholders, filled in the packed buffer itself (one copy of each, not two).
        reach=np.broadcast_to(np.inf, (k, n) if 8 * k * n <= REACH_BUDGET else (0, n)),
        corner_dist=corner_dist,
        walls=np.column_stack([walls.ax, walls.ay, walls.bx, walls.by]),
        grid=np.array([walls.x0, walls.y0, walls.cell]),
        grid_size=np.array([walls.nx, walls.ny]),
        cell_start=walls.start,
        members=walls.members,
        near=np.broadcast_to(-1.0, (k, m)),
        near_length=np.broadcast_to(0.0, (k, m)),
        convex=convex,
        rounding=_ROUNDING[metric],
    )
    # One polish run (sparse routing's) gets its cache beside these arrays, not a copy.
    buffer = kernel.pack(base, run_slots=kernel.cache_slots(k))
    geodesics = kernel.large_views(base, buffer, writeable=True)
    del base, corner_dist  # the buffer holds the corner distances from here on
    if geodesics.reach.shape[0]:
        kernel.reach_table(
            seen_start.astype(np.int64),
            seen_corner.astype(np.int64),
            seen_length.astype(np.float64),
            geodesics.corner_dist,
            geodesics.reach,
        )
    if check is not None:  # before the candidates: an unreachable terminal would be measured
        check(GeodesicCost(buffer)[np.zeros(k, dtype=np.int64), np.arange(k)])
    near, near_length = nearest_by_geodesic(buffer, neighbours)
    # Written only now: while the candidates are searched, no lookup may find a half list.
    buffer[int(buffer[kernel.NEAR]) :][: near.size] = near.ravel()
    geodesics.near_length[...] = near_length
    geodesics = geodesics._replace(near=near)
    for array in (geodesics.reach, geodesics.corner_dist, geodesics.near_length):
        array.flags.writeable = False
    if timings is not None:
        timings["graph"] = graph_done - started
        timings["distances"] = time.perf_counter() - graph_done
    return SparseDistances(labels, geodesics, buffer, corners, corner_pred, len(rows))


def nearest_by_geodesic(
    geodesics: kernel.Geodesics | np.ndarray, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each terminal's ``count`` nearest other terminals by geodesic length, and the lengths.

    ``geodesics``: the arrays, or already packed (:func:`~mdpp_opt.geometry.geodesic_kernel.pack`).

    Exact: the nearest by straight-line distance come first (a geodesic is never shorter than
    the segment), and where a geodesic among them is longer than the farthest of them (a wall
    in between), every terminal within that distance is measured too.

    Returns
    -------
    near, lengths
        ``(k, m)`` arrays, nearest first, ``m = min(count, k - 1)``.
    """
    if isinstance(geodesics, kernel.Geodesics):
        xy, buffer = geodesics.xy, kernel.pack(geodesics)
    else:
        buffer = geodesics
        k = int(buffer[kernel.K])
        xy = buffer[int(buffer[kernel.XY]) :][: 2 * k].reshape(k, 2)
    k = len(xy)
    m = min(count, k - 1)
    if m <= 0:
        return np.full((k, 0), -1), np.zeros((k, 0))
    tree = cKDTree(xy)
    probe = min(k, 2 * m + 1)
    euclid, found = tree.query(xy, k=probe)
    found = found.reshape(k, probe)
    euclid = euclid.reshape(k, probe)
    near = np.empty((k, m), dtype=np.int64)
    lengths = np.empty((k, m))
    rows = np.repeat(np.arange(k), probe).reshape(k, probe)
    measured = GeodesicCost(buffer)[rows, found]
    measured[found == rows] = np.inf  # not its own neighbour (coincident points may come first)
    pick = np.argsort(measured, axis=1, kind="stable")[:, :m]
    near[:] = np.take_along_axis(found, pick, axis=1)
    lengths[:] = np.take_along_axis(measured, pick, axis=1)
    # Where the m-th geodesic exceeds the farthest straight-line distance probed, a terminal
    # farther away may still be nearer along free space: measure all within that distance.
    recheck = np.flatnonzero((lengths[:, -1] > euclid[:, -1]) & (probe < k))
    for i in recheck:
        ball = np.asarray(tree.query_ball_point(xy[i], lengths[i, -1]), dtype=np.int64)
        ball = ball[ball != i]
        values = GeodesicCost(buffer)[np.full(len(ball), i), ball]
        best = np.argsort(values, kind="stable")[:m]
        near[i], lengths[i] = ball[best], values[best]
    return near, lengths


def _corner_distances(
    n: int, rows: np.ndarray, cols: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All-pairs shortest distances and paths over the corner graph (undirected)."""
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32)
    # Explicit zero-length edges (corners shared by two rings) stay in the sparse format.
    tail, head = np.concatenate([rows, cols]), np.concatenate([cols, rows])
    adjacency = coo_array((np.concatenate([lengths, lengths]), (tail, head)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(adjacency, directed=True, return_predecessors=True)
    return dist, pred


def _check_corner_memory(n: int) -> None:
    need = 12 * n * n
    if need > CORNER_BUDGET:
        raise SolverError(
            f"free space has {n:,} corners: their shortest distances and paths would take"
            f" {need / 2**30:.1f} GiB (at most {CORNER_BUDGET / 2**30:.0f} GiB); simplify the"
            " map or raise the robot radius"
        )


def _clear_radii(free: FreeSpace, terminals: np.ndarray) -> np.ndarray:
    """Each terminal's distance to the nearest wall, a little shrunk: a segment shorter than
    that from the terminal cannot meet a wall."""
    boundary = shapely.boundary(free.tester)
    distance = shapely.distance(shapely.points(terminals), boundary)
    return np.maximum(0.0, distance * (1 - CLEAR_MARGIN) - free.tolerance)
