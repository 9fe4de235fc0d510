"""Write output files atomically: a reader sees the old file or the whole new one, never half."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from mdpp_opt.errors import OutputError


def _default_mode() -> int:
    """``0o666`` less the process umask: the mode ``open()`` would have given a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``.

    The temporary file is flushed to disk before the rename, so a crash leaves either the old
    file or the complete new one; on any failure (including Ctrl-C) it is removed again.

    Raises
    ------
    OutputError
        If the file cannot be written (missing directory, ``path`` is a directory, disk full,
        permission denied), naming the file.
    """
    target = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    if target.is_dir():
        raise OutputError(f"cannot write {str(target)!r}: it is a directory", str(target))
    try:
        handle, temporary = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=".tmp", dir=target.parent
        )
    except OSError as exc:
        raise OutputError(
            f"cannot write {str(target)!r}: {exc.strerror or exc}", str(target)
        ) from None
    try:
        with contextlib.suppress(OSError):  # mkstemp makes 0600 files; plans are shared
            os.fchmod(handle, _default_mode())
        with os.fdopen(handle, "wb") as stream:
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except OSError as exc:
        Path(temporary).unlink(missing_ok=True)
        raise OutputError(
            f"cannot write {str(target)!r}: {exc.strerror or exc}", str(target)
        ) from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
