"""F for a re-plan from cached corner tables: only the new terminals' rows are computed.

A shortest path among the obstacles is the straight segment, when its ends see each other, or
bends only at corners of free space, entering the corner graph at a corner its first end sees
and leaving it at one its last end sees. So F splits into parts of different lifetimes:

- :class:`CornerTables`: the free space of the map and radius (built without terminals, so
  every terminal of every re-plan shares it), the corner visibility graph and all shortest
  distances and paths between corners; the same for every re-plan on that map;
- :class:`TerminalTable`: each terminal's visible corners and F among the terminals; a re-plan
  takes the old instance's rows as they are and computes only those of the new terminals (the
  robot's position, added tasks): their visible corners, their distances to every corner
  (``min`` over what they see), and from there to every other terminal.

Both are kept in a :class:`~mdpp_opt.replan.disk_cache.GeometryCache` under content-hash keys
(:func:`geometry_key`, :func:`terminal_key`). The lengths are those the dense pipeline
(:mod:`mdpp_opt.geometry.distances`) finds over the same free space: the same edges, the same
graph; ``models/replan.md``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import shapely
from scipy.sparse import coo_array
from scipy.sparse.csgraph import dijkstra

from mdpp_opt.errors import UnreachableError
from mdpp_opt.geometry import freespace as fs
from mdpp_opt.geometry.distances import DistanceMatrix
from mdpp_opt.geometry.freespace import FreeSpace, Raster
from mdpp_opt.geometry.visibility import Walls, build_visibility_graph
from mdpp_opt.instance import Instance
from mdpp_opt.replan.disk_cache import GeometryCache, content_key

_CODE = (
    "geometry/freespace.py",
    "geometry/grid.py",
    "geometry/visibility.py",
    "replan/geometry.py",
)
"""The sources whose code decides the cached values: a change to any is a new key."""

_fingerprint: list[str] = []


def code_fingerprint() -> str:
    """SHA-256 of the sources in :data:`_CODE` (so a fixed bug never serves stale geometry)."""
    if not _fingerprint:
        root = Path(__file__).resolve().parent.parent
        digest = hashlib.sha256()
        for name in _CODE:
            digest.update((root / name).read_bytes())
        _fingerprint.append(digest.hexdigest())
    return _fingerprint[0]


def cacheable(instance: Instance) -> bool:
    """Whether the free space of ``instance`` is independent of its terminals: a map or a
    boundary encloses it. (On the open plane the workspace is a box around the terminals; on a
    route graph the lengths are the graph's.)"""
    if getattr(instance, "graph", None) is not None:
        return False  # a route graph's own lengths, not free space
    return instance.grid is not None or instance.boundary is not None


def geometry_key(instance: Instance) -> str:
    """The content-hash key of the map's corner tables: the map's cells and placement, the
    obstacles, the boundary, the radius, the unknown-cell rule and the code."""
    parts: list[bytes | str] = ["corner-tables", code_fingerprint()]
    grid = instance.grid
    if grid is not None:
        state = np.ascontiguousarray(grid.state)
        placement = [
            grid.to_lattice(0.0, 0.0),
            grid.to_lattice(1.0, 0.0),
            grid.to_lattice(0.0, 1.0),
        ]
        parts += [
            state.tobytes(),
            repr(state.shape),
            repr((float(grid.resolution).hex(), [float(v).hex() for p in placement for v in p])),
        ]
    parts += [
        repr([[(float(x).hex(), float(y).hex()) for x, y in ring] for ring in instance.obstacles]),
        repr(
            None
            if instance.boundary is None
            else [(float(x).hex(), float(y).hex()) for x, y in instance.boundary]
        ),
        float(instance.robot_radius).hex(),
        repr(instance.unknown_free),
    ]
    return content_key(*parts)


def terminal_key(geometry: str, terminals: np.ndarray) -> str:
    """The key of the terminal table of ``terminals`` (in order) on the geometry ``geometry``."""
    points = np.ascontiguousarray(np.asarray(terminals, dtype=np.float64).reshape(-1, 2))
    return content_key("terminal-table", geometry, points.tobytes())


@dataclass(frozen=True, eq=False)
class CornerTables:
    """A map's free space and the shortest distances and paths between its corners.

    Attributes
    ----------
    free
        The free space, built without terminals (:func:`map_free_space`).
    corner_dist
        ``(n, n)`` shortest distances between the ``n`` corners and pinch points.
    corner_pred
        ``(n, n)`` shortest-path trees (``corner_pred[a, b]``: the node before ``b`` on the
        way from ``a``; ``-9999`` where none).
    """

    kind: ClassVar[str] = "corner-tables"

    free: FreeSpace
    corner_dist: np.ndarray
    corner_pred: np.ndarray
    _walls: list[Walls] = field(default_factory=list, init=False, repr=False)

    @property
    def nodes(self) -> np.ndarray:
        """``(n, 2)`` the corners, then the pinch points."""
        return np.concatenate([self.free.corners, self.free.pinches])

    @property
    def walls(self) -> Walls:
        """The exact segment test of the free space (built once)."""
        if not self._walls:
            self._walls.append(Walls.build(self.free))
        return self._walls[0]

    def to_arrays(self) -> dict[str, np.ndarray]:
        free = self.free
        arrays = {
            "region": np.frombuffer(shapely.to_wkb(free.region), dtype=np.uint8),
            "tester": np.frombuffer(shapely.to_wkb(free.tester), dtype=np.uint8),
            "tolerance": np.array([free.tolerance]),
            "corners": free.corners,
            "corner_prev": free.corner_prev,
            "corner_next": free.corner_next,
            "pinches": free.pinches,
            "corner_dist": self.corner_dist,
            "corner_pred": self.corner_pred,
        }
        if free.raster is not None:
            arrays["raster_blocked"] = free.raster.blocked
            arrays["raster_transform"] = free.raster.transform
            arrays["raster_cell"] = np.array([free.raster.cell])
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> CornerTables:
        tester = shapely.from_wkb(arrays["tester"].tobytes())
        shapely.prepare(tester)
        raster = None
        if "raster_blocked" in arrays:
            raster = Raster(
                arrays["raster_blocked"],
                arrays["raster_transform"],
                float(arrays["raster_cell"][0]),
            )
        free = FreeSpace(
            shapely.from_wkb(arrays["region"].tobytes()),
            float(arrays["tolerance"][0]),
            tester,
            arrays["corners"],
            arrays["corner_prev"],
            arrays["corner_next"],
            arrays["pinches"],
            raster,
        )
        return cls(free, arrays["corner_dist"], arrays["corner_pred"])


@dataclass(frozen=True, eq=False)
class BareSpace:
    """The grid map's free space without any terminal (every component, nothing protected):
    which terminals the cached corner tables must be built around (:func:`anchors_of`)."""

    kind: ClassVar[str] = "bare-space"

    tester: object

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"tester": np.frombuffer(shapely.to_wkb(self.tester), dtype=np.uint8)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> BareSpace:
        tester = shapely.from_wkb(arrays["tester"].tobytes())
        shapely.prepare(tester)
        return cls(tester)


@dataclass(frozen=True, eq=False)
class TerminalTable:
    """Terminals, the corners each sees, and F among them.

    Attributes
    ----------
    xy
        ``(k, 2)`` the terminals.
    seen_start, seen_corner, seen_length
        Compressed lists: terminal ``i`` sees corners ``seen_corner[seen_start[i]:
        seen_start[i + 1]]`` at those lengths (tangent segments only, as in the graph).
    distances
        ``(k, k)`` F (``inf`` where a pair is cut off).
    """

    kind: ClassVar[str] = "terminal-table"

    xy: np.ndarray
    seen_start: np.ndarray
    seen_corner: np.ndarray
    seen_length: np.ndarray
    distances: np.ndarray

    def seen(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = int(self.seen_start[i]), int(self.seen_start[i + 1])
        return self.seen_corner[lo:hi], self.seen_length[lo:hi]

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "xy": self.xy,
            "seen_start": self.seen_start,
            "seen_corner": self.seen_corner,
            "seen_length": self.seen_length,
            "distances": self.distances,
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> TerminalTable:
        return cls(**arrays)


def map_free_space(
    instance: Instance,
    anchors: np.ndarray | None = None,
    labels: tuple[str, ...] | None = None,
) -> FreeSpace:
    """The free space of the instance's map, obstacles and radius, without its terminals.

    As :func:`~mdpp_opt.geometry.freespace.build_free_space`, but the occupancy grid is
    extracted only for ``anchors`` (default none: every free component kept, no vertex
    protected), so the result serves every terminal of every re-plan that shares them;
    terminals are checked by the caller (:func:`covers`). Only for :func:`cacheable`
    instances.

    Parameters
    ----------
    instance
        The map, obstacles, boundary and radius.
    anchors
        ``(m, 2)`` points for the grid extraction, as its terminals: the first one's
        component is kept, and each is protected from the simplification (and joined to the
        region by its exact free neighbourhood where the grid's inflation is too cautious).
    labels
        Their names in messages.

    Raises
    ------
    InstanceError
        For an obstacle too thin for the tolerance (as the cold build).
    """
    from mdpp_opt.geometry.grid import grid_free_space

    anchor = instance.boundary[0] if instance.boundary is not None else None
    if anchor is None:
        assert instance.grid is not None
        anchor = tuple(map(float, instance.grid.corners()[0]))
    # The extent without the terminals (they lie inside the map or boundary anyway).
    bare = Instance(
        instance.name,
        anchor,
        anchor,
        (),
        instance.obstacles,
        instance.boundary,
        instance.robot_radius,
        instance.metric,
        instance.grid,
        instance.unknown_free,
    )
    extent = fs.map_extent(bare)
    tolerance = fs.RELATIVE_TOLERANCE * extent
    if instance.grid is not None:
        fs._check_cell_resolved(instance.grid, tolerance)
    radius = instance.robot_radius
    obstacles = [shapely.Polygon(ring) for ring in instance.obstacles]
    pieces = [fs._inflate(poly, radius) for poly in obstacles] if radius > 0 else obstacles
    fs._check_widths(pieces, radius, tolerance)
    blocked = shapely.unary_union(pieces)
    grid_region, raster = None, None
    grid = instance.grid
    if grid is not None:
        extracted = grid_free_space(grid, radius, instance.unknown_free, anchors, labels)
        raster = Raster(extracted.blocked, fs.raster_transform(grid), grid.resolution)
        grid_region = extracted.region
    if instance.boundary is not None:
        workspace = shapely.Polygon(instance.boundary)
        if radius > 0:
            workspace = workspace.difference(fs._thicken_ring(instance.boundary, radius))
        if grid_region is not None:
            workspace = shapely.intersection(workspace, grid_region)
    else:
        workspace = grid_region
    region = shapely.normalize(workspace.difference(blocked))
    region = fs._oriented(region, tolerance)
    tester = region.buffer(tolerance, join_style="mitre")
    shapely.prepare(tester)
    corners, prev, nxt, pinches = fs._reflex_corners(region, tolerance)
    return FreeSpace(region, tolerance, tester, corners, prev, nxt, pinches, raster)


def build_corner_tables(
    instance: Instance,
    anchors: np.ndarray | None = None,
    labels: tuple[str, ...] | None = None,
) -> CornerTables:
    """Free space (:func:`map_free_space`), corner visibility graph and all-pairs corner
    distances of ``instance``."""
    free = map_free_space(instance, anchors, labels)
    graph = build_visibility_graph(free, np.zeros((0, 2)))
    n = graph.n_corners
    if n == 0:
        return CornerTables(free, np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32))
    tail = np.concatenate([graph.rows, graph.cols])
    head = np.concatenate([graph.cols, graph.rows])
    weight = np.concatenate([graph.lengths, graph.lengths])
    # Explicit zero-length edges (corners shared by two rings) stay in the sparse format.
    adjacency = coo_array((weight, (tail, head)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(adjacency, directed=True, return_predecessors=True)
    # Node numbers fit 16 bits on any map whose corner tables fit the memory: half the file.
    return CornerTables(free, dist, pred.astype(np.int16 if n < 2**15 else np.int32))


def covers(tables: CornerTables, points: np.ndarray) -> np.ndarray:
    """Which ``points`` lie in the cached free space (grown by its tolerance)."""
    return shapely.covers(tables.free.tester, shapely.points(np.asarray(points, dtype=float)))


def sight(tables: CornerTables, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The corners each of ``points`` sees (tangent, free segments), as compressed lists."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    k = len(points)
    n = len(tables.corner_dist)
    if k == 0 or n == 0:
        return np.zeros(k + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    graph = build_visibility_graph(
        tables.free, points, between_terminals=False, among_corners=False
    )
    corner, owner, length = graph.rows, graph.cols - n, graph.lengths
    order = np.argsort(owner, kind="stable")
    start = np.searchsorted(owner[order], np.arange(k + 1)).astype(np.int64)
    return start, corner[order].astype(np.int64), length[order]


def _reach(
    tables: CornerTables, start: np.ndarray, corner: np.ndarray, length: np.ndarray
) -> np.ndarray:
    """``(k, n)`` each terminal's shortest distance to every corner (through what it sees)."""
    k = len(start) - 1
    n = len(tables.corner_dist)
    reach = np.full((k, n), np.inf)
    for i in range(k):
        lo, hi = start[i], start[i + 1]
        if hi > lo:
            reach[i] = np.min(length[lo:hi, None] + tables.corner_dist[corner[lo:hi]], axis=0)
    return reach


def _via_corners(
    reach: np.ndarray, start: np.ndarray, corner: np.ndarray, length: np.ndarray
) -> np.ndarray:
    """``(a, k)``: from each row of ``reach`` to each terminal through the corners it sees."""
    a, k = len(reach), len(start) - 1
    if len(corner) == 0 or a == 0:
        return np.full((a, k), np.inf)
    values = reach[:, corner] + length[None, :]
    counts = np.diff(start)
    nonempty = counts > 0
    out = np.full((a, k), np.inf)
    out[:, nonempty] = np.minimum.reduceat(values, start[:-1][nonempty], axis=1)
    return out


def _direct(tables: CornerTables, a: np.ndarray, b: np.ndarray, via: np.ndarray) -> np.ndarray:
    """``via`` with the straight segment wherever it is free and shorter."""
    euclid = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    out = via.copy()
    # Where the corners already give the segment's length the path is that straight line.
    test = np.flatnonzero((via > euclid * (1 + 1e-12) + 1e-300).ravel())
    if len(test):
        rows, cols = np.unravel_index(test, via.shape)
        if len(tables.corner_dist) == 0 and isinstance(tables.free.region, shapely.Polygon):
            free = np.ones(len(test), dtype=bool)  # convex free space: every pair sees each other
        else:
            free = ~tables.walls.crossed(a[rows], b[cols])
        out[rows[free], cols[free]] = euclid[rows[free], cols[free]]
    same = (a[:, None, 0] == b[None, :, 0]) & (a[:, None, 1] == b[None, :, 1])
    out[same] = 0.0
    return out


def terminal_table(
    tables: CornerTables, points: np.ndarray, previous: TerminalTable | None = None
) -> tuple[TerminalTable, int]:
    """The terminal table of ``points``, reusing the rows of ``previous`` for points it has.

    Returns
    -------
    table, computed
        The table, and how many of the points had to be computed (the new terminals).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    k = len(points)
    known: dict[tuple[float, float], int] = {}
    if previous is not None:
        for i, (x, y) in enumerate(previous.xy.tolist()):
            known.setdefault((x, y), i)
    old_of = np.array([known.get((x, y), -1) for x, y in points.tolist()], dtype=np.int64)
    fresh = np.flatnonzero(old_of < 0)
    kept = np.flatnonzero(old_of >= 0)
    f_start, f_corner, f_length = sight(tables, points[fresh])
    # Every terminal's visible corners, in the order of ``points``.
    counts = np.zeros(k, dtype=np.int64)
    pieces_corner: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * k
    pieces_length: list[np.ndarray] = [np.zeros(0)] * k
    for j, i in enumerate(fresh):
        lo, hi = f_start[j], f_start[j + 1]
        pieces_corner[i], pieces_length[i] = f_corner[lo:hi], f_length[lo:hi]
    if previous is not None:
        for i in kept:
            pieces_corner[i], pieces_length[i] = previous.seen(int(old_of[i]))
    for i in range(k):
        counts[i] = len(pieces_corner[i])
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    corner = np.concatenate(pieces_corner).astype(np.int64) if k else np.zeros(0, dtype=np.int64)
    length = np.concatenate(pieces_length) if k else np.zeros(0)
    distances = np.full((k, k), np.inf)
    if previous is not None and len(kept):
        distances[np.ix_(kept, kept)] = previous.distances[np.ix_(old_of[kept], old_of[kept])]
    if len(fresh):
        reach = _reach(tables, f_start, f_corner, f_length)
        rows = _direct(tables, points[fresh], points, _via_corners(reach, start, corner, length))
        distances[fresh, :] = rows
        distances[:, fresh] = np.minimum(distances[:, fresh], rows.T)
        distances[fresh, :] = distances[:, fresh].T
    table = TerminalTable(points, start, corner, length, distances)
    return table, len(fresh)


@dataclass(frozen=True, eq=False)
class CornerDistances(DistanceMatrix):
    """F of a re-plan, its paths expanded through the cached corner tables.

    The dense :class:`~mdpp_opt.geometry.distances.DistanceMatrix`, but for the path of a
    leg: the best pair of a corner its first end sees and one its last end sees, and the
    corner path between them.
    """

    tables: CornerTables | None = None
    table: TerminalTable | None = None

    def path(self, i: int, j: int) -> np.ndarray:
        a, b = self.terminals[i], self.terminals[j]
        if a[0] == b[0] and a[1] == b[1]:
            return np.array([a])
        length = float(self.distances[i, j])
        if not np.isfinite(length):
            raise UnreachableError(f"{self.labels[j]} cannot be reached from {self.labels[i]}")
        if length <= float(np.hypot(*(b - a))) * (1 + 1e-9):
            return np.array([a, b])
        assert self.tables is not None and self.table is not None
        ci, li = self.table.seen(i)
        cj, lj = self.table.seen(j)
        total = li[:, None] + self.tables.corner_dist[np.ix_(ci, cj)] + lj[None, :]
        first, last = np.unravel_index(int(np.argmin(total)), total.shape)
        source, node = int(ci[first]), int(cj[last])
        tree = self.tables.corner_pred[source]
        chain = [node]
        while node != source:
            node = int(tree[node])
            if node < 0:
                raise UnreachableError(f"{self.labels[j]} cannot be reached from {self.labels[i]}")
            chain.append(node)
        chain.reverse()
        return np.concatenate([[a], self.tables.nodes[chain], [b]])


def corner_distances(
    tables: CornerTables, table: TerminalTable, labels: tuple[str, ...]
) -> CornerDistances:
    """The distance matrix of ``table``'s terminals, F made exactly symmetric."""
    distances = np.minimum(table.distances, table.distances.T)
    k = len(table.xy)
    return CornerDistances(
        labels,
        np.array(table.xy, dtype=float),
        distances,
        tables.nodes,
        np.arange(k),
        None,
        0,
        None,
        tables=tables,
        table=table,
    )


def cached_distances(
    old: Instance,
    new: Instance,
    cache: GeometryCache,
    labels: tuple[str, ...],
    timings: dict[str, float],
) -> CornerDistances | None:
    """F of ``new`` from the cache: the corner tables of the map, the old instance's terminal
    table, and only the new terminals' rows computed; ``None`` when a terminal of ``new`` lies
    outside the cached free space (the caller builds F the ordinary way, which names it).

    On a grid map the corner tables are built around anchors (:func:`anchors_of`): the end
    (its component is the one every terminal must share) and the few terminals that only
    the exact neighbourhood of their cell joins to free space. Both are part of the key.

    ``timings`` receives ``graph`` (corner tables, found or built) and ``distances`` (the
    terminal rows), and ``new_terminals``, how many rows were computed.
    """
    started = time.perf_counter()
    points = np.asarray(new.terminals, dtype=float)
    key = geometry_key(new)
    anchors, anchor_labels = None, None
    if new.grid is not None:
        bare = cache.get(content_key("bare", key), lambda: BareSpace(map_free_space(new).tester))
        outside = np.flatnonzero(~shapely.covers(bare.tester, shapely.points(points)))
        end = len(points) - 1 if not new.fleet else new.route_nodes()[1][0]
        chosen = [end, *(int(i) for i in outside if i != end)]
        anchors = points[chosen]
        anchor_labels = tuple(labels[i] for i in chosen)
        key = content_key(key, np.ascontiguousarray(anchors).tobytes())
    tables = cache.get(key, lambda: build_corner_tables(new, anchors, anchor_labels))
    graph_done = time.perf_counter()
    if not covers(tables, points).all():
        return None
    old_points = np.asarray(old.terminals, dtype=float)
    previous = cache.get(
        terminal_key(key, old_points), lambda: terminal_table(tables, old_points)[0]
    )
    computed = [0]

    def build_new() -> TerminalTable:
        table, computed[0] = terminal_table(tables, points, previous)
        return table

    table = cache.get(terminal_key(key, points), build_new)
    timings["graph"] = graph_done - started
    timings["distances"] = time.perf_counter() - graph_done
    timings["new_terminals"] = float(computed[0])
    return corner_distances(tables, table, labels)
