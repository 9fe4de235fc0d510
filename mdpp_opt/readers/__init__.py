"""Instance readers, chosen by file extension."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance

MAX_FILE_BYTES = 256 * 1024 * 1024


def load_instance(path: str | os.PathLike[str], check: bool = True) -> Instance:
    """Read an instance file (``.json``, ``.geojson``, ``.tsp``) and check it.

    Parameters
    ----------
    path
        The file; its extension chooses the reader. A ``map`` it names is read relative to its
        folder.
    check
        Also check the geometry (every terminal in free space); structure is always checked.
        The free space built for the check is remembered for this instance object
        (:func:`~mdpp_opt.geometry.freespace.free_space_of`), so planning it does not build
        it again.

    Raises
    ------
    InstanceError
        Naming the offending element, for unreadable, malformed or infeasible files.
    """
    file = Path(path)
    shown = _display(file)
    text = _read_text(file)
    suffix = file.suffix.lower()
    name = file.stem
    if suffix == ".tsp":
        from mdpp_opt.readers.tsplib import read_tsplib

        instance = read_tsplib(text, name)
    elif suffix == ".geojson":
        from mdpp_opt.readers.geojson_instance import read_geojson_instance

        instance = read_geojson_instance(text, name, base=file.parent)
    elif suffix == ".json":
        from mdpp_opt.readers.json_instance import read_json_instance

        instance = read_json_instance(text, name, base=file.parent)
    else:
        raise InstanceError(
            f"{shown}: unknown instance format {suffix or '(no extension)'!r}"
            " (use .json, .geojson or .tsp)",
            "file",
        )
    instance = _with_source(instance, str(file))
    if check and instance.graph is None:  # a graph's terminals are its nodes by construction
        from mdpp_opt.geometry.freespace import free_space_of

        free_space_of(instance)
    return instance


def _read_text(
    file: Path,
    label: str | None = None,
    what: str = "an instance file",
    limit: int = MAX_FILE_BYTES,
    missing: str | None = None,
) -> str:
    """The file's text; anything but a readable regular UTF-8 file is an :class:`InstanceError`.

    Parameters
    ----------
    file
        The file to read.
    label, what, limit, missing
        As for :func:`_read_bytes`.
    """
    data = _read_bytes(file, label, what, limit, missing)
    shown = label or _display(file)
    if not data.strip():
        raise InstanceError(f"{shown} is empty", "file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InstanceError(
            f"{shown} is not UTF-8 text (bad byte at offset {exc.start})", "file"
        ) from None


def _read_bytes(
    file: Path,
    label: str | None = None,
    what: str = "an instance file",
    limit: int = MAX_FILE_BYTES,
    missing: str | None = None,
) -> bytes:
    """The file's bytes; anything but a readable regular file is an :class:`InstanceError`.

    Only regular files are read: a FIFO would block forever and a device such as ``/dev/zero``
    would never end, so both are refused before opening. At most ``limit`` bytes are read even
    if the file grows meanwhile.

    Parameters
    ----------
    file
        The file to read.
    label
        How messages name the file (default: its path).
    what
        What the file should be, for the message about a directory (``an instance file``).
    limit
        Largest size accepted, in bytes.
    missing
        The whole message for a file that does not exist (default: ``<label>: no such file``).
    """
    shown = label or _display(file)
    too_large = f"{shown} is larger than {_size(limit)}"
    try:
        info = file.stat()
        if stat.S_ISDIR(info.st_mode):
            raise InstanceError(f"{shown} is a directory, not {what}", "file")
        if not stat.S_ISREG(info.st_mode):
            raise InstanceError(f"{shown} is not a regular file", "file")
        if info.st_size > limit:
            raise InstanceError(too_large, "file")
        with file.open("rb") as stream:
            data = stream.read(limit + 1)
    except FileNotFoundError:
        raise InstanceError(missing or f"{shown}: no such file", "file") from None
    except PermissionError:
        raise InstanceError(f"{shown}: permission denied", "file") from None
    except IsADirectoryError:
        raise InstanceError(f"{shown} is a directory, not {what}", "file") from None
    except ValueError:  # e.g. an embedded NUL byte in the name
        prefix = f"{label}: " if label else ""
        raise InstanceError(f"{prefix}{str(file)!r} is not a valid file name", "file") from None
    except OSError as exc:
        raise InstanceError(f"{shown}: cannot read ({exc.strerror or exc})", "file") from None
    if len(data) > limit:
        raise InstanceError(too_large, "file")
    return data


def _size(limit: int) -> str:
    """``256 MiB``, or ``1000 bytes`` for limits that are not whole MiB."""
    return f"{limit >> 20} MiB" if limit >= 1 << 20 and limit % (1 << 20) == 0 else f"{limit} bytes"


def _display(file: Path) -> str:
    """The file name as messages show it: quoted and escaped if it holds control characters,
    so that an error stays one line whatever the name."""
    text = str(file)
    return text if text.isprintable() else repr(text)


def _with_source(instance: Instance, source: str) -> Instance:
    from dataclasses import replace

    return replace(instance, source=source)
