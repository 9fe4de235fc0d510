"""The sparse Held-Karp bound: never above the optimum, close to the dense bound, honours stop."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.instance import Instance, Task
from mdpp_opt.ordering import Problem, Stop, StopRequest, get_solver
from mdpp_opt.ordering.bounds.lower_bound import lower_bound, one_tree
from mdpp_opt.ordering.problem import nearest_neighbour, sequence_length
from mdpp_opt.ordering.sparse.sparse_bound import _Ascent, neighbour_graph, sparse_lower_bound

KINDS = ("uniform", "duplicates", "collinear", "clusters", "two points", "stretched")


def points_of(kind: str, k: int, rng: np.random.Generator) -> np.ndarray:
    """Awkward point sets: many coincident points, all on a line, far-apart clusters (the
    near-neighbour graph then falls apart), only two distinct places, a thin rectangle."""
    if kind == "uniform":
        return rng.random((k, 2))
    if kind == "duplicates":
        return np.round(rng.random((k, 2)) * 3) / 3
    if kind == "collinear":
        return np.c_[rng.random(k), np.zeros(k)]
    if kind == "clusters":
        points = rng.random((k, 2)) * 0.1
        points[k // 2 :] += 100.0
        return points
    if kind == "two points":
        return np.repeat(rng.random((2, 2)), (k + 1) // 2, axis=0)[:k]
    return rng.random((k, 2)) * [1000.0, 3.0]


def stretched(cost: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Costs like geodesics among obstacles: each pair's Euclidean distance scaled up by a
    factor of at least 1 (symmetric), half the pairs untouched."""
    factor = 1.0 + rng.exponential(0.5, cost.shape) * (rng.random(cost.shape) < 0.5)
    return cost * np.maximum(factor, factor.T)


def bound(
    points: np.ndarray, cost: np.ndarray, start: int, end: int, stop: Stop, **options: int
) -> float:
    return sparse_lower_bound(points, start, end, lambda r, c: cost[r, c], stop, **options)


def optimum(cost: np.ndarray, start: int, end: int) -> float:
    return get_solver("held-karp")(Problem.single(cost, start, end)).length


@pytest.mark.parametrize("seed", range(120))
def test_never_above_held_karp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(3, 15))
    points = points_of(KINDS[seed % len(KINDS)], k, rng)
    start, end = 0, k - 1
    if seed % 4 == 0:  # a closed tour: end at the start's coordinates, 0 apart
        points[end] = points[start]
    cost = cdist(points, points)
    if seed % 3:
        cost = stretched(cost, rng)
        if seed % 4 == 0:
            cost[start, end] = cost[end, start] = 0.0
    # Few neighbours, so that most pairs are outside G and the repair carries the bound.
    neighbours = int(rng.integers(1, 5))
    value = bound(points, cost, start, end, Stop(solution_limit=300), neighbours=neighbours)
    assert 0.0 <= value <= optimum(cost, start, end) * (1 + 1e-12)


@pytest.mark.parametrize("closed", [False, True])
def test_never_above_held_karp_on_geodesics_among_obstacles(closed: bool) -> None:
    # A wall between two rows of terminals: the geodesics across it are far longer than the
    # straight lines the bound falls back on.
    rng = np.random.default_rng(7 + closed)
    terminals = np.r_[rng.uniform([0, 0], [10, 4], (6, 2)), rng.uniform([0, 6], [10, 10], (6, 2))]
    wall = ((-1.0, 4.5), (9.0, 4.5), (9.0, 5.5), (-1.0, 5.5))
    end = tuple(terminals[0]) if closed else tuple(terminals[-1])
    instance = Instance(
        name="wall",
        start=tuple(terminals[0]),
        end=end,
        tasks=tuple(Task(tuple(p)) for p in terminals[1:-1]),
        obstacles=(wall,),
    )
    matrix = distance_matrix(instance)
    cost, points = matrix.distances, matrix.terminals
    k = len(cost)
    assert cost[0, 6] > 1.5 * np.hypot(*(points[0] - points[6]))  # the wall is in the way
    for neighbours in (1, 2, 4, 10):
        value = bound(points, cost, 0, k - 1, Stop(solution_limit=300), neighbours=neighbours)
        assert value <= optimum(cost, 0, k - 1) * (1 + 1e-12)


