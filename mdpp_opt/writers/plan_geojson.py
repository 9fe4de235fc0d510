"""GeoJSON output (RFC 7946): plans and instances as FeatureCollections for QGIS or geojson.io.

Every feature carries a ``role`` property, the same roles the GeoJSON instance reader knows
(``boundary``, ``obstacle``, ``start``, ``end``, ``task``); a plan adds one ``path`` LineString.
Polygon rings are closed and counter-clockwise, as RFC 7946 asks. Coordinates are the map's plane
coordinates, written as they are: GeoJSON viewers show them as longitude/latitude.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import shapely

from mdpp_opt.instance import Instance, Point, Ring
from mdpp_opt.plan import FleetPlan, Plan


def instance_to_geojson(instance: Instance, base: Path | None = None) -> str:
    """The instance as a GeoJSON FeatureCollection that the GeoJSON reader reads back equal
    (a map is named relative to ``base``, the folder the file goes to)."""
    features = map_features(instance) + terminal_features(instance)
    return _dump(_collection(instance, features, base))


def plan_to_geojson(plan: Plan | FleetPlan, instance: Instance, base: Path | None = None) -> str:
    """The plan as a GeoJSON FeatureCollection (a map instance's map named relative to
    ``base``, the folder the file goes to, so the plan reads back as its instance).

    Features: the boundary and obstacles (so the file shows the whole map), the path as a
    LineString with ``length``, ``solver``, ``status``, ``lower_bound`` and ``order``, and the
    terminals as Points with their ``role`` and visit ``rank`` (start 0, the first task visited
    1, ..., end ``t + 1``). A fleet plan: :func:`fleet_plan_to_geojson`.
    """
    if isinstance(plan, FleetPlan):
        return fleet_plan_to_geojson(plan, instance, base)
    path = _feature(
        _line(plan.path),
        {
            "role": "path",
            "instance": plan.instance,
            "solver": plan.solver,
            "status": plan.status,
            "length": plan.length,
            "lower_bound": plan.lower_bound,
            "order": list(plan.order),
        },
    )
    features = [*map_features(instance), path, *terminal_features(instance, plan.order)]
    return _dump(_collection(instance, features, base))


def fleet_plan_to_geojson(plan: FleetPlan, instance: Instance, base: Path | None = None) -> str:
    """A fleet plan as a FeatureCollection: the map, one ``path`` LineString per robot (with
    its ``robot`` id, ``length`` and ``order``), and the terminals: each robot's ``start`` and
    (for an open route) ``end`` with its ``robot``, every task with the ``robot`` that does it
    and its ``rank`` in that robot's route (1 for its first task).

    The collection's properties carry the fleet's figures: ``objective``, ``makespan``,
    ``length`` (the total), ``lower_bound``, ``solver`` and ``status``.
    """
    paths = [
        _feature(
            _line(route.path),
            {
                "role": "path",
                "robot": route.robot,
                "length": route.length,
                "order": list(route.order),
            },
        )
        for route in plan.routes
    ]
    doer: dict[int, tuple[str, int]] = {}
    for route in plan.routes:
        for rank, task in enumerate(route.order, start=1):
            doer[task] = (route.robot, rank)
    features: list[dict[str, Any]] = [*map_features(instance), *paths]
    for feature in terminal_features(instance):
        properties = feature["properties"]
        if properties["role"] == "task" and properties["index"] in doer:
            properties["robot"], properties["rank"] = doer[properties["index"]]
        features.append(feature)
    collection = _collection(instance, features, base)
    collection["properties"].update(
        instance=plan.instance,
        solver=plan.solver,
        status=plan.status,
        makespan=plan.makespan,
        length=plan.length,
        lower_bound=plan.lower_bound,
    )
    return _dump(collection)


def _line(path: tuple[Point, ...]) -> dict[str, Any]:
    coordinates = [list(p) for p in path]
    if len(coordinates) == 1:
        # A LineString needs two positions; a route that never moves is a zero-length one.
        coordinates = coordinates * 2
    return {"type": "LineString", "coordinates": coordinates}


def _point(xy: Point, properties: dict[str, Any]) -> dict[str, Any]:
    return _feature({"type": "Point", "coordinates": list(xy)}, properties)


def map_features(instance: Instance) -> list[dict[str, Any]]:
    """Boundary and obstacle polygons, obstacles numbered as in the instance."""
    features = []
    if instance.boundary is not None:
        features.append(_feature(_polygon(instance.boundary), {"role": "boundary"}))
    features.extend(
        _feature(_polygon(ring), {"role": "obstacle", "index": i})
        for i, ring in enumerate(instance.obstacles)
    )
    return features


def terminal_features(
    instance: Instance, order: tuple[int, ...] | None = None
) -> list[dict[str, Any]]:
    """Start, tasks in file order, end; with ``order``, each carries its visit ``rank``.

    A fleet's terminals are each robot's ``start`` (with its ``robot`` id and ``max_length``,
    and ``"end": "any"`` when it says so) and, for a route with a fixed end elsewhere, its
    ``end``, then the tasks. A route of ``"end": "any"`` has no end Point.
    """
    if instance.fleet:
        features = []
        for robot in instance.robots:
            limit = {} if robot.max_length is None else {"max_length": robot.max_length}
            if robot.end_any:
                limit["end"] = "any"  # no end Point: the route ends at its last task
            features.append(_point(robot.start, {"role": "start", "robot": robot.id, **limit}))
            if not robot.closed and not robot.end_any:
                features.append(_point(robot.end, {"role": "end", "robot": robot.id}))
        for i, task in enumerate(instance.tasks):
            properties = {"role": "task", "index": i}
            if task.id is not None:
                properties["id"] = task.id
            features.append(_point(task.xy, properties))
        return features
    ranks = {task: rank for rank, task in enumerate(order or (), start=1)}
    last = len(instance.tasks) + 1

    def point(xy: Point, properties: dict[str, Any]) -> dict[str, Any]:
        return _feature({"type": "Point", "coordinates": list(xy)}, properties)

    features = [
        point(instance.start, {"role": "start", **({"rank": 0} if order is not None else {})})
    ]
    for i, task in enumerate(instance.tasks):
        properties: dict[str, Any] = {"role": "task", "index": i}
        if task.id is not None:
            properties["id"] = task.id
        if i in ranks:
            properties["rank"] = ranks[i]
        features.append(point(task.xy, properties))
    if not instance.closed and not instance.end_any:
        features.append(
            point(instance.end, {"role": "end", **({"rank": last} if order is not None else {})})
        )
    return features


def _collection(
    instance: Instance, features: list[dict[str, Any]], base: Path | None = None
) -> dict[str, Any]:
    properties: dict[str, Any] = {"name": instance.name}
    if instance.fleet:
        properties["objective"] = instance.objective
    if instance.robot_radius:
        properties["robot_radius"] = instance.robot_radius
    if instance.end_any:
        properties["end"] = "any"
    if instance.precedence:
        properties["precedence"] = [list(pair) for pair in instance.precedence]
    if instance.grid is not None:
        from mdpp_opt.writers.instance_json import map_path

        properties["map"] = map_path(instance.grid.source, base)
        if instance.unknown_free:
            properties["unknown"] = "free"
        if instance.grid.origin[2] != 0:  # the reader zeroes an ignored yaw
            properties["map_yaw"] = "rotate"
    # "properties" on the collection is a foreign member (RFC 7946 section 6.1): viewers ignore
    # it, the reader takes the instance name and robot radius from it.
    return {"type": "FeatureCollection", "properties": properties, "features": features}


def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _polygon(ring: Ring) -> dict[str, Any]:
    points = list(ring)
    if not shapely.LinearRing(points).is_ccw:
        # Right-hand rule (RFC 7946 section 3.1.6); keep the first vertex where it was.
        points = [points[0], *points[:0:-1]]
    closed = [list(p) for p in points] + [list(points[0])]
    return {"type": "Polygon", "coordinates": [closed]}


def _dump(data: dict[str, Any]) -> str:
    """One feature per line: compact, yet readable and diffable."""
    head = {key: value for key, value in data.items() if key != "features"}
    lines = [json.dumps(head)[:-1] + ', "features": [']
    features = data["features"]
    lines.extend(
        json.dumps(f) + ("," if i < len(features) - 1 else "") for i, f in enumerate(features)
    )
    lines.append("]}")
    return "\n".join(lines) + "\n"
