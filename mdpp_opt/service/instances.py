"""Instances from request bodies: the CLI's readers, with uploaded maps named by id.

A request never names a file: an instance's ``map`` must be ``"map:<id>"`` of a map uploaded
with ``POST /v1/maps`` (:mod:`mdpp_opt.service.maps`), which is replaced here by the path of
that map's YAML under ``DATA/maps/<id>/`` before the CLI's reader sees the document. Every
other field that would name a file (a route graph, a Nav2 task file) is refused, so no path
from a request ever reaches the file system.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mdpp_opt.errors import InstanceError

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance

MAP_PREFIX = "map:"
"""How an instance names an uploaded map: ``"map": "map:<id>"``."""

MAP_ID = re.compile(r"[0-9a-f]{16}")
"""An uploaded map's id: 16 hexadecimal digits (the start of the upload's SHA-256)."""

FILE_FIELDS = ("graph",)
"""Top-level instance fields whose value is a file (refused: requests name no files)."""


def map_folder(maps: Path, map_id: str) -> Path:
    """The folder of uploaded map ``map_id`` (checked to be an id, so never another path).

    Raises
    ------
    InstanceError
        If ``map_id`` is not an id of the form :data:`MAP_ID`.
    """
    if not MAP_ID.fullmatch(map_id):
        raise InstanceError(f"map id {map_id!r} is not a map id (16 hexadecimal digits)", "map")
    return maps / map_id


def map_yaml(maps: Path, reference: object) -> Path:
    """The YAML file of the uploaded map that ``reference`` (``"map:<id>"``) names.

    Raises
    ------
    InstanceError
        For anything but ``"map:<id>"`` of an uploaded map.
    """
    if not isinstance(reference, str) or not reference.startswith(MAP_PREFIX):
        shown = json.dumps(reference)[:60]
        raise InstanceError(
            f'map must be "map:<id>" of a map uploaded with POST /v1/maps, got {shown}'
            " (the service reads no files)",
            "map",
        )
    folder = map_folder(maps, reference[len(MAP_PREFIX) :])
    names = sorted(folder.glob("*.yaml")) if folder.is_dir() else []
    if not names:
        raise InstanceError(f"map {reference!r}: no uploaded map has this id", "map")
    return names[0]


def is_geojson(data: object) -> bool:
    """Whether the request's instance is a GeoJSON FeatureCollection (else instance JSON)."""
    return isinstance(data, Mapping) and data.get("type") == "FeatureCollection"


def resolve_maps(data: Any, maps: Path) -> Any:
    """``data`` with its ``"map:<id>"`` replaced by the map's YAML path; file fields refused.

    Raises
    ------
    InstanceError
        For a ``map`` that is not an uploaded map's id, or a field that names a file.
    """
    if not isinstance(data, Mapping):
        return data  # the reader names the problem
    resolved = dict(data)
    if is_geojson(data):
        properties = data.get("properties")
        if isinstance(properties, Mapping) and properties.get("map") is not None:
            resolved["properties"] = {
                **properties,
                "map": str(map_yaml(maps, properties["map"])),
            }
        return resolved
    for key in FILE_FIELDS:
        if key in data:
            raise InstanceError(
                f"{key} names a file, which the service does not read: give the data inline",
                key,
            )
    tasks = data.get("tasks")
    if isinstance(tasks, Mapping):
        raise InstanceError(
            "tasks must be a list of points here: the service reads no task files", "tasks"
        )
    if data.get("map") is not None:
        resolved["map"] = str(map_yaml(maps, data["map"]))
    return resolved


def build_instance(
    data: Any,
    maps: Path,
    robots: int | None = None,
    objective: str | None = None,
    check: bool = True,
) -> Instance:
    """The checked :class:`~mdpp_opt.instance.Instance` of a request's instance document.

    Parameters
    ----------
    data
        Decoded instance JSON or a GeoJSON FeatureCollection, as ``mdpp solve`` reads them.
    maps
        ``DATA/maps``: where uploaded maps live.
    robots, objective
        As ``mdpp solve --robots N --objective O``.
    check
        Also check the geometry (every terminal in free space, reachable), as the CLI does.

    Raises
    ------
    InstanceError
        With the CLI's one-line message naming the element.
    """
    resolved = resolve_maps(data, maps)
    if is_geojson(resolved):
        from mdpp_opt.readers.geojson_instance import read_geojson_instance

        instance = read_geojson_instance(json.dumps(resolved), "instance", base=None)
    else:
        from mdpp_opt.readers.json_instance import instance_from_mapping

        instance = instance_from_mapping(resolved, "instance", base=None)
    _refuse_other_files(instance, maps)
    if robots is not None or objective is not None:
        instance = instance.as_fleet(robots, objective)
    if check:
        from mdpp_opt.geometry.freespace import free_space_of

        free_space_of(instance)
    return instance


def _refuse_other_files(instance: Instance, maps: Path) -> None:
    """A backstop for fields this module does not know yet: an instance that read any file
    outside the uploaded maps is refused (the instance's ``input_files``, where it has them).

    Raises
    ------
    InstanceError
        Naming the file's field kind.
    """
    files = getattr(instance, "input_files", None)
    if not callable(files):
        return
    root = maps.resolve()
    for name in files():
        path = Path(name).resolve()
        if path != root and root not in path.parents:
            raise InstanceError(
                "the instance names a file, which the service does not read: give its data"
                " inline (maps: upload them with POST /v1/maps)",
                "instance",
            )


def stored_instance(instance: Instance, map_reference: str | None) -> dict[str, Any]:
    """``instance`` as instance JSON to keep with a job, its map named ``map_reference``.

    A re-planned instance comes back with its map's YAML path; the job record names the map
    by id again, so that replans chain and no server path is shown to clients.
    """
    from mdpp_opt.writers.instance_json import instance_to_dict

    data = instance_to_dict(instance)
    if instance.fleet:
        data.pop("start", None)
        data.pop("end", None)
        data["robots"] = [_robot(robot) for robot in instance.robots]
        data["objective"] = instance.objective
    if "map" in data:
        data["map"] = map_reference
    return data


def map_reference(data: Any) -> str | None:
    """The ``"map:<id>"`` a request's instance names, if any."""
    if not isinstance(data, Mapping):
        return None
    if is_geojson(data):
        properties = data.get("properties")
        value = properties.get("map") if isinstance(properties, Mapping) else None
    else:
        value = data.get("map")
    return value if isinstance(value, str) else None


def _robot(robot: Any) -> dict[str, Any]:
    item: dict[str, Any] = {"id": robot.id, "start": list(robot.start), "end": list(robot.end)}
    if getattr(robot, "max_length", None) is not None:
        item["max_length"] = robot.max_length
    return item
