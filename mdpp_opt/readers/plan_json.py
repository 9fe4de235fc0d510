"""Plan JSON (written by ``mdpp solve -o plan.json``) back to a :class:`~mdpp_opt.plan.Plan`.

Used by ``mdpp plot --plan``: the plan is checked against the instance it is drawn on, so a plan
of another map, a hand-edited order or a truncated file is refused with one line.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Point, format_point
from mdpp_opt.plan import FleetPlan, Leg, Plan, RoutePlan, Stop
from mdpp_opt.readers.fields import parse_number, parse_point
from mdpp_opt.readers.json_instance import decode_json


def load_plan(path: str | os.PathLike[str], instance: Instance) -> Plan | FleetPlan:
    """Read a plan file (plan JSON, or a plan GeoJSON) and check it fits ``instance``.

    A plan GeoJSON (``mdpp solve -o plan.geojson``) gives the path and its properties but no
    legs, so figures drawn from it have no direction arrows.

    Raises
    ------
    InstanceError
        With element ``"plan"``, for an unreadable or malformed file, or a plan of another
        instance (name, task count, start or end differ).
    """
    # The instance reader's file handling: regular files only, bounded, UTF-8.
    from mdpp_opt.readers.base import _read_text

    file = Path(path)
    try:
        data = decode_json(_read_text(file))
        if file.suffix.lower() == ".geojson":
            data = _from_plan_geojson(data, instance.fleet)
        if instance.fleet:
            return fleet_plan_from_mapping(data, instance)
        if isinstance(data, Mapping) and "routes" in data:
            raise InstanceError("is a fleet plan, but the instance has no robots", "plan")
        return plan_from_mapping(data, instance)
    except InstanceError as exc:
        message = str(exc)
        where = "" if message.startswith(str(file)) else f"{file}: "
        raise InstanceError(f"plan {where}{message}", "plan") from None


def _from_plan_geojson(data: Any, fleet: bool = False) -> Any:
    """The plan-JSON fields carried by a plan GeoJSON's ``path`` LineString (a fleet plan:
    its collection's properties and one ``path`` per robot, as ``routes``)."""
    features = data.get("features") if isinstance(data, Mapping) else None
    if not isinstance(features, list):
        raise InstanceError("a plan GeoJSON must be a FeatureCollection", "plan")
    if fleet:
        routes = []
        for feature in features:
            properties = feature.get("properties") if isinstance(feature, Mapping) else None
            if isinstance(properties, Mapping) and properties.get("role") == "path":
                geometry = feature.get("geometry") or {}
                path = geometry.get("coordinates") if isinstance(geometry, Mapping) else None
                if isinstance(path, list) and len(path) == 2 and path[0] == path[1]:
                    path = path[:1]
                routes.append({**properties, "path": path})
        head = data.get("properties")
        if not routes or not isinstance(head, Mapping):
            raise InstanceError("no robot paths (is this a fleet plan GeoJSON?)", "plan")
        return {**head, "routes": routes}
    for feature in features:
        if not isinstance(feature, Mapping):
            continue
        properties = feature.get("properties") or {}
        geometry = feature.get("geometry") or {}
        if isinstance(properties, Mapping) and properties.get("role") == "path":
            if not isinstance(geometry, Mapping) or geometry.get("type") != "LineString":
                raise InstanceError("the 'path' feature must be a LineString", "plan")
            path = geometry.get("coordinates")
            if isinstance(path, list) and len(path) == 2 and path[0] == path[1]:
                path = path[:1]  # written twice only because a LineString needs two positions
            return {**properties, "path": path}
    raise InstanceError("no feature with role 'path' (is this a plan GeoJSON?)", "plan")


