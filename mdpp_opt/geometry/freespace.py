"""Free configuration space: obstacles merged and inflated, boundary shrunk, terminals checked.

The robot is a disk of radius ``r``. Its configuration-space obstacles are the Minkowski sums of
the obstacles with that disk; the workspace boundary shrinks by the same disk. Straight walls are
offset exactly by ``r``; the disk's arcs at corners are replaced by circumscribed polylines whose
sides span at most ``2 pi / ARC_SIDES``, so every point of the modelled outline is at least ``r``
from the original obstacle (the path keeps its clearance) and at most ``r / cos(pi / ARC_SIDES)``
from it (about 2% more, and only at corners). Obstacles too thin for the map's tolerance are
refused (:func:`_check_widths`); see ``models/visibility.md`` for the tolerance policy.

:func:`build_free_space` builds; :func:`free_space_of` builds once per instance object and hands
the same free space to every later stage (reading checks it, planning reuses it).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Point, format_point

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid

ARC_SIDES = 16
"""A full turn of the robot's disk is approximated by this many sides (22.5 degrees each)."""

RELATIVE_TOLERANCE = 1e-9
"""Geometric tolerance as a fraction of the map's extent (scale-free by construction)."""

MAX_CELL_TOLERANCE = 0.01
"""A grid map is refused when the tolerance exceeds this fraction of its cell side."""

MIN_WIDTH_TOLERANCES = 10
"""An obstacle must hold a disk this many tolerances across (see :func:`_check_widths`)."""


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """The closed free region and what the visibility graph needs from it.

    Attributes
    ----------
    region
        Free space as an oriented (Multi)Polygon: exterior rings counter-clockwise, holes
        clockwise, so walking any ring keeps free space on the left.
    tolerance
        Absolute length below which two geometric features are considered touching.
    tester
        ``region`` grown by ``tolerance`` and prepared: a segment is free iff it lies inside.
    corners
        ``(n, 2)`` reflex corners of free space: the only places a shortest path can bend.
    corner_prev, corner_next
        ``(n, 2)`` ring neighbours of each corner, for the tangency test.
    pinches
        ``(m, 2)`` points where free space pinches to a point: a vertex shared by two rings
        (or twice by one), e.g. where two obstacles touch corner to corner or a pocket touches
        the rest of free space. Free space there is several wedges, so a shortest path may bend
        from one into another whatever the turn of each ring; pinches are graph nodes without
        the tangency filter.
    raster
        For a map from an occupancy grid, the grid's blocked cells (see :class:`Raster`);
        ``None`` otherwise.
    """

    region: BaseGeometry
    tolerance: float
    tester: BaseGeometry
    corners: np.ndarray
    corner_prev: np.ndarray
    corner_next: np.ndarray
    pinches: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    raster: Raster | None = None


@dataclass(frozen=True, eq=False)
class Raster:
    """Cells whose interiors lie outside free space: a conservative picture of the obstacles.

    Free space of a grid map lies inside the free cells (:mod:`mdpp_opt.geometry.grid` only
    ever shrinks it), and extra obstacles or a boundary only cut more away, so a point inside
    a blocked cell, farther than the tolerance from its sides, is outside free space grown by
    the tolerance: a segment through it is blocked. The converse does not hold: a free cell
    may still be outside free space.

    Attributes
    ----------
    blocked
        ``(rows, cols)`` bool, read-only: True for a cell whose interior is not free.
    transform
        ``(2, 3)`` affine map from map-frame ``(x, y, 1)`` to fractional cell coordinates
        ``(row, col)``: cell ``(r, c)`` covers ``[r, r + 1) x [c, c + 1)``.
    cell
        Side of a cell in map units (what a unit of the cell coordinates is).
    """

    blocked: np.ndarray
    transform: np.ndarray
    cell: float

    def __post_init__(self) -> None:
        self.blocked.flags.writeable = False
        self.transform.flags.writeable = False


