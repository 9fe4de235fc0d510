"""The paper's method for fleets: try every assignment of the tasks to the robots, in every order.

Notes
-----
A fleet solution is the concatenation of its routes' task lists: one permutation ``p`` of
the ``t`` tasks cut into ``m`` consecutive, possibly empty, segments, segment ``r`` going to
robot ``r``. Each pair (permutation, cuts ``0 = c_0 <= c_1 <= ... <= c_m = t``) is one
solution and every solution is exactly one pair, so there are

.. math:: t! \\binom{t+m-1}{m-1} = \\frac{(t+m-1)!}{(m-1)!}

candidates (``t!`` orders times the multisets of ``m - 1`` cut positions out of ``t + 1``).
Robot ``r``'s route over the segment ``p_i .. p_{j-1}`` has length

.. math::

    \\ell_r(i, j) = f(s_r, p_i) + \\sum_{k=i}^{j-2} f(p_k, p_{k+1}) + f(p_{j-1}, e_r)
    \\quad (i < j), \\qquad \\ell_r(i, i) = f(s_r, e_r),

set to ``inf`` when it exceeds robot ``r``'s ``max_length`` (the candidate is then
infeasible). A candidate's routes have lengths ``\\ell_r(c_r, c_{r+1})``; the answer is the
candidate with the smallest key: ``(max_r, sum_r)`` lexicographically for the makespan,
``sum_r`` for the total.

Makespans that tie with the smallest by the one objective rule
(:mod:`mdpp_opt.ordering.objective`) count as equal: the answer has the least total among the
candidates of makespan at most ``band(M)``, ``M`` the least makespan, as the subset DP
(:mod:`~mdpp_opt.ordering.fleet.subsets`) computes it.
Scanning in blocks, the search keeps the Pareto front of (makespan, total) within that band
of the least makespan so far, so a later, smaller makespan cannot drop a candidate it needs.

Permutations are scored in blocks as in :mod:`mdpp_opt.ordering.exact.enumeration` (every prefix
of the first ``t - 7`` tasks times all ``7!`` orders of the rest); for a block the segment
table ``\\ell_r(i, j)`` of every robot is one numpy expression, and every cut of the block is
one gather from it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    fleet_result,
    greedy_routes,
    single_task_bound,
    trivial_fleet_result,
)
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, band
from mdpp_opt.ordering.problem import MAKESPAN, Problem
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult, offered
from mdpp_opt.ordering.stop import Stop

MAX_CANDIDATES = 20_000_000
"""Above this many (order, cut) candidates enumeration refuses (about 2 s here: 9 tasks and
3 robots is 20.0 million, 8 tasks and 3 robots 1.8 million)."""

# All orders of the last ``_SUFFIX`` positions form one block of permutations (7! = 5040 rows),
# as in the single-route enumeration; the loop in Python runs over the prefixes in front.
_SUFFIX = 7

# Route lengths a block of candidates may hold at once (float64: 16 MiB), whatever m is.
_BLOCK_ENTRIES = 1 << 21


def candidate_count(t: int, m: int) -> int:
    """``t! C(t+m-1, m-1) = (t+m-1)! / (m-1)!``: the solutions of ``t`` tasks and ``m`` robots."""
    return math.prod(range(m, m + t))


def _count_text(t: int, m: int) -> str:
    """:func:`candidate_count` for a message: exact while short, else its magnitude."""
    if t <= 20:
        return f"{candidate_count(t, m):,}"
    exponent = (math.lgamma(t + m) - math.lgamma(m)) / math.log(10)
    return f"about {10 ** (exponent % 1):.1f}e{int(exponent)}"


def stopped_result(
    problem: Problem,
    routes: Sequence[Sequence[int]] | None,
    name: str,
    lower_bound: float | None = None,
) -> OrderResult:
    """The ``"feasible"`` answer of an exact search that stopped early: ``routes`` when it had
    some, else :func:`~mdpp_opt.ordering.fleet.objective.greedy_routes`'s, bounded by the
    single-task bound (or ``lower_bound``, a bound the search proved, when larger).

    Raises
    ------
    InfeasibleLimits
        If neither has routes within the limits.
    """
    if routes is None:
        routes = greedy_routes(problem)
    if routes is None:
        raise InfeasibleLimits(f"{name} stopped before it found routes within max_length")
    bound = single_task_bound(problem)
    if lower_bound is not None:
        bound = max(bound, lower_bound)
    return fleet_result(problem, routes, FEASIBLE, lower_bound=bound)


def _cuts(t: int, m: int) -> np.ndarray:
    """Every ``0 = c_0 <= c_1 <= ... <= c_m = t`` as a ``(C(t+m-1, m-1), m+1)`` array."""
    combos = list(itertools.combinations_with_replacement(range(t + 1), m - 1))
    inner = np.array(combos, dtype=np.intp).reshape(len(combos), m - 1)  # m = 1: one empty row
    k = len(inner)
    return np.hstack([np.zeros((k, 1), np.intp), inner, np.full((k, 1), t, np.intp)])


def _permutation_blocks(tasks: list[int]):
    """The permutations of ``tasks`` as ``(N, t)`` arrays: a prefix times all orders of the rest."""
    t = len(tasks)
    suffix = min(t, _SUFFIX)
    table = np.array(list(itertools.permutations(range(suffix))), dtype=np.intp).reshape(-1, suffix)
    for prefix in itertools.permutations(tasks, t - suffix):
        rest = np.array(sorted(set(tasks) - set(prefix)), dtype=np.intp)
        head = np.broadcast_to(np.array(prefix, dtype=np.intp), (len(table), t - suffix))
        yield np.hstack([head, rest[table]])


def _segment_lengths(problem: Problem, perms: np.ndarray) -> np.ndarray:
    """``seg[n, r, i, j]`` = robot ``r``'s route over ``perms[n, i:j]`` (the Notes' ``l_r``),
    ``inf`` over its limit or for ``j < i``."""
    cost = problem.cost
    n, t = perms.shape
    m = problem.route_count
    starts, ends = np.asarray(problem.starts), np.asarray(problem.ends)
    # inner[n, i, j]: the arcs p_i -> ... -> p_{j-1}, summed in route order.
    inner = np.zeros((n, t + 1, t + 1))
    if t > 1:
        arcs = cost[perms[:, :-1], perms[:, 1:]]
        for i in range(t - 1):
            inner[:, i, i + 2 :] = np.cumsum(arcs[:, i:], axis=1)
    first = np.zeros((n, m, t + 1))  # first[n, r, i] = f(s_r, p_i); i = t is never a first task
    first[:, :, :t] = cost[starts[None, :, None], perms[:, None, :]]
    last = np.zeros((n, m, t + 1))  # last[n, r, j] = f(p_{j-1}, e_r)
    last[:, :, 1:] = cost[perms[:, None, :], ends[None, :, None]]
    values = first[:, :, :, None] + inner[:, None, :, :] + last[:, :, None, :]
    i, j = np.indices((t + 1, t + 1))
    direct = cost[starts, ends][None, :, None, None]
    seg = np.where(j > i, values, np.where(j == i, direct, np.inf))
    if problem.max_lengths is not None:
        limits = np.array([problem.limit(r) for r in range(m)]) * (1 + LIMIT_TOLERANCE)
        seg[seg > limits[None, :, None, None]] = np.inf
    return seg


def _keeps_pairs(
    perms: np.ndarray, cuts: np.ndarray, pairs: tuple[tuple[int, int], ...]
) -> np.ndarray:
    """``keeps[n, k]``: whether permutation ``n`` cut by ``cuts[k]`` keeps every pair ``(a,
    b)``: ``a`` earlier in the permutation and no cut between them (one robot's segment)."""
    position = np.empty_like(perms)
    position[np.arange(len(perms))[:, None], np.searchsorted(_sorted_nodes(perms), perms)] = (
        np.arange(perms.shape[1])
    )
    nodes = _sorted_nodes(perms)
    inner = cuts[:, 1:-1]  # (K, m - 1)
    keeps = np.ones((len(perms), len(cuts)), dtype=bool)
    for a, b in pairs:
        pa = position[:, np.searchsorted(nodes, a)]
        pb = position[:, np.searchsorted(nodes, b)]
        split = ((pa[:, None, None] < inner[None]) & (inner[None] <= pb[:, None, None])).any(axis=2)
        keeps &= (pa < pb)[:, None] & ~split
    return keeps


def _sorted_nodes(perms: np.ndarray) -> np.ndarray:
    return np.sort(perms[0])


def _front(makespans: np.ndarray, totals: np.ndarray) -> np.ndarray:
    """Indices of the Pareto front: sorted by makespan, each with a smaller total than all
    before it (of equal points, the first)."""
    order = np.lexsort((totals, makespans))
    sorted_totals = totals[order]
    before = np.minimum.accumulate(np.concatenate([[np.inf], sorted_totals[:-1]]))
    return order[sorted_totals < before]


def enumerate_fleet(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Best routes of a fleet by trying every assignment of the tasks times every order.

    Parameters
    ----------
    problem
        One or more routes, either objective, optional limits (any non-negative matrix).
    stop
        Deadline (none by default) and stop requests, polled before every block of
        candidates: either ends the search with the best routes so far as ``"feasible"``
        (the greedy routes of :func:`~mdpp_opt.ordering.fleet.objective.greedy_routes` if
        no block was scored yet).
    seed
        Ignored: the method is deterministic.
    incumbent
        Receives the result.

    Returns
    -------
    OrderResult
        The best routes, status ``"optimal"`` with ``lower_bound`` its value (``"feasible"``
        with the simple lower bound when stopped early).

    Raises
    ------
    SolverError
        If there are more than :data:`MAX_CANDIDATES` candidates (before any work).
    InfeasibleLimits
        If no candidate keeps every robot within its limit (or the search stopped before it
        found one and the greedy routes do not either).
    """
    del seed  # deterministic by definition
    stop = stop or Stop()
    trivial = trivial_fleet_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    tasks = [int(v) for v in problem.tasks]
    t, m = len(tasks), problem.route_count
    # Far past the limit the count is not multiplied out (thousands of tasks: a huge integer).
    far = math.lgamma(t + m) - math.lgamma(m) > math.log(MAX_CANDIDATES) + 1
    if far or candidate_count(t, m) > MAX_CANDIDATES:
        raise SolverError(
            f"enumerate tries every assignment and order, t! C(t+m-1, m-1) of them, and refuses "
            f"more than {MAX_CANDIDATES:,} (got {t} tasks and {m} robots: {_count_text(t, m)});"
            " use held-karp, cp-sat or routing"
        )
    if math.comb(t + m - 1, m - 1) * (m + 1) > MAX_CANDIDATES:
        # Few tasks, very many robots: the candidates are few but the table of cuts is not.
        raise SolverError(
            f"enumerate refuses {m} robots for {t} tasks: its table of cut positions would "
            f"hold {math.comb(t + m - 1, m - 1) * (m + 1):,} entries; use held-karp"
        )
    makespan_objective = problem.objective == MAKESPAN
    cuts = _cuts(t, m)
    robots = np.arange(m)[None, :]
    # The best so far: (makespan, total, routes) of the Pareto front within the band of the
    # least makespan (makespan objective), or the one best (total objective).
    kept: list[tuple[float, float, tuple[tuple[int, ...], ...]]] = []
    least = math.inf
    stopped = False
    for perms in _permutation_blocks(tasks):
        seg = _segment_lengths(problem, perms)
        chunk = max(1, _BLOCK_ENTRIES // (len(perms) * m))
        for lo in range(0, len(cuts), chunk):
            if stop.expired():
                stopped = True
                break
            part = cuts[lo : lo + chunk]
            lengths = seg[:, robots, part[:, :-1], part[:, 1:]]  # (N, K, m)
            if problem.precedence:
                lengths = np.where(
                    _keeps_pairs(perms, part, problem.precedence)[:, :, None], lengths, np.inf
                )
            totals = lengths.sum(axis=2).ravel()
            makespans = lengths.max(axis=2).ravel() if makespan_objective else totals
            block_least = float(makespans.min())
            if block_least == math.inf or block_least > band(least):
                continue
            least = min(least, block_least)
            tied = np.flatnonzero(makespans <= band(least))
            if makespan_objective:
                tied = tied[_front(makespans[tied], totals[tied])]
            else:
                tied = tied[[int(np.argmin(totals[tied]))]]
            for index in tied:
                n, k = divmod(int(index), len(part))
                row, cut = perms[n], part[k]
                routes = tuple(
                    (problem.starts[r], *map(int, row[cut[r] : cut[r + 1]]), problem.ends[r])
                    for r in range(m)
                )
                kept.append((float(makespans[index]), float(totals[index]), routes))
            kept = [entry for entry in kept if entry[0] <= band(least)]
            front = _front(np.array([e[0] for e in kept]), np.array([e[1] for e in kept]))
            kept = [kept[i] for i in front]
        if stopped:
            break
    best = min(kept, key=lambda entry: entry[1])[2] if kept else None
    if stopped:
        return offered(stopped_result(problem, best, "enumerate"), incumbent)
    if best is None:
        raise InfeasibleLimits("no assignment of the tasks keeps every robot within its max_length")
    return offered(fleet_result(problem, best, OPTIMAL), incumbent)
