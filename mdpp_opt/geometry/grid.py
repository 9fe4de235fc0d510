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
   holding no terminal), repeated until none is left. After this, free cells connect through
   edges only and every free-space outline is a simple ring.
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
   When chords of different rings meet (the polygon is not valid), the result is intersected
   with the exact outline, which keeps it conservative by construction.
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
from mdpp_opt.geometry.inflation import _inflate as inflate_polygon
from mdpp_opt.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

SIMPLIFY_DEPTH = 1.0
"""Cells of free space a simplifying chord may cut off, at most (the error bound)."""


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
                    f"{_where(grid, terminals[index], names[index])} has no way out on map "
                    f"{grid.name}: the free space around it is too narrow for the robot "
                    f"(radius {robot_radius:g}), or blocked cells touch at a corner there",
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
    simplified = simplify_rings(rings, SIMPLIFY_DEPTH, protected)
    shell = [_signed_area(ring) > 0 for ring in rings]
    exact = _polygons(grid, rings, ring_labels, shell)
    region = _polygons(grid, simplified, ring_labels, shell)
    if patches:
        # Terminals clear of every blocked cell whose own cell is not (the grid's inflation is
        # up to a cell too cautious): their exact free neighbourhood joins the region.
        around = shapely.union_all([_to_map_frame(grid, p) for p in patches.values()])
        exact = _polygonal(shapely.union(exact, around))
        region = _polygonal(shapely.union(region, around))
    repaired = False
    if not region.is_valid:
        # Chords of different rings (or of one ring across a narrow gap) met: the outline is
        # no longer a valid polygon. Intersecting with the exact outline keeps only what is
        # truly free, whatever the crossing.
        region = shapely.intersection(shapely.make_valid(region), exact)
        region = _polygonal(region)
        repaired = True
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
        reflex_before=sum(_reflex_count(r) for r in rings),
        reflex_after=sum(_reflex_count(r) for r in simplified),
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
    """Block one free cell of every 2 x 2 block whose blocked cells touch only at a corner."""
    for _ in range(blocked.size):
        a, b = blocked[:-1, :-1], blocked[:-1, 1:]
        c, d = blocked[1:, :-1], blocked[1:, 1:]
        falling = a & d & ~b & ~c  # blocked top-left and bottom-right
        rising = b & c & ~a & ~d  # blocked top-right and bottom-left
        if not (falling.any() or rising.any()):
            return
        for pattern, first, second in ((falling, (0, 1), (1, 0)), (rising, (0, 0), (1, 1))):
            i, j = np.nonzero(pattern)
            if not len(i):
                continue
            fi, fj = i + first[0], j + first[1]
            if terminal_cells is not None:
                # Keep a terminal's own cell free when the other one will do.
                holds = terminal_cells[fi, fj]
                fi = np.where(holds, i + second[0], fi)
                fj = np.where(holds, j + second[1], fj)
            blocked[fi, fj] = True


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


def _terminal_patch(
    raw_blocked: np.ndarray, point: np.ndarray, radius_cells: float
) -> BaseGeometry | None:
    """The exact free space for the robot around a terminal, in planar lattice coordinates.

    A window of cells around the point minus the blocked squares in it inflated by the radius
    (circumscribed corner fans: :func:`mdpp_opt.geometry.inflation._inflate`, so every point
    of the patch keeps the radius), the piece that holds the point; ``None`` if none does.
    """
    reach = math.ceil(radius_cells) + 2
    r0, c0 = math.floor(point[0]), math.floor(point[1])
    ii, jj = _cells_in(raw_blocked, r0 - reach, r0 + reach + 1, c0 - reach, c0 + reach + 1)
    merged = shapely.union_all(_squares(ii, jj))
    inflated = shapely.union_all(
        [
            inflate_polygon(part, radius_cells)
            for part in getattr(merged, "geoms", [merged])
            if isinstance(part, shapely.Polygon)
        ]
    )
    # Half a cell inside the window's edge: beyond it the squares outside the window count.
    margin = reach - 0.5
    window = shapely.box(
        point[1] - margin, -point[0] - margin, point[1] + margin, -point[0] + margin
    )
    free = shapely.difference(window, inflated)
    at = shapely.Point(point[1], -point[0])
    for piece in getattr(free, "geoms", [free]):
        if isinstance(piece, shapely.Polygon) and piece.covers(at):
            return piece
    return None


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


