"""Exact fleet routes by dynamic programming over subsets: every robot's Held-Karp costs, then
the best split of the tasks.

Notes
-----
Number the tasks ``0 .. t-1`` (``T`` all of them, subsets as bit masks) and the robots
``0 .. m-1``; ``f`` is the cost matrix, robot ``r`` runs from ``s_r`` to ``e_r``.

**Route costs** (Held-Karp, per robot). ``D_r(S, j)`` is the shortest path that leaves
``s_r``, visits exactly ``S`` and stops at ``j in S``:

.. math::

    D_r(\\{j\\}, j) &= f(s_r, j) \\\\
    D_r(S, j) &= \\min_{i \\in S \\setminus \\{j\\}} D_r(S \\setminus \\{j\\}, i) + f(i, j) \\\\
    c_r(S) &= \\min_{j \\in S} D_r(S, j) + f(j, e_r), \\qquad c_r(\\emptyset) = f(s_r, e_r)

and ``c_r(S) = inf`` where it exceeds robot ``r``'s ``max_length``. The split below only
needs ``c_r``, so one robot's ``D_r`` table is alive at a time; the chosen subsets' orders
are rebuilt afterwards by the same recurrence over each subset alone.

**Precedence** (``models/ordering_rules.md``): ``D_r(S, j)`` exists only when ``S`` holds
every predecessor of ``j`` (the subsets closed under predecessors), and ``c_r(S) = inf``
when ``S`` holds one task of a pair but not the other (both go to one robot).

**Split.** A fleet solution gives every robot a subset, the subsets partitioning ``T``, and
replacing each route by the shortest over its subset shortens no key, so an optimum splits
``T`` into ``S_0 .. S_{m-1}`` and routes each by ``c_r``. With ``F_r(S)`` the best over the
first ``r + 1`` robots sharing exactly ``S``:

.. math::

    F_0(S) = c_0(S), \\qquad
    F_r(S) = \\min_{A \\subseteq S} F_{r-1}(S \\setminus A) \\oplus c_r(A)

over all sub-masks ``A`` (``O(3^t)`` pairs per robot; the last robot needs only
``S = T``: ``2^t``). For the total ``\\oplus = +`` and the answer is ``F_{m-1}(T)``.

**Makespan, in two phases.** The key ``(max, sum)`` has no optimal substructure: the
lexicographically best split of a subset ``S`` among the first robots need not extend to the
best split of ``T`` (a worse split of ``S`` may have a smaller total that matters once a later
robot fixes the maximum). So:

1. ``\\oplus = max`` gives ``M^* = F_{m-1}(T)``, the least makespan (max is decomposable: the
   best maximum over ``S`` extends). ``M^*`` is exactly one of the computed ``c_r(A)``.
2. ``\\oplus = +`` over ``c'_r(A) = c_r(A)`` where ``c_r(A) <= band(M^*)``, else ``inf``:
   the least total among the splits whose every route ties with ``M^*`` or is shorter:
   exactly the splits of makespan tied with ``M^*``, since none is shorter. Phase 1's own
   split is among them, so this is finite. ``band`` is the one objective rule's
   (:func:`mdpp_opt.ordering.objective.band`), as in
   :mod:`~mdpp_opt.ordering.fleet.enumeration`.

The split is recovered backwards from ``T`` by re-evaluating each robot's ``argmin_A`` against
the kept tables ``F_{r-1}``: no parent table is stored.

**Computation.** The pairs ``(S, A)`` are enumerated in blocks: all pairs over the low
``min(t, 11)`` bits, sorted by ``S`` (one ``np.minimum.reduceat`` per block gives every
``S``'s minimum), times one assignment of the high bits (each in neither, ``A`` or
``S \\ A``). Memory is ``O(2^t (t + m))`` (:func:`table_bytes`), time
``O(m 2^t t^2 + m 3^t)``.
"""

from __future__ import annotations

import itertools
import logging
from functools import cache

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.fleet.enumeration import stopped_result
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    fleet_result,
    trivial_fleet_result,
)
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, band
from mdpp_opt.ordering.problem import MAKESPAN, Problem
from mdpp_opt.ordering.result import OPTIMAL, Incumbent, OrderResult, offered
from mdpp_opt.ordering.stop import Stop

