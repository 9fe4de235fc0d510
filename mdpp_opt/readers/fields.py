"""Checked conversion of raw decoded values (JSON, GeoJSON) into points, polygons and maps."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import shapely
from shapely.validation import explain_validity

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import MAX_ROBOTS, OBJECTIVES, Point, Ring, Robot
from mdpp_opt.readers.base import BOUNDED_REPR, MAX_MAGNITUDE

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid


def parse_number(value: Any, element: str) -> float:
    """A finite real number, or an :class:`InstanceError` naming ``element``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InstanceError(f"{element} must be a number, got {_short(value)}", element)
    number = float(value)
    if not math.isfinite(number):
        raise InstanceError(f"{element} must be finite, got {value}", element)
    if abs(number) > MAX_MAGNITUDE:
        raise InstanceError(
            f"{element} is too large, got {number:g} (at most {MAX_MAGNITUDE:g} in magnitude)",
            element,
        )
    return number


def parse_point(value: Any, element: str) -> Point:
    """An ``[x, y]`` pair of finite numbers."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise InstanceError(f"{element} must be a point [x, y], got {_short(value)}", element)
    return (parse_number(value[0], f"{element} x"), parse_number(value[1], f"{element} y"))


def parse_ring(value: Any, element: str) -> Ring:
    """A simple polygon: at least 3 distinct vertices, not self-intersecting, non-zero area.

    The closing vertex is optional; consecutive duplicate vertices are dropped.
    """
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise InstanceError(f"{element} must be a list of [x, y] vertices", element)
    points = [parse_point(p, f"{element} vertex {i}") for i, p in enumerate(value)]
    ring: list[Point] = []
    for point in points:
        if not ring or ring[-1] != point:
            ring.append(point)
    if len(ring) > 1 and ring[0] == ring[-1]:
        ring.pop()
    if len(set(ring)) < 3:
        raise InstanceError(f"{element} has fewer than 3 distinct vertices", element)
    polygon = shapely.Polygon(ring)
    if not shapely.MultiPoint(ring).convex_hull.area > 0:
        # Checked before validity: shapely would call a flat ring self-intersecting.
        raise InstanceError(f"{element} has zero area (its vertices are collinear)", element)
    if not polygon.is_valid:
        reason = explain_validity(polygon)
        raise InstanceError(f"{element} is not a simple polygon ({reason})", element)
    return tuple(ring)


JSON_TYPES = {
    "dict": "an object",
    "list": "an array",
    "tuple": "an array",
    "str": "a string",
    "int": "a number",
    "float": "a number",
    "bool": "a boolean",
    "NoneType": "null",
}


def json_type(value: Any) -> str:
    """What ``value`` is called in JSON (``an array``, ``null``...), for error messages."""
    return JSON_TYPES.get(type(value).__name__, type(value).__name__)


def _short(value: Any) -> str:
    text = BOUNDED_REPR.repr(value)  # bounded work, however large the value
    return text if len(text) <= 40 else text[:37] + "..."


UNKNOWN_CHOICES = {"blocked": False, "free": True}
"""``unknown`` values of an instance: whether the map's unknown cells count as free."""


def parse_map(value: Any, base: Path | None, map_yaw: Any = None) -> OccupancyGrid:
    """The occupancy grid an instance's ``map`` names, read relative to ``base``.

    Parameters
    ----------
    value
        The ``map`` value: a path to a map_server YAML file.
    base
        The instance file's folder (``None``: the current directory); absolute paths stay.
    map_yaw
        The instance's ``map_yaw`` (:func:`parse_map_yaw`): ``None`` or ``"ignore"`` (the
        yaw is dropped as Nav2 drops it), or ``"rotate"``.
    """
    yaw = parse_map_yaw(map_yaw, True)
    if not isinstance(value, str):
        raise InstanceError(
            f"map must be the path of a map_server YAML file, got {_short(value)}", "map"
        )
    if not value.strip():
        raise InstanceError("map must not be empty", "map")
    # Imported here: Pillow and PyYAML load only for instances that name a map.
    from mdpp_opt.readers.rosmap import read_map

    given = Path(value)
    path = given if given.is_absolute() or base is None else base / given
    return read_map(path, shown=value, yaw=yaw)