def trace_rings(
    keep: np.ndarray, component: np.ndarray | None = None
) -> tuple[list[np.ndarray], list[int]]:
    """Outlines of the ``keep`` cells along cell edges, free space on the left.

    ``keep`` is padded (its frame is never kept) and free of corner contacts. Returns the rings
    as ``(n, 2)`` float arrays of corners in planar lattice coordinates ``(x, y) = (j, -i)``
    (padded indices), and for each ring the component label of the cells it bounds (0 without
    ``component``).
    """
    a, b = keep[:-1, :-1], keep[:-1, 1:]
    c, d = keep[1:, :-1], keep[1:, 1:]
    odd = (a ^ b ^ c ^ d).astype(bool)
    vi, vj = np.nonzero(odd)  # row-major: the next corner east is the next one here
    if not len(vi):
        return [], []
    av, bv, cv, dv = a[vi, vj], b[vi, vj], c[vi, vj], d[vi, vj]
    east = bv & ~dv
    west = cv & ~av
    south = dv & ~cv
    count = len(vi)
    index = np.arange(count)
    by_column = np.lexsort((vi, vj))
    column_rank = np.empty(count, dtype=np.int64)
    column_rank[by_column] = index
    successor = np.where(east, index + 1, index - 1)
    down = by_column[np.minimum(column_rank + 1, count - 1)]
    up = by_column[np.maximum(column_rank - 1, 0)]
    vertical = ~(east | west)
    successor = np.where(vertical, np.where(south, down, up), successor)
    # Vertex (vi, vj) of the cut arrays is lattice point (vi + 1, vj + 1) of the padded grid.
    xs = (vj + 1).astype(float)
    ys = -(vi + 1).astype(float)
    cell_i = np.where(east | (vertical & ~south), vi, vi + 1)
    cell_j = np.where(east | south, vj + 1, vj)
    labels = component[cell_i, cell_j] if component is not None else np.zeros(count, int)
    seen = np.zeros(count, bool)
    successor_list = successor.tolist()
    rings: list[np.ndarray] = []
    ring_labels: list[int] = []
    for first in range(count):
        if seen[first]:
            continue
        walk = [first]
        at = successor_list[first]
        while at != first:
            walk.append(at)
            at = successor_list[at]
        order = np.asarray(walk)
        seen[order] = True
        rings.append(np.column_stack([xs[order], ys[order]]))
        ring_labels.append(int(labels[first]))
    return rings, ring_labels


