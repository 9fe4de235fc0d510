"""The sparse F: every length computed on demand equals the dense F, and so do the paths.

The dense F (Dijkstra over the full visibility graph, ``tests/test_distances.py``) is the
reference: the sparse one shares the corner visibility but decides a pair of terminals on its
own (clear radius, the corners the second terminal sees, the compiled wall test), so the two
agreeing on awkward random maps checks all of that.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from mdpp_opt.errors import InstanceError, UnreachableError
from mdpp_opt.generate import generate_instance, generate_map_instance
from mdpp_opt.geometry import geodesic_kernel
from mdpp_opt.geometry.distances import distance_matrix, terminal_distances
from mdpp_opt.geometry.freespace import build_free_space, free_space_of
from mdpp_opt.geometry.sparse_distances import (
    nearest_by_geodesic,
    sparse_distances,
    sparse_terminal_distances,
)
from mdpp_opt.geometry.visibility import build_visibility_graph
from mdpp_opt.instance import Instance
from mdpp_opt.ordering.metric import metric_cost
from mdpp_opt.readers import load_instance
from mdpp_opt.readers.json_instance import instance_from_mapping
from mdpp_opt.readers.rosmap import read_map
from tests.geometry_support import check_paths
from tests.random_maps import map_instances

INSTANCES = Path(__file__).parents[1] / "instances"

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


SLOW = pytest.mark.slow


def all_pairs(distances) -> np.ndarray:
    """The sparse F in full, each entry computed on demand."""
    k = distances.size
    rows, cols = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    return distances.cost[rows, cols]


def assert_equal_f(sparse: np.ndarray, dense: np.ndarray) -> None:
    """Equal to 1e-9 relative; infinite (cut off) and zero (coincident) entries exactly."""
    assert sparse.shape == dense.shape
    assert np.array_equal(np.isinf(sparse), np.isinf(dense))
    finite = np.isfinite(dense)
    assert np.array_equal(sparse[dense == 0], dense[dense == 0])
    gap = np.abs(sparse[finite] - dense[finite])
    assert np.all(gap <= 1e-9 * dense[finite]), gap.max()


def check_against_dense(instance: Instance, free=None) -> None:
    free = free if free is not None else free_space_of(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    dense = terminal_distances(free, terminals)
    sparse = sparse_terminal_distances(free, terminals, neighbours=4)
    full = all_pairs(sparse)
    assert_equal_f(full, dense.distances)
    # The paths behind the lengths: from terminal to terminal, of that length, clear of the
    # obstacles (the dense F's checks, on the sparse paths).
    check_paths(
        instance,
        SimpleNamespace(
            **{
                "distances": full,
                "size": sparse.size,
                "terminals": sparse.terminals,
                "path": sparse.path,
            }
        ),
    )


def _grid_instance(data: dict):
    instance = instance_from_mapping(data)
    try:
        free = build_free_space(instance)
    except InstanceError:
        free = None  # merged margins are refused; that path has its own tests
    assume(free is not None)
    return instance, free


@SETTINGS
@given(data=map_instances(max_tasks=8))
def test_sparse_f_equals_dense_f_on_awkward_grid_maps(data: dict) -> None:
    """Touching and overlapping obstacles, terminals on vertices and edges, pockets."""
    instance, free = _grid_instance(data)
    check_against_dense(instance, free)


@SETTINGS
@given(data=map_instances(max_tasks=8, radii=(0.3, 0.5)))
def test_sparse_f_equals_dense_f_with_a_robot_radius(data: dict) -> None:
    instance, free = _grid_instance(data)
    check_against_dense(instance, free)


@pytest.mark.parametrize("kind", ["convex", "nonconvex", "warehouse"])
# One map of each kind by default (every kind's geometry is checked); more seeds with -m slow.
@pytest.mark.parametrize("seed", [1, pytest.param(2, marks=SLOW), pytest.param(3, marks=SLOW)])
def test_sparse_f_equals_dense_f_on_generated_maps(kind: str, seed: int) -> None:
    instance = generate_instance(12 if kind != "warehouse" else 16, 120, seed=seed, kind=kind)
    check_against_dense(instance)


@pytest.mark.parametrize(
    "name", ["maze.json", "warehouse.json", "turtlebot3-world.json", "aws-small-warehouse.json"]
)
def test_sparse_f_equals_dense_f_on_the_bundled_maps(name: str) -> None:
    check_against_dense(load_instance(INSTANCES / name))


def test_sparse_f_equals_dense_f_on_an_occupancy_grid_with_many_tasks() -> None:
    grid = read_map(INSTANCES / "maps" / "turtlebot3_world" / "map.yaml")
    instance = generate_map_instance(grid, 150, seed=4, robot_radius=0.1)
    check_against_dense(instance)


def test_on_demand_lengths_equal_dense_ones_pair_by_pair_and_with_a_cache() -> None:
    instance = generate_instance(10, 400, seed=5, kind="nonconvex")
    dense = distance_matrix(instance).distances
    sparse = sparse_distances(instance)
    rng = np.random.default_rng(0)
    i, j = rng.integers(sparse.size, size=(2, 3000))
    for a, b in zip(i[:300], j[:300], strict=True):
        assert sparse.cost[int(a), int(b)] == pytest.approx(dense[a, b], rel=1e-9, abs=0)
        assert sparse.cost[int(a), int(b)] == sparse.cost[int(b), int(a)]  # exactly symmetric
    # The polish's own buffer, with a cache that fills as it goes: the same lengths twice.
    cached = geodesic_kernel.with_cache(sparse.buffer, 1 << 10)
    for _ in range(2):
        out = np.empty(len(i))
        geodesic_kernel.arcs(cached, i.astype(np.int64), j.astype(np.int64), out)
        assert np.allclose(out, dense[i, j], rtol=1e-9, atol=0)
        assert np.array_equal(out, sparse.cost[i, j])


def test_the_candidates_are_the_nearest_by_geodesic_length() -> None:
    # Tasks on both sides of long walls: the nearest by straight line are often not the
    # nearest along free space, which the candidates must find.
    instance = generate_instance(6, 300, seed=2, kind="warehouse")
    dense = distance_matrix(instance).distances
    sparse = sparse_distances(instance)
    near, lengths = nearest_by_geodesic(sparse.geodesics, 7)
    rows = dense.copy()
    np.fill_diagonal(rows, np.inf)
    expected = np.sort(rows, axis=1)[:, :7]
    assert np.allclose(lengths, expected, rtol=1e-9, atol=0)
    assert np.allclose(np.take_along_axis(dense, near, axis=1), lengths, rtol=1e-9, atol=0)
    assert not np.any(near == np.arange(len(near))[:, None])


def test_without_pairs_between_terminals_the_graph_keeps_every_other_edge() -> None:
    instance = generate_instance(8, 60, seed=3, kind="nonconvex")
    free = free_space_of(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    full = build_visibility_graph(free, terminals)
    part = build_visibility_graph(free, terminals, between_terminals=False)
    n = full.n_corners
    keep = full.rows < n  # at least one end a corner (rows < cols)
    assert set(zip(full.rows[keep], full.cols[keep], strict=True)) == set(
        zip(part.rows, part.cols, strict=True)
    )


def test_tsplib_rounding_is_applied_per_arc() -> None:
    instance = load_instance(INSTANCES / "tasks-1000.json")
    free = free_space_of(instance)
    terminals = np.asarray(instance.terminals, dtype=float)[:200]
    dense = terminal_distances(free, terminals).distances
    for metric in ("EUC_2D", "CEIL_2D"):
        sparse = sparse_terminal_distances(free, terminals, metric=metric)
        assert np.array_equal(all_pairs(sparse), metric_cost(dense, metric))


def test_a_pocket_is_named_as_unreachable() -> None:
    ring = [
        [(0, 0), (6, 0), (6, 1), (0, 1)],
        [(0, 5), (6, 5), (6, 6), (0, 6)],
        [(0, 1), (1, 1), (1, 5), (0, 5)],
        [(5, 1), (6, 1), (6, 5), (5, 5)],
    ]
    instance = instance_from_mapping(
        {"start": [-2, -2], "end": [8, 8], "tasks": [[9, 0], [3, 3]], "obstacles": ring}
    )
    with pytest.raises(UnreachableError, match=r"task 1 at \(3, 3\) cannot be reached") as info:
        sparse_distances(instance)
    assert info.value.element == "task 1"


def test_an_open_floor_needs_no_corners_and_every_length_is_straight() -> None:
    instance = instance_from_mapping(
        {
            "start": [0, 0],
            "tasks": np.random.default_rng(1).uniform(1, 9, (50, 2)).tolist(),
            "boundary": [[-1, -1], [10, -1], [10, 10], [-1, 10]],
        }
    )
    sparse = sparse_distances(instance)
    points = sparse.terminals
    straight = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    assert len(sparse.corners) == 0
    assert np.array_equal(all_pairs(sparse), straight)


def test_an_unreachable_terminal_is_refused_before_the_candidates_are_searched(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Issue 21: an isolated unreachable terminal made the candidate search measure it
    # against every other terminal (its geodesics are all infinite) before the refusal.
    from mdpp_opt.geometry import sparse_distances as module

    ring = [
        [(0, 0), (6, 0), (6, 1), (0, 1)],
        [(0, 5), (6, 5), (6, 6), (0, 6)],
        [(0, 1), (1, 1), (1, 5), (0, 5)],
        [(5, 1), (6, 1), (6, 5), (5, 5)],
    ]
    rng = np.random.default_rng(2)
    outside = rng.uniform([8, 0], [40, 30], (300, 2)).tolist()
    instance = instance_from_mapping(
        {"start": [-2, -2], "end": [8, 8], "tasks": [*outside, [3, 3]], "obstacles": ring}
    )

    def no_search(*args: object, **kwargs: object) -> None:
        raise AssertionError("the candidates were searched before the refusal")

    monkeypatch.setattr(module, "nearest_by_geodesic", no_search)
    with pytest.raises(UnreachableError, match=r"task 300 at \(3, 3\) cannot be reached"):
        sparse_distances(instance)


def test_the_polish_run_shares_the_arrays_and_gets_a_cache_of_its_own() -> None:
    instance = load_instance(INSTANCES / "tasks-1000.json")
    free = free_space_of(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    sparse = sparse_terminal_distances(free, terminals)
    slots = geodesic_kernel.cache_slots(sparse.size)
    first = sparse.polish_buffer(slots)
    assert np.shares_memory(first, sparse.buffer)  # no copy of the corner tables
    assert first[geodesic_kernel.SLOTS] == slots and sparse.buffer[geodesic_kernel.SLOTS] == 0
    second = sparse.polish_buffer(slots)  # a second run in another thread: its own copy
    assert not np.shares_memory(second, sparse.buffer)
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, sparse.size, (2, 2000))
    plain = sparse.cost[rows, cols]
    for buffer in (first, second, first):  # through each cache, twice: the same lengths
        out = np.empty(len(rows))
        geodesic_kernel.arcs(buffer, rows, cols, out)
        assert np.array_equal(out, plain)


def test_the_terminal_to_corner_table_is_held_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # The table (8 k n bytes: 0.4 GB at 20,000 tasks on freiburg-intel) was built, packed
    # for the candidate search and packed again into the buffer: two at a time. Now the
    # buffer is packed once and the table filled in it.
    instance = generate_instance(obstacles=20, tasks=400, seed=3, kind="nonconvex")
    free = free_space_of(instance)
    terminals = np.asarray(instance.terminals, dtype=float)
    packs: list[np.ndarray] = []
    tables: list[np.ndarray] = []
    pack, reach_table = geodesic_kernel.pack, geodesic_kernel.reach_table

    def counted_pack(*args, **kwargs):
        packs.append(pack(*args, **kwargs))
        return packs[-1]

    def seen_table(*args):
        tables.append(args[-1])
        return reach_table(*args)

    monkeypatch.setattr(geodesic_kernel, "pack", counted_pack)
    monkeypatch.setattr(geodesic_kernel, "reach_table", seen_table)
    sparse = sparse_terminal_distances(free, terminals)
    assert len(packs) == 1 and packs[0] is sparse.buffer
    assert len(tables) == 1 and np.shares_memory(tables[0], sparse.buffer)
    assert np.array_equal(sparse.geodesics.reach, tables[0])
    assert np.isfinite(sparse.geodesics.reach).any()
