"""Shared helpers of the geometry tests: a brute-force F, path checks and random maps.

The brute-force reference deliberately shares nothing with the fast path but the free-space
model: every ring vertex of free space is a node (no reflex-corner selection, no tangency, no
occluders, no wall grid), every pair is tested with ``shapely.covers``, then Dijkstra runs over
the dense matrix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from hypothesis import assume
from hypothesis import strategies as st
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

from mdpp_opt.errors import InstanceError
from mdpp_opt.geometry.distances import DistanceMatrix
from mdpp_opt.geometry.freespace import FreeSpace, build_free_space
from mdpp_opt.geometry.reference import brute_force_visibility
from mdpp_opt.instance import Instance, Task
from tests.random_maps import clear_point, clear_region

Point = tuple[float, float]


def free_space_vertices(free: FreeSpace) -> np.ndarray:
    """Every distinct vertex of every ring of free space."""
    rings = [
        np.asarray(ring.coords, dtype=float)[:-1]
        for polygon in getattr(free.region, "geoms", [free.region])
        for ring in (polygon.exterior, *polygon.interiors)
    ]
    if not rings:
        return np.empty((0, 2))
    return np.unique(np.concatenate(rings), axis=0)


def brute_force_f(free: FreeSpace, terminals: np.ndarray) -> np.ndarray:
    """Reference F: all-vertex visibility by shapely, then Dijkstra over the dense matrix."""
    terminals = np.asarray(terminals, dtype=float).reshape(-1, 2)
    points = np.concatenate([free_space_vertices(free), terminals])
    e = brute_force_visibility(free, points)
    # csgraph_from_dense with an inf null value keeps zero-length edges (coincident nodes).
    graph = csgraph_from_dense(e, null_value=np.inf)
    at = np.arange(len(points) - len(terminals), len(points))
    f = dijkstra(graph, directed=False, indices=at)[:, at]
    same = np.all(terminals[:, None, :] == terminals[None, :, :], axis=2)
    f[same] = 0.0
    return f


def assert_same_f(fast: np.ndarray, reference: np.ndarray, rel: float = 1e-9) -> None:
    """Equal reachability pattern, and equal finite entries up to ``rel`` of the largest."""
    assert np.array_equal(np.isfinite(fast), np.isfinite(reference)), (fast, reference)
    finite = np.isfinite(fast)
    if finite.any():
        scale = max(1.0, float(np.abs(reference[finite]).max()))
        np.testing.assert_allclose(fast[finite], reference[finite], rtol=rel, atol=rel * scale)


def path_length(path: np.ndarray) -> float:
    """Euclidean length of a polyline."""
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def map_extent_of(instance: Instance) -> float:
    """Largest coordinate span of the instance (for scale-relative test tolerances)."""
    pts = [*instance.terminals, *(p for r in instance.obstacles for p in r)]
    if instance.boundary:
        pts.extend(instance.boundary)
    xy = np.asarray(pts, dtype=float)
    return float(max(1e-300, np.max(xy.max(axis=0) - xy.min(axis=0))))


def check_paths(instance: Instance, matrix: DistanceMatrix) -> None:
    """Every finite F entry expands to a polyline of that length that keeps its clearance.

    Clearance: at least the robot radius (up to a tiny relative tolerance) from every original
    obstacle, and for a point robot no segment enters an obstacle's interior; the path stays
    inside the boundary by the radius too.
    """
    extent = map_extent_of(instance)
    slack = 1e-7 * extent
    radius = instance.robot_radius
    obstacles = [shapely.Polygon(r) for r in instance.obstacles]
    merged = shapely.unary_union(obstacles) if obstacles else None
    core = merged.buffer(-slack) if merged is not None else None
    boundary = shapely.Polygon(instance.boundary) if instance.boundary else None
    k = matrix.size
    for i in range(k):
        for j in range(k):
            f = matrix.distances[i, j]
            if not math.isfinite(f):
                continue
            path = matrix.path(i, j)
            assert np.array_equal(path[0], matrix.terminals[i])
            assert np.array_equal(path[-1], matrix.terminals[j])
            assert path_length(path) == _approx(f, extent)
            if len(path) < 2 or path_length(path) == 0:
                continue
            line = shapely.LineString(path)
            if radius > 0:
                for n, poly in enumerate(obstacles):
                    gap = poly.distance(line)
                    assert gap >= radius - slack, (i, j, n, gap)
                if boundary is not None:
                    assert boundary.exterior.distance(line) >= radius - slack
            elif core is not None:
                assert not core.intersects(line), (i, j, path)
            if boundary is not None:
                assert boundary.buffer(slack).covers(line)


def _approx(value: float, extent: float) -> Any:
    import pytest

    return pytest.approx(value, rel=1e-9, abs=1e-9 * extent)


def settle_instance(
    points: Sequence[Point],
    obstacles: Sequence[Sequence[Point]],
    boundary: Sequence[Point] | None = None,
    radius: float = 0.0,
) -> tuple[Instance, FreeSpace]:
    """An instance whose terminals are the given points that lie in free space (others dropped).

    Rejects the example (``hypothesis.assume``) when fewer than two points are left.
    """
    pts = list(points)
    obstacles = tuple(tuple(map(tuple, o)) for o in obstacles)
    while True:
        assume(len(pts) >= 2)
        instance = Instance(
            name="random",
            start=pts[0],
            end=pts[-1],
            tasks=tuple(Task(p) for p in pts[1:-1]),
            obstacles=obstacles,
            boundary=None if boundary is None else tuple(map(tuple, boundary)),
            robot_radius=radius,
        )
        try:
            return instance, build_free_space(instance)
        except InstanceError as error:
            label = error.element or ""
            if label == "start":
                pts.pop(0)
            elif label == "end":
                pts.pop()
            else:
                pts.pop(int(label.split()[1]) + 1)


def star_polygon(cx: float, cy: float, radii: Sequence[float], turn: float) -> list[Point]:
    """A star-shaped (so simple) polygon: vertex ``i`` at angle ``turn + 2 pi i / n``."""
    angles = [turn + 2 * math.pi * i / len(radii) for i in range(len(radii))]
    return [
        (cx + r * math.cos(a), cy + r * math.sin(a)) for r, a in zip(radii, angles, strict=True)
    ]


@st.composite
def float_maps(draw: st.DrawFn, max_obstacles: int = 5, radius: bool = True) -> dict[str, Any]:
    """Random star polygons (convex when the radii are equal), overlapping freely.

    Points that land in an obstacle (or too close to one, or outside the boundary) are moved to
    the nearest point well clear of them (:func:`~tests.random_maps.clear_point`), so almost
    every example keeps all its points. Returns keyword arguments of :func:`settle_instance`.
    """
    obstacles = []
    for _ in range(draw(st.integers(1, max_obstacles))):
        n = draw(st.integers(3, 7))
        convex = draw(st.booleans())
        r = draw(st.floats(0.5, 3.0))
        radii = [r] * n if convex else [draw(st.floats(0.3, 3.0)) for _ in range(n)]
        cx, cy = draw(st.floats(0, 10)), draw(st.floats(0, 10))
        obstacles.append(star_polygon(cx, cy, radii, draw(st.floats(0, 2 * math.pi))))
    boundary = draw(
        st.sampled_from(
            [
                None,
                [(-2, -2), (12, -2), (12, 12), (-2, 12)],
                # Non-convex: an L with its reflex corner inside the field.
                [(-2, -2), (12, -2), (12, 5), (5, 5), (5, 12), (-2, 12)],
            ]
        )
    )
    robot = draw(st.sampled_from([0.0, 0.0, 0.15])) if radius else 0.0
    coordinate = st.floats(-1.5, 11.5)
    region = clear_region(obstacles, boundary, robot, shapely.box(-1.5, -1.5, 11.5, 11.5))
    spot = st.tuples(coordinate, coordinate).map(lambda p: clear_point(region, p))
    points = draw(st.lists(spot, min_size=2, max_size=7))
    return {"points": points, "obstacles": obstacles, "boundary": boundary, "radius": robot}


def scaled(instance: Instance, factor: float, offset: Point = (0.0, 0.0)) -> Instance:
    """The same map in other units: every coordinate times ``factor``, then shifted."""

    def move(p: Point) -> Point:
        return (p[0] * factor + offset[0], p[1] * factor + offset[1])

    return Instance(
        name=instance.name,
        start=move(instance.start),
        end=move(instance.end),
        tasks=tuple(Task(move(t.xy), t.id) for t in instance.tasks),
        obstacles=tuple(tuple(move(p) for p in ring) for ring in instance.obstacles),
        boundary=None if instance.boundary is None else tuple(move(p) for p in instance.boundary),
        robot_radius=instance.robot_radius * factor,
    )
