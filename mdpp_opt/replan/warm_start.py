"""The old order as a start for the new search, and the ``keep`` rule (``models/replan.md``).

Warm start: the tasks left in the old order, in that order, with each added task put where it
lengthens the route least (cheapest insertion, after the kept tasks); for a fleet, each added
task goes into the route and place that lengthen the objective least.

``keep`` k: the route's first k tasks are fixed. The problem the solvers see is smaller by
them: the route starts at the k-th kept task, and the fixed stretch from the robot's position
through the kept tasks is added to every arc out of that node (and into it, to keep the costs
symmetric; no route enters a start). Every route length, and so every solver's objective and
lower bound, is then the full route's, and any solver, exact or not, keeps the rule without
knowing of it.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import OrderResult, Route


def insert_cheapest(
    cost: np.ndarray, routes: list[list[int]], tasks: Sequence[int], fixed: Sequence[int]
) -> None:
    """Insert each of ``tasks`` (in turn) where it adds least to its route, in place.

    ``routes`` are node sequences start .. end; position ``p`` of route ``r`` may take a new
    node only after its first ``fixed[r] + 1`` nodes (the start and the kept tasks).
    """
    for task in tasks:
        best: tuple[float, int, int] | None = None
        for r, route in enumerate(routes):
            seq = np.asarray(route)
            lo = fixed[r]
            a, b = seq[lo:-1], seq[lo + 1 :]
            if len(a) == 0:
                continue
            added = cost[a, task] + cost[task, b] - cost[a, b]
            p = int(np.argmin(added))
            if best is None or added[p] < best[0]:
                best = (float(added[p]), r, lo + p + 1)
        assert best is not None
        _, r, at = best
        routes[r].insert(at, int(task))


@dataclass(frozen=True)
class Reduced:
    """A problem without its kept tasks, and the way back to the full routes.

    Attributes
    ----------
    problem
        The smaller problem (its nodes: :attr:`nodes` of the full one).
    nodes
        Full-problem node of each reduced node.
    prefixes
        Per route, the full route's fixed first nodes (its start, then the kept tasks but the
        last, which is the reduced route's start).
    """

    problem: Problem
    nodes: np.ndarray
    prefixes: tuple[tuple[int, ...], ...]

    def full_route(self, route: Route, r: int) -> Route:
        return (*self.prefixes[r], *(int(self.nodes[v]) for v in route))

    def reduced_route(self, route: Route, r: int) -> Route:
        inverse = {int(v): i for i, v in enumerate(self.nodes)}
        return tuple(inverse[v] for v in route[len(self.prefixes[r]) :])

    def full_result(self, result: OrderResult) -> OrderResult:
        """``result`` of :attr:`problem` on the full problem's nodes (lengths are equal)."""
        from dataclasses import replace

        routes = tuple(self.full_route(route, r) for r, route in enumerate(result.routes))
        return replace(result, routes=routes)


def reduce_kept(problem: Problem, kept: Sequence[Sequence[int]]) -> Reduced | None:
    """``problem`` with route ``r`` starting at its last kept task ``kept[r][-1]``, the fixed
    stretch before it added to that node's arcs; ``None`` when nothing is kept."""
    if not any(kept):
        return None
    cost = problem.cost
    starts = list(problem.starts)
    offsets = [0.0] * len(starts)
    prefixes = []
    for r, tasks in enumerate(kept):
        if tasks:
            path = [problem.starts[r], *tasks]
            offsets[r] = float(sum(cost[a, b] for a, b in itertools.pairwise(path)))
            starts[r] = int(tasks[-1])
            prefixes.append(tuple(path[:-1]))
        else:
            prefixes.append(())
    dropped = {
        int(v) for r, tasks in enumerate(kept) for v in (problem.starts[r], *tasks[:-1]) if tasks
    }
    # A closed route whose start is dropped ends there still: keep its end node.
    keep_nodes = {int(e) for e in problem.ends}
    nodes = np.array(
        [v for v in range(problem.size) if v not in dropped or v in keep_nodes], dtype=np.int64
    )
    index = {int(v): i for i, v in enumerate(nodes)}
    sub = np.array(cost[np.ix_(nodes, nodes)], dtype=np.float64)
    for r, offset in enumerate(offsets):
        if offset:
            s = index[starts[r]]
            sub[s, :] += offset
            sub[:, s] += offset
            sub[s, s] = 0.0
    reduced = Problem(
        sub,
        [index[s] for s in starts],
        [index[int(e)] for e in problem.ends],
        objective=problem.objective,
        max_lengths=problem.max_lengths,
    )
    return Reduced(reduced, nodes, tuple(prefixes))


def route_value(problem: Problem, routes: Sequence[Route]) -> OrderResult:
    """``routes`` as a feasible result of ``problem``, with its length and makespan."""
    lengths = [problem.length(route) for route in routes]
    if problem.route_count == 1:
        return OrderResult.single(routes[0], lengths[0])
    return OrderResult(
        tuple(tuple(map(int, route)) for route in routes),
        float(sum(lengths)),
        "feasible",
        makespan=float(max(lengths)),
        objective=problem.objective,
    )