def map_extent(instance: Instance) -> float:
    """Length scale of the instance: its largest coordinate span, never below what floats resolve.

    The span is floored at ``1e-4`` of the largest absolute coordinate (a tiny map far from the
    origin cannot be resolved finer than its coordinates' precision) and at ``1e-12``, below
    which GEOS's arithmetic underflows (a map smaller than that is all one point).
    """
    points = [*instance.terminals]
    for ring in instance.obstacles:
        points.extend(ring)
    if instance.boundary is not None:
        points.extend(instance.boundary)
    coords = np.asarray(points, dtype=float)
    if instance.grid is not None:
        coords = np.concatenate([coords, instance.grid.corners()])
    span = float(np.max(coords.max(axis=0) - coords.min(axis=0)))
    scale = max(span, 1e-4 * float(np.abs(coords).max()))
    # The robot's radius is a length of the map too: when every point coincides (one spot, no
    # obstacles) the workspace is a box of size ~radius, and a tolerance of 1e-9 * 1e-12 would
    # make GEOS buffer it into nothing, rejecting every terminal.
    return max(scale, instance.robot_radius, 1e-12)


def build_free_space(instance: Instance) -> FreeSpace:
    """Merge, inflate and subtract the obstacles; check every terminal lies in free space.

    Raises
    ------
    InstanceError
        Naming the first obstacle too thin for the map's tolerance to resolve, or else the first
        terminal that lies inside an obstacle, too close to one, or outside the boundary.
    """
    extent = map_extent(instance)
    tolerance = RELATIVE_TOLERANCE * extent
    if instance.grid is not None:
        _check_cell_resolved(instance.grid, tolerance)
    radius = instance.robot_radius
    obstacles = [shapely.Polygon(ring) for ring in instance.obstacles]
    pieces = [_inflate(poly, radius) for poly in obstacles] if radius > 0 else obstacles
    _check_widths(pieces, radius, tolerance)
    blocked = shapely.unary_union(pieces)
    grid_region, raster = _grid_region(instance) if instance.grid is not None else (None, None)
    if instance.boundary is not None:
        workspace = shapely.Polygon(instance.boundary)
        if radius > 0:
            workspace = workspace.difference(_thicken_ring(instance.boundary, radius))
        if grid_region is not None:
            workspace = shapely.intersection(workspace, grid_region)
    elif grid_region is not None:
        workspace = grid_region
    else:
        workspace = _enclosing_box(instance, extent, radius)
    region = shapely.normalize(workspace.difference(blocked))
    region = _oriented(region, tolerance)
    tester = region.buffer(tolerance, join_style="mitre")
    shapely.prepare(tester)
    _check_terminals(instance, obstacles, tester, tolerance)
    corners, prev, nxt, pinches = _reflex_corners(region, tolerance)
    return FreeSpace(region, tolerance, tester, corners, prev, nxt, pinches, raster)


_BUILT: dict[int, tuple[weakref.ref[Instance], FreeSpace]] = {}
"""Free space already built, by ``id`` of the instance object it was built for."""


def free_space_of(instance: Instance) -> FreeSpace:
    """The free space of this very ``instance`` object, built on first use, then remembered.

    Reading an instance checks its terminals by building its free space, and planning needs the
    same free space again; this hands the first one on instead of building it twice.

    The memo is keyed on the object's identity, never on its value, and lives only as long as the
    object: ``dataclasses.replace`` (a new robot radius, other tasks) makes a new object, which
    gets its own free space, so a free space is never used for an instance it was not built
    for. The choice keeps :class:`~mdpp_opt.instance.Instance` a plain value that knows nothing
    of geometry (it pickles without shapely objects, e.g. to batch workers), and keeps the public
    API ``solve(load_instance(path))`` unchanged. The price is the free space's memory for as
    long as the instance is kept. A failed build is not remembered: it raises again on the next
    call.

    Raises
    ------
    InstanceError
        As :func:`build_free_space`.
    """
    key = id(instance)
    entry = _BUILT.get(key)
    if entry is not None and entry[0]() is instance:
        return entry[1]
    free = build_free_space(instance)

    def forget(ref: weakref.ref[Instance]) -> None:
        # Runs while the instance is freed, before its id can be reused; only drop the entry
        # if it is still this object's.
        if _BUILT.get(key, (None,))[0] is ref:
            _BUILT.pop(key, None)

    _BUILT[key] = (weakref.ref(instance, forget), free)
    return free


