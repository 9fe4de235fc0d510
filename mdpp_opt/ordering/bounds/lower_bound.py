"""Held-Karp lower bound on the shortest order: the 1-tree bound by subgradient optimisation.

It certifies a gap for any plan (``length - lower_bound``), including 1,000-task plans found by
the routing heuristic, and it bounds the CP-SAT model's objective from below.
"""

from __future__ import annotations

import math

import numpy as np

from mdpp_opt.errors import InternalError
from mdpp_opt.ordering.problem import Problem, nearest_neighbour, sequence_length
from mdpp_opt.ordering.stop import Stop

# Subgradient schedule (Held, Wolfe & Crowder 1974; Volgenant & Jonker 1982): the step
# multiplier starts at 2 and halves after this many iterations without a better bound.
_PATIENCE = 20
_MIN_MULTIPLIER = 1e-4
# Volgenant-Jonker smoothing: the direction is 0.7 g_k + 0.3 g_{k-1}, which damps zig-zagging.
_MOMENTUM = 0.3


DEFAULT_TIME_LIMIT = 1.0
"""Seconds of subgradient iterations when the caller gives no deadline."""


BOUND_TOLERANCE = 1e-9
"""Relative amount by which a float lower bound may exceed a route's float length before it
is a contradiction rather than rounding (every bound gives back at least ``1e-12`` of
itself; a sum of a million positive terms is off by at most about ``1e-10`` of itself)."""


def checked_bound(bound: float, length: float, solver: str) -> float:
    """``bound`` as the lower bound of a route of ``length``, checked.

    A valid lower bound is never above a route that exists. Within :data:`BOUND_TOLERANCE`
    (float sums) it is taken as the length itself; above that the bound's proof has failed,
    which must never be reported as the route being optimal.

    Raises
    ------
    InternalError
        When ``bound`` exceeds ``length`` by more than the tolerance, with both figures.
    """
    if bound > length + BOUND_TOLERANCE * max(1.0, abs(length)):
        raise InternalError(
            f"solver {solver!r}: lower bound {bound!r} is above the length {length!r} of a"
            " route it found; the bound is invalid for these costs"
        )
    return min(bound, length)


def bound_time(k: int) -> float:
    """Seconds the bound is worth for ``k`` nodes, at most 20 (what the solvers give it).

    About 400 subgradient iterations, after which the bound has settled on random points (one
    iteration, a dense Prim over ``k`` nodes, measured at 1.1 ms for ``k = 100``, 21 ms for
    1,000 and 0.21 s for 5,000).
    """
    return float(min(20.0, 0.05 + 400 * k * 2.2e-5))


