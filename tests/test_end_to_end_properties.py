"""Property tests of whole plans on random awkward maps.

Maps put obstacles on a coarse grid so that they touch, overlap and share edges, and include
non-convex shapes (an L, a cup, a comb); terminals are drawn from obstacle vertices, edge
midpoints and free points, and include duplicate tasks, tasks on the start and closed tours;
some maps have a boundary, some a robot radius. Every plan must

- visit every task exactly once (``order`` is a permutation) and start and end right, with
  each leg running from its stop to the next;
- be collision-free: no segment enters the (merged) obstacles' interior or leaves the
  boundary, and with a robot radius every segment keeps that distance (minus a tolerance);
- have ``length`` equal to the polyline's length, and no leg shorter than the straight line.
"""

from __future__ import annotations

import itertools
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from mdpp_opt.readers.geojson_instance import read_geojson_instance
from mdpp_opt.readers.json_instance import instance_from_mapping
from mdpp_opt.solve import solve
from mdpp_opt.writers.plan_json import plan_to_dict

SHAPES = {
    "square": [(0, 0), (2, 0), (2, 2), (0, 2)],
    "bar": [(0, 0), (4, 0), (4, 1), (0, 1)],
    "triangle": [(0, 0), (3, 0), (1, 2)],
    "ell": [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)],
    "cup": [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)],
    "comb": [(0, 0), (5, 0), (5, 3), (4, 3), (4, 1), (3, 1), (3, 3), (2, 3), (2, 1), (1, 1),
             (1, 3), (0, 3)],
}  # fmt: skip
BOX = [(-1, -1), (13, -1), (13, 13), (-1, 13)]

Point = tuple[float, float]


@st.composite
def maps(draw: st.DrawFn, max_tasks: int = 6) -> dict[str, Any]:
    """Instance JSON data; terminals may still turn out invalid (callers ``assume`` them)."""
    polygons = []
    for _ in range(draw(st.integers(0, 4))):
        shape = SHAPES[draw(st.sampled_from(sorted(SHAPES)))]
        dx, dy = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        flip = draw(st.booleans())
        ring = [(dx + (y if flip else x), dy + (x if flip else y)) for x, y in shape]
        polygons.append(ring[::-1] if draw(st.booleans()) else ring)  # either orientation
    radius = draw(st.sampled_from([0.0, 0.0, 0.0, 0.1, 0.3]))
    bounded = draw(st.booleans())
    if radius > 0 and polygons:
        # Vertices of the obstacles grown by a bit more than the radius: the places where a
        # shortest path bends around a configuration-space obstacle.
        grown = shapely.unary_union([shapely.Polygon(p) for p in polygons]).buffer(
            radius * 1.05, quad_segs=2
        )
        special = [
            (round(x, 9), round(y, 9))
            for g in getattr(grown, "geoms", [grown])
            for x, y in g.exterior.coords[:-1]
        ]
    else:
        special = [p for ring in polygons for p in ring]
        special += [
            ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
            for ring in polygons
            for a, b in zip(ring, ring[1:] + ring[:1], strict=True)
        ]
    coordinate = st.floats(0, 12, allow_nan=False, allow_infinity=False)
    anywhere = st.tuples(coordinate, coordinate)
    point = st.one_of(anywhere, st.sampled_from(special)) if special else anywhere
    start = draw(point)
    closed = draw(st.booleans())
    end = start if closed else draw(point)
    tasks: list[Point] = []
    for _ in range(draw(st.integers(0, max_tasks))):
        kind = draw(st.sampled_from(["new", "new", "new", "duplicate", "start"]))
        if kind == "duplicate" and tasks:
            tasks.append(draw(st.sampled_from(tasks)))
        elif kind == "start":
            tasks.append(start)
        else:
            tasks.append(draw(point))
    data: dict[str, Any] = {
        "start": list(start),
        "end": list(end),
        "tasks": [list(t) for t in tasks],
        "obstacles": [[list(p) for p in ring] for ring in polygons],
        "robot_radius": radius,
    }
    if bounded:
        data["boundary"] = [list(p) for p in BOX]
    return data


def plan_or_skip(data: dict[str, Any], solver: str) -> tuple[Any, Any]:
    try:
        instance = instance_from_mapping(data)
        plan = solve(instance, solver=solver)
    except InstanceError:  # a terminal in an obstacle, too close to one, or cut off
        assume(False)
        raise AssertionError("unreachable") from None
    return instance, plan