def _check_widths(pieces: list[BaseGeometry], radius: float, tolerance: float) -> None:
    """Refuse an obstacle so thin that the tolerance would let a route pass through it.

    Free space is tested grown by the tolerance, so a wall thinner than twice the tolerance is
    no wall at all, and pieces thinner than the tolerance are dropped as rounding noise. The
    tolerance is relative to the map's extent, which is floored at ``1e-4`` of the largest
    coordinate, so far from the origin it grows: at ``x = 1e11`` it is 0.01, and a 1 mm wall
    there would be driven through without a word.

    *Narrow* means: the obstacle as the robot meets it (inflated by the robot's radius) holds no
    disk :data:`MIN_WIDTH_TOLERANCES` tolerances across, i.e. it vanishes under a negative
    buffer of half that. The margin of five times the "no wall" width keeps every refused map
    far from the case that fails, and every real map (whose walls are millions of tolerances
    thick) far from a refusal. An inflated obstacle holds a disk of the robot's radius, so with
    a radius of at least half the limit there is nothing to test. Thin *parts* of an obstacle
    that is thick elsewhere (a spike, a thin wall of a thick polygon) are not detected: like any
    feature below the tolerance, they are outside the model.

    Raises
    ------
    InstanceError
        Naming the first narrow obstacle by its 0-based index in the file.
    """
    limit = MIN_WIDTH_TOLERANCES * tolerance
    if not pieces or 2 * radius >= limit:
        return
    thin = shapely.is_empty(shapely.buffer(np.asarray(pieces, dtype=object), -limit / 2))
    if not thin.any():
        return
    index = int(np.flatnonzero(thin)[0])
    piece = pieces[index]
    # Twice the area over the perimeter: a long wall's width, an estimate for other shapes.
    width = 2 * piece.area / max(piece.length, tolerance)
    raise InstanceError(
        f"obstacle {index} is about {width:.3g} wide, narrower than the {limit:.3g} this map "
        f"resolves ({MIN_WIDTH_TOLERANCES} times its tolerance, which grows with the map's size "
        "and its distance from the origin); thicken the obstacle or move the map nearer the "
        "origin",
        f"obstacle {index}",
    )


def _check_cell_resolved(grid: OccupancyGrid, tolerance: float) -> None:
    """Refuse a map whose cells the geometry's tolerance cannot resolve.

    The tolerance grows with the distance from the coordinates' zero (:func:`map_extent`):
    at an origin of 1e12 m it is 0.1 m, so free space grown by it swallows a one-cell wall of
    5 cm and routes go through it. A tolerance above :data:`MAX_CELL_TOLERANCE` of a cell is
    refused by name; at a UTM-sized origin (6e6 m) it is a ten-thousandth of that.

    Raises
    ------
    InstanceError
        Naming the map, its origin, the tolerance and the cell size.
    """
    if tolerance <= MAX_CELL_TOLERANCE * grid.resolution:
        return
    x0, y0, _ = grid.origin
    raise InstanceError(
        f"map {grid.name}: coordinates this far from 0 (origin ({x0:g}, {y0:g}) and the "
        f"instance's points) make the geometry's tolerance {tolerance:.3g} m, more than "
        f"{MAX_CELL_TOLERANCE:g} of the map's {grid.resolution:g} m cells, so thin walls would "
        "vanish; give the map and its points in a frame nearer 0 (for example shifted by the "
        "origin)",
        "map",
    )


def _inflate(polygon: shapely.Polygon, radius: float) -> BaseGeometry:
    return shapely.union(polygon, _thicken_ring(tuple(polygon.exterior.coords[:-1]), radius))


