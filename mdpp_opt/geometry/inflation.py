"""Inflation of obstacles by the robot's disk: straight walls offset exactly, corner arcs
replaced by circumscribed polylines (at most ``2 pi / ARC_SIDES`` per side).

Below both :mod:`mdpp_opt.geometry.freespace` (polygon obstacles) and
:mod:`mdpp_opt.geometry.grid` (the patches around a map's terminals), which share it.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from mdpp_opt.instance import Point

ARC_SIDES = 16
"""A full turn of the robot's disk is approximated by this many sides (22.5 degrees each)."""


def _inflate(polygon: shapely.Polygon, radius: float) -> BaseGeometry:
    return shapely.union(polygon, _thicken_ring(tuple(polygon.exterior.coords[:-1]), radius))


def _thicken_ring(ring: tuple[Point, ...], radius: float) -> BaseGeometry:
    """Union of the ring's edges swept by the robot (rectangles) and fans at its corners.

    Everything within ``radius`` of the ring is covered, and nothing farther than
    ``radius / cos(pi / ARC_SIDES)``: walls are offset exactly, and at each corner the arc of
    the robot's disk that the two rectangles leave open is replaced by a circumscribed polyline
    (sides tangent to the disk, each spanning at most ``2 pi / ARC_SIDES``).
    """
    pts = _distinct(np.asarray(ring, dtype=float))
    nxt = np.roll(pts, -1, axis=0)
    direction = nxt - pts
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    unit_normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    normal = unit_normal * radius
    rectangles = shapely.polygons(
        np.stack([pts + normal, nxt + normal, nxt - normal, pts - normal], axis=1)
    )
    pieces = np.concatenate([rectangles, _corner_fans(pts, unit_normal, radius)])
    return _covering_union(shapely.unary_union(pieces), pieces)


def _covering_union(region: BaseGeometry, pieces: np.ndarray) -> BaseGeometry:
    """``region`` (the union of convex ``pieces``), with any piece GEOS dropped unioned back.

    GEOS's cascaded union can lose a piece of many touching polygons: the fan at the sharp
    corner of a triangle vanished from the union of its three rectangles and three fans, so a
    path passed half the robot radius from that corner. A piece whose centroid (inside it, the
    pieces being convex) is not in the region is unioned in again, at most three rounds.
    """
    centroids = shapely.get_coordinates(shapely.centroid(pieces))
    for _ in range(3):
        shapely.prepare(region)
        missing = ~shapely.contains_xy(region, centroids[:, 0], centroids[:, 1])
        if not missing.any():
            break
        region = shapely.union(region, shapely.unary_union(pieces[missing]))
    return region


def _corner_fans(pts: np.ndarray, unit_normal: np.ndarray, radius: float) -> np.ndarray:
    """Polygons closing the gap the edge rectangles leave on the outer side of each corner.

    At vertex ``i`` the incoming edge's normal turns into the outgoing edge's normal by the
    ring's turn angle; the gap lies on the side the ring turns away from. Its fan is the corner,
    the two rectangle corners on that side, and between them the vertices of a polyline
    circumscribed about the disk, in as few equal steps as keep each below ``2 pi / ARC_SIDES``.
    """
    n_in = np.roll(unit_normal, 1, axis=0)
    n_out = unit_normal
    turn = np.arctan2(
        n_in[:, 0] * n_out[:, 1] - n_in[:, 1] * n_out[:, 0], np.sum(n_in * n_out, axis=1)
    )
    side = -np.sign(turn)[:, None]
    first, last = n_in * side, n_out * side
    start = np.arctan2(first[:, 1], first[:, 0])
    # The slack keeps exact multiples of the step (a right angle: 4 steps) from flipping to one
    # more step on rounding, which would make the outline depend on the map's scale.
    steps = np.maximum(1, np.ceil(np.abs(turn) / (2 * math.pi / ARC_SIDES) - 1e-7)).astype(int)
    fans = []
    # One vectorised batch per step count (at most ARC_SIDES / 2 of them).
    for m in np.unique(steps[np.abs(turn) > 1e-12]):
        at = np.flatnonzero((steps == m) & (np.abs(turn) > 1e-12))
        step = turn[at] / m
        angles = start[at, None] + step[:, None] * (np.arange(m) + 0.5)[None, :]
        reach = radius / np.cos(np.abs(step) / 2)
        mids = pts[at, None, :] + reach[:, None, None] * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1
        )
        outline = np.concatenate(
            [
                pts[at, None, :],
                (pts[at] + radius * first[at])[:, None, :],
                mids,
                (pts[at] + radius * last[at])[:, None, :],
            ],
            axis=1,
        )
        fans.append(shapely.polygons(outline))
    return np.concatenate(fans) if fans else np.empty(0, dtype=object)


def _distinct(ring: np.ndarray) -> np.ndarray:
    """``ring`` without vertices equal to their predecessor (cyclically).

    A zero-length edge has no direction: it would give nan normals when inflating and nan
    tangency tests at its corners.
    """
    keep = np.any(ring != np.roll(ring, 1, axis=0), axis=1)
    return ring[keep] if keep.any() else ring[:1]