logger = logging.getLogger(__name__)

MAX_TABLE_BYTES = 2**28
"""The tables (and their temporaries) may take at most this much memory (256 MiB: 19 tasks
for up to 6 robots, 18 for up to 16, see :func:`max_tasks`). The time grows faster than the
memory: 16 tasks and 3 robots take about 1 s here, 18 tasks 7 s, 19 tasks about 20 s."""

# The pairs (S, A) over this many low bits form one block: 3^11 = 177,147 pairs.
_LOW_BITS = 11


def table_bytes(t: int, m: int) -> int:
    """Bytes for ``t`` tasks and ``m`` robots: one ``2^t x t`` Held-Karp table and its largest
    temporary, ``c_r``, ``F_r`` and the phase-2 tables (``3 m`` of ``2^t``), and one block of
    pairs with its temporaries (about 64 bytes a pair)."""
    return 8 * (1 << t) * (2 * t + 3 * m + 2) + 64 * 3 ** min(t, _LOW_BITS)


def max_tasks(m: int, limit: int | None = None) -> int:
    """Most tasks whose tables for ``m`` robots fit in ``limit`` bytes (default
    :data:`MAX_TABLE_BYTES`)."""
    limit = MAX_TABLE_BYTES if limit is None else limit
    t = 0
    while table_bytes(t + 1, m) <= limit:
        t += 1
    return t


def _paths(problem: Problem, start: int, tasks: np.ndarray, stop: Stop) -> np.ndarray | None:
    """``D(S, j)`` of the Notes from ``start`` over ``tasks`` (``inf`` for ``j`` not in
    ``S``), filled one subset size at a time; ``None`` if ``stop`` came first."""
    t = len(tasks)
    c = problem.cost[np.ix_(tasks, tasks)]
    size = 1 << t
    table = np.full((size, t), np.inf)
    needs = _needs(problem, tasks)
    table[1 << np.arange(t), np.arange(t)] = np.where(
        needs == 0, problem.cost[start, tasks], np.inf
    )
    masks = np.arange(size, dtype=np.int64)
    popcount = np.zeros(size, dtype=np.int8)
    for bit in range(t):
        popcount += ((masks >> bit) & 1).astype(np.int8)
    for layer in range(2, t + 1):
        if stop.expired():
            return None
        in_layer = masks[popcount == layer]
        for j in range(t):
            with_j = in_layer[((in_layer >> j) & 1 == 1) & (in_layer & needs[j] == needs[j])]
            table[with_j, j] = (table[with_j ^ (1 << j)] + c[:, j]).min(axis=1)
    return table


def _needs(problem: Problem, tasks: np.ndarray) -> np.ndarray:
    """Per task of ``tasks``, the bit mask of its predecessors among them (precedence:
    ``D(S, j)`` exists only when ``S`` holds every predecessor of ``j``)."""
    local = {int(v): i for i, v in enumerate(tasks)}
    needs = np.zeros(len(tasks), dtype=np.int64)
    for a, b in problem.precedence:
        if a in local and b in local:
            needs[local[b]] |= 1 << local[a]
    return needs


def _route_costs(problem: Problem, r: int, stop: Stop) -> np.ndarray | None:
    """``c_r(S)`` for every subset ``S`` of the tasks, ``inf`` over robot ``r``'s limit."""
    start, end, tasks = problem.starts[r], problem.ends[r], problem.tasks
    table = _paths(problem, start, tasks, stop)
    if table is None:
        return None
    costs = (table + problem.cost[tasks, end]).min(axis=1)
    costs[0] = problem.cost[start, end]
    if problem.precedence:
        # One robot does both tasks of a pair: a subset with only one of them is no route.
        local = {int(v): i for i, v in enumerate(tasks)}
        masks = np.arange(len(costs), dtype=np.int64)
        for a, b in problem.precedence:
            costs[((masks >> local[a]) & 1) != ((masks >> local[b]) & 1)] = np.inf
    costs[costs > problem.limit(r) * (1 + LIMIT_TOLERANCE)] = np.inf
    return costs


