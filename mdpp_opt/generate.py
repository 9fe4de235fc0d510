"""Random valid instances: obstacles laid out so free space stays connected, terminals inside it.

Every generated instance is *valid* by construction and checked before it is returned: start,
end and all tasks lie in free space (outside the obstacles inflated by the robot radius, inside
the shrunk boundary) and in the same connected piece of it, so every task is reachable. The same
arguments and seed always give the same instance (``numpy.random.default_rng``, whose streams
numpy keeps stable across platforms; coordinates rounded to 1/1000 so files are short and exact).

Kinds:

``convex``
    Convex polygons (3 to 8 vertices on a rotated ellipse), one per cell of a jittered grid.
``nonconvex``
    Star-shaped polygons whose vertices alternate between an outer and an inner radius, so every
    one has reflex corners; one per cell of a jittered grid.
``warehouse``
    Shelves in pairs touching back to back (merged into one obstacle by the planner), in rows
    and columns separated by aisles; tasks are pick points in front of a shelf face; the route
    is a closed tour from a dock in the lower left corner.

In the grid kinds, cells are large enough that neighbouring obstacles always leave a passage
wider than the robot, so free space is connected whatever the seed.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from mdpp_opt.instance import Instance, Point, Ring, Task
from mdpp_opt.occupancy import OccupancyGrid

KINDS = ("convex", "nonconvex", "warehouse")

_DIGITS = 3
"""Coordinates are rounded to this many decimals: readable files, identical on every machine."""

_MAX_ROUNDS = 200
"""Rounds of rejection sampling before giving up (never reached for the layouts used here)."""


def generate_instance(
    obstacles: int,
    tasks: int,
    seed: int = 0,
    robot_radius: float = 0.0,
    kind: str = "convex",
    name: str | None = None,
) -> Instance:
    """A random valid instance.

    Parameters
    ----------
    obstacles
        Number of obstacle polygons (for ``warehouse``: shelves).
    tasks
        Number of task points.
    seed
        Seed of the random generator: equal arguments give equal instances.
    robot_radius
        Robot radius written into the instance; the layout widens its passages to match.
    kind
        ``"convex"``, ``"nonconvex"`` or ``"warehouse"`` (see the module notes).
    name
        Instance name; by default it spells out the arguments, e.g. ``convex-20o-50t-s7``.

    Raises
    ------
    ValueError
        For negative counts, a negative or non-finite radius, or an unknown kind.
    """
    if obstacles < 0 or tasks < 0:
        raise ValueError(f"obstacles and tasks must not be negative, got {obstacles}, {tasks}")
    if not (math.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot radius must be finite and non-negative, got {robot_radius}")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r} (choose from {', '.join(KINDS)})")
    rng = np.random.default_rng(seed)
    label = name or f"{kind}-{obstacles}o-{tasks}t-s{seed}"
    if kind == "warehouse":
        boundary, rings, start, end, faces = _warehouse(obstacles, robot_radius)
    else:
        boundary, rings, start, end = _grid(obstacles, robot_radius, kind, rng)
        faces = None
    layout = Instance(
        name=label,
        start=start,
        end=end,
        tasks=(),
        obstacles=tuple(rings),
        boundary=boundary,
        robot_radius=robot_radius,
    )
    points = _sample_tasks(layout, tasks, rng, faces)
    instance = Instance(
        name=label,
        start=start,
        end=end,
        tasks=tuple(Task(p) for p in points),
        obstacles=layout.obstacles,
        boundary=boundary,
        robot_radius=robot_radius,
    )
    from mdpp_opt.geometry.freespace import free_space_of

    # Belt and braces: the sampler already kept only free points; this is the reader's own check
    # (and planning the instance in this process reuses the free space it builds).
    free_space_of(instance)
    return instance


def _grid(
    count: int, radius: float, kind: str, rng: np.random.Generator
) -> tuple[Ring, list[Ring], Point, Point]:
    """Obstacles one per grid cell; start lower left, end upper right, both in the margin."""
    cols = max(1, math.ceil(math.sqrt(count)))
    rows = max(1, math.ceil(count / cols))
    # An obstacle stays within 0.45 cell of its cell centre, so neighbours are at least 0.1 cell
    # apart: that gap must exceed the robot's diameter with room to spare.
    cell = max(10.0, 30.0 * radius + 5.0)
    margin = 0.25 * cell
    width, height = cols * cell, rows * cell
    boundary = _rounded_ring(
        [
            (-margin, -margin),
            (width + margin, -margin),
            (width + margin, height + margin),
            (-margin, height + margin),
        ]
    )
    cells = rng.permutation(cols * rows)[:count]
    rings = []
    for index in sorted(int(c) for c in cells):
        cx = (index % cols + 0.5) * cell + rng.uniform(-0.1, 0.1) * cell
        cy = (index // cols + 0.5) * cell + rng.uniform(-0.1, 0.1) * cell
        size = rng.uniform(0.2, 0.35) * cell
        ring = _convex(rng, cx, cy, size) if kind == "convex" else _star(rng, cx, cy, size)
        rings.append(ring)
    start = _rounded((-margin / 2, -margin / 2))
    end = _rounded((width + margin / 2, height + margin / 2))
    return boundary, rings, start, end


def _convex(rng: np.random.Generator, cx: float, cy: float, size: float) -> Ring:
    """3 to 8 points at sorted angles on a rotated ellipse: a convex polygon."""
    n = int(rng.integers(3, 9))
    angles = np.sort(rng.uniform(0, 2 * math.pi, n))
    # Spread the angles a little so no side is degenerate (a sliver would round to a line).
    angles = np.sort((angles + np.arange(n) * (2 * math.pi / n)) % (2 * math.pi))
    a, b = size, size * rng.uniform(0.45, 1.0)
    turn = rng.uniform(0, math.pi)
    x, y = a * np.cos(angles), b * np.sin(angles)
    ring = _rounded_ring(
        list(
            zip(
                cx + x * math.cos(turn) - y * math.sin(turn),
                cy + x * math.sin(turn) + y * math.cos(turn),
                strict=True,
            )
        )
    )
    return ring if _simple(ring) else _square(cx, cy, size)


def _star(rng: np.random.Generator, cx: float, cy: float, size: float) -> Ring:
    """Vertices alternating between an outer and an inner radius around the centre."""
    n = 2 * int(rng.integers(3, 6))
    base = rng.uniform(0, 2 * math.pi)
    angles = base + (np.arange(n) + rng.uniform(-0.25, 0.25, n)) * (2 * math.pi / n)
    outer = rng.uniform(0.8, 1.0, n) * size
    inner = rng.uniform(0.3, 0.55, n) * size
    radii = np.where(np.arange(n) % 2 == 0, outer, inner)
    ring = _rounded_ring(
        list(zip(cx + radii * np.cos(angles), cy + radii * np.sin(angles), strict=True))
    )
    return ring if _simple(ring) else _square(cx, cy, size)


def _square(cx: float, cy: float, size: float) -> Ring:
    h = size / 2
    return _rounded_ring([(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)])


def _warehouse(
    count: int, radius: float
) -> tuple[Ring, list[Ring], Point, Point, list[tuple[Point, Point, Point]]]:
    """Shelf pairs touching back to back, in a grid of blocks separated by aisles.

    Returns the boundary, the shelves, start and end (the dock, a closed tour) and the pick
    faces: for each outward shelf side, its two ends and the unit normal pointing into the aisle.
    """
    shelf_w, shelf_h = 6.0, 1.2
    aisle = max(3.0, 4.0 * radius + 2.0)
    blocks = math.ceil(count / 2)
    cols = max(1, math.ceil(math.sqrt(blocks / 2)))
    rows = max(1, math.ceil(blocks / cols))
    pitch_x, pitch_y = shelf_w + aisle, 2 * shelf_h + aisle
    # The dock strip along the bottom is where the robot starts and ends.
    dock = aisle + 2.0
    width = cols * pitch_x + aisle
    height = dock + rows * pitch_y
    boundary = _rounded_ring([(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)])
    rings: list[Ring] = []
    faces: list[tuple[Point, Point, Point]] = []
    for s in range(count):
        block, upper = divmod(s, 2)
        col, row = block % cols, block // cols
        x0 = aisle + col * pitch_x
        y0 = dock + row * pitch_y + upper * shelf_h
        rings.append(
            _rounded_ring(
                [(x0, y0), (x0 + shelf_w, y0), (x0 + shelf_w, y0 + shelf_h), (x0, y0 + shelf_h)]
            )
        )
        # A lone last shelf has both long sides open; a pair only its outer sides.
        lone = upper == 0 and s == count - 1
        if upper == 0:
            faces.append(((x0, y0), (x0 + shelf_w, y0), (0.0, -1.0)))
        if upper == 1 or lone:
            top = y0 + shelf_h
            faces.append(((x0, top), (x0 + shelf_w, top), (0.0, 1.0)))
    start = _rounded((aisle / 2 + radius, dock / 2))
    return boundary, rings, start, start, faces


def _sample_tasks(
    layout: Instance,
    count: int,
    rng: np.random.Generator,
    faces: list[tuple[Point, Point, Point]] | None,
) -> list[Point]:
    """Rejection-sample ``count`` points in the start's piece of free space, in bulk."""
    from mdpp_opt.geometry.freespace import build_free_space

    if count == 0:
        return []
    free = build_free_space(layout)
    start = shapely.Point(layout.start)
    pieces = [g for g in getattr(free.region, "geoms", [free.region])]
    piece = min(pieces, key=lambda g: g.distance(start))
    shapely.prepare(piece)
    x0, y0, x1, y1 = piece.bounds
    clearance = 0.3 + 0.5 * layout.robot_radius
    found: list[Point] = []
    for _ in range(_MAX_ROUNDS):
        need = count - len(found)
        batch = max(64, 2 * need)
        if faces:
            which = rng.integers(0, len(faces), batch)
            along = rng.uniform(0.05, 0.95, batch)
            depth = layout.robot_radius + clearance + rng.uniform(0.0, 0.5, batch)
            a = np.asarray([faces[i][0] for i in which])
            b = np.asarray([faces[i][1] for i in which])
            normal = np.asarray([faces[i][2] for i in which])
            xy = a + along[:, None] * (b - a) + depth[:, None] * normal
        else:
            xy = np.column_stack([rng.uniform(x0, x1, batch), rng.uniform(y0, y1, batch)])
        xy = np.round(xy, _DIGITS)
        # Strictly inside the piece, so rounding or tolerance never puts a task on the fence.
        inside = shapely.contains_xy(piece, xy[:, 0], xy[:, 1])
        found.extend((float(x), float(y)) for x, y in xy[inside][:need])
        if len(found) == count:
            return found
    raise RuntimeError("could not place the tasks in free space")  # pragma: no cover


