"""Hand-made visibility cases: the exact rule where the paper's vector test is loose.

Every case is decided three ways that share no code beyond the free-space model: the shapely
test (``segments_free``, also behind the brute-force E), the reduced graph's own test (occluders
and the wall grid: is there an edge between the two points?), and the expectation written here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from mdpp_opt.generate import generate_instance
from mdpp_opt.geometry.distances import distance_matrix, terminal_distances
from mdpp_opt.geometry.freespace import FreeSpace, build_free_space
from mdpp_opt.geometry.reference import brute_force_visibility, segments_free
from mdpp_opt.geometry.visibility import (
    TANGENT_TOLERANCE,
    _Occluders,
    _Raster,
    _tangent_pairs,
    _unit,
    build_visibility_graph,
)
from mdpp_opt.instance import Instance, Task
from mdpp_opt.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from tests.geometry_support import assert_same_f, brute_force_f

SQUARE = ((0, 0), (2, 0), (2, 2), (0, 2))
CUP = ((0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3))
ELL = ((0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3))
LEFT = ((0, 0), (1, 0), (1, 1), (0, 1))
RIGHT = ((1, 0), (2, 0), (2, 1), (1, 1))
CORNER_TO_CORNER = ((1, 1), (2, 1), (2, 2), (1, 2))
WALL = ((4, 0), (6, 0), (6, 5), (4, 5))
"""Touches the bottom of :data:`BOX`."""
BOX = ((0, 0), (10, 0), (10, 10), (0, 10))
L_BOUNDARY = ((0, 0), (10, 0), (10, 4), (4, 4), (4, 10), (0, 10))


def _instance(a, b, obstacles, boundary=None) -> Instance:
    return Instance(
        name="case",
        start=tuple(map(float, a)),
        end=tuple(map(float, b)),
        tasks=(),
        obstacles=tuple(obstacles),
        boundary=boundary,
    )


def verdicts(a, b, obstacles, boundary=None) -> tuple[bool, bool]:
    """(shapely test, reduced-graph edge) for the segment ``a b``."""
    free = build_free_space(_instance(a, b, obstacles, boundary))
    by_shapely = bool(segments_free(free, np.array([a], float), np.array([b], float))[0])
    graph = build_visibility_graph(free, np.array([a, b], dtype=float))
    n = graph.n_corners
    by_graph = bool(np.any((graph.rows == n) & (graph.cols == n + 1)))
    return by_shapely, by_graph


CASES = [
    # (what, a, b, obstacles, boundary, free?)
    ("convex diagonal", (0, 0), (2, 2), [SQUARE], None, False),
    ("convex diagonal, other one", (2, 0), (0, 2), [SQUARE], None, False),
    ("along an edge", (0, 0), (2, 0), [SQUARE], None, True),
    ("along an edge and beyond", (-1, 0), (3, 0), [SQUARE], None, True),
    ("grazing a vertex", (1, 3), (3, 1), [SQUARE], None, True),
    ("crossing two edges", (1, -1), (1, 3), [SQUARE], None, False),
    ("from a vertex into the interior and out", (0, 0), (3, 1.5), [SQUARE], None, False),
    ("non-convex diagonal outside (ell)", (3, 1), (1, 3), [ELL], None, True),
    ("non-convex diagonal through the body", (3, 0), (0, 3), [ELL], None, False),
    ("across the mouth of a cup", (1, 3), (2, 3), [CUP], None, True),
    ("along edges and across the mouth", (0, 3), (3, 3), [CUP], None, True),
    ("into the cup from its rim", (1, 1), (2, 3), [CUP], None, True),
    ("cup corner through the body", (0, 0), (1, 1), [CUP], None, False),
    ("shared edge of touching squares", (1, 0), (1, 1), [LEFT, RIGHT], None, False),
    ("through the shared edge", (1, -1), (1, 2), [LEFT, RIGHT], None, False),
    ("along the merged top", (0, 1), (2, 1), [LEFT, RIGHT], None, True),
    (
        "through the point where two squares touch",
        (0, 2),
        (2, 0),
        [LEFT, CORNER_TO_CORNER],
        None,
        True,
    ),
    ("past an obstacle touching the boundary", (2, 1), (8, 1), [WALL], BOX, False),
    ("along the boundary under that obstacle", (2, 0), (8, 0), [WALL], BOX, False),
    ("from a boundary edge", (0, 5), (3, 5), [SQUARE], BOX, True),
    ("along a boundary edge", (0, 2), (0, 8), [((4, 4), (6, 4), (6, 6), (4, 6))], BOX, True),
    ("across the reflex corner of an L boundary", (8, 2), (2, 8), [], L_BOUNDARY, False),
    ("to the reflex corner of an L boundary", (8, 2), (4, 4), [], L_BOUNDARY, True),
    ("along the L boundary's inner edge", (8, 4), (4, 4), [], L_BOUNDARY, True),
    ("grazing the L boundary's reflex corner", (6, 2), (2, 6), [], L_BOUNDARY, True),
]


@pytest.mark.parametrize(
    ("a", "b", "obstacles", "boundary", "expected"),
    [c[1:] for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_exact_rule(a, b, obstacles, boundary, expected) -> None:
    assert verdicts(a, b, obstacles, boundary) == (expected, expected)


def test_brute_force_e_matches_the_rule_and_is_symmetric() -> None:
    free = build_free_space(_instance((-1, -1), (4, 4), [CUP]))
    points = np.array([(-1, -1), (4, 4), *CUP], dtype=float)
    e = brute_force_visibility(free, points)
    assert np.array_equal(e, e.T)
    assert np.all(np.diag(e) == 0)
    index = {p: i for i, p in enumerate(map(tuple, points.tolist()))}
    # Across the mouth (free), along an edge (free), through the body (blocked).
    assert e[index[(1.0, 3.0)], index[(2.0, 3.0)]] == 1.0
    assert e[index[(0.0, 0.0)], index[(3.0, 0.0)]] == 3.0
    assert e[index[(0.0, 0.0)], index[(1.0, 1.0)]] == math.inf


def _paper_blocked(a, b, obstacles) -> bool:
    """The paper's vector test: blocked if some obstacle edge meets the segment, alpha and beta
    in [0, 1] (eqs. 3-5). Shown for contrast with the exact rule."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    for ring in obstacles:
        pts = np.asarray(ring, float)
        for p, q in zip(pts, np.roll(pts, -1, axis=0), strict=True):
            m = np.column_stack([b - a, p - q])
            if abs(np.linalg.det(m)) < 1e-12:
                continue  # parallel: the paper's 2 x 2 system has no unique solution
            alpha, beta = np.linalg.solve(m, p - a)
            if 0 <= alpha <= 1 and 0 <= beta <= 1:
                return True
    return False