@pytest.mark.parametrize(("k", "seed", "geodesic"), [(40, 1, False), (44, 2, True)])
def test_never_above_cp_sat_proofs(k: int, seed: int, geodesic: bool) -> None:
    rng = np.random.default_rng(seed)
    points = rng.random((k, 2)) * 100
    cost = cdist(points, points)
    if geodesic:
        cost = stretched(cost, rng)
    result = get_solver("cp-sat")(Problem.single(cost, 0, k - 1), Stop.within(30))
    if result.status != "optimal":
        pytest.skip("CP-SAT proved nothing within its limit on this machine")
    value = bound(points, cost, 0, k - 1, Stop(solution_limit=500))
    assert value <= result.length * (1 + 1e-12)
    assert value >= 0.95 * result.length  # and it is a bound worth having


def dense_bound(cost: np.ndarray, iterations: int, upper: float) -> float:
    problem = Problem.single(cost, 0, len(cost) - 1)
    return lower_bound(problem, Stop.within(600), upper=upper, max_iterations=iterations)


@pytest.mark.parametrize(
    ("k", "kind", "least"),
    [(200, "uniform", 0.998), (1000, "uniform", 0.998), (600, "clustered", 0.97)],
)
def test_close_to_the_dense_bound(k: int, kind: str, least: float) -> None:
    # The same number of iterations and the same route for both. One star for all nodes
    # (0.60 of the dense bound on these clusters), the weaker star weights first planned
    # (half the neighbour radii: 0.996 on 1,000 uniform points) or an ascent that did not
    # climb (the first 1-tree: about 0.91) would fail.
    rng = np.random.default_rng(k)
    if kind == "uniform":
        points = rng.random((k, 2)) * 1000
    else:
        centres = rng.random((k // 50, 2)) * 1000
        points = centres[rng.integers(0, len(centres), k)] + rng.normal(0, 10, (k, 2))
    cost = cdist(points, points)
    upper = sequence_length(cost, nearest_neighbour(cost, 0, k - 1, np.arange(1, k - 1)))
    dense = dense_bound(cost, 300, upper)
    # 300 iterations whatever the load: the default deadline (1.1 s at 1,000 nodes) cut the
    # ascent short on a machine shared with other jobs, well before 300.
    sparse = bound(points, cost, 0, k - 1, Stop.within(600).limited(300), upper=upper)
    assert least * dense <= sparse <= upper


def first_one_tree(cost: np.ndarray) -> float:
    k = len(cost)
    return one_tree(cost, 0, k - 1, np.zeros(k))[0]


def test_a_stop_request_returns_the_first_one_tree() -> None:
    rng = np.random.default_rng(3)
    points = rng.random((300, 2))
    cost = cdist(points, points)
    request = StopRequest()
    request.set()
    value = bound(points, cost, 0, 299, Stop.within(60, request))
    # The plain 1-tree: the near-neighbour graph holds the minimum spanning tree of random
    # points, and at pi = 0 no star edge is lighter than a neighbour's.
    assert value == pytest.approx(first_one_tree(cost), rel=1e-8)
    assert value <= first_one_tree(cost)


@pytest.mark.parametrize("stop", [Stop.within(1e-9), Stop(solution_limit=1)])
def test_a_deadline_or_limit_still_gives_a_bound(stop: Stop) -> None:
    rng = np.random.default_rng(4)
    points = rng.random((300, 2))
    cost = cdist(points, points)
    assert bound(points, cost, 0, 299, stop) == pytest.approx(first_one_tree(cost), rel=1e-8)


def test_more_iterations_climb() -> None:
    rng = np.random.default_rng(5)
    points = rng.random((300, 2))
    cost = cdist(points, points)
    assert bound(points, cost, 0, 299, Stop(solution_limit=200)) > 1.05 * first_one_tree(cost)


def test_two_and_three_nodes_are_exact() -> None:
    points = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 0.0]])
    cost = cdist(points, points)
    assert bound(points[:2], cost[:2, :2], 0, 1, Stop()) == 5.0
    assert bound(points, cost, 0, 2, Stop()) == pytest.approx(10.0, rel=1e-8)
    assert bound(points, cost, 0, 1, Stop()) == pytest.approx(6.0 + 5.0, rel=1e-8)


