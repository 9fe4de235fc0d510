"""Instance JSON (README.md, "Formats") from an :class:`~mdpp_opt.instance.Instance`."""

from __future__ import annotations

import json
from typing import Any

from mdpp_opt.instance import Instance, Task


def instance_to_dict(instance: Instance) -> dict[str, Any]:
    """The instance as JSON-ready data that :func:`mdpp_opt.load_instance` reads back equal."""
    data: dict[str, Any] = {"name": instance.name}
    if instance.boundary is not None:
        data["boundary"] = [list(p) for p in instance.boundary]
    data["obstacles"] = [[list(p) for p in ring] for ring in instance.obstacles]
    if instance.robot_radius:
        data["robot_radius"] = instance.robot_radius
    data["start"] = list(instance.start)
    data["end"] = list(instance.end)
    data["tasks"] = [_task(task) for task in instance.tasks]
    return data


def _task(task: Task) -> Any:
    return list(task.xy) if task.id is None else {"id": task.id, "xy": list(task.xy)}


def instance_to_json(instance: Instance) -> str:
    """Instance JSON text: one line per vertex list, so files stay readable and diffable."""
    data = instance_to_dict(instance)
    lines = ["{", f'  "name": {json.dumps(data["name"])},']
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
        lines.append("  ]")
    else:
        lines.append('  "tasks": []')
    lines.append("}")
    return "\n".join(lines) + "\n"