def one_tree(
    cost: np.ndarray,
    special: int,
    forced: int | None,
    pi: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Weight and node degrees of a minimum 1-tree under node penalties ``pi``.

    Parameters
    ----------
    cost
        Symmetric ``(n, n)`` costs.
    special
        The node left out of the spanning tree and joined to it by two edges.
    forced
        If given, one of those two edges must be ``(special, forced)`` (with cost 0: the closing
        arc ``end -> start`` of an open path); otherwise both are the cheapest edges at
        ``special``.
    pi
        Node penalties; edge ``(i, j)`` weighs ``cost[i, j] + pi[i] + pi[j]``.

    Returns
    -------
    weight, degree
        ``sum of penalised edge weights - 2 * sum(pi)`` (a lower bound on every tour, hence on
        the optimum) and each node's degree in the 1-tree.
    """
    n = cost.shape[0]
    last = n - 1
    if special != last:
        # Move ``special`` to the end once, so that every row Prim reads is a contiguous slice.
        order = np.concatenate([np.flatnonzero(np.arange(n) != special), [special]])
        where = np.empty(n, dtype=np.intp)
        where[order] = np.arange(n)
        weight, moved = one_tree(
            cost[np.ix_(order, order)],
            last,
            None if forced is None else int(where[forced]),
            pi[order],
        )
        return weight, moved[where]
    # Prim's algorithm over the dense graph on nodes 0 .. n-2: O(n^2) with a few numpy passes per
    # added node. scipy's minimum_spanning_tree would drop zero-weight edges (duplicate points)
    # and first copy the dense matrix into a sparse one.
    m = last
    tree = cost[:m, :m]
    tree_pi = pi[:m]
    # pi of the nodes not yet in the tree, +inf for those in it: adding it to a row both prices
    # the edges and keeps tree nodes from being updated, without a separate mask.
    outside = tree_pi.copy()
    key = tree[0] + tree_pi + tree_pi[0]
    key[0] = np.inf
    outside[0] = np.inf
    parent = np.zeros(m, dtype=np.intp)
    weight = 0.0
    for _ in range(m - 1):
        j = int(key.argmin())
        weight += float(key[j])
        key[j] = np.inf
        outside[j] = np.inf
        row = tree[j] + outside
        row += tree_pi[j]
        better = row < key
        np.copyto(key, row, where=better)
        np.copyto(parent, j, where=better)
    degree = np.zeros(n, dtype=np.int64)
    degree[1:m] = 1  # each node but the root has its edge to its parent ...
    degree[:m] += np.bincount(parent[1:m], minlength=m)  # ... and one per child
    at_special = cost[last, :m] + tree_pi + pi[last]
    if forced is None:
        pair = np.argpartition(at_special, 1)[:2]
    else:
        at_special[forced] = np.inf
        pair = np.array([int(np.argmin(at_special))])
        weight += pi[special] + pi[forced]  # the closing arc itself costs 0
        degree[forced] += 1
    weight += float(at_special[pair].sum())
    degree[pair] += 1
    degree[special] = 2
    return weight - 2.0 * float(pi.sum()), degree


def lower_bound(
    problem: Problem,
    stop: Stop | None = None,
    *,
    upper: float | None = None,
    max_iterations: int = 10_000,
) -> float:
    """A proven lower bound on the shortest order from ``start`` through every task to ``end``.

    Parameters
    ----------
    problem
        One route. An asymmetric matrix is bounded through its symmetric part
        ``min(c_ij, c_ji)`` (every route costs at least as much under it).
    stop
        Deadline of the subgradient iterations (default :data:`DEFAULT_TIME_LIMIT` seconds) and
        stop requests, polled every iteration. The bound only improves with time; any stopping
        point is valid.
    upper
        Length of a known route (sharpens the step size); a nearest-neighbour route if omitted.
    max_iterations
        Hard cap on subgradient iterations.

    Returns
    -------
    float
        ``max_pi w(pi)`` over the iterations tried, rounded up to an integer when every cost is
        an integer (then so is the optimum).

    Notes
    -----
    An open path ``start -> ... -> end`` is a Hamiltonian cycle that uses the closing edge
    ``(end, start)`` at cost 0. Relax "every node has degree 2" to "a spanning tree on the nodes
    other than ``start``, plus two edges at ``start`` of which one is the closing edge" (a
    1-tree; for a closed tour both edges at ``start`` are free) and price the relaxed degree
    constraints with multipliers ``pi``:

    .. math:: w(\\pi) = \\min_{T \\in \\text{1-trees}} \\sum_{(i,j) \\in T}
              (c_{ij} + \\pi_i + \\pi_j) - 2 \\sum_i \\pi_i \\le \\text{OPT}.

    ``pi`` follows the subgradient ``deg_T(i) - 2`` with Polyak steps
    ``t = lambda (U - w) / ||g||^2``. See ``models/lower_bound.md``.
    """
    stop = (stop or Stop()).or_within(DEFAULT_TIME_LIMIT)
    trivial = problem.trivial()
    if trivial is not None:  # at most one task: the only route is optimal
        return problem.length(trivial)
    start, end, k = problem.start, problem.end, problem.size
    matrix = problem.cost
    symmetric = matrix if problem.symmetric else np.minimum(matrix, matrix.T)
    integral = problem.integral
    forced = None if start == end else end
    if upper is None:
        upper = sequence_length(symmetric, nearest_neighbour(symmetric, start, end, problem.tasks))
    # Put ``start`` last once, so that one_tree works on contiguous rows (no copy per iteration).
    order = np.concatenate([np.flatnonzero(np.arange(k) != start), [start]])
    where = np.empty(k, dtype=np.intp)
    where[order] = np.arange(k)
    symmetric = symmetric[np.ix_(order, order)]
    special = k - 1
    forced = None if forced is None else int(where[forced])
    pi = np.zeros(k)
    previous = np.zeros(k)
    best = -math.inf
    multiplier = 2.0
    stale = 0
    for _ in range(max_iterations):
        weight, degree = one_tree(symmetric, special, forced, pi)
        gradient = (degree - 2).astype(np.float64)
        if best == -math.inf or weight > best + 1e-12 * max(1.0, abs(best)):
            best, stale = weight, 0
        else:
            stale += 1
            if stale >= _PATIENCE:
                multiplier, stale = multiplier / 2, 0
        norm = float(gradient @ gradient)
        if norm == 0.0 or best >= upper - 1e-12 * max(1.0, upper):
            break  # the 1-tree is a tour: the bound is the optimum
        if multiplier < _MIN_MULTIPLIER or stop.expired():
            break
        direction = (1 - _MOMENTUM) * gradient + _MOMENTUM * previous
        step = multiplier * max(upper - weight, 1e-9 * max(1.0, upper)) / norm
        pi += step * direction
        previous = gradient
    best = max(best, 0.0)
    if integral:
        return float(math.ceil(best - 1e-9 * max(1.0, best)))
    # The 1-tree weight is a float sum; give back its last bits so that a bound that equals the
    # optimum in exact arithmetic never exceeds the route's own float sum.
    return best - 1e-12 * max(1.0, best)