def _simple(ring: Ring) -> bool:
    polygon = shapely.Polygon(ring)
    return len(set(ring)) >= 3 and polygon.is_valid and polygon.area > 0


def _rounded(point: tuple[float, float]) -> Point:
    return (round(float(point[0]), _DIGITS), round(float(point[1]), _DIGITS))


def _rounded_ring(points: list[tuple[float, float]]) -> Ring:
    return tuple(_rounded(p) for p in points)


def generate_map_instance(
    grid: OccupancyGrid,
    tasks: int,
    seed: int = 0,
    robot_radius: float = 0.0,
    unknown_free: bool = False,
    name: str | None = None,
) -> Instance:
    """Tasks sampled in the free space of an occupancy grid that the robot can reach.

    Start (the dock, also the end: a closed round) and tasks are drawn uniformly among the
    cells of the largest connected free component for a robot of this radius (see
    :func:`mdpp_opt.geometry.grid.reachable_cells`), each at a random point of its cell at
    least a tenth of a cell from the cell's edges, so rounding to 1/1000 keeps it in its cell.

    Raises
    ------
    ValueError
        For a negative count or radius, or a map with no free cell left for the robot.
    """
    from mdpp_opt.geometry.grid import reachable_cells

    if tasks < 0:
        raise ValueError(f"tasks must not be negative, got {tasks}")
    if not (math.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot radius must be finite and non-negative, got {robot_radius}")
    cells = np.argwhere(reachable_cells(grid, robot_radius, unknown_free))
    if len(cells) == 0:
        raise ValueError(
            f"map {grid.name} has no free cell a robot of radius {robot_radius:g} fits in"
        )
    rng = np.random.default_rng(seed)
    picked = cells[rng.integers(0, len(cells), tasks + 1)]
    offset = rng.uniform(0.1, 0.9, (tasks + 1, 2))
    x, y = grid.to_map(picked[:, 0] + offset[:, 0], picked[:, 1] + offset[:, 1])
    points = [_rounded((float(a), float(b))) for a, b in zip(x, y, strict=True)]
    stem = grid.name.rsplit(".", 1)[0]
    instance = Instance(
        name=name or f"{stem}-{tasks}t-s{seed}",
        start=points[0],
        end=points[0],
        tasks=tuple(Task(p) for p in points[1:]),
        robot_radius=robot_radius,
        grid=grid,
        unknown_free=unknown_free,
    )
    from mdpp_opt.geometry.freespace import free_space_of

    free_space_of(instance)  # the reader's own check, as for the polygon kinds
    return instance
