"""Shortest distances between terminals (the paper's matrix F) and the paths behind them."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import coo_array, csr_array
from scipy.sparse.csgraph import dijkstra

from mdpp_opt.errors import UnreachableError
from mdpp_opt.geometry.freespace import FreeSpace, free_space_of
from mdpp_opt.geometry.visibility import VisibilityGraph, build_visibility_graph
from mdpp_opt.instance import Instance, format_point


@dataclass(frozen=True, eq=False)
class DistanceMatrix:
    """Terminal-to-terminal shortest distances with the means to expand them into paths.

    Attributes
    ----------
    labels
        ``"start"``, ``"task 0"`` … ``"task t-1"``, ``"end"``: the rows and columns of F.
    terminals
        ``(k, 2)`` terminal coordinates in the same order.
    distances
        ``(k, k)`` matrix F (symmetric, zero diagonal, triangle inequality holds).
    nodes
        ``(N, 2)`` coordinates of the graph nodes (corners and pinch points first, then the
        terminals).
    terminal_nodes
        ``(k,)`` graph node of each terminal (where its paths start).
    predecessors
        ``(k, N)`` shortest-path tree from each terminal (``-9999`` where none), or ``None``
        when free space is convex and every path is a straight segment.
    edges
        Number of edges in the visibility graph (0 when no graph was needed).
    target_nodes
        ``(k,)`` node where paths *to* each terminal end (terminals have a source and a target
        copy in the graph, see ``models/shortest_paths.md``); ``None``: the same as
        ``terminal_nodes``.
    """

    labels: tuple[str, ...]
    terminals: np.ndarray
    distances: np.ndarray
    nodes: np.ndarray
    terminal_nodes: np.ndarray
    predecessors: np.ndarray | None
    edges: int = 0
    target_nodes: np.ndarray | None = None
    _trees: dict[int, list[int]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        for array in (self.terminals, self.distances, self.nodes, self.terminal_nodes):
            array.flags.writeable = False
        if self.target_nodes is not None:
            self.target_nodes.flags.writeable = False
        if self.predecessors is not None:
            self.predecessors.flags.writeable = False

    @property
    def size(self) -> int:
        return len(self.terminals)

    def path(self, i: int, j: int) -> np.ndarray:
        """The shortest polyline from terminal ``i`` to terminal ``j``, as ``(m, 2)`` points."""
        a, b = self.terminals[i], self.terminals[j]
        if a[0] == b[0] and a[1] == b[1]:
            return np.array([a])
        if self.predecessors is None:
            return np.array([a, b])
        # Walking a Python list is several times faster than indexing numpy scalars, and plans
        # expand many legs from the same few sources.
        tree = self._trees.get(i)
        if tree is None:
            tree = self._trees[i] = self.predecessors[i].tolist()
        targets = self.terminal_nodes if self.target_nodes is None else self.target_nodes
        source, node = int(self.terminal_nodes[i]), int(targets[j])
        chain = [node]
        while node != source:
            node = tree[node]
            if node < 0:
                raise UnreachableError(f"{self.labels[j]} cannot be reached from {self.labels[i]}")
            chain.append(node)
        chain.reverse()
        return self.nodes[chain]


def distance_matrix(
    instance: Instance,
    free: FreeSpace | None = None,
    timings: dict[str, float] | None = None,
) -> DistanceMatrix:
    """Build F for ``instance``: free space, reduced visibility graph, Dijkstra from terminals.

    Parameters
    ----------
    instance
        The problem.
    free
        Its free space, if the caller built it; otherwise the one remembered for this instance
        object (built by :func:`~mdpp_opt.readers.load_instance`), or a new one.
    timings
        If given, receives the seconds spent on ``"graph"`` (free space and visibility graph)
        and ``"distances"`` (Dijkstra).

    Raises
    ------
    InstanceError
        If a terminal lies outside free space.
    UnreachableError
        Naming the first terminal that cannot be reached from the start.
    """
    if instance.graph is not None:
        # A route graph: the robot drives its edges, there is no free space to build.
        from mdpp_opt.geometry.graph_distances import graph_distance_matrix

        return graph_distance_matrix(instance, timings)  # type: ignore[return-value]
    started = time.perf_counter()
    free = free if free is not None else free_space_of(instance)
    free_done = time.perf_counter()
    terminals = np.asarray(instance.terminals, dtype=float)
    labels = tuple(instance.terminal_label(i) for i in range(len(terminals)))
    matrix = terminal_distances(free, terminals, labels, timings)
    if timings is not None:
        # The graph stage includes building free space, as the plan's timings report it.
        timings["graph"] += free_done - started
    check_reachable(instance, matrix.distances[0], labels)
    return matrix


def terminal_distances(
    free: FreeSpace,
    terminals: np.ndarray,
    labels: tuple[str, ...] | None = None,
    timings: dict[str, float] | None = None,
) -> DistanceMatrix:
    """F over ``terminals`` in ``free``, with ``inf`` where a pair is cut off (no check).

    Parameters
    ----------
    free
        The free space the terminals lie in.
    terminals
        ``(k, 2)`` points, in the order of F's rows.
    labels
        Row names; ``"terminal i"`` when not given.
    timings
        If given, receives ``"graph"`` and ``"distances"`` seconds.
    """
    started = time.perf_counter()
    terminals = np.asarray(terminals, dtype=float).reshape(-1, 2)
    k = len(terminals)
    labels = labels if labels is not None else tuple(f"terminal {i}" for i in range(k))
    if (
        len(free.corners) == 0
        and len(free.pinches) == 0
        and isinstance(free.region, shapely.Polygon)
    ):
        # No reflex corner and one piece: free space is convex, every pair sees each other.
        _record(timings, started, time.perf_counter())
        return DistanceMatrix(
            labels, terminals, _pairwise(terminals), terminals.copy(), np.arange(k), None
        )
    graph = build_visibility_graph(free, terminals)
    graph_done = time.perf_counter()
    adjacency, nodes, sources, targets = _leaf_terminal_graph(graph, terminals)
    dist, pred = dijkstra(adjacency, directed=True, indices=sources, return_predecessors=True)
    distances = dist[:, targets]
    # Coincident terminals (a task on the start, duplicate tasks) are zero apart whatever the
    # graph says.
    same = np.all(terminals[:, None, :] == terminals[None, :, :], axis=2)
    distances[same] = 0.0
    # Dijkstra is symmetric up to the order of float additions; make F exactly symmetric.
    distances = np.minimum(distances, distances.T)
    _record(timings, started, graph_done)
    return DistanceMatrix(
        labels, terminals, distances, nodes, sources, pred, len(graph.rows), targets
    )


def _leaf_terminal_graph(
    graph: VisibilityGraph, terminals: np.ndarray
) -> tuple[csr_array, np.ndarray, np.ndarray, np.ndarray]:
    """The directed graph Dijkstra runs on: terminals only as first and last nodes.

    A shortest path never bends at a terminal (a terminal on a corner has that corner's node
    beside it), so each terminal appears twice: a *source* copy with edges only out to what it
    sees, and a *target* copy with edges only in. Dijkstra from a source then never relaxes the
    edges of the other terminals, which dominate when there are many tasks and few obstacles.

    Returns the CSR adjacency, the node coordinates (corners and pinches, sources, targets),
    and the source and target node of each terminal.
    """
    n, k = graph.n_corners, len(terminals)
    rows, cols, lengths = graph.rows, graph.cols, graph.lengths
    sources = np.arange(n, n + k)
    targets = sources + k
    inner = cols < n  # rows < cols, and terminals follow the corners
    mixed = (rows < n) & ~inner
    direct = rows >= n
    # Corner to corner both ways; source -> corner -> target; source -> target for terminals
    # that see each other.
    c, t, w = rows[mixed], cols[mixed], lengths[mixed]
    a, b, v = rows[direct], cols[direct], lengths[direct]
    tail = np.concatenate([rows[inner], cols[inner], t, c, a, b])
    head = np.concatenate([cols[inner], rows[inner], c, t + k, b + k, a + k])
    weight = np.concatenate([lengths[inner], lengths[inner], w, w, v, v])
    size = n + 2 * k
    # Explicit zero-length edges (a terminal on a corner, corners shared by two rings) are kept
    # by the sparse format and count as edges for csgraph.
    adjacency = coo_array((weight, (tail, head)), shape=(size, size)).tocsr()
    nodes = np.concatenate([graph.nodes[:n], terminals, terminals])
    return adjacency, nodes, sources, targets


def _pairwise(points: np.ndarray) -> np.ndarray:
    """Euclidean distances between all points; ``hypot`` neither underflows nor overflows on
    extreme coordinate scales, where squaring the differences would."""
    diff = points[:, None, :] - points[None, :, :]
    return np.hypot(diff[..., 0], diff[..., 1])


def _record(timings: dict[str, float] | None, started: float, graph_done: float) -> None:
    if timings is not None:
        timings["graph"] = graph_done - started
        timings["distances"] = time.perf_counter() - graph_done


def check_reachable(instance: Instance, from_first: np.ndarray, labels: tuple[str, ...]) -> None:
    """Name the first terminal whose distance from terminal 0 (``from_first``) is infinite.

    Raises
    ------
    UnreachableError
        ``task 3 at (2, 5) cannot be reached from the start: obstacles cut it off``.
    """
    unreachable = np.flatnonzero(~np.isfinite(from_first))
    if len(unreachable) == 0:
        return
    index = int(unreachable[0])
    where = f"{labels[index]} at {format_point(instance.terminals[index])}"
    # Every terminal must share the first robot's free space: one floor, one fleet.
    origin = "the start" if labels[0] == "start" else labels[0]
    raise UnreachableError(
        f"{where} cannot be reached from {origin}: obstacles cut it off", labels[index]
    )
