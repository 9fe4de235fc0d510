"""Instance JSON (README.md, "Formats") to :class:`~mdpp_opt.instance.Instance`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Task
from mdpp_opt.readers.base import decode_json
from mdpp_opt.readers.fields import (
    json_type,
    parse_map,
    parse_map_yaw,
    parse_number,
    parse_objective,
    parse_point,
    parse_ring,
    parse_robots,
    parse_unknown,
)
from mdpp_opt.readers.rules import is_end_any, parse_precedence

KNOWN_KEYS = {
    "name",
    "map",
    "map_yaw",
    "unknown",
    "boundary",
    "obstacles",
    "robot_radius",
    "start",
    "end",
    "tasks",
    "robots",
    "objective",
    "graph",
    "precedence",
}

TASK_FILE_KEYS = ("nav2", "csv")
"""``"tasks": {"nav2": "saved.yaml"}`` or ``{"csv": "tasks.csv"}``: the tasks in a file of
their own (:mod:`mdpp_opt.readers.task_files`), relative to the instance file."""


def instance_from_mapping(
    data: Any, default_name: str = "instance", *, base: Path | None = None
) -> Instance:
    """Build a checked instance from decoded instance JSON.

    Parameters
    ----------
    data
        The decoded document; must be an object with ``start`` and ``tasks``.
    default_name
        Used when the document has no ``name``.
    base
        The folder a relative ``map`` path starts from: the instance file's folder
        (``None``: the current directory).

    Raises
    ------
    InstanceError
        Naming the first offending element.
    """
    if not isinstance(data, Mapping):
        raise InstanceError(f"instance must be a JSON object, got {json_type(data)}", "instance")
    unknown = sorted(set(data) - KNOWN_KEYS)
    if unknown:
        raise InstanceError(f"unknown field {unknown[0]!r} in instance", unknown[0])
    graph = graph_nodes = None
    if data.get("graph") is not None:
        # First: terminals may name the graph's nodes ({"node": 17}) instead of points.
        from mdpp_opt.readers.graph_terminals import read_graph_of, resolve_terminals

        graph = read_graph_of(data, base)
        data, graph_nodes = resolve_terminals(data, graph)
    robots = None
    if "robots" in data:
        for key in ("start", "end"):
            if key in data:
                raise InstanceError(
                    f"instance has both 'robots' and a top-level '{key}': robots have their own",
                    key,
                )
        robots = parse_robots(data["robots"])
    elif "start" not in data:
        raise InstanceError("instance has no 'start' (nor 'robots')", "start")
    if "tasks" not in data:
        raise InstanceError("instance has no 'tasks'", "tasks")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise InstanceError("name must be a string", "name")
    objective = parse_objective(data.get("objective"), robots is not None)
    if robots is None:
        start = parse_point(data["start"], "start")
        end_any = is_end_any(data.get("end"))
        end = (
            parse_point(data["end"], "end")
            if data.get("end") is not None and not end_any
            else start
        )
    else:
        start, end = robots[0].start, robots[0].end
        end_any = False  # each robot says for itself
    task_file = None
    if isinstance(data["tasks"], Mapping):
        tasks, task_file = _tasks_from_file(data["tasks"], base)
    else:
        tasks = _parse_tasks(data["tasks"])
    precedence = parse_precedence(data.get("precedence"), tasks)
    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise InstanceError("obstacles must be a list of polygons", "obstacles")
    obstacles = tuple(parse_ring(o, f"obstacle {i}") for i, o in enumerate(obstacles_raw))
    boundary = (
        parse_ring(data["boundary"], "boundary") if data.get("boundary") is not None else None
    )
    radius = parse_number(data.get("robot_radius", 0.0), "robot_radius")
    if radius < 0:
        raise InstanceError(f"robot_radius must not be negative, got {radius:g}", "robot_radius")
    # Last: reading the map decodes an image, so every cheaper mistake is reported first.
    has_map = data.get("map") is not None
    unknown_free = parse_unknown(data.get("unknown"), has_map)
    map_yaw = parse_map_yaw(data.get("map_yaw"), has_map)
    grid = parse_map(data["map"], base, map_yaw) if has_map else None
    instance = Instance(
        name=name,
        start=start,
        end=end,
        tasks=tasks,
        obstacles=obstacles,
        boundary=boundary,
        robot_radius=radius,
        grid=grid,
        unknown_free=unknown_free,
        robots=robots or (),
        objective=objective,
        task_file=task_file,
        end_any=end_any,
        precedence=precedence,
    )
    if graph is not None:
        from mdpp_opt.readers.graph_terminals import on_graph

        instance = on_graph(instance, graph, graph_nodes)
    return instance


def _tasks_from_file(raw: Mapping[str, Any], base: Path | None) -> tuple[tuple[Task, ...], str]:
    """``{"nav2": "saved.yaml"}`` / ``{"csv": "tasks.csv"}``: the tasks of that file."""
    keys = sorted(raw)
    if len(keys) != 1 or keys[0] not in TASK_FILE_KEYS:
        raise InstanceError(
            'tasks must be a list of points, or {"nav2": FILE} or {"csv": FILE}', "tasks"
        )
    value = raw[keys[0]]
    if not isinstance(value, str) or not value.strip():
        raise InstanceError(f"tasks {keys[0]} must be a file name", "tasks")
    from mdpp_opt.readers.task_files import read_task_file

    given = Path(value)
    path = given if given.is_absolute() or base is None else base / given
    if keys[0] == "nav2" and path.suffix.lower() not in (".yaml", ".yml"):
        raise InstanceError(f"tasks nav2 file {value!r} must end in .yaml", "tasks")
    if keys[0] == "csv" and path.suffix.lower() != ".csv":
        raise InstanceError(f"tasks csv file {value!r} must end in .csv", "tasks")
    return read_task_file(path, value), str(path)


def _parse_tasks(raw: Any) -> tuple[Task, ...]:
    if not isinstance(raw, list):
        raise InstanceError("tasks must be a list of points", "tasks")
    tasks = []
    for i, item in enumerate(raw):
        tasks.append(parse_task(item, f"task {i}"))
    return tuple(tasks)


def parse_task(item: Any, element: str) -> Task:
    """One task as an instance writes it: a point ``[x, y]`` or ``{"id": ..., "xy": [x, y]}``
    (the replan events' ``add`` entries too), named ``element`` in messages."""
    if not isinstance(item, Mapping):
        return Task(parse_point(item, element))
    if "xy" not in item:
        raise InstanceError(f"{element} has no 'xy'", element)
    label = item.get("id")
    if label is not None and (isinstance(label, bool) or not isinstance(label, str | int)):
        raise InstanceError(f"{element} id must be a string", element)
    return Task(parse_point(item["xy"], element), None if label is None else str(label))


def read_json_instance(text: str, default_name: str, *, base: Path | None = None) -> Instance:
    """Parse instance JSON text; malformed JSON is an :class:`InstanceError` too.

    ``base`` is the instance file's folder, where a relative ``map`` path starts.
    """
    data = decode_json(text)
    return instance_from_mapping(data, default_name, base=base)