def simplify_rings(
    rings: list[np.ndarray], depth: float, protected: np.ndarray | None = None
) -> list[np.ndarray]:
    """One-sided Douglas-Peucker: rings that only ever lose free space, and at most ``depth``.

    Each ring (free space on its left) is cut at its first vertex and the vertex farthest from
    it into two chains. A chain ``p_a .. p_b`` is replaced by its chord when every vertex lies
    on the chord's right (blocked) side or on it, none farther than ``depth``, and no point of
    ``protected`` lies within ``|p_b - p_a| / 2 + depth`` of the chord's midpoint (the cut-off
    area lies within that ball); otherwise it is split at the vertex farthest on the free side,
    or else at the deepest one, and both halves are tried again. All chains of all rings are
    handled together, one level of the recursion per round of numpy operations.
    """
    if not rings:
        return []
    tree = None
    if protected is not None and len(protected):
        from scipy.spatial import cKDTree

        tree = cKDTree(protected)
    pieces, firsts, lasts, spans = [], [], [], []
    offset = 0
    for ring in rings:
        n = len(ring)
        far = int(np.argmax(np.sum((ring - ring[0]) ** 2, axis=1)))
        pieces.extend([ring, ring[:1]])
        firsts += [offset, offset + far]
        lasts += [offset + far, offset + n]
        spans.append((offset, n))
        offset += n + 1
    points = np.concatenate(pieces)
    keep = np.zeros(len(points), bool)
    a, b = np.asarray(firsts), np.asarray(lasts)
    keep[a] = keep[b] = True
    while len(a):
        inner = b - a - 1
        open_ = inner > 0
        a, b, inner = a[open_], b[open_], inner[open_]
        if not len(a):
            break
        starts = np.concatenate([[0], np.cumsum(inner)[:-1]])
        chain = np.repeat(np.arange(len(a)), inner)
        at = np.arange(int(inner.sum())) - np.repeat(starts, inner) + np.repeat(a + 1, inner)
        chord = points[b] - points[a]
        length = np.hypot(chord[:, 0], chord[:, 1])
        rel = points[at] - points[a][chain]
        # Signed distance from the chord's line: positive on the left (free) side.
        side = (chord[chain, 0] * rel[:, 1] - chord[chain, 1] * rel[:, 0]) / length[chain]
        left = np.maximum.reduceat(side, starts)
        deep = np.maximum.reduceat(-side, starts)
        accept = (left <= 1e-9) & (deep <= depth)
        if tree is not None and accept.any():
            middle = (points[a] + points[b]) / 2
            which = np.flatnonzero(accept)
            near = tree.query_ball_point(
                middle[which], length[which] / 2 + depth, return_length=True
            )
            accept[which[np.asarray(near) > 0]] = False
        split = ~accept
        if not split.any():
            break
        score = np.where(left[chain] > 1e-9, side, -side)
        best = np.maximum.reduceat(score, starts)
        candidate = np.where(score == best[chain], at, np.iinfo(np.int64).max)
        pivot = np.minimum.reduceat(candidate, starts)[split]
        keep[pivot] = True
        a, b = np.concatenate([a[split], pivot]), np.concatenate([pivot, b[split]])
    return [points[o : o + n][keep[o : o + n]] for o, n in spans]


def _reflex_count(ring: np.ndarray) -> int:
    """Vertices where the ring turns right: free-space corners a shortest path can bend at."""
    if len(ring) < 3:
        return 0
    before, after = ring - np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0) - ring
    turn = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    return int(np.count_nonzero(turn < 0))


def _polygons(
    grid: OccupancyGrid, rings: list[np.ndarray], labels: list[int], shell: list[bool]
) -> BaseGeometry:
    """Rings in planar lattice coordinates to map-frame polygons, one per component.

    ``shell`` says which rings are exteriors (counter-clockwise before simplification, which may
    have flattened a small one).
    """
    by_label: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for ring, label, outer in zip(rings, labels, shell, strict=True):
        coords = grid.planar_to_map(ring)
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
            polygons.append(shapely.Polygon(shells[0], holes))
        else:  # cannot happen for one component; keep whatever the rings say
            polygons.extend(shapely.Polygon(s) for s in shells)
    if len(polygons) == 1:
        return polygons[0]
    return shapely.MultiPolygon(polygons)


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _polygonal(geometry: BaseGeometry) -> BaseGeometry:
    """Only the polygons of ``geometry`` (an intersection may leave lines and points)."""
    parts = [g for g in getattr(geometry, "geoms", [geometry]) if isinstance(g, shapely.Polygon)]
    parts += [
        p
        for g in getattr(geometry, "geoms", [])
        if isinstance(g, shapely.MultiPolygon)
        for p in g.geoms
    ]
    if len(parts) == 1:
        return parts[0]
    return shapely.MultiPolygon(parts)
