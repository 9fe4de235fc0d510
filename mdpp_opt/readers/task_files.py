"""Task lists from files of their own: the RViz Nav2 panel's saved waypoints, and CSV.

**Nav2 waypoints** (``.yaml``/``.yml``): the file the panel's "Save WPs" writes
(``nav2_rviz_plugins/src/nav2_panel.cpp``, ``handleGoalSaver``), the same layout ``mdpp solve
-o route.yaml`` writes::

    waypoints:
      waypoint0:
        pose: [1.5, -0.5, 0.0]
        orientation: [1.0, 0.0, 0.0, 0.0]

Each entry becomes a task, in file order (the panel's "Load WPs" iterates the map in file
order too), with the entry's key as its id and its orientation ``[w, x, y, z]`` kept (the user
set it in RViz), normalised to a unit quaternion; ``pose`` must be three numbers (z is
ignored: plans are in the plane); an entry without ``orientation`` is a bare point. The file is
plain YAML: tags, anchors and aliases are refused, as in map files, and so are repeated keys.

**CSV** (``.csv``): one task per row, columns ``x, y`` and optionally ``id``; a first row of
column names (``x,y,id`` in any order) is allowed; blank lines and lines starting with ``#``
are skipped.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Quaternion, Task
from mdpp_opt.readers.fields import MAX_MAGNITUDE

MAX_TASK_FILE_BYTES = 64 * 1024 * 1024
"""Largest task file read (a million waypoints fit)."""

TASK_FILE_FORMATS = (".yaml", ".yml", ".csv")


def read_task_file(path: Path, shown: str) -> tuple[Task, ...]:
    """The tasks of a waypoint YAML or CSV file, chosen by its extension.

    Parameters
    ----------
    path
        The file to read.
    shown
        How messages name it (the path as the user gave it).

    Raises
    ------
    InstanceError
        Naming the file and the offending entry or line.
    """
    from mdpp_opt.readers import _read_text

    suffix = path.suffix.lower()
    label = Path(shown.replace("\\", "/")).name or shown
    if suffix not in TASK_FILE_FORMATS:
        raise InstanceError(
            f"task file {label}: unknown format {suffix or '(no extension)'!r}"
            " (use .yaml for Nav2 waypoints, or .csv)",
            "tasks",
        )
    text = _read_text(
        path,
        label=label,
        what="a task file",
        limit=MAX_TASK_FILE_BYTES,
        missing=f"task file {label}: no such file (looked for {path})",
    )
    if suffix == ".csv":
        return tasks_from_csv(text, label)
    return tasks_from_nav2_yaml(text, label)


def tasks_from_nav2_yaml(text: str, label: str) -> tuple[Task, ...]:
    """The tasks of a Nav2 waypoint file's text (see the module notes)."""
    data = load_plain_yaml(text, label)
    if not isinstance(data, Mapping) or "waypoints" not in data:
        raise InstanceError(f"{label} has no 'waypoints' (a Nav2 waypoint file)", "tasks")
    waypoints = data["waypoints"]
    if not isinstance(waypoints, Mapping) or not waypoints:
        raise InstanceError(
            f"{label}: waypoints must be a mapping of named waypoints, got {_short(waypoints)}",
            "tasks",
        )
    tasks = []
    for key, entry in waypoints.items():
        name = str(key)
        where = f"{label}: waypoint {name}"
        if not isinstance(entry, Mapping) or "pose" not in entry:
            raise InstanceError(f"{where} has no 'pose'", "tasks")
        pose = _numbers(entry["pose"], 3, f"{where} pose")
        orientation = None
        if entry.get("orientation") is not None:
            orientation = _unit_quaternion(entry["orientation"], f"{where} orientation")
        tasks.append(Task((pose[0], pose[1]), name, orientation))
    return tuple(tasks)