def assert_valid_plan(data: dict[str, Any], plan: dict[str, Any]) -> None:
    """Check a plan (as plan JSON data) against the instance data it was made for."""
    start, end = tuple(data["start"]), tuple(data["end"])
    tasks = [tuple(t) for t in data["tasks"]]
    radius = float(data.get("robot_radius", 0.0))
    order, path, legs = plan["order"], [tuple(p) for p in plan["path"]], plan["legs"]

    # every task exactly once, right ends, legs from stop to stop
    assert sorted(order) == list(range(len(tasks)))
    assert path[0] == start and path[-1] == end
    stops: list[Any] = ["start", *order, "end"]
    assert [(leg["from"], leg["to"]) for leg in legs] == list(itertools.pairwise(stops))

    def where(stop: Any) -> Point:
        return start if stop == "start" else end if stop == "end" else tasks[stop]

    joined: list[Point] = []
    for leg in legs:
        leg_path = [tuple(p) for p in leg["path"]]
        assert leg_path[0] == where(leg["from"]) and leg_path[-1] == where(leg["to"])
        straight = math.dist(leg_path[0], leg_path[-1])
        polyline = sum(math.dist(a, b) for a, b in itertools.pairwise(leg_path))
        assert leg["length"] == pytest.approx(polyline, rel=1e-9, abs=1e-9)
        assert leg["length"] >= straight - 1e-9 * max(1.0, straight)
        joined.extend(leg_path if not joined else leg_path[1:])
    assert joined == path

    # length is the polyline's length
    polyline = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
    assert plan["length"] == pytest.approx(polyline, rel=1e-9, abs=1e-9)

    # collision-free, with clearance
    extent = 14.0
    tol = 1e-7 * extent
    segments = [
        shapely.LineString([a, b]) if a != b else shapely.Point(a)
        for a, b in itertools.pairwise(path)
    ]
    obstacles = [shapely.Polygon(ring) for ring in data["obstacles"]]
    if obstacles:
        blocked = shapely.unary_union(obstacles)
        core = blocked.buffer(-tol)
        for segment in segments:
            assert not segment.intersects(core), f"{segment} enters an obstacle"
            if radius > 0:
                gap = segment.distance(blocked)
                assert gap >= radius - tol, f"{segment} is {gap} from an obstacle, radius {radius}"
    if "boundary" in data:
        room = shapely.Polygon(data["boundary"])
        inner = room.buffer(tol)
        for segment in segments:
            assert inner.covers(segment), f"{segment} leaves the boundary"
            if radius > 0:
                assert segment.distance(room.exterior) >= radius - tol

    # the plan file is strict JSON (no NaN or infinity anywhere)
    json.dumps(plan, allow_nan=False)


@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(data=maps(), solver=st.sampled_from(["auto", "held-karp"]))
def test_every_plan_is_complete_collision_free_and_measured(
    data: dict[str, Any], solver: str
) -> None:
    _, plan = plan_or_skip(data, solver)
    assert_valid_plan(data, plan_to_dict(plan))
    assert plan.status == "optimal"


@pytest.mark.slow
@settings(
    max_examples=3000,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(data=maps(max_tasks=8), solver=st.sampled_from(["auto", "held-karp", "enumerate"]))
def test_every_plan_is_valid_many_examples(data: dict[str, Any], solver: str) -> None:
    _, plan = plan_or_skip(data, solver)
    assert_valid_plan(data, plan_to_dict(plan))


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[
        HealthCheck.filter_too_much,
        HealthCheck.too_slow,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(data=maps(max_tasks=4))
def test_plan_files_written_by_the_cli_are_valid(data: dict[str, Any], tmp_path: Path) -> None:
    """Through the file formats: instance JSON in, plan JSON out, the same properties."""
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    (folder / "map.json").write_text(json.dumps(data))
    code = main(["solve", str(folder / "map.json"), "-o", str(folder / "plan.json"), "-q"])
    if code == 2:  # refused: then nothing may have been written
        assert sorted(p.name for p in folder.iterdir()) == ["map.json"]
        assume(False)
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == ["map.json", "plan.json"]
    assert_valid_plan(data, json.loads((folder / "plan.json").read_text()))

    # The GeoJSON plan is strict JSON and reads back as the same instance.
    assert main(["solve", str(folder / "map.json"), "-o", str(folder / "plan.geojson"), "-q"]) == 0
    text = (folder / "plan.geojson").read_text()
    json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in plan GeoJSON"))
    back = read_geojson_instance(text, "back")
    original = instance_from_mapping(data)
    assert back.terminals == original.terminals
    assert back.robot_radius == original.robot_radius
    assert back.boundary == original.boundary
    assert len(back.obstacles) == len(original.obstacles)


@pytest.mark.parametrize("solver", ["routing", "cp-sat"])
def test_heuristic_and_cp_sat_plans_are_valid_too(solver: str) -> None:
    data = {
        "boundary": BOX,
        "obstacles": [SHAPES["comb"], [(x + 6, y + 6) for x, y in SHAPES["cup"]]],
        "robot_radius": 0.1,
        "start": (0.5, 5.0),
        "end": (0.5, 5.0),
        "tasks": [(3.5, 2.0), (7.5, 8.0), (12, 12), (6, 0), (3.5, 2.0), (0.5, 5.0), (11, 3)],
    }
    data = json.loads(json.dumps(data))
    instance = instance_from_mapping(data)
    plan = solve(instance, solver=solver, time_limit=2)
    assert_valid_plan(data, plan_to_dict(plan))
    reference = solve(instance, solver="held-karp")
    assert plan.length >= reference.length - 1e-9 * reference.length
    assert np.isclose(plan.length, reference.length, rtol=1e-6)


def test_every_task_of_a_large_regular_grid_is_reachable() -> None:
    """400 identical non-convex obstacles in a grid with corridors between them: every task is
    reachable. A working copy of the visibility graph once cut task 19 of exactly this map off
    (blocks of candidate segments), so it stays as a regression case."""
    from mdpp_opt.geometry.distances import distance_matrix
    from tests.big_maps import grid_instance

    instance = instance_from_mapping(grid_instance(50, 20, seed=0))
    matrix = distance_matrix(instance)
    f = np.asarray(matrix.distances)
    assert np.all(np.isfinite(f))
    assert np.allclose(f, f.T)
    straight = np.hypot(*(matrix.terminals[:, None, :] - matrix.terminals[None, :, :]).T)
    assert np.all(f >= straight.T - 1e-9)
