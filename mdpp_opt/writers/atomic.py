"""Write output files atomically: a reader sees the old file or the whole new one, never half.

A payload is first *staged*: written to a temporary file beside its target and flushed to disk;
*committing* renames it over the target. :func:`write_atomic` does both for one file;
:mod:`mdpp_opt.writers.outputs` stages several before committing any.

The result is the file a plain ``open(path, "w")`` would have left, in two respects:

- **Mode.** A target that exists keeps its mode. A new file gets the mode ``open()`` gives it,
  because the temporary file is created by ``os.open(..., 0o666)`` and the kernel applies the
  umask (or the directory's default ACL) itself. The umask is never read: ``os.umask`` can only
  read it by setting it, and for that moment every other thread of the process would create its
  files with the temporary mask.
- **Symbolic links.** A target that is a link is resolved first: the temporary file goes beside
  the file the link points to and replaces that one, so the link stays a link (``os.replace`` on
  the link itself would put a regular file in its place).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path

from mdpp_opt.errors import OutputError

_NEW_FILE_MODE = 0o666
"""What ``open()`` asks for when it creates a file; the kernel then takes the umask off."""

_PRIVATE_MODE = 0o600
"""The temporary file's mode until it gets the mode of the file it will replace."""

_NAME_ATTEMPTS = 100


@dataclass(frozen=True)
class StagedFile:
    """A payload written to its temporary file, waiting to be renamed over its target.

    Parameters
    ----------
    target
        The path as the caller gave it (named in error messages).
    real
        The file that will be replaced: ``target`` with every symbolic link resolved.
    temporary
        The complete, flushed temporary file beside ``real``.
    """

    target: Path
    real: Path
    temporary: Path

    def commit(self) -> None:
        """Rename the temporary file over the target.

        Raises
        ------
        OutputError
            If the rename fails (the temporary file is removed).
        """
        try:
            os.replace(self.temporary, self.real)
        except OSError as exc:
            self.discard()
            raise _output_error(self.target, exc) from None
        except BaseException:
            self.discard()
            raise

    def discard(self) -> None:
        """Remove the temporary file; the target is left as it was."""
        with contextlib.suppress(OSError):
            self.temporary.unlink(missing_ok=True)


def stage(path: str | os.PathLike[str], data: bytes | str) -> StagedFile:
    """Write ``data`` (text as UTF-8) to a temporary file beside ``path`` and flush it to disk.

    Nothing at ``path`` changes until :meth:`StagedFile.commit`; on any failure here (including
    Ctrl-C) the temporary file is removed again.

    Raises
    ------
    OutputError
        If the file cannot be written (missing directory, ``path`` is a directory, disk full,
        permission denied), naming the file.
    """
    target = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    real = Path(os.path.realpath(target))
    try:
        if real.is_dir():
            raise OutputError(f"cannot write {str(target)!r}: it is a directory", str(target))
        mode = _existing_mode(real)
        handle, temporary = _create_temporary(
            real, _NEW_FILE_MODE if mode is None else _PRIVATE_MODE
        )
    except OSError as exc:
        raise _output_error(target, exc) from None
    staged = StagedFile(target, real, temporary)
    try:
        with os.fdopen(handle, "wb") as stream:
            if mode is not None:
                # Some file systems (FAT, some network mounts) refuse chmod; the content matters
                # more than the mode there.
                with contextlib.suppress(OSError):
                    os.fchmod(stream.fileno(), mode)
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())
    except OSError as exc:
        staged.discard()
        raise _output_error(target, exc) from None
    except BaseException:
        staged.discard()
        raise
    return staged


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``.

    The temporary file is flushed to disk before the rename, so a crash leaves either the old
    file or the complete new one; on any failure (including Ctrl-C) it is removed again. An
    existing file keeps its mode, and a symbolic link stays a link to the rewritten file.

    Raises
    ------
    OutputError
        If the file cannot be written (missing directory, ``path`` is a directory, disk full,
        permission denied), naming the file.
    """
    stage(path, data).commit()


def _existing_mode(real: Path) -> int | None:
    """The permission bits of ``real``, or ``None`` if there is no such file yet."""
    try:
        return stat.S_IMODE(os.stat(real).st_mode)
    except FileNotFoundError:
        return None


def _create_temporary(real: Path, mode: int) -> tuple[int, Path]:
    """Create a new, uniquely named file beside ``real`` (``.name.XXXXXXXX.tmp``), open for writing.

    ``tempfile.mkstemp`` cannot be used: it always creates mode 0600, so the mode a new file
    should get would have to be computed from the umask.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    flags |= getattr(os, "O_BINARY", 0)
    for _ in range(_NAME_ATTEMPTS):
        candidate = real.with_name(f".{real.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(candidate, flags, mode), candidate
        except FileExistsError:
            continue
    raise FileExistsError(f"no unused temporary name beside {str(real)!r}")


def _output_error(target: Path, exc: OSError) -> OutputError:
    return OutputError(f"cannot write {str(target)!r}: {exc.strerror or exc}", str(target))
