"""GeoJSON instance (RFC 7946 FeatureCollection) to :class:`~mdpp_opt.instance.Instance`.

The map is a FeatureCollection whose features carry a ``role`` property:

- ``Polygon`` (or ``MultiPolygon``) features with role ``obstacle`` (one obstacle per polygon, in
  feature order) or ``boundary`` (at most one);
- ``Point`` features with role ``start`` (exactly one), ``end`` (at most one; without it the
  route returns to the start) or ``task`` (in feature order, optional ``id`` property).

The collection's own ``properties`` member (a foreign member in RFC 7946 terms) may give the
instance ``name``, the ``robot_radius``, a ``map`` (a ROS map_server YAML, relative to the
GeoJSON file's folder), ``unknown`` (``free`` or ``blocked``) and ``map_yaw`` (``ignore`` or
``rotate``), as in instance JSON.
Features with role ``path`` are skipped, so a plan GeoJSON written by
``mdpp solve -o plan.geojson`` reads back as its instance (less its map: the plan writer does
not record one).

Coordinates are taken as plane coordinates (x, y), as the rest of mdpp-opt does; a third
coordinate (altitude) is ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Point, Ring, Robot, Task
from mdpp_opt.readers.fields import (
    parse_map,
    parse_map_yaw,
    parse_number,
    parse_objective,
    parse_point,
    parse_ring,
    parse_robots,
    parse_unknown,
)
from mdpp_opt.readers.json_instance import decode_json
from mdpp_opt.readers.rules import is_end_any, parse_precedence

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid

POLYGON_ROLES = ("obstacle", "boundary")
POINT_ROLES = ("start", "end", "task")
SKIPPED_ROLES = ("path",)
"""Roles the reader passes over: what ``mdpp`` itself adds to a plan GeoJSON."""


def read_geojson_instance(text: str, default_name: str, *, base: Path | None = None) -> Instance:
    """Parse GeoJSON text into a checked instance.

    Parameters
    ----------
    text
        A GeoJSON FeatureCollection.
    default_name
        The instance name when the collection's properties give none.
    base
        The GeoJSON file's folder, where a relative ``map`` path starts (``None``: the current
        directory).

    Raises
    ------
    InstanceError
        Naming the offending feature (``feature 3: unknown role 'foo'``) or the missing part
        (``GeoJSON has no start point``).
    """
    return instance_from_geojson(decode_json(text), default_name, base=base)


def instance_from_geojson(
    data: Any, default_name: str = "instance", *, base: Path | None = None
) -> Instance:
    """Build a checked instance from a decoded GeoJSON FeatureCollection (see module notes)."""
    if not isinstance(data, Mapping):
        raise InstanceError(f"GeoJSON must be an object, got {type(data).__name__}", "file")
    if data.get("type") != "FeatureCollection":
        raise InstanceError(
            f"GeoJSON must be a FeatureCollection, got type {data.get('type')!r}", "file"
        )
    features = data.get("features")
    if not isinstance(features, list):
        raise InstanceError("GeoJSON FeatureCollection has no 'features' list", "file")
    name, radius = _collection_properties(data.get("properties"), default_name)

    start: Point | None = None
    end: Point | None = None
    start_feature = end_feature = boundary_feature = -1
    boundary: Ring | None = None
    obstacles: list[Ring] = []
    tasks: list[Task] = []
    fleet_points: list[tuple[int, str, Point, Mapping[str, Any]]] = []
    for number, feature in enumerate(features):
        where = f"feature {number}"
        geometry, properties = _feature_parts(feature, where)
        role = properties.get("role")
        if role in SKIPPED_ROLES:
            continue
        if role is None:
            raise InstanceError(f"{where} has no 'role' property", where)
        kind = geometry.get("type")
        if role in POLYGON_ROLES:
            rings = _polygons(geometry, f"{where} ({role})")
            if role == "boundary":
                if boundary is not None:
                    raise InstanceError(
                        f"{where}: a second boundary (feature {boundary_feature} is the boundary)",
                        where,
                    )
                if len(rings) != 1:
                    raise InstanceError(f"{where}: the boundary must be one polygon", where)
                boundary, boundary_feature = rings[0], number
            else:
                obstacles.extend(rings)
        elif role in POINT_ROLES:
            if kind != "Point":
                raise InstanceError(f"{where}: role {role!r} needs a Point, got {kind!r}", where)
            point = _position(geometry.get("coordinates"), f"{where} ({role})")
            if "robot" in properties and role in ("start", "end"):
                fleet_points.append((number, role, point, properties))
            elif role == "start":
                if start is not None:
                    raise InstanceError(
                        f"{where}: a second start point (feature {start_feature} is the start)",
                        where,
                    )
                start, start_feature = point, number
            elif role == "end":
                if end is not None:
                    raise InstanceError(
                        f"{where}: a second end point (feature {end_feature} is the end)", where
                    )
                end, end_feature = point, number
            else:
                tasks.append(Task(point, _task_id(properties.get("id"), where)))
        else:
            known = ", ".join(POLYGON_ROLES + POINT_ROLES)
            raise InstanceError(f"{where}: unknown role {role!r} (use {known})", where)
    robots: tuple[Robot, ...] = ()
    if fleet_points:
        if start is not None or end is not None:
            first = start_feature if start is not None else end_feature
            raise InstanceError(
                f"feature {first}: a start or end without a 'robot' among robots' starts",
                f"feature {first}",
            )
        robots = _robots(fleet_points)
        start, end = robots[0].start, robots[0].end
    if start is None:
        raise InstanceError("GeoJSON has no start point (a Point with role 'start')", "start")
    raw = data.get("properties")
    objective = parse_objective(None if raw is None else raw.get("objective"), bool(robots))
    rules = raw if isinstance(raw, Mapping) else {}
    end_any = is_end_any(rules.get("end"))
    if end_any and (end is not None or robots):
        raise InstanceError(
            "GeoJSON has 'end': 'any' in its properties and an end point (or robots, whose"
            " start Points say 'end': 'any' themselves)",
            "end",
        )
    precedence = parse_precedence(rules.get("precedence"), tasks)
    grid, unknown_free = _map_properties(raw, base)
    return Instance(
        name=name,
        robots=robots,
        objective=objective,
        start=start,
        end=end if end is not None else start,
        tasks=tuple(tasks),
        obstacles=tuple(obstacles),
        boundary=boundary,
        robot_radius=radius,
        grid=grid,
        unknown_free=unknown_free,
        end_any=end_any,
        precedence=precedence,
    )


def _robots(points: list[tuple[int, str, Point, Mapping[str, Any]]]) -> tuple[Robot, ...]:
    """A fleet's robots from its start and end Points (each with a ``robot`` id; a start may
    carry ``max_length``), in the order of their start features."""
    robots: dict[str, dict[str, Any]] = {}
    ends: dict[str, tuple[int, Point]] = {}
    for number, role, point, properties in points:
        where = f"feature {number}"
        label = properties["robot"]
        if isinstance(label, bool) or not isinstance(label, str | int):
            raise InstanceError(f"{where}: 'robot' must be a robot id (a string)", where)
        label = str(label)
        if role == "start":
            if label in robots:
                raise InstanceError(f"{where}: a second start of robot {label!r}", where)
            robots[label] = {"id": label, "start": list(point)}
            if properties.get("max_length") is not None:
                robots[label]["max_length"] = properties["max_length"]
            if is_end_any(properties.get("end")):
                robots[label]["end"] = "any"
        else:
            if label in ends:
                raise InstanceError(f"{where}: a second end of robot {label!r}", where)
            ends[label] = (number, point)
    for label, (number, point) in ends.items():
        if label not in robots:
            raise InstanceError(
                f"feature {number}: the end of robot {label!r}, which has no start",
                f"feature {number}",
            )
        if robots[label].get("end") == "any":
            raise InstanceError(
                f"feature {number}: an end Point of robot {label!r}, whose start says 'end': 'any'",
                f"feature {number}",
            )
        robots[label]["end"] = list(point)
    return parse_robots(list(robots.values()))


def _map_properties(raw: Any, base: Path | None) -> tuple[OccupancyGrid | None, bool]:
    """The collection's ``map`` and ``unknown`` (``raw`` was checked to be an object or null).

    Read after the features: decoding the map image is the slow part.
    """
    if raw is None:
        return None, False
    has_map = raw.get("map") is not None
    unknown_free = parse_unknown(raw.get("unknown"), has_map)
    map_yaw = parse_map_yaw(raw.get("map_yaw"), has_map)
    return (parse_map(raw["map"], base, map_yaw) if has_map else None), unknown_free


def _collection_properties(raw: Any, default_name: str) -> tuple[str, float]:
    if raw is None:
        return default_name, 0.0
    if not isinstance(raw, Mapping):
        raise InstanceError("GeoJSON 'properties' of the collection must be an object", "file")
    name = raw.get("name", default_name)
    if not isinstance(name, str):
        raise InstanceError("GeoJSON property 'name' must be a string", "name")
    radius = parse_number(raw.get("robot_radius", 0.0), "robot_radius")
    if radius < 0:
        raise InstanceError(f"robot_radius must not be negative, got {radius:g}", "robot_radius")
    return name, radius


def _feature_parts(feature: Any, where: str) -> tuple[Mapping[str, Any], Mapping[str, Any]]:
    if not isinstance(feature, Mapping) or feature.get("type") != "Feature":
        raise InstanceError(f"{where} is not a GeoJSON Feature", where)
    geometry = feature.get("geometry")
    properties = feature.get("properties") or {}
    if not isinstance(properties, Mapping):
        raise InstanceError(f"{where}: 'properties' must be an object", where)
    if not isinstance(geometry, Mapping):
        # A feature without geometry may still be one we skip; anything else needs a shape.
        if properties.get("role") in SKIPPED_ROLES:
            return {}, properties
        raise InstanceError(f"{where} has no geometry", where)
    return geometry, properties


def _polygons(geometry: Mapping[str, Any], where: str) -> list[Ring]:
    """The outer rings of a Polygon or of each part of a MultiPolygon (holes are refused)."""
    kind = geometry.get("type")
    coordinates = geometry.get("coordinates")
    if kind == "Polygon":
        parts = [coordinates]
    elif kind == "MultiPolygon":
        if not isinstance(coordinates, list):
            raise InstanceError(f"{where}: MultiPolygon coordinates must be a list", where)
        parts = coordinates
    else:
        raise InstanceError(f"{where} needs a Polygon, got {kind!r}", where)
    rings = []
    for index, part in enumerate(parts):
        label = where if len(parts) == 1 else f"{where} part {index}"
        if not isinstance(part, list) or not part:
            raise InstanceError(f"{label}: polygon coordinates must be a list of rings", label)
        if len(part) > 1:
            # A hole would be free space inside an obstacle: model it as a separate map instead.
            raise InstanceError(f"{label}: polygons with holes are not supported", label)
        ring = part[0]
        if not isinstance(ring, Sequence) or isinstance(ring, str):
            raise InstanceError(f"{label}: a ring must be a list of positions", label)
        rings.append(parse_ring([_xy(p) for p in ring], label))
    return rings


def _position(value: Any, where: str) -> Point:
    return parse_point(_xy(value), where)


def _xy(value: Any) -> Any:
    """Drop an altitude: RFC 7946 positions may have a third element."""
    if isinstance(value, list) and len(value) == 3:
        return value[:2]
    return value


def _task_id(raw: Any, where: str) -> str | None:
    if raw is None:
        return None
    if isinstance(raw, bool) or not isinstance(raw, str | int):
        raise InstanceError(f"{where}: task id must be a string", where)
    return str(raw)
