"""A ROS 2 bag of the plan (``solve -o route.mcap``): MCAP, CDR, what Foxglove and RViz show.

Topics (every message in frame ``map``, stamped with one time, logged at that time):

``/plan``
    ``nav_msgs/msg/Path``: a pose per vertex of the whole path, facing along the segment that
    starts there (the last vertex: the segment that ends there; a vertex where the path stands
    still: the next segment that moves, else the last one).
``/waypoints``
    ``geometry_msgs/msg/PoseArray``: the tasks in visiting order, with the orientation the Nav2
    waypoint file gives them (:mod:`mdpp_opt.writers.nav2`: the waypoint's own when the task
    list came from the RViz panel, else the heading the route leaves it with).
``/map``
    ``nav_msgs/msg/OccupancyGrid`` for map instances, as map_server publishes it: row 0 of
    ``data`` is the image's bottom row, cells 0 (free), 100 (occupied), -1 (unknown), origin at
    the lower-left corner with the yaw the plan was made in: 0 when the map's yaw is ignored as
    Nav2's costmap and AMCL ignore it (the default), the YAML's with ``"map_yaw": "rotate"``, so
    the map lies under the path in RViz as the robot drives it.

A fleet gets ``/<robot>/plan`` and ``/<robot>/waypoints`` per robot (:func:`robot_namespaces`)
and one ``/map``. The file is made by ``mcap`` and ``mcap-ros2-support``; ``ros2 bag play
route.mcap`` (Jazzy on; Humble with ``-s mcap``) and Foxglove read it.
"""

from __future__ import annotations

import array
import io
import math
import re
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mdpp_opt.writers import ros2_messages as messages

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.occupancy import OccupancyGrid
    from mdpp_opt.plan import FleetPlan, Plan
    from mdpp_opt.writers.nav2 import Waypoint

FRAME = "map"


def plan_to_mcap(plan: Plan | FleetPlan, instance: Instance, stamp_ns: int | None = None) -> bytes:
    """The plan as an MCAP ROS 2 bag.

    Parameters
    ----------
    plan
        A plan of ``instance`` with its legs (as :func:`mdpp_opt.solve` returns).
    instance
        The instance planned (its map, tasks and robots).
    stamp_ns
        The time every header carries and every message is logged at, in nanoseconds since the
        epoch (default: now).

    Returns
    -------
    bytes
        The whole file.
    """
    from mcap_ros2.writer import Writer

    from mdpp_opt.plan import FleetPlan
    from mdpp_opt.writers.nav2 import plan_waypoints, route_waypoints_of

    stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
    header = _header(stamp)
    buffer = io.BytesIO()
    writer = Writer(buffer)
    schemas = {
        kind: writer.register_msgdef(kind, messages.schema_text(kind))
        for kind in (messages.PATH, messages.POSE_ARRAY, messages.OCCUPANCY_GRID)
    }
    if instance.grid is not None:
        writer.write_message(
            "/map",
            schemas[messages.OCCUPANCY_GRID],
            occupancy_grid_message(instance.grid, stamp),
            log_time=stamp,
        )
    if isinstance(plan, FleetPlan):
        names = robot_namespaces([route.robot for route in plan.routes])
        for name, (route, waypoints) in zip(names, route_waypoints_of(plan, instance), strict=True):
            tasks_only = waypoints[: len(route.order)]  # the end is no task
            _write_route(writer, schemas, f"/{name}", header, route.path, tasks_only, stamp)
    else:
        waypoints = plan_waypoints(plan, instance)[: len(plan.order)]
        _write_route(writer, schemas, "", header, plan.path, waypoints, stamp)
    writer.finish()
    return buffer.getvalue()


def _write_route(
    writer: Any,
    schemas: dict[str, Any],
    prefix: str,
    header: dict[str, Any],
    path: Sequence[tuple[float, float]],
    waypoints: Sequence[Waypoint],
    stamp: int,
) -> None:
    writer.write_message(
        f"{prefix}/plan", schemas[messages.PATH], path_message(path, header), log_time=stamp
    )
    poses = [_pose(w.x, w.y, w.quaternion) for w in waypoints]
    writer.write_message(
        f"{prefix}/waypoints",
        schemas[messages.POSE_ARRAY],
        {"header": header, "poses": poses},
        log_time=stamp,
    )


