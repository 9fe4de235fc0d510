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


def test_the_open_plane_and_fleets_replan_the_ordinary_way_and_the_cached_way():
    from mdpp_opt import replan, solve
    from mdpp_opt.instance import Instance, Task
    from mdpp_opt.replan import MemoryCache

    # No boundary, no map: the workspace is a box around the terminals, nothing is cached.
    open_plane = Instance(
        "open",
        (0.0, 0.0),
        (10.0, 0.0),
        tuple(Task((float(x), float(y))) for x, y in [(2, 3), (5, -3), (8, 3), (5, 4)]),
        obstacles=(((4, -1), (6, -1), (6, 1), (4, 1)),),
    )
    plan = solve(open_plane)
    cache = MemoryCache()
    new, new_plan = replan(open_plane, plan, {"position": [3.0, 0.0], "done": [0]}, cache=cache)
    assert len(cache) == 0
    assert new_plan.path[0] == (3.0, 0.0) and sorted(new_plan.order) == [0, 1, 2]
    # The same over a cached fleet instance: the kept task first, every task once.
    fleet = load_instance(ROOT / "instances" / "warehouse-fleet.json")
    plan = solve(fleet, time_limit=1)
    first = plan.routes[0]
    events = {"robots": {first.robot: {"done": [first.order[0]], "keep": 1}}}
    new, new_plan = replan(fleet, plan, events, cache=cache, time_limit=0.5)
    assert len(cache) > 0
    ids = [task.id for task in new.tasks]
    old_ids = [task.id or str(i) for i, task in enumerate(fleet.tasks)]
    assert ids[new_plan.routes[0].order[0]] == old_ids[first.order[1]]
    assert sorted(i for route in new_plan.routes for i in route.order) == list(range(len(ids)))
