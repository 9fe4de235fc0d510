"""Precedence pairs over the nodes of a :class:`~mdpp_opt.ordering.problem.Problem`.

A pair ``(a, b)`` of task nodes says that ``a`` is visited before ``b`` and, with several
routes, by the same route. The helpers here check routes against pairs, repair a route that
breaks some, and build the greedy route that keeps them; every solver uses them
(``models/ordering_rules.md``). The instance readers use :func:`find_cycle`, so importing
this module imports nothing but the standard library.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

Pair = tuple[int, int]


def find_cycle(n: int, pairs: Sequence[Pair]) -> list[int] | None:
    """One cycle of the directed graph on ``range(n)`` with arcs ``pairs``, or ``None``.

    Iterative depth-first search (no recursion limit on long chains), ``O(n + pairs)``.
    """
    successors: list[list[int]] = [[] for _ in range(n)]
    for a, b in pairs:
        successors[a].append(b)
    colour = [0] * n  # 0 unseen, 1 on the stack, 2 done
    parent = [-1] * n
    for root in range(n):
        if colour[root]:
            continue
        stack = [(root, 0)]
        colour[root] = 1
        while stack:
            node, i = stack[-1]
            if i < len(successors[node]):
                stack[-1] = (node, i + 1)
                nxt = successors[node][i]
                if colour[nxt] == 0:
                    colour[nxt], parent[nxt] = 1, node
                    stack.append((nxt, 0))
                elif colour[nxt] == 1:  # back arc: nxt ... node -> nxt
                    cycle, here = [node], node
                    while here != nxt:
                        here = parent[here]
                        cycle.append(here)
                    return cycle[::-1]
            else:
                colour[node] = 2
                stack.pop()
    return None


def broken_pair(routes: Sequence[Sequence[int]], pairs: Sequence[Pair]) -> Pair | None:
    """The first pair that ``routes`` break (``b`` before ``a``, or on another route), or
    ``None`` when every pair holds. A node missing from every route breaks its pairs."""
    if not pairs:
        return None
    where: dict[int, tuple[int, int]] = {}
    for r, route in enumerate(routes):
        for position, node in enumerate(route):
            where.setdefault(int(node), (r, position))
    for a, b in pairs:
        wa, wb = where.get(a), where.get(b)
        if wa is None or wb is None or wa[0] != wb[0] or wa[1] >= wb[1]:
            return a, b
    return None


def respects(routes: Sequence[Sequence[int]], pairs: Sequence[Pair]) -> bool:
    """Whether every pair holds in ``routes`` (:func:`broken_pair` finds none)."""
    return broken_pair(routes, pairs) is None


def predecessors(n: int, pairs: Sequence[Pair]) -> list[list[int]]:
    """``predecessors(n, pairs)[b]``: every ``a`` of a pair ``(a, b)``."""
    before: list[list[int]] = [[] for _ in range(n)]
    for a, b in pairs:
        before[b].append(a)
    return before


def repair(route: Sequence[int], pairs: Sequence[Pair]) -> tuple[int, ...]:
    """``route`` with every pair kept, changed as little as a greedy pass can.

    The route's inner nodes are taken in their order; one whose predecessors are not all
    placed yet waits, and is placed right after the last of them (stable topological order:
    a route that keeps every pair comes back unchanged). The first and last node stay.

    Notes
    -----
    ``O(k + pairs)``; the pairs must be acyclic (a :class:`~mdpp_opt.ordering.problem.Problem`
    checks that), and every pair's nodes inner nodes of ``route``.
    """
    if not pairs or len(route) <= 3:
        return tuple(route)
    inner = [int(v) for v in route[1:-1]]
    n = max(max(inner), max(max(p) for p in pairs)) + 1
    missing = [0] * n
    after: list[list[int]] = [[] for _ in range(n)]
    for a, b in pairs:
        missing[b] += 1
        after[a].append(b)
    rank = {v: i for i, v in enumerate(inner)}
    out: list[int] = []
    ready: list[tuple[int, int]] = []  # nodes freed by a placement, by their rank

    def place(v: int) -> None:
        out.append(v)
        for w in after[v]:
            missing[w] -= 1
            if missing[w] == 0 and w in waiting:
                heapq.heappush(ready, (rank[w], w))

    waiting: set[int] = set()
    for v in inner:
        if missing[v]:
            waiting.add(v)
            continue
        place(v)
        while ready:
            _, w = heapq.heappop(ready)
            waiting.discard(w)
            place(w)
    assert not waiting, "precedence pairs form a cycle"
    return (int(route[0]), *out, int(route[-1]))


def greedy_route(
    cost: np.ndarray, start: int, end: int, tasks: np.ndarray, pairs: Sequence[Pair]
) -> tuple[int, ...]:
    """Nearest-neighbour route that keeps ``pairs``: from ``start`` always to the nearest
    task whose predecessors are all visited (ties: lowest node), then to ``end``."""
    import numpy as np

    k = cost.shape[0]
    missing = np.zeros(k, dtype=np.int64)
    after: list[list[int]] = [[] for _ in range(k)]
    for a, b in pairs:
        missing[b] += 1
        after[a].append(b)
    open_ = np.zeros(k, dtype=bool)
    open_[tasks] = True
    sequence, here = [start], start
    for _ in range(len(tasks)):
        allowed = open_ & (missing == 0)
        here = int(np.argmin(np.where(allowed, cost[here], math.inf)))
        if not allowed[here]:  # every allowed arc is infinite: take the first allowed
            here = int(np.flatnonzero(allowed)[0])
        open_[here] = False
        sequence.append(here)
        for w in after[here]:
            missing[w] -= 1
    sequence.append(end)
    return tuple(sequence)