def path_message(path: Sequence[tuple[float, float]], header: dict[str, Any]) -> dict[str, Any]:
    """``nav_msgs/msg/Path`` of ``path``: one stamped pose per vertex (:func:`path_headings`)."""
    points = np.asarray(path, dtype=float).reshape(-1, 2)
    yaw = path_headings(points)
    half = 0.5 * yaw
    w, z = np.cos(half) + 0.0, np.sin(half) + 0.0
    poses = [
        {"header": header, "pose": _pose(x, y, (qw, 0.0, 0.0, qz))}
        for x, y, qw, qz in zip(
            points[:, 0].tolist(), points[:, 1].tolist(), w.tolist(), z.tolist(), strict=True
        )
    ]
    return {"header": header, "poses": poses}


def path_headings(points: np.ndarray) -> np.ndarray:
    """Yaw at each vertex of a polyline: the segment that starts there, the last vertex the one
    that ends there; where the path stands still, the next segment that moves (else the last
    one that did); 0 for a path that never moves."""
    n = len(points)
    if n < 2:
        return np.zeros(n)
    step = np.diff(points, axis=0)
    moves = np.any(step != 0.0, axis=1)
    if not moves.any():
        return np.zeros(n)
    yaw = np.arctan2(step[:, 1], step[:, 0])
    index = np.where(moves, np.arange(n - 1), n - 1)
    # Each segment takes the heading of the next moving segment at or after it ...
    after = np.minimum.accumulate(index[::-1])[::-1]
    last_moving = int(np.flatnonzero(moves)[-1])
    # ... and segments after the last move keep the last heading.
    after = np.where(after == n - 1, last_moving, after)
    headings = yaw[after]
    return np.append(headings, yaw[last_moving])


def occupancy_grid_message(grid: OccupancyGrid, stamp: int) -> dict[str, Any]:
    """``nav_msgs/msg/OccupancyGrid`` of ``grid`` as map_server publishes it."""
    from mdpp_opt.occupancy import FREE, OCCUPIED

    rows, cols = grid.shape
    values = np.full(grid.state.shape, -1, dtype=np.int8)
    values[grid.state == FREE] = 0
    values[grid.state == OCCUPIED] = 100
    x, y, yaw = grid.origin
    header = _header(stamp)
    return {
        "header": header,
        "info": {
            "map_load_time": header["stamp"],
            "resolution": float(grid.resolution),
            "width": cols,
            "height": rows,
            "origin": _pose(x, y, _yaw_quaternion(yaw)),
        },
        # map_server fills data from the image's bottom row up (ROS grids grow along +y).
        "data": array.array("b", values[::-1].tobytes()),
    }


def robot_namespaces(robots: Sequence[str]) -> list[str]:
    """A ROS 2 name token per robot id, for ``/<token>/plan``: letters, digits and ``_``, not
    starting with a digit, no ``__``; ids that come out equal get ``_<position>`` until unique
    (``a b`` and ``a/b`` -> ``a_b``, ``a_b_1``)."""
    names: list[str] = []
    taken: set[str] = set()
    for position, robot in enumerate(robots):
        token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", robot)).strip("_") or "robot"
        if token[0].isdigit():
            token = f"robot_{token}"
        name = token
        while name in taken:
            name = f"{token}_{position}"
            token = name
        taken.add(name)
        names.append(name)
    return names


def _header(stamp: int) -> dict[str, Any]:
    return {
        "stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
        "frame_id": FRAME,
    }


def _pose(x: float, y: float, quaternion: tuple[float, float, float, float]) -> dict[str, Any]:
    w, qx, qy, qz = quaternion
    return {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": float(qx), "y": float(qy), "z": float(qz), "w": float(w)},
    }


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(0.5 * yaw) + 0.0, 0.0, 0.0, math.sin(0.5 * yaw) + 0.0)
