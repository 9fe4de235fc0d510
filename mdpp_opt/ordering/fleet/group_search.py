"""A fleet search whose moves never break a precedence pair: relocate whole groups.

A *group* is a connected set of tasks under the precedence pairs (a task in no pair is a group
of its own); all of a group's tasks must be on one route. One move takes a group off its route
and inserts its tasks into any route (its own included), one at a time in an order that keeps
its pairs (each task by cheapest insertion after every predecessor already placed), and keeps
the result when it improves the objective's key within every limit. Sweeps over the groups in
random order repeat until none improves (:func:`relocate_groups`); :func:`improve_groups`
then kicks (a few groups out and back in) and searches again until the stop. See
``models/ordering_rules.md``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, MAKESPAN
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.stop import Stop


def groups(problem: Problem) -> list[list[int]]:
    """The tasks in groups connected by precedence pairs, each in a topological order (every
    task after its predecessors), groups by their lowest task."""
    parent = {int(t): int(t) for t in problem.tasks}

    def find(v: int) -> int:
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    for a, b in problem.precedence:
        parent[find(a)] = find(b)
    members: dict[int, list[int]] = {}
    for t in parent:
        members.setdefault(find(t), []).append(t)
    before: dict[int, list[int]] = {}
    for a, b in problem.precedence:
        before.setdefault(b, []).append(a)
    ordered = []
    for tasks in sorted(members.values(), key=min):
        placed: list[int] = []
        left = sorted(tasks)
        while left:
            ready = next(t for t in left if all(a in placed for a in before.get(t, ())))
            placed.append(ready)
            left.remove(ready)
        ordered.append(placed)
    return ordered


def _insert(
    cost: np.ndarray, route: list[int], group: Sequence[int], before: dict[int, list[int]]
) -> tuple[list[int], float]:
    """``route`` with ``group``'s tasks inserted in turn, each at its cheapest position after
    its predecessors, and the added length."""
    route = list(route)
    added = 0.0
    for task in group:
        lo = max((route.index(a) for a in before.get(task, ())), default=0)
        here = np.asarray(route[lo:])
        delta = cost[here[:-1], task] + cost[task, here[1:]] - cost[here[:-1], here[1:]]
        p = int(np.argmin(delta))
        route.insert(lo + p + 1, task)
        added += float(delta[p])
    return route, added


def improve_groups(
    problem: Problem, routes: Sequence[Route], stop: Stop, *, seed: int = 0
) -> list[Route]:
    """Iterated group search until ``stop``: :func:`relocate_groups` to a local optimum, then
    over and over a kick (a few random groups taken out and put back, each where it serves
    the key best) and the local search again, keeping the best routes.

    Parameters
    ----------
    problem, routes, stop, seed
        As for :func:`relocate_groups`; the kicks draw from ``seed`` too. With a
        ``solution_limit``, that many kicks at most.

    Returns
    -------
    list of tuple of int
        Routes never worse than ``routes`` in the objective's key, keeping every pair and limit.
    """
    rng = np.random.default_rng(seed)
    best = relocate_groups(problem, routes, stop, seed=seed)
    best_key = _key(problem, best)
    current, current_key = best, best_key
    all_groups = groups(problem)
    kicks = 0
    while not stop.expired() and len(all_groups) > 1:
        if stop.solution_limit is not None and kicks >= stop.solution_limit:
            break
        kicks += 1
        count = int(rng.integers(1, max(2, len(all_groups) // 4) + 1))
        picked = [all_groups[int(i)] for i in rng.choice(len(all_groups), count, replace=False)]
        kicked = _reinsert(problem, current, picked, rng)
        if kicked is None:
            continue
        trial = relocate_groups(problem, kicked, stop, seed=int(rng.integers(2**31)))
        trial_key = _key(problem, trial)
        if trial_key < best_key:
            best, best_key = trial, trial_key
        # Accept a trial no worse than the current routes (ties too: they move the search on).
        if trial_key <= current_key:
            current, current_key = trial, trial_key
        else:
            current, current_key = best, best_key
    return best


def _key(problem: Problem, routes: Sequence[Route]) -> tuple[float, ...]:
    return _score(problem, np.array([problem.length(route) for route in routes]))


def _reinsert(
    problem: Problem,
    routes: Sequence[Route],
    picked: list[list[int]],
    rng: np.random.Generator,
) -> list[Route] | None:
    """``routes`` with the groups ``picked`` taken out and put back one by one (random order),
    each into the route where the key is best; ``None`` when one fits no route's limit."""
    out = set().union(*picked)
    current = [[v for v in route if v not in out] for route in routes]
    lengths = np.array([problem.length(route) for route in current])
    limits = np.array([problem.limit(r) for r in range(problem.route_count)])
    limits = limits * (1 + LIMIT_TOLERANCE)
    before: dict[int, list[int]] = {}
    for a, b in problem.precedence:
        before.setdefault(b, []).append(a)
    for g in rng.permutation(len(picked)):
        group = picked[int(g)]
        choice: tuple[tuple[float, ...], int, list[int], float] | None = None
        for q in range(problem.route_count):
            grown, added = _insert(problem.cost, current[q], group, before)
            if lengths[q] + added > limits[q]:
                continue
            trial = lengths.copy()
            trial[q] += added
            key = _score(problem, trial)
            if choice is None or key < choice[0]:
                choice = (key, q, grown, lengths[q] + added)
        if choice is None:
            return None
        _, q, grown, new_length = choice
        current[q], lengths[q] = grown, new_length
    return [tuple(route) for route in current]


