"""F over a route graph: shortest directed paths between terminals along the graph's edges.

On a nav2_route graph (:mod:`mdpp_opt.readers.route_graph`) the robot moves only along edges,
each one way. ``F[i, j]`` is the length of the shortest directed path from terminal ``i``'s
node to terminal ``j``'s, by Dijkstra from the distinct terminal nodes
(``scipy.sparse.csgraph.dijkstra`` over the edges, parallel edges reduced to the shortest),
with the predecessors that give each leg's nodes and edges. F is generally asymmetric; when
every edge has a reverse edge of the same length, F is made exactly symmetric (it is so in
exact arithmetic) so the solvers that need symmetry apply.

Arcs no route can use (into a robot's start, out of an open route's end, between two robots'
starts or ends) may have no path; the solvers never take them, and the matrix they get must be
finite, so such an arc gets the length of its reverse, else the longest finite arc: harmless for
every bound, as a bound only ever lower-bounds the arcs a route takes.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from mdpp_opt.errors import UnreachableError
from mdpp_opt.instance import Instance
from mdpp_opt.readers.route_graph import RouteGraph


@dataclass(frozen=True, eq=False)
class GraphDistanceMatrix:
    """Terminal-to-terminal shortest directed distances over a route graph, with their paths.

    Attributes
    ----------
    labels
        The terminals' names (``start``, ``task 0``, ..., ``end``), the rows and columns of F.
    terminals
        ``(k, 2)`` terminal coordinates (their nodes' positions).
    distances
        ``(k, k)`` F: finite, zero diagonal, generally asymmetric.
    graph
        The route graph.
    terminal_nodes
        ``(k,)`` the graph node index of each terminal.
    predecessors
        ``(s, n)`` Dijkstra's predecessor per source node (row ``source_row[i]`` for
        terminal ``i``).
    source_row
        ``(k,)`` the row of ``predecessors`` for each terminal.
    arc_edges
        The edge index used for each ``(tail, head)`` pair of nodes (the shortest parallel
        edge).
    """

    labels: tuple[str, ...]
    terminals: np.ndarray
    distances: np.ndarray
    graph: RouteGraph
    terminal_nodes: np.ndarray
    predecessors: np.ndarray
    source_row: np.ndarray
    arc_edges: dict[tuple[int, int], int]
    edges: int = 0
    _chains: dict[tuple[int, int], list[int]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        for array in (self.terminals, self.distances, self.terminal_nodes, self.predecessors):
            array.flags.writeable = False

    @property
    def size(self) -> int:
        return len(self.terminals)

    def node_chain(self, i: int, j: int) -> list[int]:
        """Node indices along the shortest path from terminal ``i`` to terminal ``j``."""
        key = (i, j)
        chain = self._chains.get(key)
        if chain is not None:
            return chain
        source, node = int(self.terminal_nodes[i]), int(self.terminal_nodes[j])
        tree = self.predecessors[self.source_row[i]]
        chain = [node]
        while node != source:
            node = int(tree[node])
            if node < 0:
                raise UnreachableError(
                    f"{self.labels[j]} cannot be reached from {self.labels[i]} along"
                    f" {self.graph.label}'s edges"
                )
            chain.append(node)
        chain.reverse()
        self._chains[key] = chain
        return chain

    def path(self, i: int, j: int) -> np.ndarray:
        """The leg from terminal ``i`` to ``j`` as ``(m, 2)`` node positions."""
        return self.graph.xy[self.node_chain(i, j)]

    def leg_ids(self, i: int, j: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The graph's own node ids and edge ids along the leg from ``i`` to ``j`` (what
        nav2_route's ComputeAndTrackRoute takes as start and goal ids, and what it drives)."""
        chain = self.node_chain(i, j)
        nodes = tuple(int(self.graph.node_ids[n]) for n in chain)
        edges = tuple(
            int(self.graph.edge_ids[self.arc_edges[a, b]]) for a, b in itertools.pairwise(chain)
        )
        return nodes, edges


