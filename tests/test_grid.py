"""Occupancy grid to free space: synthetic grids with known answers, and properties on random ones.

Cells are 1 m unless a test says otherwise; grids are drawn as text, top row first
(``.`` free, ``#`` occupied, ``?`` unknown), so row 0 is the top of the map, as in an image.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mdpp_opt.errors import InstanceError, UnreachableError
from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.geometry.freespace import build_free_space
from mdpp_opt.geometry.grid import (
    SIMPLIFY_DEPTH,
    grid_free_space,
    reachable_cells,
    simplify_rings,
    trace_rings,
)
from mdpp_opt.occupancy import FREE, OCCUPIED, OccupancyGrid
from mdpp_opt.solve import solve
from tests.grid_support import (
    blocked_squares,
    cell_center,
    clearance,
    grid_from_rows,
    grid_from_state,
    map_instance,
    overlap_area,
)

TOL = 1e-9


def test_one_blocked_cell_route_goes_round_its_corners() -> None:
    grid = grid_from_rows([".....", ".....", "..#..", ".....", "....."])
    instance = map_instance(grid, (0.5, 2.5), (4.5, 2.5), [])
    matrix = distance_matrix(instance)
    # Around the cell (2..3) x (2..3): to its corner (2, 3), along its top edge, down again.
    expected = 2 * math.hypot(1.5, 0.5) + 1
    assert matrix.distances[0, -1] == pytest.approx(expected, rel=1e-12)


def test_exact_outline_follows_cell_edges() -> None:
    grid = grid_from_rows([".....", ".....", "..#..", ".....", "....."])
    free = grid_free_space(grid)
    # The image (0..5)^2 with the one cell (2..3) x (2..3) cut out, exactly.
    expected = shapely.box(0, 0, 5, 5).difference(shapely.box(2, 2, 3, 3))
    assert free.exact.symmetric_difference(expected).area == pytest.approx(0, abs=1e-12)
    assert free.region.symmetric_difference(expected).area == pytest.approx(0, abs=1e-12)


def test_wall_one_cell_thick_seals_the_other_side() -> None:
    grid = grid_from_rows(["..#..", "..#..", "..#..", "..#.."])
    instance = map_instance(grid, (0.5, 0.5), (0.5, 3.5), [(4.5, 1.5)])
    with pytest.raises(UnreachableError, match=r"task 0 at \(4.5, 1.5\) cannot be reached"):
        build_free_space(instance)


def test_gap_in_a_wall_admits_a_point_robot_but_not_a_wide_one() -> None:
    grid = grid_from_rows(["..#..", "..#..", ".....", "..#..", "..#.."])
    point = map_instance(grid, (0.5, 4.5), (4.5, 4.5), [])
    # Through the gap (2..3) x (2..3): down to its corner (2, 3), across, up again.
    assert distance_matrix(point).distances[0, -1] == pytest.approx(
        2 * math.hypot(1.5, 1.5) + 1, rel=1e-12
    )
    wide = map_instance(grid, (0.5, 4.5), (4.5, 4.5), [], robot_radius=0.3)
    with pytest.raises(InstanceError):
        build_free_space(wide)


def test_cells_touching_at_a_corner_are_a_wall_even_for_a_point_robot() -> None:
    # A diagonal staircase of cells touching only at corners splits the map in two: no robot,
    # not even a point, may slip through a zero-width gap (documented in models/grid.md).
    grid = grid_from_rows(["#....", ".#...", "..#..", "...#.", "....#"])
    instance = map_instance(grid, (0.5, 0.5), (0.5, 0.5), [(4.5, 4.5)])
    with pytest.raises(UnreachableError, match="task 0"):
        build_free_space(instance)


def test_corner_contact_keeps_the_terminal_cell_free() -> None:
    # Blocked top-left and bottom-right of the middle 2 x 2: one of the two free cells there is
    # blocked to separate them, never the one holding a terminal.
    rows = ["....", ".#..", "..#.", "...."]
    grid = grid_from_rows(rows)
    for cell in ((1, 2), (2, 1)):
        xy = cell_center(grid, *cell)
        instance = map_instance(grid, (0.5, 0.5), (0.5, 0.5), [xy])
        free = build_free_space(instance)
        assert shapely.covers(free.tester, shapely.Point(xy))


def test_terminal_errors_name_the_terminal_and_the_map() -> None:
    grid = grid_from_rows(["....?", "..#.?", "....?"])
    cases = {
        (2.5, 1.5): "task 0 at (2.5, 1.5) lies in an occupied cell of map test.yaml",
        (4.5, 1.5): "task 0 at (4.5, 1.5) lies in an unknown cell of map test.yaml",
        (7.0, 1.0): "task 0 at (7, 1) lies outside map test.yaml",
        (-0.5, 1.0): "task 0 at (-0.5, 1) lies outside map test.yaml",
    }
    for xy, message in cases.items():
        with pytest.raises(InstanceError) as raised:
            build_free_space(map_instance(grid, (0.5, 0.5), (0.5, 0.5), [xy]))
        assert str(raised.value) == message
        assert raised.value.element == "task 0"


def test_terminal_too_close_to_a_wall_for_the_radius() -> None:
    rows = ["........"] * 3 + ["...##..."] + ["........"] * 4
    grid = grid_from_rows(rows, resolution=0.1)
    # 0.05 m below the blocked cells' bottom edge (y = 0.4): closer than the radius 0.1.
    instance = map_instance(grid, (0.15, 0.15), (0.15, 0.15), [(0.45, 0.35)], robot_radius=0.1)
    with pytest.raises(InstanceError, match=r"task 0 at \(0.45, 0.35\) is 0.05 from an occupied"):
        build_free_space(instance)


def test_unknown_free_opens_unknown_cells() -> None:
    grid = grid_from_rows(["..?..", "..?..", "..?.."])
    blocked = map_instance(grid, (0.5, 0.5), (4.5, 0.5), [])
    with pytest.raises(UnreachableError):
        build_free_space(blocked)
    opened = map_instance(grid, (0.5, 0.5), (4.5, 0.5), [], unknown_free=True)
    assert distance_matrix(opened).distances[0, -1] == pytest.approx(4.0)


def test_terminal_on_a_cell_edge_next_to_a_wall_is_allowed() -> None:
    grid = grid_from_rows(["....", ".##.", "...."])
    # (1.5, 2.0) lies on the top edge of the blocked cells.
    instance = map_instance(grid, (0.5, 0.5), (0.5, 0.5), [(1.5, 2.0)])
    assert distance_matrix(instance).distances[0, 1] > 0


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 0.7, -2.5])
def test_yaw_rotates_the_map_about_its_origin(yaw: float) -> None:
    rows = ["......", "..##..", "..#...", "......"]
    flat = grid_from_rows(rows, resolution=0.5)
    turned = grid_from_rows(rows, resolution=0.5, origin=(3.0, -1.0, yaw))
    cells = [(0, 0), (3, 5), (2, 4), (0, 5)]
    distances = []
    for grid in (flat, turned):
        points = [cell_center(grid, *c) for c in cells]
        instance = map_instance(grid, points[0], points[-1], points[1:-1])
        distances.append(distance_matrix(instance).distances)
    np.testing.assert_allclose(distances[1], distances[0], rtol=1e-9)
    # The rotated cell centre lies where the yaw says: origin + R(yaw) (local offset).
    x, y = cell_center(turned, 3, 0)
    c, s = math.cos(yaw), math.sin(yaw)
    assert (x, y) == pytest.approx((3.0 + c * 0.25 - s * 0.25, -1.0 + s * 0.25 + c * 0.25))


def test_only_the_start_component_is_kept() -> None:
    grid = grid_from_rows(["...#...", "...#...", "...#...", "...#..."])
    instance = map_instance(grid, (0.5, 3.5), (0.5, 3.5), [])
    free = build_free_space(instance)
    # The right-hand room is free but unreachable: it is not part of the region.
    assert free.region.area == pytest.approx(12.0)
    assert free.region.bounds == pytest.approx((0, 0, 3, 4))


def test_staircase_wall_simplifies_to_few_vertices() -> None:
    size = 40
    state = np.zeros((size, size), dtype=np.uint8)
    for i in range(size):
        state[i, : size - i] = OCCUPIED  # a diagonal wall, one step per cell
    grid = grid_from_state(state)
    free = grid_free_space(grid)
    assert free.stats.vertices_before >= 2 * size - 2
    assert free.stats.vertices_after <= 6
    squares = blocked_squares(grid)
    assert overlap_area(free.region, squares) == pytest.approx(0, abs=1e-9)


def test_simplification_never_cuts_off_a_protected_point() -> None:
    # A one-cell notch in a straight wall: the chord across its mouth would cut it off.
    keep = np.zeros((6, 9), bool)
    keep[1:4, 1:8] = True
    keep[4, 4] = True  # the notch
    rings, _ = trace_rings(keep)
    notch = np.array([[4.5, -4.5]])  # planar (j, -i) of the notch cell's centre
    cut = simplify_rings(rings, SIMPLIFY_DEPTH)
    kept = simplify_rings(rings, SIMPLIFY_DEPTH, notch)
    assert not shapely.Polygon(cut[0]).covers(shapely.Point(notch[0]))
    assert shapely.Polygon(kept[0]).covers(shapely.Point(notch[0]))


def test_simplification_never_cuts_a_one_cell_corridor() -> None:
    # Issue 21, fault 4: chords of two rings met across a one-cell corridor; the repair
    # (intersection with the exact outline) then cut the free space in two, 27 of 125 cells
    # lost, and the task at (12.5, 2.5) was refused as unreachable.
    rows = [
        "...##..#..#.#.",
        "...#..#.....#.",
        ".##....#.##...",
        "..#........#..",
        "#..#...#...#.#",
        "#...##...#....",
        "...........#..",
        ".....#......#.",
        "...##....#.#.#",
        "......#.###...",
        "#.#.###..##.##",
        "#..#...#.....#",
        "#......#......",
        "###.##....#...",
    ]
    grid = grid_from_rows(rows)
    start, task = cell_center(grid, 6, 5), cell_center(grid, 11, 12)
    instance = map_instance(grid, start, start, [task])
    free = build_free_space(instance)
    assert isinstance(free.region, shapely.Polygon)
    assert free.region.covers(shapely.Point(task))
    assert np.isfinite(distance_matrix(instance).distances).all()
    alone = grid_free_space(grid)
    pieces = list(getattr(alone.region, "geoms", [alone.region]))
    for part in getattr(alone.exact, "geoms", [alone.exact]):
        assert sum(part.covers(p.representative_point()) for p in pieces) <= 1
    assert alone.stats.reverted > 0


def test_reachable_cells_is_the_largest_component() -> None:
    grid = grid_from_rows(["..#....", "..#....", "..#...."])
    mask = reachable_cells(grid)
    assert mask.sum() == 12 and mask[:, 3:].all()


# --- properties on random grids -----------------------------------------------------------


@st.composite
def random_grids(draw: st.DrawFn) -> tuple[np.ndarray, float, int]:
    rows = draw(st.integers(4, 14))
    cols = draw(st.integers(4, 14))
    density = draw(st.sampled_from([0.1, 0.25, 0.4]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    state = np.where(rng.random((rows, cols)) < density, OCCUPIED, FREE).astype(np.uint8)
    radius = draw(st.sampled_from([0.0, 0.0, 0.3, 0.75, 1.6]))
    return state, radius, seed


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_grids())
def test_simplified_free_space_stays_clear_of_every_blocked_cell(
    case: tuple[np.ndarray, float, int],
) -> None:
    state, radius, _ = case
    grid = grid_from_state(state, resolution=1.0, origin=(-2.0, 1.0, 0.3))
    free = grid_free_space(grid, radius)
    if free.region.is_empty:
        return
    squares = blocked_squares(grid)
    assert overlap_area(free.region, squares) < 1e-9
    if radius > 0:
        assert clearance(free.region, squares) >= radius - TOL
    # Never more free space than the exact outline, and at most the error bound less of it.
    assert free.region.difference(free.exact).area < 1e-9
    # Simplification never splits a component (it may drop one a few cells across).
    pieces = list(getattr(free.region, "geoms", [free.region]))
    for part in getattr(free.exact, "geoms", [free.exact]):
        assert sum(part.covers(p.representative_point()) for p in pieces) <= 1
    assert free.stats.vertices_after <= free.stats.vertices_before


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_grids(), st.integers(1, 4))
def test_every_plan_stays_clear_of_every_blocked_cell(
    case: tuple[np.ndarray, float, int], tasks: int
) -> None:
    state, radius, seed = case
    grid = grid_from_state(state, resolution=0.5, origin=(1.0, -3.0, -0.4))
    cells = np.argwhere(reachable_cells(grid, radius))
    if len(cells) == 0:
        return
    points = points_in_cells(grid, cells, tasks + 1, seed, margin=0.05)
    instance = map_instance(grid, points[0], points[0], points[1:], robot_radius=radius)
    plan = solve(instance, solver="held-karp")
    path = np.asarray(plan.path, dtype=float)
    squares = blocked_squares(grid)
    if len(path) >= 2:
        route = shapely.LineString(path)
        assert clearance(route, squares) >= radius - TOL
        # Touching a blocked cell is allowed; passing through its interior never.
        assert not shapely.intersects(route, shapely.buffer(squares, -1e-9)).any()
    # The plan never beats the straight lines between its own stops.
    stops = np.asarray([instance.start, *(instance.tasks[i].xy for i in plan.order), instance.end])
    straight = float(np.sum(np.hypot(*np.diff(stops, axis=0).T)))
    assert plan.length >= straight - 1e-9


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_grids(), st.integers(1, 3))
def test_terminals_anywhere_clear_give_a_clear_plan_or_a_named_refusal(
    case: tuple[np.ndarray, float, int], tasks: int
) -> None:
    # Terminals anywhere in free cells, many of them nearer a wall than a whole cell: either
    # the plan keeps the radius from every blocked cell, or a terminal is refused by name.
    state, radius, seed = case
    grid = grid_from_state(state, resolution=1.0, origin=(0.0, 0.0, 0.2))
    cells = np.argwhere(state == FREE)
    if len(cells) == 0:
        return
    points = points_in_cells(grid, cells, tasks + 1, seed, margin=0.0)
    instance = map_instance(grid, points[0], points[0], points[1:], robot_radius=radius)
    squares = blocked_squares(grid)
    try:
        plan = solve(instance, solver="held-karp")
    except InstanceError as refused:
        assert refused.element in {"start", *(f"task {i}" for i in range(tasks))}
        return
    path = np.asarray(plan.path, dtype=float)
    if len(path) >= 2:
        assert clearance(shapely.LineString(path), squares) >= radius - TOL
    for point in points:
        assert clearance(shapely.Point(point), squares) >= radius - TOL


def test_route_from_a_terminal_near_the_patch_window_edge_keeps_the_radius() -> None:
    # Issue 21, fault 1: the exact patch around a terminal spans its window, but only blocked
    # squares near the terminal's own cell were subtracted, so near the window's edge it held
    # free space 0.05 m from pixel (13, 20) although the radius is 0.2.
    state = np.full((40, 40), FREE, dtype=np.uint8)
    state[10, 10] = state[13, 20] = OCCUPIED
    grid = grid_from_state(state, resolution=0.05, origin=(-12.5, 3.1, 0.0))

    def at(i: float, j: float) -> tuple[float, float]:
        x, y = grid.to_map(np.array(i), np.array(j))
        return (float(x), float(y))

    start = at(13.84, 13.84)
    squares = blocked_squares(grid)
    assert 0.2 < clearance(shapely.Point(start), squares) < 0.201
    instance = map_instance(grid, start, start, [at(5, 19), at(24, 19)], robot_radius=0.2)
    plan = solve(instance, solver="held-karp")
    assert clearance(shapely.LineString(plan.path), squares) >= 0.2 - TOL


@st.composite
def near_wall_cases(draw: st.DrawFn) -> tuple[np.ndarray, float, list[tuple[float, float]]]:
    """A random grid, a radius of up to four cells, and terminals each between ``r`` and
    ``r + 1.5`` cells from the nearest blocked square (where the cell-level inflation is too
    cautious and terminals get exact patches)."""
    rows = draw(st.integers(4, 16))
    cols = draw(st.integers(4, 16))
    density = draw(st.sampled_from([0.03, 0.1, 0.25]))
    radius = draw(st.sampled_from([0.0, 0.3, 0.75, 1.6, 2.5, 4.0]))
    count = draw(st.integers(2, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    state = np.where(rng.random((rows, cols)) < density, OCCUPIED, FREE).astype(np.uint8)
    ii, jj = np.nonzero(np.pad(state != FREE, 1, constant_values=True))
    ii, jj = ii - 1.0, jj - 1.0
    candidates = rng.uniform(0.0, 1.0, (4000, 2)) * (rows, cols)
    di = np.maximum(np.maximum(ii - candidates[:, :1], candidates[:, :1] - ii - 1), 0)
    dj = np.maximum(np.maximum(jj - candidates[:, 1:], candidates[:, 1:] - jj - 1), 0)
    gap = np.hypot(di, dj).min(axis=1)
    chosen = candidates[(gap >= radius) & (gap <= radius + 1.5)][:count]
    return state, radius, [(float(i), float(j)) for i, j in chosen]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_wall_cases())
def test_terminals_near_walls_give_a_clear_plan_or_a_named_refusal(
    case: tuple[np.ndarray, float, list[tuple[float, float]]],
) -> None:
    state, radius, lattice = case
    if len(lattice) < 2:
        return
    grid = grid_from_state(state, resolution=1.0, origin=(0.5, -1.0, 0.0))
    x, y = grid.to_map(*np.asarray(lattice).T)
    points = [(float(a), float(b)) for a, b in zip(x, y, strict=True)]
    instance = map_instance(grid, points[0], points[0], points[1:], robot_radius=radius)
    squares = blocked_squares(grid)
    try:
        free = build_free_space(instance)
        plan = solve(instance, solver="held-karp")
    except InstanceError as refused:
        assert refused.element in {"start", *(f"task {i}" for i in range(len(points) - 1))}
        return
    # The region with the terminals' exact patches keeps the radius, not just the route.
    assert overlap_area(free.region, squares) < 1e-9
    if radius > 0:
        assert clearance(free.region, squares) >= radius - TOL
    path = np.asarray(plan.path, dtype=float)
    if len(path) >= 2:
        assert clearance(shapely.LineString(path), squares) >= radius - TOL
        assert not shapely.intersects(
            shapely.LineString(path), shapely.buffer(squares, -1e-9)
        ).any()


def test_patched_terminals_get_the_same_distances_with_and_without_the_raster() -> None:
    # Cells of 0.5 m, radius 0.2: terminals 0.25 from two walls sit in cells the grid's
    # inflation blocks; their exact patches reach into those cells, which the visibility
    # graph's raster test must therefore not count as blocked.

    from mdpp_opt.geometry.distances import terminal_distances

    rows = ["##########"] + ["#........#"] * 6 + ["##########"]
    grid = grid_from_rows(rows, resolution=0.5)
    corners = [(0.75, 0.75), (4.25, 3.25), (0.75, 3.25), (4.25, 0.75)]
    instance = map_instance(grid, (2.5, 2.0), (2.5, 2.0), corners, robot_radius=0.2)
    free = build_free_space(instance)
    assert free.raster is not None
    points = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, points).distances
    plain = terminal_distances(replace(free, raster=None), points).distances
    np.testing.assert_allclose(fast, plain, rtol=1e-12)
    assert np.isfinite(fast).all()
    # Corner to corner along the wall: 3.5 m straight, but the cells along the wall are
    # blocked for the robot outside the patches (the grid's caution), so a little more.
    assert 3.5 < fast[1, 4] < 3.5 + 0.1


def points_in_cells(
    grid: OccupancyGrid, cells: np.ndarray, count: int, seed: int, margin: float
) -> list[tuple[float, float]]:
    """``count`` map-frame points, each in a random one of ``cells``, ``margin`` cells or more
    from its edges."""
    rng = np.random.default_rng(seed)
    picked = cells[rng.integers(0, len(cells), count)]
    offset = rng.uniform(margin, 1.0 - margin, (count, 2))
    x, y = grid.to_map(picked[:, 0] + offset[:, 0], picked[:, 1] + offset[:, 1])
    return [(float(a), float(b)) for a, b in zip(x, y, strict=True)]


def test_both_free_cells_of_a_corner_contact_hold_terminals_at_radius_zero() -> None:
    # Issue 21, fault 8: one of the two free cells of a corner contact must be blocked, and
    # with a terminal in each the second was refused ("no way out") though it lies in a free
    # cell. Now its terminal gets an exact patch that keeps the contact closed.
    rows = [".....", ".....", ".#...", "..#..", ".....", "....."]
    grid = grid_from_rows(rows)
    b, c = cell_center(grid, 2, 2), cell_center(grid, 3, 1)
    instance = map_instance(grid, (0.5, 0.5), (0.5, 0.5), [b, c])
    plan = solve(instance, solver="held-karp")
    route = shapely.LineString(plan.path)
    # Never through the point where the two blocked cells touch (x, y) = (2, 3).
    assert route.distance(shapely.Point(2.0, 3.0)) > 0.05
    squares = blocked_squares(grid)
    assert not shapely.intersects(route, shapely.buffer(squares, -1e-9)).any()
    # b to c goes round a blocked cell: at least the way round its far corner.
    leg = solve(map_instance(grid, b, c, []), solver="held-karp")
    assert leg.length > 2 * math.hypot(0.5, 1.5) - 1e-9


def test_terminal_at_one_point_zero_one_radius_from_a_cell_corner_is_accepted() -> None:
    # Issue 21, fault 8: the patch's circumscribed fans stand 2% beyond the radius at corners,
    # so a task 1.01 r from a single blocked cell's corner was refused as "too narrow". The
    # angles are those of the fans' vertices (11.25 degrees off a tangent point).
    state = np.full((40, 40), FREE, dtype=np.uint8)
    state[20, 20] = OCCUPIED
    grid = grid_from_state(state, resolution=0.05)
    radius = 0.2
    corner = np.array(grid.to_map(np.array(20.0), np.array(21.0)))  # the cell's top-right
    squares = blocked_squares(grid)
    for angle in (math.pi / 16, 3 * math.pi / 16, 5 * math.pi / 16):
        task = corner + 1.01 * radius * np.array([math.cos(angle), math.sin(angle)])
        instance = map_instance(grid, (0.3, 0.3), (0.3, 0.3), [tuple(task)], robot_radius=radius)
        plan = solve(instance, solver="held-karp")
        assert clearance(shapely.LineString(plan.path), squares) >= radius - TOL


def test_terminal_at_exactly_the_radius_from_a_cell_edge_is_accepted() -> None:
    state = np.full((20, 20), FREE, dtype=np.uint8)
    state[10, 10] = OCCUPIED
    grid = grid_from_state(state, resolution=0.125)
    # The cell spans x in [1.25, 1.375]; 0.3 to its right, level with its middle: exactly r.
    task = (1.375 + 0.3, 2.5 - 10.5 * 0.125)
    instance = map_instance(grid, (0.6, 0.6), (0.6, 0.6), [task], robot_radius=0.3)
    plan = solve(instance, solver="held-karp")
    assert clearance(shapely.LineString(plan.path), blocked_squares(grid)) >= 0.3 - TOL


def test_terminal_next_to_a_corner_contact_is_refused_for_that_reason() -> None:
    rows = [".....", ".#...", "..#..", "....."]
    grid = grid_from_rows(rows)
    # The blocked cells touch at (2, 2); task 0 keeps cell (1, 2) free, so cell (2, 1) is
    # blocked to close the contact, and task 1 there, 0.03 from the contact, gets a patch that
    # leaves out a small square round the contact: the refusal names it.
    tasks = [(2.5, 2.5), (1.98, 1.98)]
    instance = map_instance(grid, (0.5, 0.5), (0.5, 0.5), tasks)
    with pytest.raises(InstanceError, match=r"task 1 at \(1.98, 1.98\) lies .*touch at a corner"):
        build_free_space(instance)


def _contact_chain(rows: int, cols: int) -> np.ndarray:
    """Chains of cells where closing one corner contact makes the next, one block row up."""
    state = np.full((rows, cols), FREE, dtype=np.uint8)
    for j in range(1, cols - 3, 4):
        state[rows - 2, j + 1] = OCCUPIED
        for i in range(rows - 3, 0, -2):
            state[i, j] = OCCUPIED
            state[i - 1, j + 2] = OCCUPIED
    return state


def _corner_contacts_left(mask: np.ndarray) -> int:
    a, b, c, d = mask[:-1, :-1], mask[:-1, 1:], mask[1:, :-1], mask[1:, 1:]
    return int(np.count_nonzero((a & d & ~b & ~c) | (b & c & ~a & ~d)))


def test_corner_contact_chain_is_separated_in_one_pass() -> None:
    # Issue 21, fault 7: rounds over the whole grid, each closing the contacts the previous
    # made, took rows - 3 rounds on this chain (6.9 s at 800 x 800; now 0.07 s).
    # Its speed (under a second at 800 x 800) is measured by benchmarks/grid_speed.py.
    from mdpp_opt.geometry.grid import _separate_corner_contacts

    state = _contact_chain(800, 800)
    blocked = np.pad(state != FREE, 1, constant_values=True)
    before = int(blocked.sum())
    _separate_corner_contacts(blocked, None)
    assert _corner_contacts_left(blocked) == 0
    # One cell per link of each chain: the upper free cell of every contact in turn.
    links = sum(len(range(800 - 3, 0, -2)) * 2 for _ in range(1, 800 - 3, 4))
    assert int(blocked.sum()) - before == links


def test_corner_contact_chain_near_a_terminal_is_separated_too() -> None:
    # A terminal in an upper free cell sends the separation down a row; it still ends clean.
    from mdpp_opt.geometry.grid import _separate_corner_contacts

    state = _contact_chain(40, 40)
    blocked = np.pad(state != FREE, 1, constant_values=True)
    terminals = np.zeros_like(blocked)
    terminals[20:24, 2:4] = True
    _separate_corner_contacts(blocked, terminals)
    assert _corner_contacts_left(blocked) == 0
    assert not (blocked & terminals & ~np.pad(state != FREE, 1, constant_values=True)).any()


@pytest.mark.parametrize("offset", [0.0, 1e-13])
def test_extra_obstacle_touching_a_blocked_cell_at_a_corner_is_a_wall(offset: float) -> None:
    # Issue 21, fault 10: the extra obstacle (3..4) x (2..3) touches the blocked cell
    # (2..3) x (3..4) at (3, 3), a gap of zero width (or of rounding), and a point robot went
    # straight through it, as it may not between two blocked cells.
    grid = grid_from_rows(["......", "......", "..#...", "......", "......", "......"])
    obstacle = ((3 + offset, 2.0), (4.0, 2.0), (4.0, 3 - offset), (3 + offset, 3 - offset))
    instance = replace(map_instance(grid, (2.5, 2.5), (3.5, 3.5), []), obstacles=(obstacle,))
    free = build_free_space(instance)
    route = shapely.LineString(solve(instance, solver="held-karp").path)
    assert route.distance(shapely.Point(3.0, 3.0)) > 1e-9
    assert route.length > math.sqrt(2) + 0.5
    # The region stays out of the obstacle and the cell, as before.
    squares = blocked_squares(grid)
    assert overlap_area(free.region, squares) < 1e-9
    assert free.region.intersection(shapely.Polygon(obstacle)).area < 1e-12


def test_a_speckled_map_extracts_conservatively_in_one_piece() -> None:
    # Issue 21, "also": a speckled map at r = 0 (every twentieth cell blocked at random, so
    # tens of thousands of one-cell holes) spent seconds repairing chords that met (GEOS
    # make_valid on the whole region) and validating it: 6.6 s of CPU at 600 x 600 before,
    # 0.3 s now (36 s at 1000 x 1000 in the review): benchmarks/grid_speed.py measures it.
    rng = np.random.default_rng(0)
    state = np.where(rng.random((600, 600)) < 0.05, OCCUPIED, FREE).astype(np.uint8)
    state[-3:, :3] = FREE
    grid = grid_from_state(state, resolution=0.05)
    terminals = np.array([[0.025, 0.025], [0.075, 0.075]])
    free = grid_free_space(grid, 0.0, terminals=terminals)
    assert free.stats.rings > 10_000
    # Still conservative: no blocked cell lost, nothing beyond the exact outline.
    assert free.region.difference(free.exact).area < 1e-9
    # One piece, and the simplification (within a cell of the outline) lost little of it.
    assert isinstance(free.region, shapely.Polygon)
    assert free.region.area > 0.99 * free.exact.area
