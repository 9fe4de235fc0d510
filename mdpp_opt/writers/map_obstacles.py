"""The obstacles extracted from an occupancy grid (``mdpp map``), as GeoJSON or JSON.

The obstacles are everything inside the image that the robot may not enter: the image
rectangle minus the conservative free region of :mod:`mdpp_opt.geometry.grid` (with a robot
radius, its configuration-space obstacles). A wall ring around a room is one polygon with the
room as a hole, so obstacles are written as polygons with holes (GeoJSON ``Polygon``
coordinates: exterior first, then holes).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from mdpp_opt.geometry.grid import GridFreeSpace
from mdpp_opt.occupancy import OccupancyGrid


def map_obstacles(grid: OccupancyGrid, free: GridFreeSpace) -> list[shapely.Polygon]:
    """Obstacle polygons: the image rectangle minus the free region, largest first."""
    image = shapely.Polygon(grid.corners())
    blocked = shapely.difference(image, free.region)
    parts = [
        shapely.geometry.polygon.orient(g, sign=1.0)
        for g in getattr(blocked, "geoms", [blocked])
        if isinstance(g, shapely.Polygon) and not g.is_empty
    ]
    return sorted(parts, key=lambda p: -p.area)


def _rings(polygon: shapely.Polygon) -> list[list[list[float]]]:
    return [_ring(polygon.exterior), *(_ring(h) for h in polygon.interiors)]


def _ring(ring: BaseGeometry) -> list[list[float]]:
    return np.asarray(ring.coords, dtype=float).tolist()


def _header(grid: OccupancyGrid, free: GridFreeSpace, robot_radius: float) -> dict[str, Any]:
    return {
        "map": grid.name,
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "size": {"rows": grid.shape[0], "cols": grid.shape[1]},
        "robot_radius": robot_radius,
        "statistics": free.stats.as_dict(),
    }


def map_to_geojson(grid: OccupancyGrid, free: GridFreeSpace, robot_radius: float) -> str:
    """A FeatureCollection: the image rectangle (role ``boundary``), then each obstacle
    (role ``obstacle``); the map's placement and the extraction's statistics as properties."""
    features = [
        {
            "type": "Feature",
            "properties": {"role": "boundary"},
            "geometry": {"type": "Polygon", "coordinates": [_ring_of(grid.corners())]},
        }
    ]
    features.extend(
        {
            "type": "Feature",
            "properties": {"role": "obstacle", "index": i},
            "geometry": {"type": "Polygon", "coordinates": _rings(polygon)},
        }
        for i, polygon in enumerate(map_obstacles(grid, free))
    )
    collection = {
        "type": "FeatureCollection",
        "properties": _header(grid, free, robot_radius),
        "features": features,
    }
    return json.dumps(collection, separators=(",", ":")) + "\n"


def map_to_json(grid: OccupancyGrid, free: GridFreeSpace, robot_radius: float) -> str:
    """``{"map", "resolution", "origin", "size", "robot_radius", "statistics", "boundary",
    "obstacles": [{"exterior": ring, "holes": [ring, ...]}, ...]}``."""
    data = _header(grid, free, robot_radius)
    data["boundary"] = _ring_of(grid.corners())
    data["obstacles"] = [
        {"exterior": _ring(p.exterior), "holes": [_ring(h) for h in p.interiors]}
        for p in map_obstacles(grid, free)
    ]
    return json.dumps(data, separators=(",", ":")) + "\n"


def _ring_of(corners: np.ndarray) -> list[list[float]]:
    return [*corners.tolist(), corners[0].tolist()]