def _thicken_ring(ring: tuple[Point, ...], radius: float) -> BaseGeometry:
    """Union of the ring's edges swept by the robot (rectangles) and fans at its corners.

    Everything within ``radius`` of the ring is covered, and nothing farther than
    ``radius / cos(pi / ARC_SIDES)``: walls are offset exactly, and at each corner the arc of
    the robot's disk that the two rectangles leave open is replaced by a circumscribed polyline
    (sides tangent to the disk, each spanning at most ``2 pi / ARC_SIDES``).
    """
    pts = _distinct(np.asarray(ring, dtype=float))
    nxt = np.roll(pts, -1, axis=0)
    direction = nxt - pts
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    unit_normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    normal = unit_normal * radius
    rectangles = shapely.polygons(
        np.stack([pts + normal, nxt + normal, nxt - normal, pts - normal], axis=1)
    )
    pieces = np.concatenate([rectangles, _corner_fans(pts, unit_normal, radius)])
    return _covering_union(shapely.unary_union(pieces), pieces)


def _covering_union(region: BaseGeometry, pieces: np.ndarray) -> BaseGeometry:
    """``region`` (the union of convex ``pieces``), with any piece GEOS dropped unioned back.

    GEOS's cascaded union can lose a piece of many touching polygons: the fan at the sharp
    corner of a triangle vanished from the union of its three rectangles and three fans, so a
    path passed half the robot radius from that corner. A piece whose centroid (inside it, the
    pieces being convex) is not in the region is unioned in again, at most three rounds.
    """
    centroids = shapely.get_coordinates(shapely.centroid(pieces))
    for _ in range(3):
        shapely.prepare(region)
        missing = ~shapely.contains_xy(region, centroids[:, 0], centroids[:, 1])
        if not missing.any():
            break
        region = shapely.union(region, shapely.unary_union(pieces[missing]))
    return region


def _corner_fans(pts: np.ndarray, unit_normal: np.ndarray, radius: float) -> np.ndarray:
    """Polygons closing the gap the edge rectangles leave on the outer side of each corner.

    At vertex ``i`` the incoming edge's normal turns into the outgoing edge's normal by the
    ring's turn angle; the gap lies on the side the ring turns away from. Its fan is the corner,
    the two rectangle corners on that side, and between them the vertices of a polyline
    circumscribed about the disk, in as few equal steps as keep each below ``2 pi / ARC_SIDES``.
    """
    n_in = np.roll(unit_normal, 1, axis=0)
    n_out = unit_normal
    turn = np.arctan2(
        n_in[:, 0] * n_out[:, 1] - n_in[:, 1] * n_out[:, 0], np.sum(n_in * n_out, axis=1)
    )
    side = -np.sign(turn)[:, None]
    first, last = n_in * side, n_out * side
    start = np.arctan2(first[:, 1], first[:, 0])
    # The slack keeps exact multiples of the step (a right angle: 4 steps) from flipping to one
    # more step on rounding, which would make the outline depend on the map's scale.
    steps = np.maximum(1, np.ceil(np.abs(turn) / (2 * math.pi / ARC_SIDES) - 1e-7)).astype(int)
    fans = []
    # One vectorised batch per step count (at most ARC_SIDES / 2 of them).
    for m in np.unique(steps[np.abs(turn) > 1e-12]):
        at = np.flatnonzero((steps == m) & (np.abs(turn) > 1e-12))
        step = turn[at] / m
        angles = start[at, None] + step[:, None] * (np.arange(m) + 0.5)[None, :]
        reach = radius / np.cos(np.abs(step) / 2)
        mids = pts[at, None, :] + reach[:, None, None] * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1
        )
        outline = np.concatenate(
            [
                pts[at, None, :],
                (pts[at] + radius * first[at])[:, None, :],
                mids,
                (pts[at] + radius * last[at])[:, None, :],
            ],
            axis=1,
        )
        fans.append(shapely.polygons(outline))
    return np.concatenate(fans) if fans else np.empty(0, dtype=object)