@pytest.mark.parametrize(
    ("a", "b", "obstacles"),
    [
        ((1, 3), (3, 1), [SQUARE]),  # grazing a vertex
        ((0, 0), (2, 0), [SQUARE]),  # an edge from vertex to vertex touches the other edges
        ((3, 1), (1, 3), [ELL]),  # non-convex diagonal outside
    ],
)
def test_the_paper_test_blocks_what_the_exact_rule_allows(a, b, obstacles) -> None:
    assert _paper_blocked(a, b, obstacles)
    assert verdicts(a, b, obstacles) == (True, True)


def test_obstacle_touching_the_boundary_forces_the_way_over_it() -> None:
    matrix = distance_matrix(_instance((2, 1), (8, 1), [WALL], BOX))
    assert matrix.distances[0, 1] == pytest.approx(2 * math.hypot(2, 4) + 2, rel=1e-12)


def test_point_on_a_boundary_edge() -> None:
    block = ((4, 4), (6, 4), (6, 6), (4, 6))
    matrix = distance_matrix(_instance((0, 5), (10, 5), [block], BOX))
    assert matrix.distances[0, 1] == pytest.approx(2 * math.hypot(4, 1) + 2, rel=1e-12)


def test_non_convex_boundary_bends_at_its_reflex_corner() -> None:
    matrix = distance_matrix(_instance((8, 2), (2, 8), [], L_BOUNDARY))
    assert matrix.distances[0, 1] == pytest.approx(2 * math.hypot(4, 2), rel=1e-12)
    np.testing.assert_allclose(matrix.path(0, 1), [(8, 2), (4, 4), (2, 8)])