def plan_from_mapping(data: Any, instance: Instance) -> Plan:
    """A checked :class:`Plan` from decoded plan JSON (see :func:`load_plan`)."""
    if not isinstance(data, Mapping):
        raise InstanceError("a plan must be a JSON object", "plan")
    for key in ("instance", "solver", "status", "length", "order", "path"):
        if key not in data:
            raise InstanceError(f"no {key!r} field (is this a plan JSON?)", "plan")
    name = data["instance"]
    if name != instance.name:
        raise InstanceError(f"plan is for instance {name!r}, not {instance.name!r}", "plan")
    for key in ("solver", "status"):
        if not isinstance(data[key], str):
            raise InstanceError(f"{key!r} must be a string", "plan")
    length = parse_number(data["length"], "length")
    bound_raw = data.get("lower_bound")
    lower_bound = None if bound_raw is None else parse_number(bound_raw, "lower_bound")
    order = _order(data["order"], len(instance.tasks))
    path = _points(data["path"], "path")
    if not path:
        raise InstanceError("'path' is empty", "plan")
    end = _open_end(instance.end_any, instance, order, instance.start) or instance.end
    for label, expected, got in (
        ("start", instance.start, path[0]),
        ("end", end, path[-1]),
    ):
        if not _close(expected, got):
            raise InstanceError(
                f"path {'begins' if label == 'start' else 'ends'} at {format_point(got)}, "
                f"but the instance's {label} is {format_point(expected)}",
                "plan",
            )
    legs_raw = data.get("legs", [])
    if not isinstance(legs_raw, list):
        raise InstanceError("'legs' must be a list", "plan")
    legs = tuple(_leg(leg, i) for i, leg in enumerate(legs_raw))
    timings_raw = data.get("timings") or {}
    if not isinstance(timings_raw, Mapping):
        raise InstanceError("'timings' must be an object", "plan")
    timings = {str(k): parse_number(v, f"timings {k}") for k, v in timings_raw.items()}
    return Plan(
        instance=name,
        solver=data["solver"],
        status=data["status"],
        length=length,
        lower_bound=lower_bound,
        order=order,
        path=path,
        legs=legs,
        timings=timings,
        end_any=instance.end_any,
    )


def _open_end(
    end_any: bool, instance: Instance, order: Sequence[int], start: Point
) -> Point | None:
    """Where a route with ``"end": "any"`` ends: its last task (its start without tasks);
    ``None`` for a route with a fixed end."""
    if not end_any:
        return None
    if not order or not 0 <= order[-1] < len(instance.tasks):
        return start
    return instance.tasks[order[-1]].xy