@pytest.mark.parametrize(
    ("start", "end", "neighbours"), [(0, 0, 10), (0, 5, 10), (-1, 2, 10), (0, 2, 0)]
)
def test_bad_arguments_are_refused(start: int, end: int, neighbours: int) -> None:
    points = np.zeros((3, 2))
    with pytest.raises(ValueError, match=r"start|neighbours"):
        sparse_lower_bound(
            points, start, end, lambda r, c: np.zeros(len(r)), Stop(), neighbours=neighbours
        )


@pytest.mark.parametrize("neighbours", [1, 3, 8])
def test_pairs_outside_the_graph_are_at_least_the_radii_apart(neighbours: int) -> None:
    rng = np.random.default_rng(neighbours)
    points = np.round(rng.random((60, 2)) * 4) / 4  # many coincident points
    rows, cols, radius = neighbour_graph(points, neighbours)
    assert np.all(rows < cols)
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) == len(rows)
    listed = np.zeros((60, 60), dtype=bool)
    listed[rows, cols] = listed[cols, rows] = True
    assert np.all(listed.sum(axis=1) >= neighbours)
    distance = cdist(points, points)
    outside = ~listed & ~np.eye(60, dtype=bool)
    assert np.all(distance[outside] >= np.maximum.outer(radius, radius)[outside])


def test_memory_stays_sparse() -> None:
    # 20,000 nodes: a dense float matrix would be 3.2 GB.
    rng = np.random.default_rng(6)
    points = rng.random((20_000, 2))

    def arcs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return np.hypot(*(points[rows] - points[cols]).T)

    tracemalloc.start()
    try:
        value = sparse_lower_bound(points, 0, 19_999, arcs, Stop(solution_limit=2))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert value > 0
    assert peak < 100e6


@pytest.mark.parametrize("seed", range(60))
def test_crowded_blocks_taken_cell_by_cell_stay_below_held_karp(seed: int) -> None:
    # With ``crowded=0`` every node's surroundings are bounded cell by cell (the way of
    # thousands of coincident points): never above the optimum either.
    rng = np.random.default_rng(1000 + seed)
    k = int(rng.integers(3, 14))
    points = points_of(KINDS[seed % len(KINDS)], k, rng)
    cost = cdist(points, points)
    if seed % 2:
        cost = stretched(cost, rng)
    neighbours = int(rng.integers(1, 4))
    ascent = _Ascent(points, 0, k - 1, min(neighbours, k - 1), lambda r, c: cost[r, c], crowded=0)
    assert (
        0.0 <= ascent.run(Stop(solution_limit=300), None) <= optimum(cost, 0, k - 1) * (1 + 1e-12)
    )


def test_sixteen_thousand_coincident_points_keep_a_half_second_limit() -> None:
    # Issue 21: the k-d tree query and the star bounds were quadratic in coincident points
    # (2.1 s against a 0.5 s limit here).
    def arcs_of(points: np.ndarray):
        return lambda rows, cols: np.hypot(*(points[rows] - points[cols]).T)

    warm = np.zeros((50, 2))
    warm[-1] = 1.0
    sparse_lower_bound(warm, 0, 49, arcs_of(warm), Stop(solution_limit=2))  # compiled, loaded
    points = np.zeros((16_000, 2))
    points[-1] = (1.0, 0.0)  # the end; the optimum is 1
    # This thread's CPU time, not the wall clock: on a loaded machine the 0.5 s deadline
    # comes after far less work, and the old code's quadratic set-up alone took 0.8 s of it.
    began = time.thread_time()
    value = sparse_lower_bound(points, 0, 15_999, arcs_of(points), Stop.within(0.5))
    assert time.thread_time() - began < 0.75
    assert 0.99 <= value <= 1.0


def test_the_neighbour_graph_of_many_coincident_points_is_exact() -> None:
    # One query per distinct site: the same neighbours and radii as taking them point by point.
    rng = np.random.default_rng(11)
    sites = rng.random((7, 2))
    points = sites[rng.integers(0, 7, 90)]
    for neighbours in (1, 5, 20, 60):
        rows, cols, radius = neighbour_graph(points, neighbours)
        distance = cdist(points, points)
        np.fill_diagonal(distance, np.inf)
        expected = np.sort(distance, axis=1)[:, neighbours - 1]
        assert np.array_equal(radius, expected)
        listed = np.zeros((90, 90), dtype=bool)
        listed[rows, cols] = listed[cols, rows] = True
        outside = ~listed & ~np.eye(90, dtype=bool)
        assert np.all(distance[outside] >= np.maximum.outer(radius, radius)[outside])