def test_graph_nodes_are_the_convex_corners_only() -> None:
    free = build_free_space(_instance((-1, -1), (4, 4), [CUP]))
    corners = {tuple(p) for p in free.corners.tolist()}
    # The cup's two reflex vertices (inside its mouth) are never bend points.
    assert corners == {(0, 0), (3, 0), (3, 3), (2, 3), (1, 3), (0, 3)}


def test_stats_count_each_filter() -> None:
    free = build_free_space(_instance((-1, -1), (9, 9), [SQUARE, ((5, 5), (7, 5), (7, 7), (5, 7))]))
    graph = build_visibility_graph(free, np.array([(-1, -1), (9, 9)], float))
    stats = graph.stats
    assert stats["pairs"] == 10 * 9 // 2
    assert stats["pairs"] >= stats["tangent"] >= stats["exact_tests"] >= len(graph.rows)


def _office_grid(seed: int) -> OccupancyGrid:
    """A small occupancy grid like a real map: one outer wall, rooms with doors, a staircase
    diagonal wall, pillars and an unknown corner (its free region is one polygon whose exterior
    ring carries most walls, with a few holes)."""
    rng = np.random.default_rng(seed)
    rows, cols = 60, 90
    state = np.full((rows, cols), FREE, dtype=np.uint8)
    state[[0, -1], :] = OCCUPIED
    state[:, [0, -1]] = OCCUPIED
    state[:, 30] = OCCUPIED
    state[8:16, 30] = FREE
    state[40:48, 30] = FREE
    state[:, 60] = OCCUPIED
    state[25:33, 60] = FREE
    state[30, 1:30] = OCCUPIED
    state[30, 10:18] = FREE
    for t in range(18):
        state[35 + t, 63 + t : 65 + t] = OCCUPIED
    for _ in range(5):
        i, j = int(rng.integers(4, rows - 6)), int(rng.integers(4, cols - 6))
        if j % 30 > 4 and j % 30 < 26:
            state[i : i + 3, j : j + 2] = OCCUPIED
    state[50:59, 1:8] = UNKNOWN
    state.setflags(write=False)
    return OccupancyGrid(
        source="office.yaml",
        image="office.pgm",
        resolution=0.05,
        origin=(-1.0, 2.0, 0.3),
        state=state,
        grey=state,
    )


def _grid_instance(seed: int, radius: float) -> Instance:
    """Six terminals in random cells well clear of every blocked cell."""
    from scipy import ndimage

    grid = _office_grid(seed)
    clear = ndimage.distance_transform_edt(grid.state == FREE) > radius / grid.resolution + 3
    cells = np.argwhere(clear)
    rng = np.random.default_rng(seed)
    pick = cells[rng.choice(len(cells), 6, replace=False)]
    x, y = grid.to_map(pick[:, 0] + rng.random(6), pick[:, 1] + rng.random(6))
    points = [(float(a), float(b)) for a, b in zip(x, y, strict=True)]
    return Instance(
        name="office",
        start=points[0],
        end=points[-1],
        tasks=tuple(Task(p) for p in points[1:-1]),
        robot_radius=radius,
        grid=grid,
    )


GRID_CASES = [(seed, radius) for seed in (0, 1) for radius in (0.0, 0.1)]


def _prefilter_verdicts(
    free: FreeSpace, prefilter: type[_Occluders] | type[_Raster] = _Occluders
) -> tuple[np.ndarray, np.ndarray]:
    """(rejected by the prefilter, free by shapely) for every tangent pair of corners."""
    nodes = np.concatenate([free.corners, free.pinches])
    n = len(free.corners)
    to_prev = _unit(free.corner_prev - free.corners)
    to_next = _unit(free.corner_next - free.corners)
    slack = np.full(n, TANGENT_TOLERANCE)
    i, j = _tangent_pairs(nodes, n, to_prev, to_next, slack, 0, len(nodes))
    test = prefilter.build(free, nodes)
    assert test is not None
    rejected = test.blocked(nodes, i, j)
    return rejected, segments_free(free, nodes[i], nodes[j])


