"""Instances read on one machine and planned on another: the instance file's bytes and those of
every file it names, read together, then parsed from memory.

``mdpp batch`` reads each input here on the machine that runs it
(:func:`read_instance_files`) and sends the bytes to a worker, which builds the instance with
:func:`instance_from_bytes`: the worker needs no access to the files, and the instance it plans
is made of exactly the bytes that were read (which ``--resume`` hashes).

The files an instance names besides itself: its map's map_server YAML (the ``map`` of a
``.json`` instance, or of a ``.geojson`` collection's properties) and the image that YAML
names; a ``.json`` instance's route ``graph`` and its task file (``"tasks": {"nav2": FILE}`` or
``{"csv": FILE}``). Each is read relative to the instance file's folder, as the readers read
it.
:func:`instance_from_bytes` gives every read of the readers the outcome it had in
:func:`read_instance_files` (the bytes, or the error: a missing map reads as missing), so the
instance, or the one-line error, is the one :func:`~mdpp_opt.readers.load_instance` gives for
the files where they were read. A reader that comes to open another kind of file must have it
listed by :func:`named_files` too.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mdpp_opt.instance import Instance
from mdpp_opt.readers.base import GIVEN_FILES, _read_bytes, fetch_bytes, given_key

FileContent = bytes | Exception
"""A file as it was read: its bytes, or the exception reading it raised."""


@dataclass(frozen=True)
class InstanceFiles:
    """An instance file's bytes and the files it names, as read on one machine.

    Attributes
    ----------
    path
        The instance file as it was read (its extension chooses the reader; a relative
        ``map`` starts in its folder).
    data
        Its bytes.
    files
        Every other file it names, by the path the reader opens
        (:func:`~mdpp_opt.readers.given_key`): the bytes, or the exception reading it raised.
    """

    path: str
    data: bytes
    files: Mapping[str, FileContent] = field(default_factory=dict)


def read_instance_files(
    path: str | os.PathLike[str], cache: MutableMapping[str, FileContent] | None = None
) -> InstanceFiles:
    """Read an instance file and the files it names (see the module docstring).

    Parameters
    ----------
    path
        The instance file.
    cache
        Files already read, by :func:`~mdpp_opt.readers.given_key`; the files read now are
        added (a batch reads each map once for all its instances).

    Raises
    ------
    InstanceError
        If the instance file itself cannot be read: the message
        :func:`~mdpp_opt.readers.load_instance` gives. A named file that cannot be read is not
        an error here: its error is kept for :func:`instance_from_bytes` to raise in its place.
    """
    file = Path(path)
    data = _read_bytes(file)
    cache = {} if cache is None else cache
    files: dict[str, FileContent] = {}
    for named in named_files(file, data, lambda p: _cached(p, cache)):
        files[given_key(named)] = _cached(named, cache)
    return InstanceFiles(str(file), data, files)


def named_files(
    file: Path, data: bytes, read: Callable[[Path], FileContent] | None = None
) -> list[Path]:
    """The files the instance ``file`` with content ``data`` names, in the order the readers
    open them: its route graph, its task file, its map's YAML, then the image the YAML names
    (``read`` gives the YAML's content; default: from the disk). Content the readers would
    refuse names none."""
    read = read or _outcome
    document = _document(file.suffix.lower(), data)
    if document is None:
        return []
    base = file.parent
    found = []
    if file.suffix.lower() == ".json":
        graph = _file_value(document.get("graph"))
        if graph is not None:
            found.append(_relative_to(graph, base))
        tasks = document.get("tasks")
        if isinstance(tasks, dict) and len(tasks) == 1:
            task_file = _file_value(next(iter(tasks.values())))
            if task_file is not None:
                found.append(_relative_to(task_file, base))
    holder = document if file.suffix.lower() == ".json" else document.get("properties")
    value = _file_value(holder.get("map")) if isinstance(holder, dict) else None
    if value is None:
        return found
    yaml_path = _relative_to(value, base)
    found.append(yaml_path)
    image = _image_value(read(yaml_path))
    if image is not None:
        from mdpp_opt.readers.rosmap import _image_path

        found.append(_image_path(yaml_path, image))
    return found


def instance_from_bytes(
    path: str | os.PathLike[str],
    data: bytes,
    files: Mapping[str, FileContent] | None = None,
    check: bool = True,
) -> Instance:
    """The instance :func:`~mdpp_opt.readers.load_instance` reads from ``path``, built from
    ``data`` and ``files`` instead of the disk.

    Parameters
    ----------
    path
        The instance file's path where it was read: its extension chooses the reader, its
        stem is the default name, its folder is where a relative ``map`` starts, and
        messages name it.
    data
        The instance file's bytes.
    files
        The files it names (:attr:`InstanceFiles.files`); a file the readers open that is not
        among them does not exist.
    check
        As for :func:`~mdpp_opt.readers.load_instance`.

    Raises
    ------
    InstanceError
        As :func:`~mdpp_opt.readers.load_instance` raises it for those files.
    """
    from mdpp_opt.readers import load_instance

    given = {given_key(name): content for name, content in (files or {}).items()}
    given[given_key(path)] = data
    token = GIVEN_FILES.set(given)
    try:
        return load_instance(path, check=check)
    finally:
        GIVEN_FILES.reset(token)


def _outcome(path: Path) -> FileContent:
    try:
        return fetch_bytes(path)
    except (OSError, ValueError) as exc:
        return exc


def _cached(path: Path, cache: MutableMapping[str, FileContent]) -> FileContent:
    key = given_key(path)
    if key not in cache:
        cache[key] = _outcome(path)
    return cache[key]


def _document(suffix: str, data: bytes) -> dict[str, Any] | None:
    """The instance's JSON object, if it is readable enough to name files."""
    if suffix not in (".json", ".geojson"):
        return None
    try:
        document = json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    return document if isinstance(document, dict) else None


def _file_value(value: Any) -> str | None:
    return value if isinstance(value, str) and value.strip() else None


def _relative_to(value: str, base: Path) -> Path:
    """A file an instance names: absolute as given, else in the instance file's folder."""
    given = Path(value)
    return given if given.is_absolute() else base / given


def _image_value(content: FileContent) -> str | None:
    """The ``image`` a map YAML names, if its content is readable enough to name one."""
    if isinstance(content, Exception):
        return None
    import yaml

    try:
        document = yaml.safe_load(content.decode("utf-8-sig"))
    except (UnicodeDecodeError, yaml.YAMLError, ValueError, TypeError, RecursionError):
        return None
    value = document.get("image") if isinstance(document, dict) else None
    return value if isinstance(value, str) and value.strip() else None
