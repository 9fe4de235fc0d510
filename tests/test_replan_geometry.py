"""F of a re-plan from cached corner tables equals the dense F over the same free space."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from mdpp_opt.geometry.distances import terminal_distances
from mdpp_opt.readers import load_instance
from mdpp_opt.replan.geometry import (
    build_corner_tables,
    corner_distances,
    geometry_key,
    terminal_table,
)

ROOT = Path(__file__).resolve().parents[1]


def free_points(tables, count: int, seed: int) -> np.ndarray:
    region = tables.free.region
    inner = region.buffer(-0.05)
    x0, y0, x1, y1 = region.bounds
    rng = np.random.default_rng(seed)
    points = rng.uniform([x0, y0], [x1, y1], size=(count * 20, 2))
    return points[shapely.covers(inner, shapely.points(points))][:count]


@pytest.mark.parametrize("name", ["warehouse.json", "maze.json", "turtlebot3-world.json"])
def test_new_rows_alone_give_the_dense_f(name):
    instance = load_instance(ROOT / "instances" / name, check=False)
    tables = build_corner_tables(instance)
    old = np.asarray(instance.terminals, dtype=float)
    new = free_points(tables, 6, seed=1)
    # The robot moved (a new first terminal), two tasks gone, new tasks added.
    points = np.concatenate([new[:1], old[1:-3], new[1:], old[-1:]])
    previous, computed_old = terminal_table(tables, old)
    table, computed = terminal_table(tables, points, previous)
    assert computed_old == len(old)
    assert computed == len(new)  # only the new terminals' rows
    dense = terminal_distances(tables.free, points).distances
    np.testing.assert_allclose(table.distances, dense, rtol=1e-9, atol=1e-9)
    fresh, _ = terminal_table(tables, points)
    np.testing.assert_allclose(fresh.distances, dense, rtol=1e-9, atol=1e-9)

    matrix = corner_distances(tables, table, tuple(f"t{i}" for i in range(len(points))))
    for i in range(0, len(points), 3):
        for j in range(len(points)):
            if not np.isfinite(matrix.distances[i, j]):
                continue  # a point sampled in a pocket of the map the others cannot reach
            path = matrix.path(i, j)
            assert np.allclose(path[0], points[i]) and np.allclose(path[-1], points[j])
            walked = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
            assert walked == pytest.approx(matrix.distances[i, j], rel=1e-9, abs=1e-9)
            if len(path) > 1:
                assert shapely.covers(tables.free.tester, shapely.LineString(path))


def test_the_key_follows_the_map_the_radius_and_the_obstacles():
    from dataclasses import replace

    instance = load_instance(ROOT / "instances" / "turtlebot3-world.json", check=False)
    key = geometry_key(instance)
    assert geometry_key(replace(instance, tasks=(), start=(0.0, 0.0))) == key
    assert geometry_key(replace(instance, robot_radius=0.2)) != key
    assert geometry_key(replace(instance, obstacles=(((0, 0), (1, 0), (0, 1)),))) != key
    grid = instance.grid
    state = grid.state.copy()
    state[10, 10] = 1 - state[10, 10] if state[10, 10] < 2 else 0
    changed = replace(grid, state=state)
    assert geometry_key(replace(instance, grid=changed)) != key
