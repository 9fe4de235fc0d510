"""The pipeline's stages and its geometry cache: the same figures with a cache as without, a
second plan on a map reuses its free space and corner graph, keys that never serve geometry
built for something else."""

from __future__ import annotations

import dataclasses
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt import load_instance, solve
from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Task
from mdpp_opt.pipeline import (
    CORNER_GRAPH,
    FREE_SPACE,
    Distances,
    MemoryCache,
    OrderingProblem,
    check,
    free_space,
    geometry_key,
    ordering_problem,
    read_instance,
    run,
    terminal_distances,
)

INSTANCES = Path(__file__).resolve().parent.parent / "instances"


def with_tasks(instance, tasks):
    return dataclasses.replace(instance, tasks=tuple(Task(xy) for xy in tasks))


# --- the cache --------------------------------------------------------------------------


def test_memory_cache_builds_once_and_keeps_at_most_its_entries() -> None:
    cache = MemoryCache(max_entries=2)
    built: list[str] = []

    def build(key: str):
        def make() -> str:
            built.append(key)
            return key.upper()

        return make

    assert cache.get("a", build("a")) == "A"
    assert cache.get("a", build("a")) == "A"
    assert built == ["a"] and cache.hits == 1 and cache.misses == 1
    cache.get("b", build("b"))
    cache.get("a", build("a"))  # a is now the most recently used
    cache.get("c", build("c"))  # b goes
    assert len(cache) == 2 and "a" in cache and "c" in cache and "b" not in cache
    with pytest.raises(ValueError):
        MemoryCache(0)


def test_a_failed_build_stores_nothing() -> None:
    cache = MemoryCache()

    def fail() -> str:
        raise InstanceError("no", "x")

    with pytest.raises(InstanceError):
        cache.get("k", fail)
    assert "k" not in cache
    assert cache.get("k", lambda: "v") == "v"


