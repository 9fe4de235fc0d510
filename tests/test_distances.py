"""Matrix F: Dijkstra from the terminals, paths, coincident terminals, unreachable pockets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdpp_opt.errors import InstanceError, UnreachableError
from mdpp_opt.geometry.distances import distance_matrix, terminal_distances
from mdpp_opt.geometry.freespace import build_free_space
from mdpp_opt.instance import Instance, Task
from mdpp_opt.readers.json_instance import instance_from_mapping
from tests.geometry_support import assert_same_f, brute_force_f, check_paths, path_length, scaled

SQUARE = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
# Four bars closing a ring around the pocket (1, 5) x (1, 5).
RING = [
    [(0, 0), (6, 0), (6, 1), (0, 1)],
    [(0, 5), (6, 5), (6, 6), (0, 6)],
    [(0, 0), (1, 0), (1, 6), (0, 6)],
    [(5, 0), (6, 0), (6, 6), (5, 6)],
]


def _instance(start, end, tasks=(), obstacles=(), boundary=None, radius=0.0) -> Instance:
    return Instance(
        name="t",
        start=start,
        end=end,
        tasks=tuple(Task(t) for t in tasks),
        obstacles=tuple(tuple(map(tuple, o)) for o in obstacles),
        boundary=boundary,
        robot_radius=radius,
    )


def test_around_a_square_and_the_path_behind_it() -> None:
    matrix = distance_matrix(_instance((-1, 1), (3, 1), [(1, 3)], [SQUARE]))
    f = matrix.distances
    assert f[0, 2] == pytest.approx(2 * math.hypot(1, 1) + 2)
    assert f[0, 1] == pytest.approx(math.hypot(2, 2))  # touches the corner (0, 2) on the way
    path = matrix.path(0, 2)
    assert path_length(path) == pytest.approx(f[0, 2])
    assert {tuple(p) for p in path[1:-1].tolist()} in ({(0, 2), (2, 2)}, {(0, 0), (2, 0)})
    assert matrix.labels == ("start", "task 0", "end")
    check_paths(matrix_instance := _instance((-1, 1), (3, 1), [(1, 3)], [SQUARE]), matrix)
    assert matrix_instance.closed is False


def test_f_is_symmetric_with_zero_diagonal_and_triangle_inequality() -> None:
    instance = _instance(
        (-1, -1), (9, 9), [(3, 5), (5, 3), (1, 7), (8, 0)], [SQUARE, ((4, 4), (7, 4), (5, 7))]
    )
    f = distance_matrix(instance).distances
    assert np.array_equal(f, f.T)
    assert np.all(np.diag(f) == 0)
    k = len(f)
    for i in range(k):
        for j in range(k):
            assert f[i, j] <= min(f[i, m] + f[m, j] for m in range(k)) + 1e-12


def test_coincident_terminals_are_zero_apart() -> None:
    instance = _instance((-1, 1), (-1, 1), [(3, 1), (3, 1), (-1, 1)], [SQUARE])
    matrix = distance_matrix(instance)
    f = matrix.distances
    assert f[0, 3] == 0 and f[0, 4] == 0 and f[1, 2] == 0
    assert f[0, 1] == pytest.approx(2 * math.sqrt(2) + 2)
    assert len(matrix.path(1, 2)) == 1


def test_terminals_on_vertices_and_edges() -> None:
    instance = _instance((0, 0), (2, 2), [(1, 0), (2, 1)], [SQUARE])
    matrix = distance_matrix(instance)
    f = matrix.distances
    assert f[0, 3] == pytest.approx(4.0)  # opposite corners: around, never through
    assert f[0, 1] == pytest.approx(1.0)  # along the edge
    assert f[1, 2] == pytest.approx(2.0)  # around the corner (2, 0)
    check_paths(instance, matrix)


def test_pocket_inside_a_ring_of_obstacles_is_unreachable() -> None:
    instance = _instance((-2, -2), (8, 8), [(9, 0), (3, 3)], RING)
    with pytest.raises(UnreachableError, match=r"task 1 at \(3, 3\) cannot be reached") as info:
        distance_matrix(instance)
    assert info.value.element == "task 1"
    # Without the check, F says why: the pocket is cut off from everything else.
    free = build_free_space(instance)
    f = terminal_distances(free, np.asarray(instance.terminals)).distances
    assert np.isinf(f[2, [0, 1, 3]]).all() and np.isfinite(f[np.ix_([0, 1, 3], [0, 1, 3])]).all()


def test_pocket_from_one_non_convex_obstacle_and_a_partner() -> None:
    cup = [(0, 0), (6, 0), (6, 6), (4, 6), (4, 2), (2, 2), (2, 6), (0, 6)]
    lid = [(1, 6), (5, 6), (5, 7), (1, 7)]  # touches the cup's rims: the cup is closed
    instance = _instance((-1, -1), (-1, 8), [(3, 4)], [cup, lid])
    with pytest.raises(UnreachableError, match="task 0"):
        distance_matrix(instance)


def test_pocket_touching_free_space_at_a_point_is_reachable_through_it() -> None:
    # The bars and the triangle close a small pocket that touches the rest of free space only at
    # the points (3, 5) and (4, 4): the exact rule lets a path through such a point.
    data = {
        "start": (0.0, 0.0),
        "tasks": [(4, 4)],
        "obstacles": [
            [(4, 4), (8, 4), (8, 5), (4, 5)],
            [(2, 3), (5, 3), (3, 5)],
            [(0, 0), (4, 0), (4, 1), (0, 1)],
            [(0, 5), (4, 5), (4, 6), (0, 6)],
        ],
    }
    instance = instance_from_mapping(data)
    free = build_free_space(instance)
    assert {(3.0, 5.0), (4.0, 4.0)} <= {tuple(p) for p in free.pinches.tolist()}
    f = distance_matrix(instance).distances
    assert f[0, 1] == pytest.approx(1 + math.hypot(3, 4) + math.sqrt(2))
    assert_same_f(f, brute_force_f(free, np.asarray(instance.terminals)))


@pytest.mark.parametrize(
    ("where", "start", "task", "end", "message"),
    [
        ("start", (-0.2, 1), (5, 5), (-3, -3), r"start at \(-0.2, 1\) is 0.2 from obstacle 0"),
        ("task 0", (-3, 3), (2.3, 1), (-3, -3), r"task 0 at \(2.3, 1\) is 0.3 from obstacle 0"),
        ("end", (-3, 3), (5, 5), (1, -0.1), r"end at \(1, -0.1\) is 0.1 from obstacle 0"),
    ],
)
def test_terminal_closer_than_the_robot_radius(where, start, task, end, message) -> None:
    instance = _instance(start, end, [task], [SQUARE], radius=0.5)
    with pytest.raises(InstanceError, match=message + ", closer than the robot radius 0.5") as e:
        distance_matrix(instance)
    assert e.value.element == where


def test_terminal_closer_than_the_radius_to_the_boundary() -> None:
    box = ((0, 0), (10, 0), (10, 10), (0, 10))
    instance = _instance((5, 0.2), (5, 5), [], [SQUARE], boundary=box, radius=0.5)
    with pytest.raises(InstanceError, match=r"start at \(5, 0.2\) is 0.2 from the boundary"):
        distance_matrix(instance)


def test_robot_radius_path_keeps_clearance_and_approximates_the_arc() -> None:
    instance = _instance((-1, 1), (3, 1), [], [SQUARE], radius=0.5)
    matrix = distance_matrix(instance)
    check_paths(instance, matrix)
    # Exact length around the disk-rounded square: two tangents, two arcs, the top side.
    r, centre = 0.5, math.sqrt(2)
    tangent = math.sqrt(centre**2 - r**2)
    arc = r * (math.radians(225) - math.acos(r / centre) - math.pi / 2)
    exact = 2 * (tangent + arc) + 2
    # Circumscribed 16-gons: never shorter than the true disk, at most 1/cos(pi/16) longer.
    assert exact - 1e-9 <= matrix.distances[0, 1] <= exact / math.cos(math.pi / 16)


@pytest.mark.parametrize("radius", [0.0, 0.3])
def test_collinear_and_duplicate_vertices_change_nothing(radius: float) -> None:
    plain = _instance((-1, 1), (3, 1), [(1, 3)], [SQUARE], radius=radius)
    messy_ring = [(0, 0), (1, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 2), (0, 2), (0, 1), (0, 0)]
    messy = _instance((-1, 1), (3, 1), [(1, 3)], [messy_ring], radius=radius)
    np.testing.assert_allclose(
        distance_matrix(messy).distances, distance_matrix(plain).distances, rtol=1e-12
    )
    # The reader drops the duplicates; the collinear vertices stay and are no corners.
    read = instance_from_mapping(
        {"start": [-1, 1], "end": [3, 1], "tasks": [[1, 3]], "obstacles": [messy_ring]}
    )
    free = build_free_space(read)
    assert len(free.corners) == 4


def test_obstacles_sharing_edges_and_vertices_merge() -> None:
    halves = [
        [(0, 0), (1, 0), (1, 2), (0, 2)],
        [(1, 0), (2, 0), (2, 2), (1, 2)],  # shares an edge with the first
        [(2, 2), (3, 2), (3, 3), (2, 3)],  # shares a vertex with the second
    ]
    whole = [list(SQUARE), [(2, 2), (3, 2), (3, 3), (2, 3)]]
    args = ((-1, 1), (4, 1), [(1, -1), (2.5, 4)])
    np.testing.assert_allclose(
        distance_matrix(_instance(*args, halves)).distances,
        distance_matrix(_instance(*args, whole)).distances,
        rtol=1e-12,
    )


@pytest.mark.parametrize("factor", [1e-3, 1e6])
def test_millimetres_and_kilometres_give_the_same_plan_up_to_scale(factor: float) -> None:
    instance = _instance(
        (-1, -1), (9, 9), [(3, 5), (5, 3)], [SQUARE, ((4, 4), (7, 4), (5, 7))], radius=0.1
    )
    f = distance_matrix(instance).distances
    g = distance_matrix(scaled(instance, factor, (1e3 * factor, -5e2 * factor))).distances
    np.testing.assert_allclose(g, f * factor, rtol=1e-9)


def test_convex_free_space_needs_no_graph() -> None:
    box = ((0, 0), (10, 0), (10, 10), (0, 10))
    matrix = distance_matrix(_instance((1, 1), (9, 9), [(5, 1)], boundary=box))
    assert matrix.predecessors is None and matrix.edges == 0
    assert matrix.distances[0, 2] == pytest.approx(8 * math.sqrt(2))
    np.testing.assert_array_equal(matrix.path(0, 2), [(1, 1), (9, 9)])


def test_timings_are_reported() -> None:
    timings: dict[str, float] = {}
    distance_matrix(_instance((-1, 1), (3, 1), [], [SQUARE]), timings=timings)
    assert set(timings) == {"graph", "distances"} and min(timings.values()) >= 0
