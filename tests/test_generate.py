"""Random instances: deterministic per seed, valid (terminals in free space) and solvable."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from mdpp_opt import distance_matrix, solve
from mdpp_opt.generate import KINDS, generate_instance
from mdpp_opt.readers.json_instance import read_json_instance
from mdpp_opt.writers.instance_json import instance_to_json


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_instance_other_seed_other_instance(kind):
    first = generate_instance(6, 12, seed=11, robot_radius=0.2, kind=kind)
    assert first == generate_instance(6, 12, seed=11, robot_radius=0.2, kind=kind)
    assert (
        first.task_points
        != generate_instance(6, 12, seed=12, robot_radius=0.2, kind=kind).task_points
    )


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("radius", [0.0, 0.6])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generated_instances_are_valid_and_every_task_is_reachable(kind, radius, seed):
    instance = generate_instance(9, 7, seed=seed, robot_radius=radius, kind=kind)
    assert len(instance.obstacles) == 9 and len(instance.tasks) == 7
    assert instance.robot_radius == radius
    matrix = distance_matrix(instance)  # raises if a terminal is blocked or cut off
    assert np.isfinite(matrix.distances).all()
    plan = solve(instance, solver="enumerate")
    assert plan.status == "optimal" and sorted(plan.order) == list(range(7))
    assert instance.closed == (kind == "warehouse")


def test_nonconvex_obstacles_are_nonconvex_and_convex_ones_convex():
    for ring in generate_instance(8, 0, seed=3, kind="nonconvex").obstacles:
        polygon = shapely.Polygon(ring)
        assert polygon.convex_hull.area > polygon.area * 1.01
    for ring in generate_instance(8, 0, seed=3, kind="convex").obstacles:
        polygon = shapely.Polygon(ring)
        assert polygon.convex_hull.area == pytest.approx(polygon.area)


def test_warehouse_shelves_touch_in_pairs():
    shelves = [shapely.Polygon(r) for r in generate_instance(6, 0, kind="warehouse").obstacles]
    for a, b in zip(shelves[::2], shelves[1::2], strict=True):
        assert a.touches(b) and a.intersection(b).length > 0


def test_written_instance_reads_back_equal():
    instance = generate_instance(4, 5, seed=9, robot_radius=0.25, kind="nonconvex")
    assert read_json_instance(instance_to_json(instance), "x") == instance


def test_zero_obstacles_and_zero_tasks():
    instance = generate_instance(0, 0, seed=5)
    assert instance.obstacles == () and instance.tasks == ()
    assert solve(instance).length > 0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"obstacles": -1, "tasks": 1}, "must not be negative"),
        ({"obstacles": 1, "tasks": 1, "robot_radius": float("inf")}, "finite"),
        ({"obstacles": 1, "tasks": 1, "kind": "maze"}, "unknown kind 'maze'"),
    ],
)
def test_bad_arguments(arguments, message):
    with pytest.raises(ValueError, match=message):
        generate_instance(**arguments)
