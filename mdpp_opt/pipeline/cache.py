"""Geometry caches: what a long-lived process (the service, a replan) keeps of the maps it has
seen, so planning on one again skips its free space and its corner visibility graph.

A cache is anything with the :class:`GeometryCache` interface; :class:`MemoryCache` is the one
kept in memory, and a disk cache plugs in the same way. Entries are keyed by
:func:`geometry_key`, a hash of what the stage's result depends on, never by the instance
object or its file name: the same map under another name hits, an edited map misses.
"""

from __future__ import annotations

import hashlib
import struct
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance

T = TypeVar("T")

FREE_SPACE = "free space"
"""Stage name of the free space (:func:`mdpp_opt.geometry.freespace.build_free_space`)."""

CORNER_GRAPH = "corner graph"
"""Stage name of the visibility graph among free space's corners and pinch points alone
(:func:`mdpp_opt.geometry.visibility.build_visibility_graph` without terminals)."""

TERMINAL_DEPENDENT = frozenset({FREE_SPACE, CORNER_GRAPH})
"""Stages whose result depends on the terminals as well as the map (see :func:`geometry_key`)."""

KEY_VERSION = "mdpp-geometry-1"
"""Part of every key: bump it when a stage's result changes for the same input, so that a
disk cache filled by an older version misses instead of serving stale geometry."""


class GeometryCache(Protocol):
    """The interface the pipeline's geometry stages take a cache by."""

    def get(self, key: str, build: Callable[[], T]) -> T:
        """The value cached under ``key``; else ``build()``, stored under ``key`` and returned.

        A ``build`` that raises stores nothing (the error reaches the caller).
        """
        ...


class MemoryCache:
    """A :class:`GeometryCache` in memory: a dict, thread-safe, bounded by entries.

    The least recently used entry goes when a new one would exceed ``max_entries``. Builds of
    different keys run in parallel; concurrent requests for one key build it once (the others
    wait for it).

    Parameters
    ----------
    max_entries
        How many values it holds at most (at least 1). A free space and a corner graph are two
        entries per map and robot radius.
    """

    def __init__(self, max_entries: int = 32) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries must be at least 1, got {max_entries}")
        self.max_entries = max_entries
        self._values: OrderedDict[str, object] = OrderedDict()
        self._lock = threading.Lock()
        self._building: dict[str, threading.Lock] = {}
        self.hits = 0
        self.misses = 0

    def get(self, key: str, build: Callable[[], T]) -> T:
        """The value cached under ``key``, else ``build()`` stored and returned."""
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                self.hits += 1
                return self._values[key]  # type: ignore[return-value]
            gate = self._building.setdefault(key, threading.Lock())
        with gate:
            with self._lock:  # built by another thread while this one waited
                if key in self._values:
                    self._values.move_to_end(key)
                    self.hits += 1
                    return self._values[key]  # type: ignore[return-value]
            try:
                value = build()
            finally:
                with self._lock:
                    self._building.pop(key, None)
            with self._lock:
                self.misses += 1
                self._values[key] = value
                self._values.move_to_end(key)
                while len(self._values) > self.max_entries:
                    self._values.popitem(last=False)
            return value

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._values

    def clear(self) -> None:
        """Forget every entry."""
        with self._lock:
            self._values.clear()


def geometry_key(instance: Instance, stage: str) -> str:
    """The cache key of ``stage``'s result for ``instance``: a hex digest.

    It hashes the map's content (the bytes of the map_server YAML and image, and the decoded
    cells, resolution and origin; or the obstacle and boundary coordinates), the robot radius,
    the map options (``unknown``, and ``map_yaw`` where the instance has it) and the stage
    name. Names and file paths are not part of it.

    For :data:`FREE_SPACE` and :data:`CORNER_GRAPH` it also hashes what of the terminals their
    result depends on, so a key never serves geometry built for other terminals that would
    differ: the map's length scale (it sets the geometric tolerance) always; the bounding box
    of terminals and obstacles when there is no boundary (free space is then a box around
    them); and on an occupancy grid the terminals themselves (only the free components they
    reach are kept, and a terminal in a cell the radius blocks gets an exact patch). On a map
    with a boundary, new tasks inside it therefore reuse the geometry.

    Parameters
    ----------
    instance
        The instance.
    stage
        The stage's name, e.g. :data:`FREE_SPACE`.
    """
    digest = hashlib.blake2b(digest_size=20)

    def put(tag: str, data: bytes) -> None:
        # Length-prefixed, so that no two different inputs concatenate to the same bytes.
        digest.update(tag.encode())
        digest.update(struct.pack("<Q", len(data)))
        digest.update(data)

    put("version", KEY_VERSION.encode())
    put("stage", stage.encode())
    put("radius", _floats([instance.robot_radius]))
    put("metric", instance.metric.encode())
    put("unknown", b"free" if instance.unknown_free else b"blocked")
    put("map_yaw", repr(getattr(instance, "map_yaw", None)).encode())
    put("obstacles", b"".join(_floats(_flat(ring)) + b";" for ring in instance.obstacles))
    put("boundary", b"" if instance.boundary is None else _floats(_flat(instance.boundary)))
    grid = instance.grid
    if grid is not None:
        for name in (grid.source, grid.image):
            put("file", _file_bytes(name, instance.source))
        put("cells", grid.state.tobytes() + repr(grid.state.shape).encode())
        put("frame", _floats([grid.resolution, *grid.origin]))
        put("mode", repr((grid.mode, grid.negate, grid.occupied_thresh, grid.free_thresh)).encode())
    if stage in TERMINAL_DEPENDENT:
        from mdpp_opt.geometry.freespace import map_extent

        put("extent", _floats([map_extent(instance)]))
        terminals = list(instance.terminals)
        if grid is not None:
            put("terminals", _floats(_flat(terminals)))
        elif instance.boundary is None:
            points = [*terminals, *(p for ring in instance.obstacles for p in ring)]
            xs, ys = [p[0] for p in points], [p[1] for p in points]
            put("box", _floats([min(xs), min(ys), max(xs), max(ys)]))
    return digest.hexdigest()


def _floats(values: Iterable[float]) -> bytes:
    values = [float(v) for v in values]
    return struct.pack(f"<{len(values)}d", *values)


def _flat(points: Iterable[tuple[float, float]]) -> list[float]:
    return [float(c) for p in points for c in p]


def _file_bytes(name: str, instance_source: str | None) -> bytes:
    """The file's bytes (the YAML is named relative to the instance file), or nothing if it
    cannot be read: the decoded cells are hashed too, so the key stays exact either way."""
    path = Path(name)
    candidates = [path]
    if not path.is_absolute() and instance_source:
        candidates.insert(0, Path(instance_source).parent / path)
    for candidate in candidates:
        try:
            return candidate.read_bytes()
        except OSError:
            continue
    return b""
