"""Instances on a nav2_route graph: the graph file, and terminals as nodes.

An instance with ``"graph": "graph.geojson"`` plans along the graph's directed edges instead of
through free space, so it has no ``map``, ``obstacles``, ``boundary`` or ``robot_radius`` (the
graph's edges are what the robot may drive). Every terminal (start, end, tasks, robots' starts
and ends) stands at a node: ``{"node": 17}`` names one by its id (a task may add an ``"id"``),
and a point ``[x, y]`` is moved to the nearest node (the first in file order among equals),
said on stderr when it was not on one.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Point, format_point
from mdpp_opt.readers.route_graph import RouteGraph, read_route_graph

logger = logging.getLogger(__name__)

GRAPH_FORMATS = (".geojson", ".json")
NOT_WITH_GRAPH = ("map", "map_yaw", "obstacles", "boundary", "unknown")


def read_graph_of(data: Mapping[str, Any], base: Path | None) -> RouteGraph:
    """The route graph an instance's ``graph`` names, read relative to ``base``.

    Raises
    ------
    InstanceError
        For a graph beside a map or obstacles, a robot radius, or a bad graph file.
    """
    for key in NOT_WITH_GRAPH:
        if data.get(key) not in (None, []):
            raise InstanceError(
                f"an instance on a route graph has no {key!r}: the robot drives the graph's edges",
                key,
            )
    radius = data.get("robot_radius", 0)
    if radius not in (0, 0.0, None):
        raise InstanceError(
            "robot_radius has no meaning on a route graph (its edges are where the robot may"
            " drive); leave it out",
            "robot_radius",
        )
    value = data["graph"]
    if not isinstance(value, str) or not value.strip():
        raise InstanceError("graph must be the path of a nav2_route GeoJSON file", "graph")
    given = Path(value)
    if given.suffix.lower() not in GRAPH_FORMATS:
        raise InstanceError(f"graph {value!r} must end in .geojson or .json", "graph")
    path = given if given.is_absolute() or base is None else base / given
    return read_route_graph(path, str(path))


def resolve_terminals(
    data: Mapping[str, Any], graph: RouteGraph
) -> tuple[dict[str, Any], list[tuple[Point, int]]]:
    """``data`` with every ``{"node": id}`` terminal replaced by the node's position, and the
    ``(position, node index)`` of each.

    Raises
    ------
    InstanceError
        For a node id the graph does not have, or a malformed node reference.
    """
    resolved: dict[str, Any] = dict(data)
    nodes: list[tuple[Point, int]] = []

    def point_of(value: Any, element: str) -> Any:
        if not isinstance(value, Mapping) or "node" not in value:
            return value
        if set(value) != {"node"}:
            extra = sorted(set(value) - {"node"})[0]
            raise InstanceError(f"{element}: unknown field {extra!r} beside 'node'", element)
        node_id = value["node"]
        index = (
            graph.index_of(node_id)
            if isinstance(node_id, int) and not isinstance(node_id, bool)
            else None
        )
        if index is None:
            raise InstanceError(
                f"{element}: node {_short(node_id)} is not in {graph.label}", element
            )
        xy = (float(graph.xy[index, 0]), float(graph.xy[index, 1]))
        nodes.append((xy, index))
        return list(xy)

    for key in ("start", "end"):
        if key in resolved:
            resolved[key] = point_of(resolved[key], key)
    if isinstance(resolved.get("tasks"), list):
        tasks = []
        for i, item in enumerate(resolved["tasks"]):
            element = f"task {i}"
            if isinstance(item, Mapping) and "node" in item and "xy" not in item:
                rest = {k: v for k, v in item.items() if k != "node"}
                tasks.append({**rest, "xy": point_of({"node": item["node"]}, element)})
            else:
                tasks.append(point_of(item, element))
        resolved["tasks"] = tasks
    if isinstance(resolved.get("robots"), list):
        robots = []
        for i, robot in enumerate(resolved["robots"]):
            if isinstance(robot, Mapping):
                robot = dict(robot)
                for key in ("start", "end"):
                    if key in robot:
                        robot[key] = point_of(robot[key], f"robot {i} {key}")
            robots.append(robot)
        resolved["robots"] = robots
    return resolved, nodes


def on_graph(
    instance: Instance, graph: RouteGraph, named: list[tuple[Point, int]] | None
) -> Instance:
    """``instance`` planned on ``graph``: every terminal at a node (the named ones where their
    reference put them, every other point moved to its nearest node, said on stderr).

    Raises
    ------
    InstanceError
        If two terminals at one position were given different nodes.
    """
    nodes: dict[Point, int] = {}
    for point, index in named or []:
        if nodes.setdefault(point, index) != index:
            raise InstanceError(
                f"nodes {graph.node_ids[nodes[point]]} and {graph.node_ids[index]} of"
                f" {graph.label} lie at the same point {format_point(point)}; name one node"
                " per place",
                "graph",
            )

    moved: dict[Point, Point] = {}  # a point given twice (a closed tour's end) moves once

    def snapped(point: Point, label: str) -> Point:
        if point in nodes:
            return point
        if point in moved:
            return moved[point]
        index, gap = graph.nearest(point)
        xy = (float(graph.xy[index, 0]), float(graph.xy[index, 1]))
        if gap > 0:
            logger.warning(
                "%s at %s is %.3g from the nearest node of %s: planned from node %d at %s",
                label,
                format_point(point),
                gap,
                graph.label,
                int(graph.node_ids[index]),
                format_point(xy),
            )
        nodes.setdefault(xy, index)
        moved[point] = xy
        return xy

    if not instance.robots:
        start, end = snapped(instance.start, "start"), snapped(instance.end, "end")
    tasks = tuple(
        replace(task, xy=snapped(task.xy, f"task {i}")) for i, task in enumerate(instance.tasks)
    )
    robots = tuple(
        replace(
            robot,
            start=snapped(robot.start, f"{robot.name} start"),
            end=snapped(robot.end, f"{robot.name} end"),
        )
        for robot in instance.robots
    )
    if robots:
        start, end = robots[0].start, robots[0].end
    return replace(
        instance,
        start=start,
        end=end,
        tasks=tasks,
        robots=robots,
        graph=graph,
        graph_nodes=tuple(nodes.items()),
    )


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
