"""Ordering problems with rules (precedence pairs, ends anywhere) and a reference optimum that
shares no code with any solver: every assignment, every order, filtered by the pairs."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence

import numpy as np

from mdpp_opt.ordering.problem import MAKESPAN, Problem

TIE = 1e-9


def random_pairs(
    rng: np.random.Generator, tasks: Sequence[int], count: int
) -> list[tuple[int, int]]:
    """``count`` distinct pairs ``(a, b)`` that follow a random hidden order of ``tasks`` (so
    they never form a cycle), chains and shared tasks included."""
    hidden = list(rng.permutation(list(tasks)))
    candidates = [
        (hidden[i], hidden[j]) for i in range(len(hidden)) for j in range(i + 1, len(hidden))
    ]
    picked = rng.choice(len(candidates), size=min(count, len(candidates)), replace=False)
    return [(int(candidates[i][0]), int(candidates[i][1])) for i in sorted(picked)]


def rules_problem(
    seed: int,
    t: int,
    robots: Sequence[str] = ("open",),
    pairs: int = 3,
    objective: str = MAKESPAN,
    max_lengths: Sequence[float | None] | None = None,
) -> Problem:
    """``t`` tasks among uniform random points, one robot per entry of ``robots``: ``"closed"``
    (start = end), ``"open"`` (an end point of its own) or ``"any"`` (a dummy end at cost 0
    from everywhere, as ``"end": "any"`` makes it); ``pairs`` random precedence pairs.

    Nodes: the robots' starts, then their ends (closed robots none), then the tasks.
    """
    rng = np.random.default_rng(seed)
    m = len(robots)
    starts = list(range(m))
    ends: list[int] = []
    following = m
    for r, kind in enumerate(robots):
        if kind == "closed":
            ends.append(r)
        else:
            ends.append(following)
            following += 1
    k = following + t
    points = rng.uniform(0, 100, size=(k, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    for r, kind in enumerate(robots):
        if kind == "any":
            cost[ends[r], :] = 0.0
            cost[:, ends[r]] = 0.0
    tasks = list(range(following, k))
    precedence = random_pairs(rng, tasks, pairs)
    return Problem(
        cost, starts, ends, objective=objective, max_lengths=max_lengths, precedence=precedence
    )


def route_length(cost: np.ndarray, route: Sequence[int]) -> float:
    return float(sum(cost[a, b] for a, b in itertools.pairwise(route)))


def keeps(route: Sequence[int], pairs: Sequence[tuple[int, int]]) -> bool:
    """Whether ``route`` visits ``a`` before ``b`` for every pair with both on it, and holds
    both or neither of every pair."""
    where = {v: i for i, v in enumerate(route)}
    for a, b in pairs:
        if (a in where) != (b in where):
            return False
        if a in where and where[a] >= where[b]:
            return False
    return True


def brute_force(problem: Problem) -> tuple[float, float] | None:
    """``(makespan, total)`` of the optimum (for the total objective, ``(total, total)``), by
    every assignment of the tasks and every order of each robot's tasks that keeps the pairs;
    ``None`` when none keeps the limits."""
    cost, m = problem.cost, problem.route_count
    tasks = [int(v) for v in problem.tasks]
    pairs = problem.precedence

    @functools.cache
    def best(r: int, subset: tuple[int, ...]) -> float:
        s, e = problem.starts[r], problem.ends[r]
        lengths = [
            route_length(cost, (s, *order, e))
            for order in itertools.permutations(subset)
            if keeps(order, pairs)
        ]
        return min(lengths, default=float("inf"))

    found = []
    for owner in itertools.product(range(m), repeat=len(tasks)):
        lengths = [
            best(r, tuple(x for x, o in zip(tasks, owner, strict=True) if o == r)) for r in range(m)
        ]
        if any(length > problem.limit(r) * (1 + TIE) for r, length in enumerate(lengths)):
            continue
        found.append((max(lengths), sum(lengths)))
    if not found:
        return None
    if problem.objective != MAKESPAN:
        total = min(f[1] for f in found)
        return total, total
    least = min(f[0] for f in found)
    return least, min(f[1] for f in found if f[0] <= least * (1 + TIE))