def tasks_from_csv(text: str, label: str) -> tuple[Task, ...]:
    """The tasks of a CSV file's text (see the module notes)."""
    rows = [
        (number, row)
        for number, row in enumerate(csv.reader(io.StringIO(text)), start=1)
        if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise InstanceError(f"{label} holds no tasks", "tasks")
    columns = {"x": 0, "y": 1, "id": 2}
    _, first = rows[0]
    names = [cell.strip().lower() for cell in first]
    if not _is_number(first[0]) and {"x", "y"} <= set(names):
        columns = {name: names.index(name) for name in ("x", "y", "id") if name in names}
        rows = rows[1:]
    tasks = []
    for number, row in rows:
        where = f"{label} line {number}"
        try:
            x, y = (_coordinate(row[columns[axis]], where) for axis in ("x", "y"))
        except IndexError:
            raise InstanceError(
                f"{where}: expected x,y[,id], got {_short(','.join(row))}", "tasks"
            ) from None
        label_column = columns.get("id")
        task_id = None
        if label_column is not None and label_column < len(row) and row[label_column].strip():
            task_id = row[label_column].strip()
        tasks.append(Task((x, y), task_id))
    if not tasks:
        raise InstanceError(f"{label} holds no tasks (only its header row)", "tasks")
    return tuple(tasks)


def load_plain_yaml(text: str, label: str) -> Any:
    """``yaml.safe_load`` of ``text`` refusing tags, anchors and aliases and repeated keys,
    every failure one :class:`InstanceError` line naming ``label``."""
    import yaml

    class PlainLoader(yaml.SafeLoader):
        def compose_node(self, parent: Any, index: Any) -> Any:  # type: ignore[override]
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                line = event.start_mark.line + 1
                raise _RefusedError(f"YAML anchors and aliases (line {line}) are not allowed here")
            tag = getattr(event, "tag", None)  # None unless the file wrote one
            if tag is not None and tag != "!":
                shown = tag.replace("tag:yaml.org,2002:", "!!")
                raise _RefusedError(f"YAML tag {shown!r} is not allowed here (plain values only)")
            return super().compose_node(parent, index)

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, list | dict):
                    raise _RefusedError("a mapping key must be a plain value")
                if key in seen:
                    raise _RefusedError(f"key {_short(key)} appears twice")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    try:
        return yaml.load(text, Loader=PlainLoader)  # a SafeLoader subclass
    except _RefusedError as exc:
        raise InstanceError(f"{label}: {exc}", "tasks") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise InstanceError(f"{label}: invalid YAML{where}", "tasks") from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError):
        raise InstanceError(f"{label}: invalid YAML", "tasks") from None


class _RefusedError(Exception):
    """A construct plain YAML does not allow (message: what and where)."""


def _numbers(value: Any, count: int, where: str) -> list[float]:
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) != count
        or not all(_finite(v) for v in value)
    ):
        raise InstanceError(f"{where} must be {count} numbers, got {_short(value)}", "tasks")
    numbers = [float(v) for v in value]
    if max(abs(v) for v in numbers) > MAX_MAGNITUDE:
        raise InstanceError(f"{where} lies beyond {MAX_MAGNITUDE:g}", "tasks")
    return numbers


def _unit_quaternion(value: Any, where: str) -> Quaternion:
    w, x, y, z = _numbers(value, 4, f"{where} [w, x, y, z]")
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm == 0.0:
        raise InstanceError(f"{where} is the zero quaternion (no rotation)", "tasks")
    if abs(norm - 1.0) <= 1e-9:
        return (w, x, y, z)
    return (w / norm, x / norm, y / norm, z / norm)


def _coordinate(cell: str, where: str) -> float:
    text = cell.strip()
    if not _is_number(text):
        raise InstanceError(f"{where}: {_short(text)} is not a number (columns x,y[,id])", "tasks")
    number = float(text)
    if not math.isfinite(number) or abs(number) > MAX_MAGNITUDE:
        raise InstanceError(f"{where}: {text} is not a finite coordinate", "tasks")
    return number


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _finite(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
