"""The paper's own n x n matrices over every node: E (visibility, eqs. 1-5) and F (Dijkstra).

For readers reproducing the paper on small maps. The planner itself never builds these: it uses
the reduced visibility graph and runs Dijkstra from the terminals only (``mdpp matrix`` without
``--all-nodes``).

Node numbering (0-based, the rows and columns of both matrices):

1. every vertex of every obstacle as given in the file: obstacle 0's vertices in file order,
   then obstacle 1's, ... (labels ``obstacle i vertex j``; a closing vertex that repeats the
   first is not counted);
2. ``start``;
3. the tasks in file order (``task 0`` ... ``task t-1``);
4. ``end`` (also for a closed tour, where it repeats the start).

``E[i, j]`` is the Euclidean distance when the segment between nodes i and j stays in free
space (touching a vertex or running along an edge is allowed), ``inf`` otherwise; the diagonal
is 0. ``F`` is the all-pairs shortest-path matrix over the graph E describes.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance

logger = logging.getLogger(__name__)

MAX_NODES = 2000
"""Above this many nodes an n x n matrix is too big to read and too slow to build by brute force:
about 2 million segment tests and 32 MB per matrix at the limit."""


def node_labels(instance: Instance) -> tuple[str, ...]:
    """Labels of every node in the documented order (see the module notes)."""
    vertices = [
        f"obstacle {i} vertex {j}"
        for i, ring in enumerate(instance.obstacles)
        for j in range(len(ring))
    ]
    tasks = [f"task {i}" for i in range(len(instance.tasks))]
    return (*vertices, "start", *tasks, "end")


def node_points(instance: Instance) -> np.ndarray:
    """``(n, 2)`` coordinates of every node, in the order of :func:`node_labels`."""
    vertices = [p for ring in instance.obstacles for p in ring]
    return np.asarray([*vertices, *instance.terminals], dtype=float).reshape(-1, 2)


def all_node_matrix(instance: Instance, which: str = "F") -> tuple[tuple[str, ...], np.ndarray]:
    """The paper's E or F over every node.

    Parameters
    ----------
    instance
        A point robot map (``robot_radius`` 0): with a radius, the original vertices lie inside
        the inflated obstacles and the paper's matrices have no meaning.
    which
        ``"E"`` (direct visibility) or ``"F"`` (shortest distances).

    Returns
    -------
    labels, matrix
        Node labels and the ``(n, n)`` matrix (``inf`` where no segment or path exists).

    Raises
    ------
    InstanceError
        For a robot radius, or more than :data:`MAX_NODES` nodes.
    """
    from mdpp_opt.geometry.freespace import free_space_of
    from mdpp_opt.geometry.reference import brute_force_visibility

    if which not in ("E", "F"):
        raise ValueError(f"which must be 'E' or 'F', got {which!r}")
    if instance.grid is not None:
        raise InstanceError(
            f"the all-nodes matrices are the paper's, over the vertices of polygon obstacles; "
            f"{instance.name!r} takes its obstacles from map {instance.grid.name}, whose "
            "vertices are not the file's (see them with mdpp map; use mdpp matrix without "
            "--all-nodes for the terminal matrix F)",
            "map",
        )
    if instance.robot_radius > 0:
        raise InstanceError(
            f"the all-nodes matrices are the paper's, for a point robot; {instance.name!r} has "
            f"robot_radius {instance.robot_radius:g}, so its obstacle vertices lie inside the "
            "inflated obstacles (use mdpp matrix without --all-nodes)",
            "robot_radius",
        )
    labels = node_labels(instance)
    n = len(labels)
    if n > MAX_NODES:
        raise InstanceError(
            f"{n} nodes: an n x n matrix makes sense up to {MAX_NODES} nodes "
            "(use mdpp matrix without --all-nodes for the terminal matrix F)",
            "instance",
        )
    free = free_space_of(instance)
    logger.info("testing %d segments between %d nodes", n * (n - 1) // 2, n)
    e = brute_force_visibility(free, node_points(instance))
    if which == "E":
        return labels, e
    # csgraph_from_dense keeps explicit zero-length edges (coincident nodes, e.g. a task on a
    # vertex); a plain dense input would read them as "no edge".
    graph = csgraph_from_dense(e, null_value=np.inf)
    return labels, dijkstra(graph, directed=False)