def fleet_plan_from_mapping(data: Any, instance: Instance) -> FleetPlan:
    """A checked :class:`FleetPlan` from decoded fleet plan JSON: the instance's robots in
    order, every task in exactly one route, each path from its robot's start to its end."""
    if not isinstance(data, Mapping):
        raise InstanceError("a plan must be a JSON object", "plan")
    if "routes" not in data and "order" in data:
        raise InstanceError("is a single-robot plan, but the instance has robots", "plan")
    for key in ("instance", "solver", "status", "makespan", "length", "routes"):
        if key not in data:
            raise InstanceError(f"no {key!r} field (is this a fleet plan JSON?)", "plan")
    name = data["instance"]
    if name != instance.name:
        raise InstanceError(f"plan is for instance {name!r}, not {instance.name!r}", "plan")
    for key in ("solver", "status"):
        if not isinstance(data[key], str):
            raise InstanceError(f"{key!r} must be a string", "plan")
    raw_routes = data["routes"]
    if not isinstance(raw_routes, list) or len(raw_routes) != len(instance.robots):
        raise InstanceError(
            f"'routes' must hold one route per robot ({len(instance.robots)})", "plan"
        )
    routes = []
    for robot, raw in zip(instance.robots, raw_routes, strict=True):
        where = f"route of {robot.name}"
        if not isinstance(raw, Mapping) or raw.get("robot") != robot.id:
            raise InstanceError(f"{where}: routes must be in the instance's robot order", "plan")
        order_raw = raw.get("order")
        if not isinstance(order_raw, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in order_raw
        ):
            raise InstanceError(f"{where}: 'order' must be a list of task indices", "plan")
        path = _points(raw.get("path"), f"{where} path")
        if not path:
            raise InstanceError(f"{where}: 'path' is empty", "plan")
        end = _open_end(robot.end_any, instance, order_raw, robot.start) or robot.end
        for label, expected, got in (("start", robot.start, path[0]), ("end", end, path[-1])):
            if not _close(expected, got):
                raise InstanceError(
                    f"{where}: path {'begins' if label == 'start' else 'ends'} at "
                    f"{format_point(got)}, but its {label} is {format_point(expected)}",
                    "plan",
                )
        legs_raw = raw.get("legs", [])
        if not isinstance(legs_raw, list):
            raise InstanceError(f"{where}: 'legs' must be a list", "plan")
        legs = tuple(_leg(leg, i) for i, leg in enumerate(legs_raw))
        length = parse_number(raw.get("length"), f"{where} length")
        routes.append(
            RoutePlan(robot.id, tuple(order_raw), length, path, legs, end_any=robot.end_any)
        )
    done = sorted(task for route in routes for task in route.order)
    if done != list(range(len(instance.tasks))):
        raise InstanceError(
            f"the routes must visit each of the instance's {len(instance.tasks)} tasks once",
            "plan",
        )
    bound_raw = data.get("lower_bound")
    objective = data.get("objective", instance.objective)
    if objective not in ("makespan", "total"):
        raise InstanceError(f"'objective' must be makespan or total, got {objective!r}", "plan")
    timings_raw = data.get("timings") or {}
    if not isinstance(timings_raw, Mapping):
        raise InstanceError("'timings' must be an object", "plan")
    return FleetPlan(
        instance=name,
        solver=data["solver"],
        status=data["status"],
        objective=objective,
        makespan=parse_number(data["makespan"], "makespan"),
        length=parse_number(data["length"], "length"),
        lower_bound=None if bound_raw is None else parse_number(bound_raw, "lower_bound"),
        routes=tuple(routes),
        timings={str(k): parse_number(v, f"timings {k}") for k, v in timings_raw.items()},
    )


def _order(raw: Any, tasks: int) -> tuple[int, ...]:
    if not isinstance(raw, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) for i in raw
    ):
        raise InstanceError("'order' must be a list of task indices", "plan")
    if sorted(raw) != list(range(tasks)):
        raise InstanceError(
            f"'order' must visit each of the instance's {tasks} tasks once "
            f"(0 to {tasks - 1}), got {len(raw)} entries",
            "plan",
        )
    return tuple(raw)


def _points(raw: Any, element: str) -> tuple[Point, ...]:
    if not isinstance(raw, list) or raw is None:
        raise InstanceError(f"{element!r} must be a list of [x, y] points", "plan")
    return tuple(parse_point(p, f"{element} point {i}") for i, p in enumerate(raw))


def _leg(raw: Any, index: int) -> Leg:
    where = f"leg {index}"
    if not isinstance(raw, Mapping) or not {"from", "to", "length", "path"} <= set(raw):
        raise InstanceError(f"{where} needs 'from', 'to', 'length' and 'path'", "plan")
    return Leg(
        _stop(raw["from"], where),
        _stop(raw["to"], where),
        parse_number(raw["length"], f"{where} length"),
        _points(raw["path"], f"{where} path"),
        _ids(raw.get("nodes"), f"{where} nodes"),
        _ids(raw.get("edges"), f"{where} edges"),
    )


def _ids(raw: Any, where: str) -> tuple[int, ...] | None:
    """A route-graph leg's node or edge ids (absent on other plans)."""
    if raw is None:
        return None
    if not isinstance(raw, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) for i in raw
    ):
        raise InstanceError(f"{where} must be a list of whole numbers", "plan")
    return tuple(raw)


def _stop(raw: Any, where: str) -> Stop:
    if raw in ("start", "end") or (isinstance(raw, int) and not isinstance(raw, bool)):
        return raw
    raise InstanceError(f"{where}: a stop is 'start', 'end' or a task index, got {raw!r}", "plan")


def _close(a: Point, b: Point) -> bool:
    # Plans are written with full float precision; allow only rounding by a hand editor.
    return math.dist(a, b) <= 1e-6 * max(1.0, abs(a[0]), abs(a[1]))