MAP_YAW_CHOICES = ("ignore", "rotate")
"""``map_yaw`` values of an instance: the origin's yaw ignored (as Nav2 does), or applied."""


def parse_map_yaw(value: Any, has_map: bool) -> str:
    """``map_yaw``: ``"ignore"`` (the default) or ``"rotate"``; only an instance with a map
    has one."""
    if value is None:
        return MAP_YAW_CHOICES[0]
    if not isinstance(value, str) or value not in MAP_YAW_CHOICES:
        raise InstanceError(f"map_yaw must be 'ignore' or 'rotate', got {_short(value)}", "map_yaw")
    if not has_map:
        raise InstanceError(
            "map_yaw says how a map's origin yaw counts, but there is no map", "map_yaw"
        )
    return value


def parse_unknown(value: Any, has_map: bool) -> bool:
    """Whether ``"unknown": "free"`` (``"blocked"``, the default, gives ``False``)."""
    if value is None:
        return False
    if not isinstance(value, str) or value not in UNKNOWN_CHOICES:
        raise InstanceError(f"unknown must be 'free' or 'blocked', got {_short(value)}", "unknown")
    if not has_map:
        raise InstanceError(
            "unknown says how a map's unknown cells count, but there is no map", "unknown"
        )
    return UNKNOWN_CHOICES[value]


ROBOT_KEYS = {"id", "start", "end", "max_length"}


def parse_robots(value: Any) -> tuple[Robot, ...]:
    """A fleet's ``robots``: a non-empty list of ``{"id", "start", "end", "max_length"}``
    objects (only ``start`` required), with distinct ids."""
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise InstanceError(f"robots must be a list of robots, got {json_type(value)}", "robots")
    if not value:
        raise InstanceError("robots is empty: a fleet needs at least one robot", "robots")
    if len(value) > MAX_ROBOTS:
        raise InstanceError(
            f"{len(value):,} robots is more than the {MAX_ROBOTS:,} mdpp-opt plans", "robots"
        )
    robots: list[Robot] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(value):
        element = f"robot {i}"
        if not isinstance(item, dict):
            raise InstanceError(f"{element} must be an object, got {json_type(item)}", element)
        unknown = sorted(set(item) - ROBOT_KEYS)
        if unknown:
            raise InstanceError(f"unknown field {unknown[0]!r} in {element}", element)
        label = item.get("id", element)
        if isinstance(label, bool) or not isinstance(label, str | int) or str(label) == "":
            raise InstanceError(f"{element} id must be a non-empty string", element)
        label = str(label)
        if label in seen:
            raise InstanceError(
                f"{element} has the id {label!r} of robot {seen[label]}: ids must differ", element
            )
        seen[label] = i
        if "start" not in item:
            raise InstanceError(f"{element} has no 'start'", element)
        start = parse_point(item["start"], f"{element} start")
        from mdpp_opt.readers.rules import is_end_any

        end_any = is_end_any(item.get("end"))
        end = (
            parse_point(item["end"], f"{element} end")
            if item.get("end") is not None and not end_any
            else start
        )
        limit = item.get("max_length")
        if limit is not None:
            limit = parse_number(limit, f"{element} max_length")
            if limit <= 0:
                raise InstanceError(
                    f"{element} max_length must be positive, got {limit:g}", element
                )
        robots.append(Robot(label, start, end, limit, end_any=end_any))
    return tuple(robots)


def parse_objective(value: Any, fleet: bool) -> str:
    """``objective``: ``makespan`` (the default) or ``total``; only a fleet has one."""
    if value is None:
        return OBJECTIVES[0]
    if not isinstance(value, str) or value not in OBJECTIVES:
        raise InstanceError(
            f"objective must be one of {', '.join(OBJECTIVES)}, got {_short(value)}", "objective"
        )
    if not fleet:
        raise InstanceError(
            "objective chooses between a fleet's routes, but there are no robots", "objective"
        )
    return value
