"""Occupancy grid to conservative free-space polygons.

The steps, each on the whole grid at numpy speed (``models/grid.md`` writes them down):

1. *Blocked cells*: occupied cells, unknown cells (unless the instance says ``"unknown":
   "free"``) and a one-cell frame of everything outside the image.
2. *Robot radius, on the grid*: a cell is blocked for the robot when any point of it lies within
   the radius ``r`` of any blocked cell, both taken as full squares. The distance between cells
   offset by ``(di, dj)`` is ``hypot(max(|di| - 1, 0), max(|dj| - 1, 0))`` cells, so this is a
   dilation by a 3 x 3 square followed by the cells whose centres lie within ``r`` of that
   (a Euclidean distance transform): exact, and fast for any radius. Every point of a cell left
   free is at least ``r`` from every blocked cell.
3. *Corner contacts*: where two blocked cells touch only at a corner, the robot may not pass
   between them (a zero-width gap; and a diagonal wall drawn as a staircase of cells would be
   porous otherwise). One of the two free cells of such a 2 x 2 pattern is blocked too (one
   holding no terminal), in one bottom-up sweep of the block rows. After this, free cells
   connect through edges only and every free-space outline is a simple ring. A terminal
   whose cells are blocked though it keeps the radius gets an exact patch of free space.
4. *Reachable part*: the free cells are labelled (4-connected); only the start's component is
   kept, so walls, noise and unknown fans elsewhere never reach the visibility graph. A terminal
   in another component is named as unreachable.
5. *Outlines exactly along the cell edges*: every lattice point where an odd number of the four
   cells around it is free is a corner of the outline; each corner's outgoing edge follows from
   those four cells, and the next corner along it is the next corner in the same lattice row or
   column. Rings are oriented with free space on their left.
6. *Conservative simplification* (:func:`simplify_rings`): a one-sided Douglas-Peucker. A chord
   replaces a stretch of outline only when the whole stretch lies on its blocked side, at most
   :data:`SIMPLIFY_DEPTH` cells from it, and no terminal lies within reach of the free area it
   cuts off. Free space only ever shrinks, by at most that depth, so the obstacles still contain
   every blocked cell; staircases (ragged and diagonal walls) collapse to straight lines.
   Where a simplified ring is not simple, meets another ring, or cuts off the area another
   ring lies in, the exact stretch under the chords to blame goes back
   (:func:`untangle_rings`), so the polygon is valid with the exact one's topology: no
   corridor is cut, no component split.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from mdpp_opt.errors import InstanceError, UnreachableError
from mdpp_opt.geometry.grid_rings import (
    SIMPLIFY_DEPTH,
    _linear_rings,
    _polygonal,
    _reflex_total,
    _same_components,
    _signed_areas,
    simplify_rings,
    trace_rings,
    untangle_rings,
)
from mdpp_opt.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


@dataclass(frozen=True)
class ExtractionStats:
    """What the extraction did, for ``mdpp map`` and the benchmarks."""

    cells: int
    occupied: int
    unknown: int
    free: int
    blocked_for_robot: int
    components: int
    kept_cells: int
    rings: int
    vertices_before: int
    vertices_after: int
    reflex_before: int
    reflex_after: int
    seconds: float
    repaired: bool = False
    """A component of the exact outline was put back whole (its terminals were not in one
    piece of the simplified region)."""
    reverted: int = 0
    """Rings with exact stretches put back because their chords met or cut off a ring."""

    def as_dict(self) -> dict[str, int | float | bool]:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class GridFreeSpace:
    """Free space of an occupancy grid in map-frame metres.

    Attributes
    ----------
    region
        The conservative free region (a Polygon, or a MultiPolygon when every component is
        kept).
    exact
        The unsimplified free region along the cell edges, same components.
    stats
        Counts and time of the extraction.
    blocked
        Padded ``(rows + 2, cols + 2)`` mask of cells no point of ``region`` lies inside: the
        cells blocked for the robot, except those under a terminal's exact patch. The
        visibility graph's raster test relies on it (a segment through such a cell's interior
        is blocked).
    """

    region: BaseGeometry
    exact: BaseGeometry
    stats: ExtractionStats
    blocked: np.ndarray = field(repr=False)


def grid_free_space(
    grid: OccupancyGrid,
    robot_radius: float = 0.0,
    unknown_free: bool = False,
    terminals: np.ndarray | None = None,
    labels: tuple[str, ...] | None = None,
) -> GridFreeSpace:
    """Extract the free space of ``grid`` for a robot of ``robot_radius``.

    Parameters
    ----------
    grid
        The map.
    robot_radius
        Metres; every point of the region keeps at least this distance from every blocked cell.
    unknown_free
        Count unknown cells as free.
    terminals
        ``(k, 2)`` map-frame points, start first. When given, each is checked against the grid,
        only the start's component is kept, and no simplification cuts a terminal off. Without
        terminals every free component is kept (``mdpp map``).
    labels
        Names of the terminals for messages (default ``terminal i``).

    Raises
    ------
    InstanceError
        Naming the first terminal outside the image, in an occupied or unknown cell, or closer
        than the robot radius to a blocked cell.
    UnreachableError
        Naming the first terminal in a part of the map sealed off from the start.
    """
    started = time.perf_counter()
    state = grid.state
    raw_blocked = _raw_blocked(state, unknown_free)
    radius_cells = robot_radius / grid.resolution
    blocked = _inflate(raw_blocked, radius_cells)
    points = None if terminals is None else grid.padded_lattice(terminals)
    patched: list[int] = []
    if points is not None:
        names = labels or tuple(f"terminal {i}" for i in range(len(points)))
        patched = _check_terminal_cells(grid, raw_blocked, blocked, points, names, robot_radius)
    _separate_corner_contacts(blocked, _terminal_cells(points, blocked.shape))
    if points is not None:
        # Both free cells of a corner contact may hold terminals; one of them had to be
        # blocked, and its terminals (clear of every blocked square) get an exact patch too.
        patched += [
            k
            for k, point in enumerate(points)
            if k not in patched and _free_cell_of(point, blocked) is None
        ]
    from scipy import ndimage

    component, count = ndimage.label(~blocked)
    patches: dict[int, BaseGeometry] = {}
    if points is not None:
        assert terminals is not None
        reach: list[set[int]] = []
        for index, point in enumerate(points):
            if index in patched:
                patch = _terminal_patch(raw_blocked, point, radius_cells)
                labels_under = _labels_under(patch, component) if patch is not None else set()
                if patch is not None:
                    patches[index] = patch
            else:
                cell = _free_cell_of(point, blocked)
                labels_under = {int(component[cell])} if cell is not None else set()
            if not labels_under:
                raise InstanceError(
                    _no_way_out(
                        grid, terminals[index], names[index], robot_radius, index in patches
                    ),
                    names[index],
                )
            reach.append(labels_under)
        for index, labels_under in enumerate(reach):
            if not labels_under & reach[0]:
                raise UnreachableError(
                    f"{_where(grid, terminals[index], names[index])} cannot be reached from "
                    f"{_origin(names[0])}: it lies in a part of map {grid.name} that walls,"
                    " unknown space or the robot's radius seal off",
                    names[index],
                )
        keep = np.isin(component, sorted(reach[0]))
    else:
        keep = component > 0
    rings, ring_labels = trace_rings(keep, component)
    protected = None if points is None else np.column_stack([points[:, 1], -points[:, 0]])
    simplified, reverted = untangle_rings(rings, simplify_rings(rings, SIMPLIFY_DEPTH, protected))
    shell = (_signed_areas(rings) > 0).tolist()
    exact = _polygons(grid, rings, ring_labels, shell)
    region = _polygons(grid, simplified, ring_labels, shell)
    if patches:
        # Terminals clear of every blocked cell whose own cell is not (the grid's inflation is
        # up to a cell too cautious): their exact free neighbourhood joins the region.
        around = shapely.union_all([_to_map_frame(grid, p) for p in patches.values()])
        exact = _polygonal(shapely.union(exact, around))
        region = _polygonal(shapely.union(region, around))
    # untangle_rings leaves simple rings that never meet, none in another's cut-off area: a
    # valid polygon by construction, so GEOS's validity check (seconds on a speckled map of
    # 40,000 holes) is not needed. The terminals' components are checked all the same.
    repaired = False
    if terminals is not None:
        region, repaired = _same_components(region, exact, terminals)
    stats = ExtractionStats(
        cells=int(state.size),
        occupied=int(np.count_nonzero(state == OCCUPIED)),
        unknown=int(np.count_nonzero(state == UNKNOWN)),
        free=int(np.count_nonzero(state == FREE)),
        blocked_for_robot=int(np.count_nonzero(blocked[1:-1, 1:-1])),
        components=int(count),
        kept_cells=int(np.count_nonzero(keep)),
        rings=len(rings),
        vertices_before=sum(len(r) for r in rings),
        vertices_after=sum(len(r) for r in simplified),
        reverted=reverted,
        reflex_before=_reflex_total(rings),
        reflex_after=_reflex_total(simplified),
        seconds=time.perf_counter() - started,
        repaired=repaired,
    )
    return GridFreeSpace(region, exact, stats, _outside_region(blocked, patches.values()))


def reachable_cells(
    grid: OccupancyGrid, robot_radius: float = 0.0, unknown_free: bool = False
) -> np.ndarray:
    """``(rows, cols)`` mask of the cells of the largest free component for the robot: where
    :func:`grid_free_space` lets a terminal be (e.g. for sampling tasks)."""
    from scipy import ndimage

    blocked = _inflate(_raw_blocked(grid.state, unknown_free), robot_radius / grid.resolution)
    _separate_corner_contacts(blocked, None)
    component, count = ndimage.label(~blocked)
    if count == 0:
        return np.zeros(grid.shape, bool)
    sizes = np.bincount(component.ravel())
    sizes[0] = 0
    return (component == int(np.argmax(sizes)))[1:-1, 1:-1]


# --- cells --------------------------------------------------------------------------------


def _raw_blocked(state: np.ndarray, unknown_free: bool) -> np.ndarray:
    """Blocked cells with a one-cell frame of outside (padded by one on every side)."""
    blocked = state == OCCUPIED if unknown_free else state != FREE
    return np.pad(blocked, 1, constant_values=True)


def _inflate(blocked: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells any point of which lies closer than ``radius_cells`` to a blocked cell.

    Squares offset by ``(di, dj)`` are ``hypot(max(|di|-1, 0), max(|dj|-1, 0))`` apart: the
    offsets within the radius are a 3 x 3 square plus the integer offsets ``e`` with
    ``|e| < radius``. So: dilate by the square, then add the cells whose centre is closer than
    the radius to a cell of that (exact Euclidean distance transform).
    """
    if radius_cells <= 0:
        return blocked.copy()
    from scipy import ndimage

    square = ndimage.binary_dilation(blocked, structure=np.ones((3, 3), bool), border_value=1)
    if radius_cells <= 1:
        return square  # only offset 0 has |e| < radius
    distance = ndimage.distance_transform_edt(~square)
    return square | (distance * distance < radius_cells * radius_cells)