def _grid_region(instance: Instance) -> tuple[BaseGeometry, Raster]:
    """The free space of the instance's occupancy grid, its terminals checked against the cells
    (see :mod:`mdpp_opt.geometry.grid`), and the grid's blocked cells as a :class:`Raster`."""
    from mdpp_opt.geometry.grid import grid_free_space

    grid = instance.grid
    assert grid is not None
    labels = tuple(instance.terminal_label(i) for i in range(len(instance.terminals)))
    extracted = grid_free_space(
        grid,
        instance.robot_radius,
        instance.unknown_free,
        np.asarray(instance.terminals, dtype=float),
        labels,
    )
    raster = Raster(extracted.blocked, raster_transform(grid), grid.resolution)
    return extracted.region, raster


def raster_transform(grid: OccupancyGrid) -> np.ndarray:
    """The ``(2, 3)`` affine map from map-frame ``(x, y, 1)`` to padded cell coordinates.

    ``blocked`` is padded by one cell on every side: padded cell ``(r, c)`` is lattice cell
    ``(r - 1, c - 1)``. The matrix is written from the resolution, the yaw and the origin
    (:meth:`~mdpp_opt.occupancy.OccupancyGrid.to_lattice` solved for its coefficients), never
    from differences of ``to_lattice`` values: at a UTM-sized origin those are ~1e8 cells and
    their differences keep only a few digits (0.06 cells off at 3 cm cells and 6e6 m).
    """
    rows = grid.shape[0]
    x0, y0, yaw = grid.origin
    c, s = math.cos(yaw), math.sin(yaw)
    k = 1.0 / grid.resolution
    # i = rows - (-s (x - x0) + c (y - y0)) / res, j = (c (x - x0) + s (y - y0)) / res.
    return np.array(
        [
            [s * k, -c * k, rows + 1.0 - (s * x0 - c * y0) * k],
            [c * k, s * k, 1.0 - (c * x0 + s * y0) * k],
        ]
    )


def _enclosing_box(instance: Instance, extent: float, radius: float) -> shapely.Polygon:
    """A box so far around everything that no shortest path can touch it."""
    points = np.asarray(
        [*instance.terminals, *(p for ring in instance.obstacles for p in ring)], dtype=float
    )
    margin = extent + 4 * radius
    (x0, y0), (x1, y1) = points.min(axis=0) - margin, points.max(axis=0) + margin
    return shapely.box(x0, y0, x1, y1)


def _oriented(region: BaseGeometry, tolerance: float) -> BaseGeometry:
    """``region`` as oriented polygons, without pieces and holes thinner than the tolerance.

    Unions of many rectangles and fans can leave slivers of area ~1e-16 (rounding in GEOS);
    a piece whose mean width ``2 * area / perimeter`` is below the tolerance is such noise, not
    a place a robot can be or an obstacle it must avoid.
    """

    def thin(ring_or_polygon: BaseGeometry) -> bool:
        polygon = shapely.Polygon(ring_or_polygon)
        return 2 * polygon.area < 2 * tolerance * max(polygon.length, tolerance)

    polygons = []
    for g in getattr(region, "geoms", [region]):
        if not isinstance(g, shapely.Polygon) or g.is_empty or thin(g.exterior):
            continue
        holes = [h for h in g.interiors if not thin(h)]
        if len(holes) < len(g.interiors):
            g = shapely.Polygon(g.exterior, holes)
        polygons.append(shapely.geometry.polygon.orient(g, sign=1.0))
    if len(polygons) == 1:
        return polygons[0]
    return shapely.MultiPolygon(polygons)