def relocate_groups(
    problem: Problem, routes: Sequence[Route], stop: Stop, *, seed: int = 0
) -> list[Route]:
    """Improve routes that keep every pair by group moves until no move improves or ``stop``.

    Parameters
    ----------
    problem
        A fleet problem (any costs), its precedence pairs kept by ``routes``.
    routes
        Feasible routes (within the limits, every pair on one route in order).
    stop
        Deadline and requests, checked before every move.
    seed
        Order of the groups in each sweep.

    Returns
    -------
    list of tuple of int
        Routes never worse than ``routes`` in the objective's key, keeping every pair and limit.
    """
    cost = problem.cost
    current = [list(route) for route in routes]
    lengths = np.array([problem.length(route) for route in current])
    limits = np.array([problem.limit(r) for r in range(problem.route_count)])
    limits = limits * (1 + LIMIT_TOLERANCE)
    before: dict[int, list[int]] = {}
    for a, b in problem.precedence:
        before.setdefault(b, []).append(a)
    where = {v: r for r, route in enumerate(current) for v in route[1:-1]}
    rng = np.random.default_rng(seed)
    all_groups = groups(problem)
    improved = True
    while improved and not stop.expired():
        improved = False
        for g in rng.permutation(len(all_groups)):
            if stop.expired():
                break
            group = all_groups[int(g)]
            r = where[group[0]]
            members = set(group)
            stripped = [v for v in current[r] if v not in members]
            stripped_length = problem.length(stripped)
            key = _score(problem, lengths)
            best: tuple[tuple[float, ...], int, list[int], float] | None = None
            for q in range(problem.route_count):
                base = stripped if q == r else current[q]
                base_length = stripped_length if q == r else lengths[q]
                grown, added = _insert(cost, base, group, before)
                new_length = base_length + added
                if new_length > limits[q]:
                    continue
                trial = lengths.copy()
                trial[r] = stripped_length
                trial[q] = new_length
                trial_key = _score(problem, trial)
                if trial_key < key and (best is None or trial_key < best[0]):
                    best = (trial_key, q, grown, new_length)
            if best is not None and _improves(best[0], key):
                _, q, grown, new_length = best
                if q != r:
                    current[r] = stripped
                    lengths[r] = stripped_length
                current[q] = grown
                lengths[q] = problem.length(grown)
                for v in group:
                    where[v] = q
                improved = True
    return [tuple(route) for route in current]


def _improves(new: tuple[float, ...], old: tuple[float, ...]) -> bool:
    """Whether ``new`` beats ``old`` by more than rounding (no endless cycling on ties)."""
    for x, y in zip(new, old, strict=True):
        if x < y - 1e-9 * max(1.0, abs(y)):
            return True
        if x > y + 1e-9 * max(1.0, abs(y)):
            return False
    return False


def _score(problem: Problem, lengths: np.ndarray) -> tuple[float, ...]:
    """The search's own order of solutions: ``(makespan, total)`` or ``(total,)``, compared
    exactly (a move is taken when it lowers this; whether the result beats the fleet search's
    best is then judged by the one objective rule, :mod:`mdpp_opt.ordering.objective`)."""
    total = float(lengths.sum())
    if problem.objective == MAKESPAN:
        return (float(lengths.max(initial=0.0)), total)
    return (total,)