def graph_distance_matrix(
    instance: Instance, timings: dict[str, float] | None = None
) -> GraphDistanceMatrix:
    """F of a route-graph instance (see the module notes).

    Raises
    ------
    UnreachableError
        Naming the first pair of terminals a route may need that has no directed path: a
        task a robot's start cannot reach, a task that cannot reach a robot's end, two tasks
        of which one cannot reach the other, or (fleets) a robot's start that cannot reach its
        end.
    """
    started = time.perf_counter()
    graph = instance.graph
    assert graph is not None
    adjacency, arc_edges = _adjacency(graph)
    graph_done = time.perf_counter()
    labels = tuple(instance.terminal_label(i) for i in range(len(instance.terminals)))
    nodes = np.asarray([instance.graph_node(point) for point in instance.terminals], dtype=np.int64)
    sources, source_row = np.unique(nodes, return_inverse=True)
    from_sources, predecessors = dijkstra(
        adjacency, directed=True, indices=sources, return_predecessors=True
    )
    distances = from_sources[source_row][:, nodes]
    np.fill_diagonal(distances, 0.0)
    if _two_way(graph):
        distances = np.minimum(distances, distances.T)
    _check_needed_arcs(instance, distances, labels, nodes, graph)
    distances = _filled_unused_arcs(distances)
    if timings is not None:
        timings["graph"] = graph_done - started
        timings["distances"] = time.perf_counter() - graph_done
    return GraphDistanceMatrix(
        labels=labels,
        terminals=graph.xy[nodes].copy(),
        distances=distances,
        graph=graph,
        terminal_nodes=nodes,
        predecessors=predecessors,
        source_row=source_row.astype(np.int64),
        arc_edges=arc_edges,
        edges=len(graph.edge_ids),
    )


def _adjacency(graph: RouteGraph) -> tuple[csr_array, dict[tuple[int, int], int]]:
    """The graph as a CSR matrix of arc lengths (parallel edges: the shortest; self-loops
    dropped) and the edge behind each arc."""
    n = len(graph.node_ids)
    keep = graph.tails != graph.heads
    edge = np.flatnonzero(keep)
    # Sort by (tail, head, length): the first of each pair is its shortest edge.
    order = np.lexsort((graph.lengths[edge], graph.heads[edge], graph.tails[edge]))
    edge = edge[order]
    tails, heads = graph.tails[edge], graph.heads[edge]
    first = np.ones(len(edge), dtype=bool)
    first[1:] = (tails[1:] != tails[:-1]) | (heads[1:] != heads[:-1])
    edge, tails, heads = edge[first], tails[first], heads[first]
    # Built as CSR directly (a COO conversion would sum duplicates and drop nothing else;
    # explicit zero lengths stay edges for csgraph).
    indptr = np.searchsorted(tails, np.arange(n + 1))
    adjacency = csr_array((graph.lengths[edge], heads, indptr), shape=(n, n))
    arcs = dict(zip(zip(tails.tolist(), heads.tolist(), strict=True), edge.tolist(), strict=True))
    return adjacency, arcs


def _two_way(graph: RouteGraph) -> bool:
    """Whether every edge has a reverse edge of exactly its length (then F is symmetric)."""
    forward = set(
        zip(graph.tails.tolist(), graph.heads.tolist(), graph.lengths.tolist(), strict=True)
    )
    return all((b, a, w) in forward for a, b, w in forward if a != b)


def _check_needed_arcs(
    instance: Instance,
    distances: np.ndarray,
    labels: tuple[str, ...],
    nodes: np.ndarray,
    graph: RouteGraph,
) -> None:
    """Refuse, naming the pair, an arc some route must be able to take that has no path."""
    starts, ends = instance.route_nodes()
    first, t = instance.first_task(), len(instance.tasks)
    tasks = range(first, first + t)

    def refuse(a: int, b: int) -> None:
        raise UnreachableError(
            f"{labels[b]} (node {graph.node_ids[nodes[b]]}) cannot be reached from"
            f" {labels[a]} (node {graph.node_ids[nodes[a]]}) along {graph.label}'s"
            " directed edges"
        )

    # Every route may take any task (the solvers know no reachability but F's), so each
    # route's start must reach every task, every task its end, and every task every other.
    for s, e in zip(starts, ends, strict=True):
        for task in tasks:
            if not np.isfinite(distances[s, task]):
                refuse(s, task)
            if not np.isfinite(distances[task, e]):
                refuse(task, e)
        if len(starts) > 1 and not np.isfinite(distances[s, e]):
            refuse(s, e)  # a robot may be given no task at all
    block = distances[first : first + t, first : first + t]
    bad = np.argwhere(~np.isfinite(block))
    if len(bad):
        a, b = bad[0]
        refuse(first + int(a), first + int(b))
    if t == 0 and not np.isfinite(distances[starts[0], ends[0]]):
        refuse(starts[0], ends[0])


def _filled_unused_arcs(distances: np.ndarray) -> np.ndarray:
    """F with every remaining infinite arc (one no route takes) set to its reverse's length,
    else the longest finite arc."""
    missing = ~np.isfinite(distances)
    if not missing.any():
        return distances
    filled = np.where(missing, distances.T, distances)
    still = ~np.isfinite(filled)
    if still.any():
        longest = float(np.max(distances[np.isfinite(distances)], initial=0.0))
        filled[still] = longest
    return filled