@pytest.mark.parametrize(("seed", "radius"), GRID_CASES)
def test_occluders_reject_only_blocked_segments_on_a_grid_map(seed: int, radius: float) -> None:
    # Chains of the exterior ring do most of the work on a map: they must never reject a free
    # segment, and they reject most blocked ones (holes alone: about half here).
    rejected, free_pairs = _prefilter_verdicts(build_free_space(_grid_instance(seed, radius)))
    assert not np.any(rejected & free_pairs)
    assert rejected.sum() >= 0.75 * (~free_pairs).sum()


@pytest.mark.parametrize("kind", ["nonconvex", "warehouse"])
def test_occluders_reject_only_blocked_segments_on_generated_fields(kind: str) -> None:
    free = build_free_space(generate_instance(25, 4, seed=5, robot_radius=0.1, kind=kind))
    assert free.raster is None
    rejected, free_pairs = _prefilter_verdicts(free)
    assert not np.any(rejected & free_pairs)
    assert rejected.sum() >= 0.9 * (~free_pairs).sum()


@pytest.mark.parametrize(("seed", "radius"), GRID_CASES)
def test_raster_rejects_only_blocked_segments_on_a_grid_map(seed: int, radius: float) -> None:
    rejected, free_pairs = _prefilter_verdicts(
        build_free_space(_grid_instance(seed, radius)), _Raster
    )
    assert not np.any(rejected & free_pairs)
    assert rejected.sum() >= 0.75 * (~free_pairs).sum()


def test_raster_places_terminals_in_free_cells_and_corners_on_cell_sides() -> None:
    # The transform from the map frame (rotated, moved) to the padded cells: a swapped axis or
    # a missing pad would put terminals in blocked cells and corners off the lattice.
    instance = _grid_instance(0, 0.1)
    free = build_free_space(instance)
    raster = free.raster
    assert raster is not None
    rows, cols = instance.grid.shape
    assert raster.blocked.shape == (rows + 2, cols + 2)
    transform = raster.transform
    cells = np.asarray(instance.terminals) @ transform[:, :2].T + transform[:, 2]
    assert not raster.blocked[tuple(np.floor(cells).astype(int).T)].any()
    corners = free.corners @ transform[:, :2].T + transform[:, 2]
    on_lattice = np.all(np.abs(corners - np.round(corners)) < 1e-9, axis=1)
    assert on_lattice.mean() > 0.9


def test_fast_f_equals_brute_force_on_a_grid_map_with_obstacles_and_a_boundary() -> None:
    # Extra obstacles and a boundary cut free space beyond the grid's cells: the raster does
    # not know them, and must stay conservative (the exact test finds them).
    base = _grid_instance(1, 0.1)
    x, y = base.grid.to_map(np.array([60.0, 5.0, 5.0, 60.0]), np.array([5.0, 5.0, 85.0, 85.0]))
    boundary = tuple((float(a), float(b)) for a, b in zip(x, y, strict=True))
    bx, by = base.grid.to_map(np.array([22.0, 22.0, 27.0, 27.0]), np.array([40, 48, 48, 40.0]))
    block = tuple((float(a), float(b)) for a, b in zip(bx, by, strict=True))
    terminals = [
        t
        for t in base.terminals
        if shapely.Polygon(boundary).buffer(-0.2).contains(shapely.Point(t))
        and not shapely.Polygon(block).buffer(0.2).contains(shapely.Point(t))
    ]
    assert len(terminals) >= 3
    instance = Instance(
        name="office",
        start=terminals[0],
        end=terminals[-1],
        tasks=tuple(Task(p) for p in terminals[1:-1]),
        obstacles=(block,),
        boundary=boundary,
        robot_radius=0.1,
        grid=base.grid,
    )
    free = build_free_space(instance)
    assert free.raster is not None
    pts = np.asarray(instance.terminals, dtype=float)
    assert_same_f(terminal_distances(free, pts).distances, brute_force_f(free, pts))


@pytest.mark.parametrize(("seed", "radius"), GRID_CASES)
def test_fast_f_equals_brute_force_on_a_grid_map(seed: int, radius: float) -> None:
    instance = _grid_instance(seed, radius)
    free = build_free_space(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    fast = terminal_distances(free, terminals)
    assert_same_f(fast.distances, brute_force_f(free, terminals))
    assert np.isfinite(fast.distances).all()