def _route(problem: Problem, r: int, subset: int) -> tuple[int, ...]:
    """Robot ``r``'s shortest route over the tasks of ``subset``, by Held-Karp over them alone
    and the walk back that re-evaluates each ``argmin_i``."""
    start, end = problem.starts[r], problem.ends[r]
    tasks = problem.tasks[[b for b in range(len(problem.tasks)) if subset >> b & 1]]
    if not len(tasks):
        return (start, end)
    table = _paths(problem, start, tasks, Stop())
    assert table is not None  # no stop: the fill runs to the end
    c = problem.cost[np.ix_(tasks, tasks)]
    mask = (1 << len(tasks)) - 1
    order = [int(np.argmin(table[mask] + problem.cost[tasks, end]))]
    while mask != 1 << order[-1]:
        mask ^= 1 << order[-1]
        order.append(int(np.argmin(table[mask] + c[:, order[-1]])))
    return (start, *(int(tasks[i]) for i in reversed(order)), end)


@cache
def _low_pairs(bits: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every pair ``A ⊆ S`` over ``bits`` bits, sorted by ``S``: ``(S, A, S \\ A, starts)``,
    ``starts`` where each ``S``'s run begins (every ``S`` has one: ``A = ∅``)."""
    s = np.zeros(1, dtype=np.int64)
    a = np.zeros(1, dtype=np.int64)
    for bit in range(bits):
        b = 1 << bit
        s = np.concatenate([s, s | b, s | b])  # the bit in neither, in S \ A, in A
        a = np.concatenate([a, a, a | b])
    order = np.argsort(s, kind="stable")
    s, a = s[order], a[order]
    starts = np.flatnonzero(np.concatenate([[True], s[1:] != s[:-1]]))
    for array in (s, a, starts):
        array.flags.writeable = False
    rest = s ^ a
    rest.flags.writeable = False
    return s, a, rest, starts


def _split_step(
    previous: np.ndarray, costs: np.ndarray, combine: np.ufunc, t: int, stop: Stop
) -> np.ndarray | None:
    """``F(S) = min_{A ⊆ S} combine(previous[S \\ A], costs[A])`` for every ``S``, by blocks
    of pairs (the Notes' Computation); ``None`` if ``stop`` came first."""
    low = min(t, _LOW_BITS)
    width = 1 << low
    _, a_low, rest_low, starts = _low_pairs(low)
    out = np.full(1 << t, np.inf)
    for high in itertools.product(range(3), repeat=t - low):
        if stop.expired():
            return None
        # Each high bit in neither (0), in S \ A (1) or in A (2).
        rest_high = sum(1 << (low + i) for i, where in enumerate(high) if where == 1)
        a_high = sum(1 << (low + i) for i, where in enumerate(high) if where == 2)
        s_high = rest_high | a_high
        values = combine(
            previous[rest_high : rest_high + width][rest_low], costs[a_high : a_high + width][a_low]
        )
        block = out[s_high : s_high + width]
        np.minimum(block, np.minimum.reduceat(values, starts), out=block)
    return out


def _split(
    costs: list[np.ndarray], combine: np.ufunc, t: int, stop: Stop
) -> tuple[float, list[np.ndarray]] | None:
    """The best split's value ``F_{m-1}(T)`` and the tables ``F_0 .. F_{m-2}`` it came from."""
    tables = [costs[0]]
    for r in range(1, len(costs) - 1):
        step = _split_step(tables[-1], costs[r], combine, t, stop)
        if step is None:
            return None
        tables.append(step)
    full = (1 << t) - 1
    if len(costs) == 1:
        return float(costs[0][full]), tables
    subsets = np.arange(1 << t)
    return float(combine(tables[-1][full ^ subsets], costs[-1][subsets]).min()), tables


def _subsets_of(mask: int) -> np.ndarray:
    """Every sub-mask of ``mask``."""
    bits = [b for b in range(mask.bit_length()) if mask >> b & 1]
    index = np.arange(1 << len(bits), dtype=np.int64)
    subsets = np.zeros_like(index)
    for i, b in enumerate(bits):
        subsets |= ((index >> i) & 1) << b
    return subsets


def _assignment(
    costs: list[np.ndarray], tables: list[np.ndarray], combine: np.ufunc, t: int
) -> list[int]:
    """Each robot's subset in the best split, walked back from ``T`` through ``tables``."""
    m = len(costs)
    subsets = [0] * m
    remaining = (1 << t) - 1
    for r in range(m - 1, 0, -1):
        candidates = _subsets_of(remaining)
        values = combine(tables[r - 1][remaining ^ candidates], costs[r][candidates])
        subsets[r] = int(candidates[np.argmin(values)])
        remaining ^= subsets[r]
    subsets[0] = remaining
    return subsets


def subset_dp(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Best routes of a fleet by dynamic programming over subsets of the tasks.

    Parameters
    ----------
    problem
        One or more routes, either objective, optional limits (the costs need not be
        symmetric).
    stop
        Deadline (none by default) and stop requests, polled between subset sizes of the
        route costs and between blocks of the split: either abandons the DP and returns
        ``"feasible"`` routes: phase 1's split when phase 2 was stopped (its makespan is
        optimal, and the bound says so), else the greedy routes
        (:func:`~mdpp_opt.ordering.fleet.objective.greedy_routes`).
    seed
        Ignored: the method is deterministic.
    incumbent
        Receives the result.

    Returns
    -------
    OrderResult
        Optimal routes, status ``"optimal"`` with ``lower_bound`` its value.

    Raises
    ------
    SolverError
        If the tables would exceed :data:`MAX_TABLE_BYTES` (checked before allocating).
    InfeasibleLimits
        If no split keeps every robot within its limit (or the DP stopped early and the
        greedy routes do not either).
    """
    del seed
    stop = stop or Stop()
    trivial = trivial_fleet_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    t, m = len(problem.tasks), problem.route_count
    need = table_bytes(t, m)
    if need > MAX_TABLE_BYTES:
        # Past ~1,000 tasks the byte count no longer fits a float: give its power of two.
        size = (
            f"{need / 2**20:,.0f} MiB" if need.bit_length() < 1000 else f"2^{need.bit_length()} B"
        )
        raise SolverError(
            f"held-karp needs {size} for {t} tasks and {m} robots "
            f"(limit {MAX_TABLE_BYTES / 2**20:.0f} MiB, at most {max_tasks(m)} tasks); "
            "use cp-sat or routing"
        )
    costs: list[np.ndarray] = []
    for r in range(m):
        logger.debug("held-karp: route costs of robot %d of %d", r + 1, m)
        route_costs = _route_costs(problem, r, stop)
        if route_costs is None:
            return offered(stopped_result(problem, None, "held-karp"), incumbent)
        costs.append(route_costs)
    if problem.objective == MAKESPAN:
        phase = _split(costs, np.maximum, t, stop)
        if phase is None:
            return offered(stopped_result(problem, None, "held-karp"), incumbent)
        least = phase[0]
        if least == np.inf:
            raise InfeasibleLimits(
                "no assignment of the tasks keeps every robot within its max_length"
            )
        # If phase 2 is stopped, phase 1's own split is the answer: its makespan is optimal.
        makespan_split = _assignment(costs, phase[1], np.maximum, t)
        del phase  # its tables: phase 2 makes its own (table_bytes counts one set)
        # Phase 2: M* is a limit on every route (see the Notes).
        for c in costs:
            c[c > band(least)] = np.inf
    split = _split(costs, np.add, t, stop)
    if split is None:
        if problem.objective != MAKESPAN:
            return offered(stopped_result(problem, None, "held-karp"), incumbent)
        routes = [_route(problem, r, subset) for r, subset in enumerate(makespan_split)]
        return offered(stopped_result(problem, routes, "held-karp", least), incumbent)
    value, tables = split
    if value == np.inf:
        raise InfeasibleLimits("no assignment of the tasks keeps every robot within its max_length")
    subsets = _assignment(costs, tables, np.add, t)
    routes = [_route(problem, r, subset) for r, subset in enumerate(subsets)]
    return offered(fleet_result(problem, routes, OPTIMAL), incumbent)