def test_concurrent_requests_for_one_key_build_it_once() -> None:
    cache = MemoryCache()
    calls = []

    def slow() -> int:
        calls.append(1)
        time.sleep(0.05)
        return 7

    results: list[int] = []
    threads = [
        threading.Thread(target=lambda: results.append(cache.get("k", slow))) for _ in range(8)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert results == [7] * 8 and len(calls) == 1


# --- the keys ---------------------------------------------------------------------------


def test_keys_follow_the_map_and_the_radius_not_the_name() -> None:
    maze = load_instance(INSTANCES / "maze.json")
    key = geometry_key(maze, FREE_SPACE)
    assert geometry_key(dataclasses.replace(maze, name="other", source=None), FREE_SPACE) == key
    assert geometry_key(maze, CORNER_GRAPH) != key
    assert geometry_key(dataclasses.replace(maze, robot_radius=0.4), FREE_SPACE) != key
    moved = [tuple((x + 0.5, y) for x, y in maze.obstacles[0]), *maze.obstacles[1:]]
    assert geometry_key(dataclasses.replace(maze, obstacles=tuple(moved)), FREE_SPACE) != key
    # Inside the boundary the tasks do not change the free space: the key stays.
    assert geometry_key(with_tasks(maze, [maze.start]), FREE_SPACE) == key


def test_a_boundless_map_keys_on_the_box_around_its_terminals() -> None:
    paper = load_instance(INSTANCES / "paper.json")
    boundless = dataclasses.replace(paper, boundary=None)
    key = geometry_key(boundless, FREE_SPACE)
    far = with_tasks(boundless, [*(t.xy for t in boundless.tasks), (500.0, 500.0)])
    assert geometry_key(far, FREE_SPACE) != key


def test_a_grid_map_keys_on_its_content_and_its_terminals(tmp_path: Path) -> None:
    instance = load_instance(INSTANCES / "turtlebot3-world.json")
    key = geometry_key(instance, FREE_SPACE)
    # A copy of the map files under other names is the same map.
    copy = tmp_path / "copy"
    shutil.copytree(INSTANCES / "maps" / "turtlebot3_world", copy)
    grid = instance.grid
    assert grid is not None
    moved = dataclasses.replace(
        grid, source=str(copy / "map.yaml"), image=str(copy / Path(grid.image).name)
    )
    assert geometry_key(dataclasses.replace(instance, grid=moved), FREE_SPACE) == key
    # On a grid the kept components and terminal patches depend on the terminals.
    assert geometry_key(with_tasks(instance, [instance.start]), FREE_SPACE) != key
    # Other cells are another map.
    cells = np.array(grid.state)
    cells[0, 0] = 0 if cells[0, 0] else 1  # FREE <-> OCCUPIED
    other = dataclasses.replace(grid, state=cells)
    assert geometry_key(dataclasses.replace(instance, grid=other), FREE_SPACE) != key


# --- the stages -------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["maze.json", "turtlebot3-world.json"])
def test_a_cache_gives_the_same_distances_and_plans(name: str) -> None:
    instance = load_instance(INSTANCES / name)
    plain = terminal_distances(instance)
    cache = MemoryCache()
    fresh = read_instance(INSTANCES / name, cache=cache)  # the check fills the cache
    cached = terminal_distances(fresh, cache)
    assert isinstance(cached, Distances) and not cached.sparse
    assert np.allclose(cached.matrix.distances, plain.matrix.distances, rtol=1e-12, atol=0)
    assert cached.matrix.edges == plain.matrix.edges
    assert cache.misses == 2  # the free space and the corner graph, built once each
    again = terminal_distances(fresh, cache)
    assert cache.hits >= 2 and np.array_equal(again.matrix.distances, cached.matrix.distances)
    one = run(instance, solver="held-karp" if len(instance.tasks) <= 12 else "auto")
    two = solve(fresh, solver=one.solver.split("/")[0], cache=cache)
    assert two.length == pytest.approx(one.length, rel=1e-9)
    assert two.order == one.order


def test_other_tasks_on_a_seen_map_reuse_its_geometry() -> None:
    maze = load_instance(INSTANCES / "maze.json")
    cache = MemoryCache()
    terminal_distances(maze, cache)
    fewer = with_tasks(maze, [t.xy for t in maze.tasks[:5]])
    cached = terminal_distances(fewer, cache)
    assert cache.misses == 2 and cache.hits == 2
    plain = terminal_distances(with_tasks(maze, [t.xy for t in maze.tasks[:5]]))
    assert np.allclose(cached.matrix.distances, plain.matrix.distances, rtol=1e-12, atol=0)


def test_a_cached_free_space_still_checks_the_new_terminals() -> None:
    maze = load_instance(INSTANCES / "maze.json")
    cache = MemoryCache()
    free_space(maze, cache)
    import shapely

    inside = shapely.Polygon(maze.obstacles[0]).representative_point()
    bad = with_tasks(maze, [(inside.x, inside.y)])
    with pytest.raises(InstanceError) as plain:
        load_instance_like(bad)
    with pytest.raises(InstanceError) as cached:
        free_space(bad, cache)
    assert str(cached.value) == str(plain.value)


def load_instance_like(instance):
    from mdpp_opt.geometry.freespace import build_free_space

    return build_free_space(instance)


def test_the_stages_have_typed_results() -> None:
    instance = read_instance(INSTANCES / "paper.json")
    distances = terminal_distances(instance)
    problem = ordering_problem(instance, distances)
    assert isinstance(problem, OrderingProblem) and not problem.fleet
    assert problem.problem.size == distances.size == len(instance.terminals)
    checked = check(instance)
    assert checked.problem is None and checked.distances.size == distances.size
    fleet = read_instance(INSTANCES / "paper.json", robots=2)
    assert fleet.fleet and ordering_problem(fleet, terminal_distances(fleet)).fleet
