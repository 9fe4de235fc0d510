"""Instance JSON (README.md, "Formats") from an :class:`~mdpp_opt.instance.Instance`."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from mdpp_opt.instance import Instance, Task


def instance_to_dict(instance: Instance, base: Path | None = None) -> dict[str, Any]:
    """The instance as JSON-ready data that :func:`mdpp_opt.load_instance` reads back equal
    (but for a ``map``: it is read again from its YAML, and grids compare by identity).

    Parameters
    ----------
    instance
        The instance to write.
    base
        The folder the file is written to: a ``map`` path is made relative to it, as the
        reader takes it (``None``: the current directory).
    """
    data: dict[str, Any] = {"name": instance.name}
    if instance.grid is not None:
        data["map"] = map_path(instance.grid.source, base)
        if instance.unknown_free:
            data["unknown"] = "free"
        if instance.grid.origin[2] != 0:  # the reader zeroes an ignored yaw
            data["map_yaw"] = "rotate"
    if instance.boundary is not None:
        data["boundary"] = [list(p) for p in instance.boundary]
    data["obstacles"] = [[list(p) for p in ring] for ring in instance.obstacles]
    if instance.robot_radius:
        data["robot_radius"] = instance.robot_radius
    data["start"] = list(instance.start)
    data["end"] = "any" if instance.end_any else list(instance.end)
    data["tasks"] = [_task(task) for task in instance.tasks]
    if instance.precedence:
        data["precedence"] = [list(pair) for pair in instance.precedence]
    return data


def map_path(source: str, base: Path | None) -> str:
    """The map YAML's path relative to ``base`` (absolute when there is no relative path)."""
    target = os.path.abspath(source)
    try:
        return Path(os.path.relpath(target, os.path.abspath(base or "."))).as_posix()
    except ValueError:  # another drive on Windows
        return Path(target).as_posix()


def _task(task: Task) -> Any:
    return list(task.xy) if task.id is None else {"id": task.id, "xy": list(task.xy)}


def instance_to_json(instance: Instance, base: Path | None = None) -> str:
    """Instance JSON text: one line per vertex list, so files stay readable and diffable.

    ``base`` is the folder the file goes to (see :func:`instance_to_dict`).
    """
    data = instance_to_dict(instance, base)
    lines = ["{", f'  "name": {json.dumps(data["name"])},']
    lines.extend(
        f"  {json.dumps(key)}: {json.dumps(data[key])},"
        for key in ("map", "unknown", "map_yaw")
        if key in data
    )
    if "boundary" in data:
        lines.append(f'  "boundary": {json.dumps(data["boundary"])},')
    obstacles = data["obstacles"]
    if obstacles:
        lines.append('  "obstacles": [')
        lines.extend(
            f"    {json.dumps(ring)}{',' if i < len(obstacles) - 1 else ''}"
            for i, ring in enumerate(obstacles)
        )
        lines.append("  ],")
    else:
        lines.append('  "obstacles": [],')
    if "robot_radius" in data:
        lines.append(f'  "robot_radius": {json.dumps(data["robot_radius"])},')
    lines.append(f'  "start": {json.dumps(data["start"])},')
    lines.append(f'  "end": {json.dumps(data["end"])},')
    tasks = data["tasks"]
    if tasks:
        lines.append('  "tasks": [')
        lines.extend(
            f"    {json.dumps(task)}{',' if i < len(tasks) - 1 else ''}"
            for i, task in enumerate(tasks)
        )
        lines.append("  ]" + ("," if "precedence" in data else ""))
    else:
        lines.append('  "tasks": []' + ("," if "precedence" in data else ""))
    if "precedence" in data:
        lines.append(f'  "precedence": {json.dumps(data["precedence"])}')
    lines.append("}")
    return "\n".join(lines) + "\n"
