"""A route polish whose moves never break a precedence pair.

Two moves, each evaluated for every position at once with numpy:

- **or-opt**: a stretch of 1 to 3 consecutive nodes moves elsewhere on the route, but only
  between the last of its members' predecessors and the first of their successors that stay
  outside the stretch (so every pair keeps its order); with symmetric costs also reversed when
  no pair lies inside the stretch;
- **2-opt** (symmetric costs): a stretch is reversed only while no pair has both tasks in it
  (growing the stretch from its first node, the first such pair ends the scan).

Local search applies the best improving move of each stretch until none improves; an iterated
search then kicks the route (a random allowed or-opt move, improving or not) and searches
again, keeping the best route, until the stop. ``O(k)`` numpy work per stretch. See
``models/ordering_rules.md``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.stop import Stop

SEGMENT = 3
"""Longest stretch an or-opt move carries."""

_EPS = 1e-9


class _Rules:
    """Each node's predecessors and successors under the pairs."""

    def __init__(self, k: int, pairs: Sequence[tuple[int, int]]) -> None:
        self.before: list[list[int]] = [[] for _ in range(k)]
        self.after: list[list[int]] = [[] for _ in range(k)]
        for a, b in pairs:
            self.before[b].append(a)
            self.after[a].append(b)


def _or_opt(
    d: np.ndarray, route: list[int], i: int, length: int, rules: _Rules, symmetric: bool
) -> tuple[float, list[int]] | None:
    """The best allowed move of ``route[i : i + length]``: its gain (negative: shorter) and
    the new route, or ``None`` when no allowed position differs from where it is."""
    seg = route[i : i + length]
    rest = route[:i] + route[i + length :]
    members = set(seg)
    where = {v: p for p, v in enumerate(rest)}
    lo = 0
    hi = len(rest) - 2  # insert after rest[p], p in [lo, hi]: before the end
    inside_pair = False
    for v in seg:
        for a in rules.before[v]:
            if a in members:
                inside_pair = True
            else:
                lo = max(lo, where[a])
        for b in rules.after[v]:
            if b not in members:
                hi = min(hi, where[b] - 1)
    if lo > hi:
        return None
    removed = (
        d[route[i - 1], seg[0]] + d[seg[-1], route[i + length]] - d[route[i - 1], route[i + length]]
    )
    r = np.asarray(rest)
    p = np.arange(lo, hi + 1)
    left, right = r[p], r[p + 1]
    added = d[left, seg[0]] + d[seg[-1], right] - d[left, right]
    best_gain, best_p, best_reverse = np.inf, -1, False
    added[p == i - 1] = np.inf  # its own place
    j = int(np.argmin(added))
    if added[j] - removed < best_gain:
        best_gain, best_p = float(added[j] - removed), int(p[j])
    if symmetric and length > 1 and not inside_pair:
        # Reversed in its own place too (then it is a 2-opt of the stretch).
        flipped = d[left, seg[-1]] + d[seg[0], right] - d[left, right]
        j = int(np.argmin(flipped))
        if flipped[j] - removed < best_gain:
            best_gain, best_p, best_reverse = float(flipped[j] - removed), int(p[j]), True
    if best_p < 0:
        return None
    moved = seg[::-1] if best_reverse else seg
    return best_gain, rest[: best_p + 1] + moved + rest[best_p + 1 :]


def _two_opt(
    d: np.ndarray, route: list[int], i: int, rules: _Rules
) -> tuple[float, list[int]] | None:
    """The best reversal of ``route[i : j + 1]`` over the ``j`` that hold no pair (symmetric
    costs): its gain and the new route."""
    n = len(route)
    held: set[int] = set()
    last = i
    for j in range(i, n - 1):
        v = route[j]
        if any(a in held for a in rules.before[v]) or any(b in held for b in rules.after[v]):
            break
        held.add(v)
        last = j
    if last <= i:
        return None
    r = np.asarray(route)
    j = np.arange(i + 1, last + 1)
    gain = d[r[i - 1], r[j]] + d[r[i], r[j + 1]] - d[r[i - 1], r[i]] - d[r[j], r[j + 1]]
    best = int(np.argmin(gain))
    if gain[best] >= -_EPS:
        return None
    end = int(j[best])
    return float(gain[best]), route[:i] + route[i : end + 1][::-1] + route[end + 1 :]


def _local_search(
    d: np.ndarray, route: list[int], rules: _Rules, symmetric: bool, stop: Stop
) -> list[int]:
    improved = True
    while improved and not stop.expired():
        improved = False
        i = 1
        while i < len(route) - 1:
            best: tuple[float, list[int]] | None = None
            for length in range(1, SEGMENT + 1):
                if i + length > len(route) - 1:
                    break
                move = _or_opt(d, route, i, length, rules, symmetric)
                if move is not None and (best is None or move[0] < best[0]):
                    best = move
            if symmetric:
                move = _two_opt(d, route, i, rules)
                if move is not None and (best is None or move[0] < best[0]):
                    best = move
            if best is not None and best[0] < -_EPS:
                route = best[1]
                improved = True
            i += 1
    return route


def _kick(route: list[int], rules: _Rules, rng: np.random.Generator) -> list[int]:
    """A random allowed or-opt move (improving or not)."""
    for _ in range(20):
        i = int(rng.integers(1, len(route) - 1))
        length = int(rng.integers(1, SEGMENT + 1))
        if i + length > len(route) - 1:
            continue
        seg = route[i : i + length]
        rest = route[:i] + route[i + length :]
        members = set(seg)
        where = {v: p for p, v in enumerate(rest)}
        lo, hi = 0, len(rest) - 2
        for v in seg:
            for a in rules.before[v]:
                if a not in members:
                    lo = max(lo, where[a])
            for b in rules.after[v]:
                if b not in members:
                    hi = min(hi, where[b] - 1)
        if lo >= hi:
            continue
        p = int(rng.integers(lo, hi + 1))
        return rest[: p + 1] + seg + rest[p + 1 :]
    return route


def polish_keeping_pairs(
    problem: Problem, route: Sequence[int], stop: Stop, *, seed: int = 0
) -> Route:
    """Shorten one route of ``problem`` without breaking a precedence pair, until ``stop``.

    Parameters
    ----------
    problem
        Its costs (symmetric or not) and pairs; ``route`` runs from a start to an end (equal for
        a closed tour) through nodes of it.
    route
        A route that keeps every pair of its nodes.
    stop
        Deadline and requests; with a ``solution_limit``, that many kicks at most.
    seed
        Seeds the kicks.

    Returns
    -------
    tuple of int
        A route with the same ends and nodes, never longer, keeping every pair.
    """
    d = problem.cost
    rules = _Rules(problem.size, problem.precedence)
    symmetric = problem.symmetric
    rng = np.random.default_rng(seed)
    current = _local_search(d, [int(v) for v in route], rules, symmetric, stop)
    best, best_length = current, problem.length(current)
    kicks = 0
    while len(current) > 4 and not stop.expired():
        if stop.solution_limit is not None and kicks >= stop.solution_limit:
            break
        kicks += 1
        trial = _local_search(d, _kick(_kick(best, rules, rng), rules, rng), rules, symmetric, stop)
        length = problem.length(trial)
        if length < best_length - _EPS * max(1.0, best_length):
            best, best_length = trial, length
    return tuple(best)
