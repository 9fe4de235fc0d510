"""Free space: merging, robot-radius inflation, boundary shrink, corners, terminal checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from mdpp_opt.errors import InstanceError
from mdpp_opt.geometry.freespace import ARC_SIDES, RELATIVE_TOLERANCE, build_free_space
from mdpp_opt.instance import Instance, Task

SQUARE = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
STAR = tuple(
    (5 + (3 if i % 2 == 0 else 1.2) * math.cos(i * math.pi / 5),
     5 + (3 if i % 2 == 0 else 1.2) * math.sin(i * math.pi / 5))
    for i in range(10)
)  # fmt: skip
BOX = ((-5.0, -5.0), (15.0, -5.0), (15.0, 15.0), (-5.0, 15.0))
CORNER_MARGIN = (2 + 0.505 * math.cos(math.pi / 16), 2 + 0.505 * math.sin(math.pi / 16))
"""0.505 from the corner (2, 2) of :data:`SQUARE` at 11.25 degrees, where its fan of radius 0.5
has a vertex at 0.5 / cos(11.25 degrees) = 0.5098: closer to a corner of the polyline than to
the disk."""


def _instance(start=(-4, -4), end=(14, 14), tasks=(), obstacles=(), boundary=None, radius=0.0):
    return Instance(
        name="f",
        start=start,
        end=end,
        tasks=tuple(Task(t) for t in tasks),
        obstacles=tuple(obstacles),
        boundary=boundary,
        robot_radius=radius,
    )


@pytest.mark.parametrize("ring", [SQUARE, STAR], ids=["square", "star"])
@pytest.mark.parametrize("radius", [0.05, 0.7])
def test_inflation_keeps_the_radius_and_overshoots_only_at_corners(ring, radius) -> None:
    free = build_free_space(_instance(obstacles=[ring], radius=radius))
    original = shapely.Polygon(ring)
    blocked_outline = free.region.interiors[0]
    vertices = shapely.points(np.asarray(blocked_outline.coords))
    gaps = shapely.distance(original, vertices)
    # Every point of the modelled outline keeps at least the radius ...
    assert original.distance(blocked_outline) >= radius * (1 - 1e-9)
    # ... and none lies farther than the circumscribed polygon's corners.
    assert gaps.max() <= radius / math.cos(math.pi / ARC_SIDES) * (1 + 1e-9)
    # The inflated obstacle contains the true Minkowski sum with the disk.
    true_sum = original.buffer(radius * (1 - 1e-9), quad_segs=64)
    assert shapely.Polygon(blocked_outline).covers(true_sum)


def test_straight_walls_are_offset_exactly() -> None:
    free = build_free_space(_instance(obstacles=[SQUARE], radius=0.5))
    outline = shapely.Polygon(free.region.interiors[0])
    assert outline.bounds == pytest.approx((-0.5, -0.5, 2.5, 2.5))
    # Points on the offset walls (not at corners) are free, a hair inside them are not.
    assert free.tester.covers(shapely.Point(1, 2.5))
    assert not free.tester.covers(shapely.Point(1, 2.5 - 1e-6))


def test_boundary_shrinks_by_the_radius() -> None:
    box = ((0, 0), (10, 0), (10, 10), (0, 10))
    free = build_free_space(_instance((5, 5), (5, 5), boundary=box, radius=1.0))
    assert free.region.equals(shapely.box(1, 1, 9, 9))


def test_reflex_corners_of_obstacles_and_of_a_non_convex_boundary() -> None:
    cup = ((0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3))
    ell = ((-5, -5), (15, -5), (15, 4), (8, 4), (8, 15), (-5, 15))
    free = build_free_space(_instance((-4, -4), (-4, 14), obstacles=[cup], boundary=ell))
    corners = {tuple(p) for p in free.corners.tolist()}
    assert corners == {(0, 0), (3, 0), (3, 3), (2, 3), (1, 3), (0, 3), (8, 4)}
    # Each corner's neighbours are its ring neighbours in free space.
    for corner, prev, nxt in zip(free.corners, free.corner_prev, free.corner_next, strict=True):
        assert np.hypot(*(prev - corner)) > 0 and np.hypot(*(nxt - corner)) > 0


def test_collinear_and_merged_vertices_are_not_corners() -> None:
    left = ((0, 0), (1, 0), (1, 1), (0, 1))
    right = ((1, 0), (2, 0), (2, 1), (1, 1))
    free = build_free_space(_instance(obstacles=[left, right, ((5, 5), (6, 5), (7, 5), (7, 7))]))
    corners = {tuple(p) for p in free.corners.tolist()}
    assert corners == {(0, 0), (2, 0), (2, 1), (0, 1), (5, 5), (7, 5), (7, 7)}


def test_corner_to_corner_contact_is_a_pinch() -> None:
    free = build_free_space(
        _instance(obstacles=[((0, 0), (1, 0), (1, 1), (0, 1)), ((1, 1), (2, 1), (2, 2), (1, 2))])
    )
    assert free.pinches.tolist() == [[1.0, 1.0]]
    assert (1.0, 1.0) not in {tuple(p) for p in free.corners.tolist()}


def test_tolerance_is_relative_to_the_map() -> None:
    small = build_free_space(_instance((-4e-3, -4e-3), (14e-3, 14e-3)))
    large = build_free_space(_instance((-4e3, -4e3), (14e3, 14e3)))
    assert small.tolerance == pytest.approx(RELATIVE_TOLERANCE * 18e-3)
    assert large.tolerance == pytest.approx(RELATIVE_TOLERANCE * 18e3)


def test_no_boundary_means_a_box_far_around_everything() -> None:
    free = build_free_space(_instance(obstacles=[SQUARE]))
    x0, y0, x1, y1 = free.region.bounds
    assert x0 <= -4 - 18 and y0 <= -4 - 18 and x1 >= 14 + 18 and y1 >= 14 + 18


HALVES = [((0, 0), (1, 0), (1, 1), (0, 1)), ((1, 0), (2, 0), (2, 1), (1, 1))]
ON_BOUNDARY = [((-5, 0), (0, 0), (0, 2), (-5, 2))]
ERRORS = {
    "inside": (
        {"tasks": [(1, 1)], "obstacles": [SQUARE]},
        "task 0",
        r"task 0 at \(1, 1\) lies inside obstacle 0",
    ),
    "outside-boundary": (
        {"start": (20, 0), "boundary": BOX},
        "start",
        r"start at \(20, 0\) lies outside the boundary",
    ),
    "shared-edge": (
        {"tasks": [(1, 0.5)], "obstacles": HALVES},
        "task 0",
        r"task 0 at \(1, 0.5\) lies on obstacle \d where it meets another obstacle",
    ),
    "edge-on-boundary": (
        {"end": (-5, 1), "obstacles": ON_BOUNDARY, "boundary": BOX},
        "end",
        r"end at \(-5, 1\) lies on obstacle 0 where it meets another obstacle or the boundary",
    ),
    "corner-margin": (
        {"tasks": [CORNER_MARGIN], "obstacles": [SQUARE], "radius": 0.5},
        "task 0",
        r"task 0 at .* lies within the corner margin of the robot radius 0.5 around obstacle 0",
    ),
}


@pytest.mark.parametrize(("kwargs", "element", "message"), ERRORS.values(), ids=ERRORS.keys())
def test_terminal_errors_name_the_element(kwargs, element, message) -> None:
    with pytest.raises(InstanceError, match=message) as info:
        build_free_space(_instance(**kwargs))
    assert info.value.element == element


def test_terminals_on_vertices_edges_and_the_boundary_are_allowed() -> None:
    from mdpp_opt.geometry.distances import distance_matrix

    box = ((0, 0), (10, 0), (10, 10), (0, 10))
    wedge = ((2, 0), (4, 0), (4, 4), (2, 2))
    # start on the boundary's edge, end on its corner; tasks on the wedge's vertex (2, 2), on the
    # boundary's edge right beside the wedge, and on the wedge's vertex (4, 4).
    instance = _instance((0, 5), (10, 10), [(2, 2), (1, 0), (4, 4)], [wedge], box)
    free = build_free_space(instance)
    for xy in instance.terminals:
        point = shapely.Point(xy)
        assert shapely.covers(free.tester, point), xy
        # On the outline of free space, not pushed inside or outside it.
        assert free.region.boundary.distance(point) <= free.tolerance, xy
    f = distance_matrix(instance).distances
    start, on_corner, beside, on_top, end = range(5)
    # Straight segments that touch the wedge at a vertex or run along its edge are free.
    assert f[start, on_corner] == pytest.approx(math.hypot(2, 3))
    assert f[beside, on_corner] == pytest.approx(math.hypot(1, 2))
    assert f[on_corner, on_top] == pytest.approx(math.hypot(2, 2))
    assert f[on_top, end] == pytest.approx(math.hypot(6, 6))
    # The straight line from (1, 0) to (4, 4) cuts the wedge: the path bends at (2, 2).
    assert f[beside, on_top] == pytest.approx(math.hypot(1, 2) + math.hypot(2, 2))
    assert np.isfinite(f).all()


WALL_MM = 0.001


def _wall_instance(x0: float, radius: float = 0.0) -> Instance:
    """A 1 mm x 10 m wall at ``x = x0`` between start and end (obstacle 1), and a thick
    obstacle 0 out of the way, so the message must pick the right one."""
    wall = ((x0, -5.0), (x0 + WALL_MM, -5.0), (x0 + WALL_MM, 5.0), (x0, 5.0))
    block = ((x0 - 1, 7.0), (x0 + 1, 7.0), (x0 + 1, 9.0), (x0 - 1, 9.0))
    return _instance(start=(x0 - 3, 0.0), end=(x0 + 3, 0.0), obstacles=[block, wall], radius=radius)


def test_a_thin_wall_far_from_the_origin_is_refused_naming_it() -> None:
    from mdpp_opt.geometry.distances import distance_matrix

    # At x = 1e11 the tolerance is 0.01: the wall used to vanish and the route went straight
    # through it (F = 6).
    with pytest.raises(
        InstanceError, match=r"^obstacle 1 is about 0\.001\d* wide, narrower"
    ) as info:
        distance_matrix(_wall_instance(1e11))
    assert info.value.element == "obstacle 1"
    assert "\n" not in str(info.value)


def test_the_same_thin_wall_near_the_origin_is_walked_around() -> None:
    from mdpp_opt.geometry.distances import distance_matrix

    instance = _wall_instance(0.0)
    matrix = distance_matrix(instance)
    around = math.hypot(3, 5) + WALL_MM + math.hypot(3 - WALL_MM, 5)
    assert matrix.distances[0, 1] == pytest.approx(around, rel=1e-12)
    path = shapely.LineString(matrix.path(0, 1))
    assert not path.crosses(shapely.Polygon(instance.obstacles[1]))


def test_a_robot_radius_makes_a_thin_wall_far_away_thick_enough() -> None:
    from mdpp_opt.geometry.distances import distance_matrix

    # The robot meets the wall inflated by its radius: 1 m thick, which the map resolves, so
    # the route goes around it and keeps its clearance.
    instance = _wall_instance(1e11, radius=0.5)
    matrix = distance_matrix(instance)
    assert matrix.distances[0, 1] > 2 * math.hypot(3, 5)
    path = shapely.LineString(matrix.path(0, 1) - (1e11, 0))
    wall = shapely.Polygon(np.asarray(instance.obstacles[1]) - (1e11, 0))
    assert wall.distance(path) >= 0.5 * (1 - 1e-6)


def test_a_sharp_corner_keeps_its_fan_in_the_union() -> None:
    # Found by hypothesis: GEOS's union of this triangle's rectangles and fans dropped the fan at
    # its sharp corner near (0, 4.21), and the path from (0, 0) to (0, 5) passed 0.075 from it.
    from mdpp_opt.geometry.distances import terminal_distances

    triangle = (
        (3.4405364788358543, 5.774074123704043),
        (0.0011510012577549134, 4.2116560076225635),
        (3.0739375199063907, 2.0142698686733946),
    )
    other = ((2.0, 0.0), (0.5000000000000002, 0.8660254037844387), (0.5, -0.8660254037844384))
    instance = Instance(
        name="sharp",
        start=(0.0, 0.0),
        end=(0.0, 5.0),
        tasks=(),
        obstacles=(triangle, other),
        robot_radius=0.15,
    )
    free = build_free_space(instance)
    matrix = terminal_distances(free, np.asarray(instance.terminals, dtype=float))
    path = shapely.LineString(matrix.path(0, 1))
    assert shapely.Polygon(triangle).distance(path) >= 0.15 * (1 - 1e-9)
    assert shapely.Polygon(other).distance(path) >= 0.15 * (1 - 1e-9)
