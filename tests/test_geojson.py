"""GeoJSON in and out: round trips, RFC 7946 shape, and one clear error per malformed feature."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import shapely

from mdpp_opt import load_instance, solve
from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Ring
from mdpp_opt.readers.geojson_instance import read_geojson_instance
from mdpp_opt.writers.plan_geojson import instance_to_geojson, plan_to_geojson

INSTANCES = Path(__file__).resolve().parents[1] / "instances"


def counter_clockwise(ring: Ring) -> Ring:
    """The ring as RFC 7946 writes it: counter-clockwise, same first vertex."""
    if shapely.LinearRing(ring).is_ccw:
        return ring
    return (ring[0], *ring[:0:-1])


def as_written(instance: Instance) -> Instance:
    from dataclasses import replace

    return replace(
        instance,
        obstacles=tuple(counter_clockwise(r) for r in instance.obstacles),
        boundary=None if instance.boundary is None else counter_clockwise(instance.boundary),
    )


@pytest.mark.parametrize("name", ["paper.json", "warehouse.json", "maze.json"])
def test_instance_json_to_geojson_and_back_is_the_same_instance(name):
    original = load_instance(INSTANCES / name)
    back = read_geojson_instance(instance_to_geojson(original), "ignored")
    assert back == as_written(original)
    assert back.name == original.name and back.robot_radius == original.robot_radius


def test_paper_round_trip_is_exact_and_matches_the_bundled_file():
    original = load_instance(INSTANCES / "paper.json")
    assert read_geojson_instance(instance_to_geojson(original), "x") == original
    assert load_instance(INSTANCES / "paper.geojson") == original


def test_clockwise_rings_are_written_counter_clockwise_and_closed():
    instance = Instance(
        name="cw",
        start=(0.0, 0.0),
        end=(5.0, 5.0),
        tasks=(),
        obstacles=(((1.0, 1.0), (1.0, 2.0), (2.0, 2.0), (2.0, 1.0)),),
    )
    (feature,) = [
        f
        for f in json.loads(instance_to_geojson(instance))["features"]
        if f["properties"]["role"] == "obstacle"
    ]
    (ring,) = feature["geometry"]["coordinates"]
    assert ring[0] == ring[-1] == [1.0, 1.0]
    assert shapely.LinearRing(ring).is_ccw
    assert shapely.Polygon(ring).equals(shapely.Polygon(instance.obstacles[0]))


def test_plan_geojson_has_the_path_and_ranked_terminals():
    instance = load_instance(INSTANCES / "paper.json")
    plan = solve(instance)
    data = json.loads(plan_to_geojson(plan, instance))
    assert data["type"] == "FeatureCollection"
    for feature in data["features"]:
        assert feature["type"] == "Feature" and isinstance(feature["properties"], dict)
    (line,) = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    assert line["geometry"]["coordinates"] == [list(p) for p in plan.path]
    assert line["properties"]["length"] == plan.length
    assert line["properties"]["solver"] == plan.solver
    assert line["properties"]["status"] == plan.status
    points = {
        (f["properties"]["role"], f["properties"].get("index")): f["properties"]
        for f in data["features"]
        if f["geometry"]["type"] == "Point"
    }
    assert points[("start", None)]["rank"] == 0 and points[("end", None)]["rank"] == 4
    for rank, task in enumerate(plan.order, start=1):
        assert points[("task", task)]["rank"] == rank
    assert points[("task", 0)]["id"] == "T1"


def test_plan_geojson_reads_back_as_its_instance():
    instance = load_instance(INSTANCES / "warehouse.json")
    plan = solve(
        instance, solver="enumerate" if len(instance.tasks) <= 8 else "routing", time_limit=1
    )
    back = read_geojson_instance(plan_to_geojson(plan, instance), "x")
    assert back == as_written(instance)
    assert back.closed


def test_positions_with_altitude_and_multipolygons_are_read():
    text = json.dumps(
        {
            "type": "FeatureCollection",
            "features": [
                feature("Point", [0, 0, 12.5], role="start"),
                feature("Point", [9, 9], role="task", id=7),
                feature(
                    "MultiPolygon",
                    [[[[1, 1], [2, 1], [2, 2], [1, 1]]], [[[4, 4], [5, 4], [5, 5], [4, 4]]]],
                    role="obstacle",
                ),
            ],
        }
    )
    instance = read_geojson_instance(text, "default-name")
    assert instance.name == "default-name" and instance.start == (0.0, 0.0)
    assert instance.closed and instance.tasks[0].id == "7"
    assert len(instance.obstacles) == 2


def feature(kind: str, coordinates: object, **properties: object) -> dict:
    return {
        "type": "Feature",
        "geometry": {"type": kind, "coordinates": coordinates},
        "properties": properties,
    }


START = feature("Point", [0, 0], role="start")
SQUARE = [[[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]]]


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([], "GeoJSON must be an object, got list"),
        ({"type": "Feature"}, "must be a FeatureCollection, got type 'Feature'"),
        ({"type": "FeatureCollection"}, "has no 'features' list"),
        ({"type": "FeatureCollection", "features": []}, "GeoJSON has no start point"),
        (
            {
                "type": "FeatureCollection",
                "features": [START, feature("Point", [1, 0], role="foo")],
            },
            "feature 1: unknown role 'foo'",
        ),
        (
            {"type": "FeatureCollection", "features": [START, feature("Point", [1, 0])]},
            "feature 1 has no 'role' property",
        ),
        (
            {"type": "FeatureCollection", "features": [START, START]},
            "feature 1: a second start point (feature 0 is the start)",
        ),
        (
            {
                "type": "FeatureCollection",
                "features": [START, feature("Polygon", SQUARE, role="task")],
            },
            "feature 1: role 'task' needs a Point, got 'Polygon'",
        ),
        (
            {
                "type": "FeatureCollection",
                "features": [START, feature("Point", [1, 1], role="obstacle")],
            },
            "feature 1 (obstacle) needs a Polygon, got 'Point'",
        ),
        (
            {
                "type": "FeatureCollection",
                "features": [
                    START,
                    feature(
                        "Polygon",
                        [*SQUARE, [[1.2, 1.2], [1.5, 1.2], [1.5, 1.5], [1.2, 1.2]]],
                        role="obstacle",
                    ),
                ],
            },
            "feature 1 (obstacle): polygons with holes are not supported",
        ),
        (
            {
                "type": "FeatureCollection",
                "features": [START, feature("Point", ["a", 1], role="task")],
            },
            "feature 1 (task) x must be a number",
        ),
        (
            {
                "type": "FeatureCollection",
                "features": [
                    START,
                    feature("Polygon", [[[0, 0], [1, 1], [0, 0]]], role="obstacle"),
                ],
            },
            "feature 1 (obstacle) has fewer than 3 distinct vertices",
        ),
        (
            {"type": "FeatureCollection", "features": [START, {"type": "Feature"}]},
            "feature 1 has no geometry",
        ),
        (
            {"type": "FeatureCollection", "properties": {"robot_radius": -1}, "features": [START]},
            "robot_radius must not be negative",
        ),
    ],
)
def test_malformed_geojson_is_refused_with_a_clear_message(document, message):
    with pytest.raises(InstanceError, match=None) as raised:
        read_geojson_instance(json.dumps(document), "x")
    assert message in str(raised.value)


def test_invalid_json_text():
    with pytest.raises(InstanceError, match="invalid JSON at line 1"):
        read_geojson_instance("{", "x")
