"""Hypothesis strategy for small random maps with awkward features.

Obstacles sit on an integer grid so that they often touch, overlap or share edges; terminals are
drawn from random points, obstacle vertices and edge midpoints (on the boundary of an
obstacle), so every awkward case the exact visibility rule must decide comes up often.

Terminals are drawn where the map accepts them, so that almost every example reaches the
assertions: a point robot's terminals outside obstacle interiors, a disk robot's moved out of
the obstacles' reach (:func:`clear_point`) rather than refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import shapely
from hypothesis import strategies as st
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

Point = tuple[float, float]

CLEARANCE_FACTOR = 1.05
"""Terminals of a disk robot keep this many radii from the obstacles: the inflated outline
reaches at most ``1 / cos(pi / 16) = 1.0196`` radii at corners (``ARC_SIDES``)."""

CLEARANCE_MARGIN = 0.01
"""And this much more, so that no rounding puts a moved terminal on the margin."""


def clear_region(
    obstacles: Sequence[Sequence[Point]],
    boundary: Sequence[Point] | None,
    radius: float,
    frame: BaseGeometry,
) -> BaseGeometry:
    """Where in ``frame`` a terminal is well clear of every obstacle and of the boundary."""
    reach = CLEARANCE_FACTOR * radius + CLEARANCE_MARGIN
    region = frame
    if boundary is not None:
        region = region.intersection(shapely.Polygon(boundary).buffer(-reach))
    if obstacles:
        blocked = shapely.unary_union([shapely.Polygon(p) for p in obstacles])
        region = region.difference(blocked.buffer(reach))
    return region


def clear_point(region: BaseGeometry, point: Point) -> Point:
    """``point`` if it lies in ``region``, else the nearest point of ``region`` (unless empty).

    Moving a terminal that landed in an obstacle out of it keeps the example instead of
    rejecting it, and the moved terminals crowd the obstacles' margins: awkward cases too.
    """
    if region.is_empty or region.covers(shapely.Point(point)):
        return point
    nearest = nearest_points(region, shapely.Point(point))[0]
    return (nearest.x, nearest.y)


SHAPES = {
    "square": [(0, 0), (2, 0), (2, 2), (0, 2)],
    "bar": [(0, 0), (4, 0), (4, 1), (0, 1)],
    "triangle": [(0, 0), (3, 0), (1, 2)],
    "ell": [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)],
    "cup": [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)],
}


@st.composite
def obstacles(draw: st.DrawFn) -> list[list[tuple[float, float]]]:
    count = draw(st.integers(0, 4))
    result = []
    for _ in range(count):
        shape = SHAPES[draw(st.sampled_from(sorted(SHAPES)))]
        dx, dy = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        flip = draw(st.booleans())
        result.append([(dx + (y if flip else x), dy + (x if flip else y)) for x, y in shape])
    return result


@st.composite
def map_instances(
    draw: st.DrawFn,
    max_tasks: int = 6,
    closed: bool | None = None,
    radii: Sequence[float] = (0.0,),
) -> dict[str, Any]:
    """Instance JSON data for a small valid-looking map (terminals outside obstacle interiors).

    With a robot radius drawn from ``radii`` above 0, terminals are random points moved out of
    the obstacles' reach (points on an obstacle's outline are always too close to it). Terminals
    may still be unreachable (an enclosed pocket); callers reject those.
    """
    polygons = draw(obstacles())
    bounded = draw(st.booleans())
    radius = draw(st.sampled_from(list(radii)))
    box = [(-1, -1), (12, -1), (12, 12), (-1, 12)]
    if radius > 0:
        region = clear_region(polygons, box if bounded else None, radius, shapely.box(0, 0, 11, 11))
        coordinate = st.floats(0, 11, allow_nan=False, allow_infinity=False)
        spot = st.tuples(coordinate, coordinate).map(lambda p: clear_point(region, p))
        start = draw(spot)
        end = start if (draw(st.booleans()) if closed is None else closed) else draw(spot)
        tasks = [draw(spot) for _ in range(draw(st.integers(1, max_tasks)))]
        data = {"start": start, "end": end, "tasks": tasks, "obstacles": polygons}
        data["robot_radius"] = radius
        if bounded:
            data["boundary"] = box
        return data
    blocked = shapely.unary_union([shapely.Polygon(p) for p in polygons]) if polygons else None
    if blocked is not None and bounded:
        # The outside of the boundary is blocked too and merges with the obstacles touching it:
        # a point on such an obstacle's edge along the boundary has no free space around it.
        outside = shapely.box(-2, -2, 13, 13).difference(shapely.box(-1, -1, 12, 12))
        blocked = shapely.unary_union([blocked, outside]).buffer(-1e-9)
    special = [p for poly in polygons for p in poly]
    special += [
        ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        for poly in polygons
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True)
    ]
    coordinate = st.floats(0, 11, allow_nan=False, allow_infinity=False)
    anywhere = st.tuples(coordinate, coordinate)
    point = st.one_of(anywhere, st.sampled_from(special)) if special else anywhere

    def free_point() -> tuple[float, float]:
        candidate = draw(point)
        if blocked is not None and blocked.contains(shapely.Point(candidate)):
            candidate = draw(anywhere.filter(lambda p: not blocked.contains(shapely.Point(p))))
        return candidate

    start = free_point()
    is_closed = draw(st.booleans()) if closed is None else closed
    end = start if is_closed else free_point()
    tasks = [free_point() for _ in range(draw(st.integers(1, max_tasks)))]
    data: dict[str, Any] = {"start": start, "end": end, "tasks": tasks, "obstacles": polygons}
    if bounded:
        data["boundary"] = box
    return data
