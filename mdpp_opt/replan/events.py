"""Re-planning events (``mdpp replan ... EVENTS``): what changed since the plan was made.

One robot::

    {"position": [12.3, 4.5], "done": ["shelf-3", 7], "add": [[20.0, 8.5]],
     "remove": ["shelf-9"], "keep": 1}

A fleet: ``position``, ``done`` and ``keep`` per robot, under ``robots``; ``add`` and
``remove`` for the whole task list::

    {"robots": {"r1": {"position": [1, 2], "done": [0], "keep": 1}}, "add": [...],
     "remove": [...]}

Tasks are named by id (a string) or by 0-based index in the instance (a whole number). Only
the structure is checked here; what the names refer to is checked against the instance and
the plan in :mod:`mdpp_opt.replan.new_instance`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Point, Task
from mdpp_opt.readers.fields import json_type, parse_point
from mdpp_opt.readers.json_instance import parse_task

TaskRef = int | str
"""A task named by its 0-based index in the instance (``int``) or by its id (``str``)."""

ROBOT_KEYS = frozenset({"position", "done", "keep"})
"""What a robot's entry may hold (one robot's events: these at the top level)."""

KNOWN_KEYS = frozenset({"position", "done", "add", "remove", "keep", "robots"})


@dataclass(frozen=True)
class RobotEvents:
    """What happened to one robot.

    Attributes
    ----------
    position
        Where it stands now, or ``None`` (then its route starts where it started).
    done
        Tasks it has done since the plan was made.
    keep
        The next ``keep`` tasks of its old order stay next, in that order.
    """

    position: Point | None = None
    done: tuple[TaskRef, ...] = ()
    keep: int = 0


@dataclass(frozen=True)
class Events:
    """Everything a re-plan takes into account.

    Attributes
    ----------
    robots
        Per robot id (``""`` for the only robot of a single-robot instance), its events.
    add
        New tasks (ids optional), appended after the tasks left.
    remove
        Tasks cancelled.
    fleet
        Whether the document was written for a fleet (a ``robots`` object).
    """

    robots: Mapping[str, RobotEvents]
    add: tuple[Task, ...] = ()
    remove: tuple[TaskRef, ...] = ()
    fleet: bool = False

    @property
    def single(self) -> RobotEvents:
        """The only robot's events (single-robot documents)."""
        return self.robots.get("", RobotEvents())


def load_events(path: str | os.PathLike[str]) -> Events:
    """Read and check an events file (JSON).

    Raises
    ------
    InstanceError
        Element ``events``: unreadable, not JSON, or malformed (naming the field).
    """
    from mdpp_opt.readers.base import _read_text
    from mdpp_opt.readers.json_instance import decode_json

    file = Path(path)
    try:
        return events_from_mapping(decode_json(_read_text(file, what="an events file")))
    except InstanceError as exc:
        message = str(exc)
        prefix = "" if message.startswith("events") or message.startswith(str(file)) else "events "
        raise InstanceError(f"{prefix}{file}: {message}", "events") from None


def events_from_mapping(data: Any) -> Events:
    """Check decoded events JSON (the structure only).

    Raises
    ------
    InstanceError
        Naming the offending field: ``add 2 must be a point [x, y], got 'a'``.
    """
    if not isinstance(data, Mapping):
        raise InstanceError(f"events must be a JSON object, got {json_type(data)}", "events")
    unknown = sorted(set(data) - KNOWN_KEYS)
    if unknown:
        raise InstanceError(f"unknown field {unknown[0]!r} in events", unknown[0])
    add = _tasks(data.get("add", []))
    remove = _refs(data.get("remove", []), "remove")
    if "robots" not in data:
        return Events({"": _robot(data, "")}, add, remove)
    for key in ROBOT_KEYS:
        if key in data:
            raise InstanceError(
                f"events have both 'robots' and a top-level {key!r}: give it per robot", key
            )
    robots = data["robots"]
    if not isinstance(robots, Mapping):
        raise InstanceError(
            f"'robots' must be an object of robot ids, got {json_type(robots)}", "robots"
        )
    parsed: dict[str, RobotEvents] = {}
    for name, entry in robots.items():
        if not isinstance(entry, Mapping):
            raise InstanceError(
                f"robot {name!r} events must be an object, got {json_type(entry)}", "robots"
            )
        extra = sorted(set(entry) - ROBOT_KEYS)
        if extra:
            raise InstanceError(f"unknown field {extra[0]!r} in robot {name!r} events", extra[0])
        parsed[str(name)] = _robot(entry, f"robot {name!r} ")
    return Events(parsed, add, remove, fleet=True)


def _robot(data: Mapping[str, Any], where: str) -> RobotEvents:
    position = data.get("position")
    point = None if position is None else parse_point(position, f"{where}position")
    done = _refs(data.get("done", []), f"{where}done")
    keep = data.get("keep", 0)
    if isinstance(keep, bool) or not isinstance(keep, int) or keep < 0:
        raise InstanceError(f"{where}keep must be a whole number >= 0, got {keep!r}", "keep")
    return RobotEvents(point, done, keep)


def _refs(raw: Any, field: str) -> tuple[TaskRef, ...]:
    if not isinstance(raw, list):
        raise InstanceError(f"{field} must be a list of task ids or indices", field)
    refs: list[TaskRef] = []
    for i, item in enumerate(raw):
        if isinstance(item, bool) or not isinstance(item, int | str):
            raise InstanceError(
                f"{field} {i} must be a task id (string) or index (whole number), got {item!r}",
                field,
            )
        refs.append(item)
    return tuple(refs)


def _tasks(raw: Any) -> tuple[Task, ...]:
    if not isinstance(raw, list):
        raise InstanceError("add must be a list of points or {id, xy} objects", "add")
    tasks = []
    for i, item in enumerate(raw):
        element = f"add {i}"
        if isinstance(item, Mapping):
            extra = sorted(set(item) - {"id", "xy"})
            if extra:
                raise InstanceError(f"unknown field {extra[0]!r} in {element}", element)
        tasks.append(parse_task(item, element))
    return tuple(tasks)
