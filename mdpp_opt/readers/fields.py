"""Checked conversion of raw decoded values (JSON, GeoJSON) into points, polygons and maps."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import shapely
from shapely.validation import explain_validity

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Point, Ring

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid

MAX_MAGNITUDE = 1e12
"""Largest coordinate (or radius) accepted. Squared distances of larger values lose all
precision the geometric tolerances rely on (and overflow near 1e154), so they are refused
rather than planned wrongly; 1e12 still holds any map in metres, even in geographic
projections."""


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
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


UNKNOWN_CHOICES = {"blocked": False, "free": True}
"""``unknown`` values of an instance: whether the map's unknown cells count as free."""


def parse_map(value: Any, base: Path | None) -> OccupancyGrid:
    """The occupancy grid an instance's ``map`` names, read relative to ``base``.

    Parameters
    ----------
    value
        The ``map`` value: a path to a map_server YAML file.
    base
        The instance file's folder (``None``: the current directory); absolute paths stay.
    """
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
    return read_map(path, shown=value)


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
