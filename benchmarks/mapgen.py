"""Random obstacle fields for the geometry benchmarks (never imported by the package).

Obstacles are random star-shaped polygons (convex or not), each inside its own cell of a square
grid with a margin, so they never overlap or touch: every peer (pyvisgraph, extremitypathfinder)
accepts the map as it is and all tools solve exactly the same problem.
"""

from __future__ import annotations

import math

import numpy as np

from mdpp_opt.instance import Instance, Task


def random_field(
    n_obstacles: int,
    n_terminals: int,
    *,
    vertices: int = 6,
    nonconvex: float = 0.5,
    seed: int = 0,
    cell: float = 10.0,
    robot_radius: float = 0.0,
) -> Instance:
    """A square map with ``n_obstacles`` disjoint polygons and ``n_terminals`` free points.

    Parameters
    ----------
    n_obstacles
        Obstacles, one per grid cell (the grid is the smallest square that holds them).
    n_terminals
        Start, tasks and end together (at least 2); the end differs from the start.
    vertices
        Vertices of each obstacle.
    nonconvex
        Fraction of obstacles whose radii vary enough to make them non-convex.
    seed
        Seed of the random generator; the same seed gives the same map.
    cell
        Side of a grid cell (the map is ``side * cell`` wide).
    robot_radius
        The robot's radius; terminals keep more than that from the obstacles.
    """
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n_obstacles))
    cells = rng.permutation(side * side)[:n_obstacles]
    obstacles = []
    for c in cells:
        cx, cy = (c % side + 0.5) * cell, (c // side + 0.5) * cell
        # Sorted random angles make a star-shaped (hence simple) polygon around the centre.
        angles = np.sort(rng.uniform(0, 2 * math.pi, vertices))
        # Spread the angles a little so no two vertices nearly coincide.
        angles = 0.7 * angles + 0.3 * (2 * math.pi * np.arange(vertices) / vertices)
        if rng.random() < nonconvex:
            radii = rng.uniform(0.12, 0.4, vertices) * cell
        else:
            radii = np.full(vertices, rng.uniform(0.25, 0.4) * cell)
        ring = np.column_stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)])
        obstacles.append(tuple((float(x), float(y)) for x, y in ring))
    terminals = _free_points(rng, obstacles, n_terminals, side * cell, 1.1 * robot_radius)
    start, *tasks, end = terminals
    return Instance(
        name=f"field-{n_obstacles}-{n_terminals}-{seed}",
        start=start,
        end=end,
        tasks=tuple(Task(p) for p in tasks),
        obstacles=tuple(obstacles),
        robot_radius=robot_radius,
    )


def _free_points(
    rng: np.random.Generator, obstacles: list, count: int, width: float, clearance: float
) -> list[tuple[float, float]]:
    import shapely

    blocked = shapely.unary_union([shapely.Polygon(o) for o in obstacles])
    # Keep a small gap to the obstacles so points are comfortably in free space for every peer.
    blocked = blocked.buffer(max(clearance, 0.01 * width / max(1, math.sqrt(len(obstacles)))))
    shapely.prepare(blocked)
    points: list[tuple[float, float]] = []
    while len(points) < count:
        xy = rng.uniform(0, width, (4 * count, 2))
        ok = ~shapely.intersects(blocked, shapely.points(xy))
        points.extend((float(x), float(y)) for x, y in xy[ok])
    return points[:count]
