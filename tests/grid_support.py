"""Occupancy grids built in memory for the map tests, and the clearance check against raw cells."""

from __future__ import annotations

import numpy as np
import shapely

from mdpp_opt.instance import Instance, Task
from mdpp_opt.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def grid_from_rows(
    rows: list[str],
    resolution: float = 1.0,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> OccupancyGrid:
    """A grid drawn as text, top row first: ``.`` free, ``#`` occupied, ``?`` unknown."""
    codes = {".": FREE, "#": OCCUPIED, "?": UNKNOWN}
    state = np.array([[codes[ch] for ch in row] for row in rows], dtype=np.uint8)
    return grid_from_state(state, resolution, origin)


def grid_from_state(
    state: np.ndarray,
    resolution: float = 1.0,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> OccupancyGrid:
    state = np.array(state, dtype=np.uint8)
    grey = np.where(state == FREE, 254, np.where(state == OCCUPIED, 0, 205)).astype(np.uint8)
    state.setflags(write=False)
    grey.setflags(write=False)
    return OccupancyGrid(
        source="test.yaml",
        image="test.pgm",
        resolution=resolution,
        origin=origin,
        state=state,
        grey=grey,
    )


def map_instance(
    grid: OccupancyGrid,
    start: tuple[float, float],
    end: tuple[float, float],
    tasks: list[tuple[float, float]],
    robot_radius: float = 0.0,
    unknown_free: bool = False,
) -> Instance:
    return Instance(
        name="grid",
        start=start,
        end=end,
        tasks=tuple(Task(t) for t in tasks),
        robot_radius=robot_radius,
        grid=grid,
        unknown_free=unknown_free,
    )


def cell_center(grid: OccupancyGrid, row: int, col: int) -> tuple[float, float]:
    x, y = grid.to_map(np.array(row + 0.5), np.array(col + 0.5))
    return (float(x), float(y))


def blocked_squares(grid: OccupancyGrid, unknown_free: bool = False) -> np.ndarray:
    """Every blocked cell of the raw grid as a map-frame square, plus a frame of squares one
    cell wide around the image (outside is blocked)."""
    blocked = grid.state == OCCUPIED if unknown_free else grid.state != FREE
    padded = np.pad(blocked, 1, constant_values=True)
    i, j = np.nonzero(padded)
    i, j = i - 1.0, j - 1.0  # lattice of the image
    corners = [grid.to_map(i + di, j + dj) for di, dj in ((0, 0), (0, 1), (1, 1), (1, 0))]
    rings = np.stack([np.column_stack(c) for c in corners], axis=1)
    return shapely.polygons(rings)


def clearance(geometry: shapely.Geometry, squares: np.ndarray) -> float:
    """Smallest distance from ``geometry`` to any of ``squares`` (0 when they overlap)."""
    tree = shapely.STRtree(squares)
    near = tree.query(geometry, predicate="dwithin", distance=1e9)
    if len(near) == 0:
        return float("inf")
    return float(np.min(shapely.distance(geometry, squares[near])))


def overlap_area(geometry: shapely.Geometry, squares: np.ndarray) -> float:
    """Area ``geometry`` shares with the squares' interiors (shrunk by 1e-7 of their side).

    The shrink keeps GEOS's overlay robust: a free-space edge running along a cell's edge in a
    rotated frame is collinear with it only up to rounding, and GEOS then sometimes returns the
    whole cell as the intersection although the cell's centre lies outside the geometry.
    """
    side = float(np.sqrt(np.max(shapely.area(squares)))) if len(squares) else 0.0
    inner = shapely.buffer(squares, -1e-7 * side, join_style="mitre")
    return float(np.sum(shapely.area(shapely.intersection(geometry, inner))))