def _reflex_corners(
    region: BaseGeometry, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices where free space turns right (its interior angle exceeds 180 degrees).

    Returns the corners, their ring neighbours (previous, next) and the pinch points (see
    :class:`FreeSpace`); a pinch point is never also returned as a corner.
    """
    found: list[np.ndarray] = []
    prevs: list[np.ndarray] = []
    nexts: list[np.ndarray] = []
    everything: list[np.ndarray] = []
    for polygon in getattr(region, "geoms", [region]):
        for ring in [polygon.exterior, *polygon.interiors]:
            pts = _distinct(np.asarray(ring.coords, dtype=float)[:-1])
            everything.append(pts)
            if len(pts) < 3:
                continue
            prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
            turn = _cross(pts - prev, nxt - pts)
            scale = np.linalg.norm(pts - prev, axis=1) * np.linalg.norm(nxt - pts, axis=1)
            # A right turn by more than the tolerance: collinear and near-collinear points
            # (left by union or duplicated by the file) are never corners.
            reflex = turn < -tolerance * np.sqrt(scale)
            found.append(pts[reflex])
            prevs.append(prev[reflex])
            nexts.append(nxt[reflex])
    empty = np.empty((0, 2))
    if not everything:
        return empty, empty, empty, empty
    # GEOS's overlay nodes every touching point, so a pinch is an exactly repeated vertex.
    vertices, counts = np.unique(np.concatenate(everything), axis=0, return_counts=True)
    pinches = vertices[counts > 1]
    if not found:
        return empty, empty, empty, pinches
    corners, prev, nxt = np.concatenate(found), np.concatenate(prevs), np.concatenate(nexts)
    if len(pinches):
        at_pinch = (corners[:, None, :] == pinches[None, :, :]).all(axis=2).any(axis=1)
        corners, prev, nxt = corners[~at_pinch], prev[~at_pinch], nxt[~at_pinch]
    return corners, prev, nxt, pinches


def _distinct(ring: np.ndarray) -> np.ndarray:
    """``ring`` without vertices equal to their predecessor (cyclically).

    A zero-length edge has no direction: it would give nan normals when inflating and nan
    tangency tests at its corners.
    """
    keep = np.any(ring != np.roll(ring, 1, axis=0), axis=1)
    return ring[keep] if keep.any() else ring[:1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _check_terminals(
    instance: Instance,
    obstacles: list[shapely.Polygon],
    tester: BaseGeometry,
    tolerance: float,
) -> None:
    points = shapely.points(np.asarray(instance.terminals, dtype=float))
    inside = shapely.covers(tester, points)
    if inside.all():
        return
    index = int(np.flatnonzero(~inside)[0])
    label = instance.terminal_label(index)
    xy = instance.terminals[index]
    where = f"{label} at {format_point(xy)}"
    radius = instance.robot_radius
    point = points[index]
    for i, poly in enumerate(obstacles):
        if poly.contains(point) and poly.exterior.distance(point) > tolerance:
            raise InstanceError(f"{where} lies inside obstacle {i}", label)
    for i, poly in enumerate(obstacles):
        gap = poly.distance(point)
        if gap < radius - tolerance:
            raise InstanceError(
                f"{where} is {gap:g} from obstacle {i}, closer than the robot radius {radius:g}",
                label,
            )
    if instance.boundary is not None:
        workspace = shapely.Polygon(instance.boundary)
        if not workspace.buffer(tolerance).covers(point):
            raise InstanceError(f"{where} lies outside the boundary", label)
        gap = workspace.exterior.distance(point)
        if gap < radius - tolerance:
            raise InstanceError(
                f"{where} is {gap:g} from the boundary, closer than the robot radius {radius:g}",
                label,
            )
    near = min(range(len(obstacles)), key=lambda i: obstacles[i].distance(point), default=None)
    what = f"obstacle {near}" if near is not None else "the boundary"
    if radius > 0:
        raise InstanceError(
            f"{where} lies within the corner margin of the robot radius {radius:g} around {what}",
            label,
        )
    # On an obstacle's edge, but where that edge is shared with another obstacle or runs along
    # the boundary: the merged blocked region surrounds the point.
    raise InstanceError(
        f"{where} lies on {what} where it meets another obstacle or the boundary: "
        "no free space around it",
        label,
    )