def _separate_corner_contacts(blocked: np.ndarray, terminal_cells: np.ndarray | None) -> None:
    """Block one free cell of every 2 x 2 block whose blocked cells touch only at a corner.

    The cell blocked is the block's upper free cell (the lower one when a terminal holds the
    upper). Blocking an upper cell can make a new contact only in the block row above (a
    lower one, only in the row below), so the block rows are swept from the bottom up, each
    once, and a row is visited again only when a cell next to a terminal was blocked below it:
    ``O(rows + 8 t rows)`` row operations for ``t`` terminal cells, and a single sweep
    without terminals, where repeating whole-grid rounds took one round per link of a chain
    of contacts (``rows`` rounds on a crafted chain).
    """
    import heapq

    a, b = blocked[:-1, :-1], blocked[:-1, 1:]
    c, d = blocked[1:, :-1], blocked[1:, 1:]
    rows_with = np.unique(np.nonzero((a & d & ~b & ~c) | (b & c & ~a & ~d))[0])
    pending = [-int(i) for i in rows_with]  # a max-heap of block rows: the lowest first
    heapq.heapify(pending)
    queued = set(rows_with.tolist())
    last = blocked.shape[0] - 2
    while pending:
        i = -heapq.heappop(pending)
        queued.discard(i)
        top, bottom = blocked[i], blocked[i + 1]
        a, b, c, d = top[:-1], top[1:], bottom[:-1], bottom[1:]
        falling = np.flatnonzero(a & d & ~b & ~c)  # blocked top-left and bottom-right
        rising = np.flatnonzero(b & c & ~a & ~d)  # blocked top-right and bottom-left
        if not (len(falling) or len(rising)):
            continue
        # Upper free cell: top-right of a falling contact, top-left of a rising one.
        upper = np.concatenate([falling + 1, rising])
        lower = np.concatenate([falling, rising + 1])
        low = np.zeros(len(upper), bool)
        if terminal_cells is not None:
            # Keep a terminal's own cell free when the other one will do.
            low = terminal_cells[i, upper]
        top[upper[~low]] = True
        bottom[lower[low]] = True
        # Look at this row again too (two contacts may share a block), and at the rows the
        # new cells can touch.
        for row, needed in ((i, True), (i - 1, (~low).any()), (i + 1, low.any())):
            if needed and 0 <= row <= last and row not in queued:
                queued.add(row)
                heapq.heappush(pending, -row)


