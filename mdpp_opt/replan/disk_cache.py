"""Geometry caches behind one interface: ``get(key, build)``.

:class:`GeometryCache` is the interface the pipeline's stages use (``get`` returns the value
stored under ``key``, or builds, stores and returns it); :class:`MemoryCache` keeps values in a
long-lived process, :class:`DiskCache` across processes, in files under the user cache
directory (:func:`default_directory`).

The disk cache is safe by construction rather than by locking:

- *content-hash keys*: a key is the hash of everything the value depends on (the map's cells,
  the robot radius, the code that builds it), so a changed map or radius is a different key
  and a stale entry is never read for it;
- *atomic writes*: a value goes to a temporary file in the cache directory, then
  :func:`os.replace` puts it in place: a reader sees a whole old file or a whole new one, and
  two writers of the same key write the same content;
- *verified reads*: each file holds its key, its kind, its payload's size and CRC-32 (a
  checksum against torn or damaged files; the key is already the content hash, and a CRC reads
  the corner tables of a large map twice as fast as SHA-256 would); a file that is truncated,
  corrupt, of another key or another format version is a miss (it is built again and
  replaced), never an error.

Values stored on disk are :class:`Storable`: plain numpy arrays in and out, no pickle (a cache
file is data, never code).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
import threading
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np

logger = logging.getLogger(__name__)

T = TypeVar("T")

MAGIC = b"MDPP-CACHE\n"
FORMAT_VERSION = 2
MAX_BYTES = 2 * 2**30
"""Most bytes the disk cache keeps; beyond it the least recently used files go."""


class GeometryCache(Protocol):
    """Where geometry stages keep what they built (the pipeline's interface)."""

    def get(self, key: str, build: Callable[[], T]) -> T:
        """The value under ``key``; built with ``build()`` and stored when there is none."""
        ...


class MemoryCache:
    """Values kept in this process (thread-safe; a long-lived process, e.g. a server)."""

    def __init__(self) -> None:
        self._values: dict[str, object] = {}
        self._lock = threading.Lock()

    def get(self, key: str, build: Callable[[], T]) -> T:
        with self._lock:
            if key in self._values:
                return self._values[key]  # type: ignore[return-value]
        value = build()
        with self._lock:
            return self._values.setdefault(key, value)  # type: ignore[return-value]

    def __len__(self) -> int:
        return len(self._values)


@runtime_checkable
class Storable(Protocol):
    """A value the disk cache can write: a kind and named arrays, and back."""

    kind: ClassVar[str]

    def to_arrays(self) -> dict[str, np.ndarray]: ...

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> Storable: ...


def default_directory() -> Path:
    """``$XDG_CACHE_HOME/mdpp-opt``, or ``~/.cache/mdpp-opt``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mdpp-opt"


class DiskCache:
    """Values in files under ``directory`` (default :func:`default_directory`), one per key,
    with a :class:`MemoryCache` in front (a process reads each file at most once).

    Parameters
    ----------
    directory
        Where the files go; created when first written. When it cannot be written, values
        are still built and returned, and kept in memory only.
    kinds
        The :class:`Storable` classes it may read back, by their ``kind``.
    max_bytes
        Size above which the least recently used files are removed after a write.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str] | None = None,
        kinds: tuple[type[Storable], ...] = (),
        max_bytes: int = MAX_BYTES,
    ) -> None:
        self.directory = Path(directory) if directory is not None else default_directory()
        self.kinds = {kind.kind: kind for kind in kinds}
        self.max_bytes = max_bytes
        self.memory = MemoryCache()
        self.hits = 0
        self.misses = 0

    def get(self, key: str, build: Callable[[], T]) -> T:
        def load_or_build() -> T:
            value = self._read(key)
            if value is not None:
                self.hits += 1
                return value  # type: ignore[return-value]
            self.misses += 1
            built = build()
            if isinstance(built, Storable) and built.kind in self.kinds:
                self._write(key, built)
            return built

        return self.memory.get(key, load_or_build)

    def path(self, key: str) -> Path:
        """The file of ``key`` (keys are hex digests, safe as file names)."""
        safe = "".join(c for c in key if c.isalnum() or c in "-_")
        return self.directory / f"{safe}.bin"

    def _read(self, key: str) -> Storable | None:
        file = self.path(key)
        try:
            with open(file, "rb") as handle:
                data = handle.read()
        except OSError:
            return None
        try:
            value = self._decode(key, data)
        except (ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
            logger.info("cache file %s is unusable (%s); building it again", file, exc)
            return None
        with contextlib.suppress(OSError):
            os.utime(file)  # recently used: the last to be evicted
        return value

    def _decode(self, key: str, data: bytes) -> Storable:
        if not data.startswith(MAGIC):
            raise ValueError("not a cache file")
        at = len(MAGIC)
        size = int.from_bytes(data[at : at + 8], "little")
        header = json.loads(data[at + 8 : at + 8 + size].decode("utf-8"))
        payload = memoryview(data)[at + 8 + size :]
        if header.get("version") != FORMAT_VERSION or header.get("key") != key:
            raise ValueError("another key or format version")
        if len(payload) != header["bytes"]:
            raise ValueError("truncated")
        if zlib.crc32(payload) != header["crc32"]:
            raise ValueError("checksum mismatch")
        kind = self.kinds[header["kind"]]
        arrays = {}
        for name, dtype, shape, offset, nbytes in header["arrays"]:
            array = np.frombuffer(payload[offset : offset + nbytes], dtype=np.dtype(dtype))
            arrays[name] = array.reshape(shape)
        return kind.from_arrays(arrays)

    def _write(self, key: str, value: Storable) -> None:
        arrays = {name: np.ascontiguousarray(a) for name, a in value.to_arrays().items()}
        table, offset = [], 0
        for name, array in arrays.items():
            table.append([name, array.dtype.str, list(array.shape), offset, array.nbytes])
            offset += array.nbytes
        crc = 0
        for array in arrays.values():
            crc = zlib.crc32(_raw(array), crc)
        header = json.dumps(
            {
                "version": FORMAT_VERSION,
                "key": key,
                "kind": value.kind,
                "arrays": table,
                "bytes": offset,
                "crc32": crc,
            }
        ).encode("utf-8")
        target = self.path(key)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(prefix=".tmp-", dir=self.directory)
        except OSError as exc:
            logger.info("cannot write the cache in %s (%s)", self.directory, exc)
            return
        try:
            with os.fdopen(handle, "wb") as out:
                out.write(MAGIC)
                out.write(len(header).to_bytes(8, "little"))
                out.write(header)
                for array in arrays.values():
                    out.write(_raw(array))
            os.replace(temporary, target)  # atomic: readers see the old file or this one
        except OSError as exc:
            logger.info("cannot write cache file %s (%s)", target, exc)
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            return
        self._evict()

    def _evict(self) -> None:
        """Remove the least recently used files while the directory holds too many bytes."""
        try:
            files = [
                (entry.stat().st_mtime, entry.stat().st_size, Path(entry.path))
                for entry in os.scandir(self.directory)
                if entry.is_file() and entry.name.endswith(".bin")
            ]
        except OSError:
            return
        total = sum(size for _, size, _ in files)
        for _, size, file in sorted(files):
            if total <= self.max_bytes:
                break
            try:
                file.unlink()
            except OSError:
                continue
            total -= size


def content_key(*parts: bytes | str) -> str:
    """A SHA-256 hex digest of ``parts`` (each length-prefixed, so they cannot run together)."""
    digest = hashlib.sha256()
    for part in parts:
        data = part.encode("utf-8") if isinstance(part, str) else part
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def _raw(array: np.ndarray) -> np.ndarray:
    """The bytes of a C-contiguous array, as a flat ``uint8`` view (empty arrays too)."""
    return array.reshape(-1).view(np.uint8)
