"""nav2_route graphs (GeoJSON) to :class:`RouteGraph`, read as Nav2's route server reads them.

The rules follow nav2_route's ``GeoJsonGraphFileLoader`` (``geojson_graph_file_loader.cpp``):

- the file is a FeatureCollection; a ``Point`` feature is a node, a ``LineString`` or
  ``MultiLineString`` feature is an edge, features of other geometry types are ignored;
- a node has an integer ``properties.id`` and its position in ``geometry.coordinates``
  (x, y; a z is ignored), optionally ``properties.frame`` (only the map frame is planned here:
  Nav2 would transform other frames through TF, which a file does not have);
- an edge has integer ``id``, ``startid`` and ``endid`` and leads from its start node to its
  end node only (a two-way corridor is two edges); a ``startid`` or ``endid`` that names no
  node is an error, as upstream;
- the graph needs nodes and edges (upstream: "does not contain nodes or edges").

Where upstream is silent or lenient this reader is strict, so that every leg's ids mean one
thing: a node id or edge id that appears twice is an error (upstream silently keeps the last
node), and so is a negative id (upstream stores them unsigned). An edge's ``cost``, when
given, is a non-negative number and is its length for planning; without one its length is
the straight distance between its nodes, as nav2_route's default ``DistanceScorer`` (weight 1,
no speed limit) scores it. Operations and other metadata are ignored.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mdpp_opt.errors import InstanceError
from mdpp_opt.readers.fields import MAX_MAGNITUDE

MAX_GRAPH_BYTES = 256 * 1024 * 1024
"""Largest graph file read (the instance files' own limit)."""

EDGE_TYPES = ("LineString", "MultiLineString")

MAX_ID = 2**32 - 1
"""Largest node or edge id: nav2_route stores ids as ``unsigned int``."""


@dataclass(frozen=True, eq=False)
class RouteGraph:
    """A directed route graph: nodes with positions and ids, edges with ids and lengths.

    Attributes
    ----------
    source
        The file as the instance named it (messages say ``graph <basename>``).
    node_ids
        ``(n,)`` the nodes' own ids, in file order (node ``index`` is a position here).
    xy
        ``(n, 2)`` node positions in the map frame.
    edge_ids
        ``(m,)`` the edges' own ids.
    tails, heads
        ``(m,)`` node indices each edge leads from and to.
    lengths
        ``(m,)`` each edge's length for planning (its ``cost``, else the straight distance
        between its nodes).
    """

    source: str
    node_ids: np.ndarray
    xy: np.ndarray
    edge_ids: np.ndarray
    tails: np.ndarray
    heads: np.ndarray
    lengths: np.ndarray

    def __post_init__(self) -> None:
        for array in (self.node_ids, self.xy, self.edge_ids, self.tails, self.heads, self.lengths):
            array.flags.writeable = False

    @property
    def name(self) -> str:
        """``graph.geojson``: the file's name, as messages cite it."""
        return self.source.replace("\\", "/").rsplit("/", 1)[-1]

    @property
    def label(self) -> str:
        return f"graph {self.name}"

    def index_of(self, node_id: int) -> int | None:
        """The index of the node with id ``node_id``, or ``None``."""
        found = np.flatnonzero(self.node_ids == node_id)
        return int(found[0]) if len(found) else None

    def nearest(self, point: tuple[float, float]) -> tuple[int, float]:
        """The node nearest ``point`` (the first in file order among equals) and its distance."""
        gaps = np.hypot(self.xy[:, 0] - point[0], self.xy[:, 1] - point[1])
        index = int(np.argmin(gaps))
        return index, float(gaps[index])


def read_route_graph(path: Path, shown: str) -> RouteGraph:
    """Read and check a nav2_route GeoJSON graph file.

    Parameters
    ----------
    path
        The file to read.
    shown
        The file as the instance named it (kept as :attr:`RouteGraph.source`).

    Raises
    ------
    InstanceError
        ``graph <name>: ...`` naming the first offending feature.
    """
    from mdpp_opt.readers import _read_text
    from mdpp_opt.readers.json_instance import decode_json

    label = f"graph {Path(shown.replace(chr(92), '/')).name or shown}"
    text = _read_text(
        path,
        label=label,
        what="a route graph file",
        limit=MAX_GRAPH_BYTES,
        missing=f"{label}: no such file (looked for {path})",
    )
    try:
        data = decode_json(text)
    except InstanceError as exc:
        raise InstanceError(f"{label}: {exc}", "graph") from None
    return route_graph_from_mapping(data, shown, label)


def route_graph_from_mapping(data: Any, shown: str, label: str | None = None) -> RouteGraph:
    """A :class:`RouteGraph` from decoded nav2_route GeoJSON (see the module notes)."""
    label = label or f"graph {shown}"
    if not isinstance(data, Mapping) or data.get("type") != "FeatureCollection":
        raise InstanceError(f"{label} must be a GeoJSON FeatureCollection", "graph")
    features = data.get("features")
    if not isinstance(features, list):
        raise InstanceError(f"{label} has no list of 'features'", "graph")
    node_ids: list[int] = []
    xy: list[tuple[float, float]] = []
    node_feature: dict[int, int] = {}
    edges: list[tuple[int, int, int, float | None, int]] = []
    edge_feature: dict[int, int] = {}
    for number, feature in enumerate(features):
        where = f"{label} feature {number}"
        if not isinstance(feature, Mapping) or not isinstance(feature.get("geometry"), Mapping):
            raise InstanceError(f"{where} has no geometry object", "graph")
        kind = feature["geometry"].get("type")
        properties = feature.get("properties")
        if kind != "Point" and kind not in EDGE_TYPES:
            continue  # as upstream: only points and lines make the graph
        if not isinstance(properties, Mapping):
            raise InstanceError(f"{where} has no properties object", "graph")
        if kind == "Point":
            node = _identifier(properties, "id", f"{where} (a node)")
            if node in node_feature:
                raise InstanceError(
                    f"{label}: node id {node} appears twice (features {node_feature[node]}"
                    f" and {number})",
                    "graph",
                )
            frame = properties.get("frame", "map")
            if frame not in ("map", ""):
                raise InstanceError(
                    f"{label}: node {node} is in frame {_short(frame)}; only the map frame"
                    " is planned (Nav2 would transform it through TF)",
                    "graph",
                )
            node_feature[node] = number
            node_ids.append(node)
            xy.append(_position(feature["geometry"].get("coordinates"), f"{label}: node {node}"))
        else:
            edge = _identifier(properties, "id", f"{where} (an edge)")
            if edge in edge_feature:
                raise InstanceError(
                    f"{label}: edge id {edge} appears twice (features {edge_feature[edge]}"
                    f" and {number})",
                    "graph",
                )
            edge_feature[edge] = number
            start = _identifier(properties, "startid", f"{label}: edge {edge}")
            end = _identifier(properties, "endid", f"{label}: edge {edge}")
            cost = properties.get("cost")
            if cost is not None:
                cost = _cost(cost, f"{label}: edge {edge} cost")
            edges.append((edge, start, end, cost, number))
    if not node_ids:
        raise InstanceError(f"{label} has no nodes (Point features)", "graph")
    if not edges:
        raise InstanceError(f"{label} has no edges (LineString features)", "graph")
    index = {node: i for i, node in enumerate(node_ids)}
    positions = np.asarray(xy, dtype=float)
    tails, heads, lengths = [], [], []
    for edge, start, end, cost, _ in edges:
        for role, node in (("starts", start), ("ends", end)):
            if node not in index:
                raise InstanceError(
                    f"{label}: edge {edge} {role} at node {node}, which the graph does not have",
                    "graph",
                )
        tail, head = index[start], index[end]
        tails.append(tail)
        heads.append(head)
        if cost is None:
            dx, dy = positions[head] - positions[tail]
            cost = math.hypot(dx, dy)
        lengths.append(cost)
    return RouteGraph(
        source=shown,
        node_ids=np.asarray(node_ids, dtype=np.int64),
        xy=positions,
        edge_ids=np.asarray([edge for edge, *_ in edges], dtype=np.int64),
        tails=np.asarray(tails, dtype=np.int64),
        heads=np.asarray(heads, dtype=np.int64),
        lengths=np.asarray(lengths, dtype=float),
    )


def _identifier(properties: Mapping[str, Any], key: str, where: str) -> int:
    value = properties.get(key)
    if value is None:
        raise InstanceError(f"{where} has no '{key}'", "graph")
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_ID:
        raise InstanceError(
            f"{where}: {key} must be a whole number from 0 to {MAX_ID}, got {_short(value)}",
            "graph",
        )
    return value


def _position(value: Any, where: str) -> tuple[float, float]:
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) < 2
        or not all(_finite(v) for v in value[:2])
    ):
        raise InstanceError(
            f"{where} must have coordinates [x, y] of finite numbers, got {_short(value)}",
            "graph",
        )
    x, y = float(value[0]), float(value[1])
    if max(abs(x), abs(y)) > MAX_MAGNITUDE:
        raise InstanceError(f"{where} lies beyond {MAX_MAGNITUDE:g}", "graph")
    return x, y


def _cost(value: Any, where: str) -> float:
    if not _finite(value) or float(value) < 0:
        raise InstanceError(
            f"{where} must be a finite number of at least 0, got {_short(value)}", "graph"
        )
    return float(value)


def _finite(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
