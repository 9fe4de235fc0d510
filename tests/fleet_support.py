"""Fleet instances and a reference optimum written independently of every fleet solver."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence

import numpy as np

from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, band
from mdpp_opt.ordering.problem import MAKESPAN, Problem


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def layout(closed: Sequence[bool], t: int) -> tuple[list[int], list[int], int]:
    """Starts ``0 .. m-1``, then the open robots' ends, then the ``t`` tasks:
    ``(starts, ends, nodes)``."""
    m = len(closed)
    starts, ends = list(range(m)), []
    following = m
    for r, is_closed in enumerate(closed):
        if is_closed:
            ends.append(r)
        else:
            ends.append(following)
            following += 1
    return starts, ends, following + t


def random_problem(
    seed: int,
    t: int,
    closed: Sequence[bool],
    objective: str = MAKESPAN,
    max_lengths: Sequence[float | None] | None = None,
    asymmetric: bool = False,
) -> Problem:
    """``t`` tasks and one robot per entry of ``closed`` among uniform random points (or a
    random asymmetric matrix): ties have probability zero."""
    starts, ends, k = layout(closed, t)
    rng = np.random.default_rng(seed)
    if asymmetric:
        cost = rng.uniform(1, 100, size=(k, k))
        np.fill_diagonal(cost, 0)
    else:
        cost = euclidean(rng.uniform(0, 100, size=(k, 2)))
    return Problem(cost, starts, ends, objective=objective, max_lengths=max_lengths)


def route_length(cost: np.ndarray, route: Sequence[int]) -> float:
    return float(sum(cost[a, b] for a, b in itertools.pairwise(route)))


def brute_force(problem: Problem) -> tuple[tuple[float, ...], tuple[tuple[int, ...], ...]] | None:
    """The optimum's key and routes, by trying every assignment of the tasks to the robots and
    every order of each robot's tasks (``None`` when no assignment keeps the limits).

    For one assignment, each robot's shortest order is best for both objectives (a shorter
    route lowers neither the maximum nor the sum less), so robots are ordered independently.
    """
    cost, m = problem.cost, problem.route_count
    tasks = [int(v) for v in problem.tasks]

    @functools.cache
    def best_route(r: int, subset: tuple[int, ...]) -> tuple[float, tuple[int, ...]]:
        s, e = problem.starts[r], problem.ends[r]
        return min(
            (route_length(cost, (s, *order, e)), (s, *order, e))
            for order in itertools.permutations(subset)
        )

    found = []
    for owner in itertools.product(range(m), repeat=len(tasks)):
        picked = [
            best_route(r, tuple(x for x, o in zip(tasks, owner, strict=True) if o == r))
            for r in range(m)
        ]
        lengths = [length for length, _ in picked]
        if any(
            length > problem.limit(r) * (1 + LIMIT_TOLERANCE) for r, length in enumerate(lengths)
        ):
            continue
        found.append((max(lengths), sum(lengths), tuple(route for _, route in picked)))
    if not found:
        return None
    if problem.objective != MAKESPAN:
        total, routes = min((f[1], f[2]) for f in found)
        return (total,), routes
    least = min(f[0] for f in found)
    makespan, total, routes = min((f for f in found if f[0] <= band(least)), key=lambda f: f[1])
    return (makespan, total), routes
