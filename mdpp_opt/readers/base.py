"""What every reader shares, below them all: reading a file safely and the largest number
accepted (so :mod:`~mdpp_opt.readers.rosmap`, :mod:`~mdpp_opt.readers.fields` and the package
import it without importing each other)."""

from __future__ import annotations

import json
import os
import reprlib
import stat
from collections.abc import Mapping
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError

MAX_FILE_BYTES = 256 * 1024 * 1024


MAX_MAGNITUDE = 1e12
"""Largest coordinate (or radius) accepted. Squared distances of larger values lose all
precision the geometric tolerances rely on (and overflow near 1e154), so they are refused
rather than planned wrongly; 1e12 still holds any map in metres, even in geographic
projections."""

GIVEN_FILES: ContextVar[Mapping[str, bytes | Exception] | None] = ContextVar(
    "mdpp_given_files", default=None
)
"""Files to read from memory instead of the disk, by normalised path: their bytes, or the
exception reading them raised where they were read (:mod:`mdpp_opt.readers.from_bytes` sets it;
a path not in it does not exist)."""


class NotARegularFileError(OSError):
    """The path names a FIFO, a device or a socket (never read: it could block or never end)."""


class FileTooLargeError(OSError):
    """The file is larger than the reader's limit."""


def _bounded_repr() -> reprlib.Repr:
    """A repr that shows a few items per level, a few levels deep, and cuts long strings: the
    cost of rendering stays small for any value (a ``repr`` walks all of it)."""
    shown = reprlib.Repr()
    shown.maxlevel = 3
    shown.maxlist = shown.maxtuple = shown.maxdict = shown.maxset = 6
    shown.maxstring = shown.maxother = 40
    shown.maxlong = 40
    return shown


BOUNDED_REPR = _bounded_repr()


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
        data = fetch_bytes(file, limit)
    except FileNotFoundError:
        raise InstanceError(missing or f"{shown}: no such file", "file") from None
    except PermissionError:
        raise InstanceError(f"{shown}: permission denied", "file") from None
    except IsADirectoryError:
        raise InstanceError(f"{shown} is a directory, not {what}", "file") from None
    except NotARegularFileError:
        raise InstanceError(f"{shown} is not a regular file", "file") from None
    except FileTooLargeError:
        raise InstanceError(too_large, "file") from None
    except ValueError:  # e.g. an embedded NUL byte in the name
        prefix = f"{label}: " if label else ""
        raise InstanceError(f"{prefix}{str(file)!r} is not a valid file name", "file") from None
    except OSError as exc:
        raise InstanceError(f"{shown}: cannot read ({exc.strerror or exc})", "file") from None
    return data


def fetch_bytes(file: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, or the exception that says why
    not (:class:`FileNotFoundError`, :class:`PermissionError`, :class:`IsADirectoryError`,
    :class:`NotARegularFileError`, :class:`FileTooLargeError`, another :class:`OSError`, or
    :class:`ValueError` for a name the system refuses).

    Within :func:`~mdpp_opt.readers.from_bytes.instance_from_bytes` the file comes from
    :data:`GIVEN_FILES` instead, with the same outcome it had where it was read.
    """
    given = GIVEN_FILES.get()
    if given is not None:
        content = given.get(given_key(file))
        if content is None:
            raise FileNotFoundError(2, "No such file or directory", str(file))
        if isinstance(content, Exception):
            raise content
        if len(content) > limit:
            raise FileTooLargeError(str(file))
        return content
    info = file.stat()
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(21, "Is a directory", str(file))
    if not stat.S_ISREG(info.st_mode):
        raise NotARegularFileError(str(file))
    if info.st_size > limit:
        raise FileTooLargeError(str(file))
    with file.open("rb") as stream:
        data = stream.read(limit + 1)
    if len(data) > limit:
        raise FileTooLargeError(str(file))
    return data


def given_key(file: str | os.PathLike[str]) -> str:
    """How :data:`GIVEN_FILES` names a file: its path as the reader forms it, normalised."""
    return os.path.normpath(os.fspath(file))


def _size(limit: int) -> str:
    """``256 MiB``, or ``1000 bytes`` for limits that are not whole MiB."""
    return f"{limit >> 20} MiB" if limit >= 1 << 20 and limit % (1 << 20) == 0 else f"{limit} bytes"


def _display(file: Path) -> str:
    """The file name as messages show it: quoted and escaped if it holds control characters,
    so that an error stays one line whatever the name."""
    text = str(file)
    return text if text.isprintable() else repr(text)


def decode_json(text: str) -> Any:
    """``json.loads`` whose failures (syntax, absurd nesting) become :class:`InstanceError`."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InstanceError(
            f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}", "file"
        ) from None
    except RecursionError:
        raise InstanceError("invalid JSON: nested too deeply", "file") from None