# --- terminals ----------------------------------------------------------------------------


def _candidate_cells(point: np.ndarray, shape: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells whose closed square holds ``point`` (one, two on an edge, four at a corner)."""
    options = []
    for axis in (0, 1):
        value = point[axis]
        low = math.floor(value)
        choices = [low - 1, low] if value == low else [low]
        options.append([c for c in choices if 0 <= c < shape[axis]])
    return [(r, c) for r in options[0] for c in options[1]]


def _free_cell_of(point: np.ndarray, blocked: np.ndarray) -> tuple[int, int] | None:
    for cell in _candidate_cells(point, blocked.shape):
        if not blocked[cell]:
            return cell
    return None


def _terminal_cells(points: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray | None:
    if points is None:
        return None
    mask = np.zeros(shape, bool)
    for point in points:
        for cell in _candidate_cells(point, shape):
            mask[cell] = True
    return mask


def _check_terminal_cells(
    grid: OccupancyGrid,
    raw_blocked: np.ndarray,
    blocked: np.ndarray,
    points: np.ndarray,
    names: tuple[str, ...],
    robot_radius: float,
) -> list[int]:
    """Name the first terminal outside the image, in a blocked cell, or too near one.

    Returns the terminals whose cells are all blocked for the robot although the point itself
    keeps the radius from every blocked cell (the cell-level inflation is conservative by up to
    a cell): they get an exact patch of free space (:func:`_terminal_patch`).
    """
    rows, cols = grid.shape
    patched = []
    for index, point in enumerate(points):
        cells = _candidate_cells(point, raw_blocked.shape)
        where = _where(grid, None, names[index], point)
        inside = [(r, c) for r, c in cells if 1 <= r <= rows and 1 <= c <= cols]
        if not inside:
            raise InstanceError(f"{where} lies outside map {grid.name}", names[index])
        if all(raw_blocked[cell] for cell in cells):
            kind = grid.state[inside[0][0] - 1, inside[0][1] - 1]
            what = "an occupied" if kind == OCCUPIED else "an unknown"
            raise InstanceError(f"{where} lies in {what} cell of map {grid.name}", names[index])
        if all(blocked[cell] for cell in cells):
            gap, kind = _nearest_blocked(raw_blocked, grid, point, robot_radius)
            if gap >= robot_radius * (1 - 1e-12):
                patched.append(index)
                continue
            raise InstanceError(
                f"{where} is {gap:.3g} from {kind} of map {grid.name}, closer than the robot "
                f"radius {robot_radius:g}",
                names[index],
            )
    return patched


CONTACT_GAP = 1.0 / 16
"""Half the side (cells) of the square a terminal's patch leaves out around each point where
two blocked cells touch at a corner (radius 0): the zero-width gap stays closed, by far more
than the geometric tolerance, while the terminal's own cell stays usable."""


def _terminal_patch(
    raw_blocked: np.ndarray, point: np.ndarray, radius_cells: float
) -> BaseGeometry | None:
    """The exact free space for the robot around a terminal, in planar lattice coordinates.

    A window of cells around the point minus every blocked square that comes within the radius
    of it, inflated by the radius (circumscribed corner fans:
    :func:`mdpp_opt.geometry.inflation._thicken_ring`, so every point of the patch keeps the
    radius), plus the convex set beyond every square's tangent line facing the point
    (:func:`_beyond_tangents`: the point itself keeps the radius exactly, though it may lie in
    a fan's 2% margin); the piece that holds the point, ``None`` if none does. At radius 0 the
    squares are not inflated, and a small square (:data:`CONTACT_GAP`) around every corner
    contact of two blocked squares is left out, so the patch never joins their two sides.
    """
    reach = math.ceil(radius_cells) + 2
    # Half a cell inside the window's edge: beyond it the squares outside the window count.
    margin = reach - 0.5
    # Every square that comes within the radius of the window: a square farther out cannot
    # reach into it, one nearer must be subtracted wherever it lies.
    span = margin + radius_cells
    i0, i1 = max(math.floor(point[0] - span) - 1, 0), math.ceil(point[0] + span) + 1
    j0, j1 = max(math.floor(point[1] - span) - 1, 0), math.ceil(point[1] + span) + 1
    ii, jj = _cells_in(raw_blocked, i0, i1, j0, j1)
    merged = shapely.union_all(_squares(ii, jj))
    window = shapely.box(
        point[1] - margin, -point[0] - margin, point[1] + margin, -point[0] + margin
    )
    if radius_cells > 0:
        obstacle = _inflated_squares(merged, radius_cells)
        free = shapely.union(
            shapely.difference(window, obstacle),
            _beyond_tangents(window, ii, jj, point, radius_cells),
        )
    else:
        contacts = _corner_contacts(raw_blocked[i0:i1, j0:j1]) + np.array([i0, j0])
        closing = shapely.box(
            contacts[:, 1] - CONTACT_GAP,
            -contacts[:, 0] - CONTACT_GAP,
            contacts[:, 1] + CONTACT_GAP,
            -contacts[:, 0] + CONTACT_GAP,
        )
        free = shapely.difference(window, shapely.union_all([merged, *closing]))
    at = shapely.Point(point[1], -point[0])
    for piece in getattr(free, "geoms", [free]):
        if isinstance(piece, shapely.Polygon) and piece.covers(at):
            return piece
    return None


def _inflated_squares(merged: BaseGeometry, radius_cells: float) -> BaseGeometry:
    """Squares merged into polygons, each grown by the radius along every ring, holes too
    (walls round a room in the window enclose a hole)."""
    from mdpp_opt.geometry.inflation import _thicken_ring

    parts = [p for p in getattr(merged, "geoms", [merged]) if isinstance(p, shapely.Polygon)]
    pieces = list(parts)
    for part in parts:
        for ring in (part.exterior, *part.interiors):
            pieces.append(_thicken_ring(tuple(ring.coords[:-1]), radius_cells))
    return shapely.union_all(pieces)


def _beyond_tangents(
    window: BaseGeometry, ii: np.ndarray, jj: np.ndarray, point: np.ndarray, radius: float
) -> BaseGeometry:
    """The points of ``window`` beyond the tangent line of every square's offset that faces
    the point: a convex set that keeps the radius from every square and holds the point.

    For square ``S`` with nearest point ``q`` to the point ``t`` and ``u = (t - q) / |t - q|``,
    every ``x`` with ``(x - q) . u >= r`` is at least ``r`` from ``S`` (``q`` maximises
    ``. u`` over ``S``), and ``t`` itself satisfies it when ``|t - q| >= r``. The circumscribed
    fans of the inflated squares stand up to 2% beyond the radius at corners, so a terminal
    1.01 ``r`` from a corner lies inside them; this set reaches it.
    """
    t = np.array([point[1], -point[0]])
    x0 = jj.astype(float)
    y1 = -ii.astype(float)
    q = np.column_stack([np.clip(t[0], x0, x0 + 1.0), np.clip(t[1], y1 - 1.0, y1)])
    away = t - q
    gap = np.hypot(away[:, 0], away[:, 1])
    if len(gap) and gap.min() <= 0:
        return shapely.Polygon()
    u = away / gap[:, None]
    # A point a rounding error inside the radius (accepted by the check) keeps its own gap.
    offset = np.sum(q * u, axis=1) + np.minimum(radius, gap)
    polygon = np.asarray(window.exterior.coords[:-1], dtype=float)
    cuts = (polygon @ u.T - offset).min(axis=0) < 0  # half planes that cut the window
    for normal, limit in zip(u[cuts], offset[cuts], strict=True):
        polygon = _clip_half_plane(polygon, normal, float(limit))
        if len(polygon) < 3:
            return shapely.Polygon()
    return shapely.Polygon(polygon)


def _clip_half_plane(polygon: np.ndarray, normal: np.ndarray, limit: float) -> np.ndarray:
    """The convex ``polygon`` cut to the half plane ``x . normal >= limit``."""
    value = polygon @ normal - limit
    if (value >= 0).all():
        return polygon
    out = []
    for k in range(len(polygon)):
        a, b = polygon[k], polygon[(k + 1) % len(polygon)]
        va, vb = value[k], value[(k + 1) % len(polygon)]
        if va >= 0:
            out.append(a)
        if (va >= 0) != (vb >= 0):
            out.append(a + (b - a) * (va / (va - vb)))
    return np.asarray(out).reshape(-1, 2)


def _corner_contacts(blocked: np.ndarray) -> np.ndarray:
    """``(n, 2)`` lattice points ``(i, j)`` (relative to ``blocked``) where two blocked cells
    touch only at a corner."""
    a, b = blocked[:-1, :-1], blocked[:-1, 1:]
    c, d = blocked[1:, :-1], blocked[1:, 1:]
    i, j = np.nonzero((a & d & ~b & ~c) | (b & c & ~a & ~d))
    return np.column_stack([i + 1.0, j + 1.0])


def _outside_region(blocked: np.ndarray, patches: Iterable[BaseGeometry]) -> np.ndarray:
    """``blocked`` without the cells a patch may reach into (their bounding boxes)."""
    outside = blocked.copy()
    for patch in patches:
        i0, i1, j0, j1 = _cell_range(patch)
        outside[max(i0, 0) : i1, max(j0, 0) : j1] = False
    return outside


def _labels_under(patch: BaseGeometry, component: np.ndarray) -> set[int]:
    """Components of the free cells the patch overlaps (planar lattice coordinates)."""
    ii, jj = _cells_in(component, *_cell_range(patch))
    overlap = shapely.area(shapely.intersection(patch, _squares(ii, jj))) > 1e-9
    return {int(v) for v in component[ii[overlap], jj[overlap]]}


def _cell_range(geometry: BaseGeometry) -> tuple[int, int, int, int]:
    """Rows ``i0:i1`` and columns ``j0:j1`` of the cells under a planar lattice geometry."""
    x0, y0, x1, y1 = geometry.bounds
    return math.floor(-y1), math.ceil(-y0), math.floor(x0), math.ceil(x1)


def _cells_in(mask: np.ndarray, i0: int, i1: int, j0: int, j1: int) -> tuple[np.ndarray, ...]:
    """Row and column indices of the set cells of ``mask`` in a window (clipped to it)."""
    i0, j0 = max(i0, 0), max(j0, 0)
    ii, jj = np.nonzero(mask[i0:i1, j0:j1])
    return ii + i0, jj + j0


def _squares(ii: np.ndarray, jj: np.ndarray) -> np.ndarray:
    """Cells ``(ii, jj)`` as unit squares in planar lattice coordinates ``(j, -i)``."""
    return shapely.box(jj, -(ii + 1.0), jj + 1.0, -ii.astype(float))


def _to_map_frame(grid: OccupancyGrid, geometry: BaseGeometry) -> BaseGeometry:
    """Planar padded lattice coordinates ``(j, -i)`` to the map frame."""
    return shapely.transform(geometry, grid.planar_to_map)


def _nearest_blocked(
    raw_blocked: np.ndarray, grid: OccupancyGrid, point: np.ndarray, robot_radius: float
) -> tuple[float, str]:
    """Distance (metres) from ``point`` to the nearest raw blocked cell square, and its kind."""
    reach = math.ceil(robot_radius / grid.resolution) + 2
    r0, c0 = math.floor(point[0]), math.floor(point[1])
    ii, jj = _cells_in(raw_blocked, r0 - reach, r0 + reach + 1, c0 - reach, c0 + reach + 1)
    di = np.maximum(np.maximum(ii - point[0], point[0] - (ii + 1)), 0)
    dj = np.maximum(np.maximum(jj - point[1], point[1] - (jj + 1)), 0)
    dist = np.hypot(di, dj)
    k = int(np.argmin(dist))
    rows, cols = grid.shape
    r, c = ii[k] - 1, jj[k] - 1
    if not (0 <= r < rows and 0 <= c < cols):
        kind = "the edge"
    else:
        kind = "an occupied cell" if grid.state[r, c] == OCCUPIED else "an unknown cell"
    return float(dist[k]) * grid.resolution, kind


def _no_way_out(
    grid: OccupancyGrid, xy: np.ndarray, name: str, robot_radius: float, patched: bool
) -> str:
    """The true reason a terminal that keeps the radius from every blocked cell is refused.

    ``patched`` says whether it got a patch at all (see :func:`_terminal_patch`).
    """
    where = _where(grid, xy, name)
    if not patched:
        # Only at radius 0, next to a point where two blocked squares touch: the square left
        # out there (CONTACT_GAP) holds it.
        return (
            f"{where} lies within {CONTACT_GAP:g} of a cell of a point where blocked cells of "
            f"map {grid.name} touch at a corner: that gap has zero width and is closed to "
            "every robot"
        )
    reach = math.ceil(robot_radius / grid.resolution) + 2
    return (
        f"{where} has no way out on map {grid.name}: the space around it that keeps the robot "
        f"radius {robot_radius:g} meets none of the cells the grid leaves free for the robot "
        f"within {reach} cells (the grid blocks every cell any point of which is nearer than "
        "the radius to a blocked cell, and one free cell where blocked cells touch at a corner)"
    )


def _origin(label: str) -> str:
    """``the start``, or a fleet's first robot's start (``robot r1 start``)."""
    return "the start" if label == "start" else label


def _where(
    grid: OccupancyGrid,
    xy: np.ndarray | None,
    name: str,
    lattice: np.ndarray | None = None,
) -> str:
    if xy is None:
        assert lattice is not None
        x, y = grid.padded_to_map(np.asarray(lattice[0]), np.asarray(lattice[1]))
        xy = np.array([float(x), float(y)])
    return f"{name} at ({float(xy[0]):g}, {float(xy[1]):g})"


# --- outlines -----------------------------------------------------------------------------


def _polygons(
    grid: OccupancyGrid, rings: list[np.ndarray], labels: list[int], shell: list[bool]
) -> BaseGeometry:
    """Rings in planar lattice coordinates to map-frame polygons, one per component.

    ``shell`` says which rings are exteriors (counter-clockwise before simplification, which may
    have flattened a small one).
    """
    if not rings:
        return shapely.MultiPolygon()
    points = np.concatenate(rings)
    coords_all = grid.planar_to_map(points)  # all rings in one call
    ends = np.cumsum([len(r) for r in rings]).tolist()
    moved = [coords_all[e - len(r) : e] for r, e in zip(rings, ends, strict=True)]
    by_label: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for coords, label, outer in zip(moved, labels, shell, strict=True):
        shells, holes = by_label.setdefault(label, ([], []))
        (shells if outer else holes).append(coords)
    polygons = []
    for shells, holes in by_label.values():
        shells = [s for s in shells if len(s) >= 3]
        if not shells:
            # A component a few cells across whose outline the simplification cut down to a
            # line: it had less free area than the error bound allows to keep (never a
            # terminal's: chords never cut near terminals).
            continue
        if len(shells) == 1:
            inner = _linear_rings(holes) if holes else None
            polygons.append(shapely.polygons(_linear_rings(shells)[0], holes=inner))
        else:  # cannot happen for one component; keep whatever the rings say
            polygons.extend(shapely.Polygon(s) for s in shells)
    if len(polygons) == 1:
        return polygons[0]
    return shapely.MultiPolygon(polygons)
