"""What every fleet solver shares: route lengths, the objective's order, feasibility, results.

A fleet solution is a tuple of routes, one per robot in problem order, route ``r`` running
from ``problem.starts[r]`` to ``problem.ends[r]`` (a closed tour's start appears first and
last), the routes together visiting every task exactly once. It is *feasible* when no route
is longer than its robot's limit. Solutions are compared by the one objective rule,
:class:`mdpp_opt.ordering.objective.Objective` (:func:`rule` gives a problem's).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdpp_opt.errors import SolverError, SolverFault
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, Objective
from mdpp_opt.ordering.problem import MAKESPAN, Problem, sequence_length
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, OrderResult, Route


class InfeasibleLimits(SolverError):  # noqa: N818 - named for what the user must change
    """No assignment of the tasks keeps every robot within its ``max_length`` (proven, or
    none was found in the time the search had: the message says which)."""


def route_lengths(problem: Problem, routes: Sequence[Route]) -> np.ndarray:
    """Each route's length along the problem's costs (float64, one per route)."""
    return np.array([sequence_length(problem.cost, route) for route in routes], dtype=np.float64)


def rule(problem: Problem) -> Objective:
    """The objective rule of ``problem`` (:class:`~mdpp_opt.ordering.objective.Objective`)."""
    return Objective(problem.objective)


def routes_key(problem: Problem, routes: Sequence[Route]) -> tuple[float, float]:
    """``(makespan, total)`` of ``routes`` along the problem's costs."""
    return rule(problem).key(route_lengths(problem, routes))


def within_limits(problem: Problem, lengths: Sequence[float] | np.ndarray) -> bool:
    """Whether no route is longer than its robot's limit (up to :data:`LIMIT_TOLERANCE`)."""
    if problem.max_lengths is None:
        return True
    return all(
        length <= problem.limit(r) * (1 + LIMIT_TOLERANCE) for r, length in enumerate(lengths)
    )


def fits(problem: Problem, route: int, length: float) -> bool:
    """Whether one route of ``length`` keeps robot ``route``'s limit."""
    return length <= problem.limit(route) * (1 + LIMIT_TOLERANCE)


def fleet_result(
    problem: Problem,
    routes: Sequence[Sequence[int]],
    status: str = FEASIBLE,
    lower_bound: float | None = None,
    solver: str | None = None,
) -> OrderResult:
    """The result of ``routes``: total length, makespan and the problem's objective.

    ``lower_bound`` bounds the objective's value (the makespan, or the total). A proven
    optimum carries its own value as its bound when none is given.
    """
    routes = tuple(tuple(int(v) for v in route) for route in routes)
    lengths = route_lengths(problem, routes)
    total, makespan = float(lengths.sum()), float(lengths.max(initial=0.0))
    value = makespan if problem.objective == MAKESPAN else total
    if status == OPTIMAL and lower_bound is None:
        lower_bound = value
    if lower_bound is not None:
        lower_bound = min(float(lower_bound), value)
    return OrderResult(
        routes,
        total,
        status,
        lower_bound=lower_bound,
        solver=solver,
        makespan=makespan,
        objective=problem.objective,
    )


def check_routes(problem: Problem, routes: Sequence[Sequence[int]], solver: str) -> None:
    """Refuse routes that are not one per robot, each from its start to its end, together
    visiting every task exactly once, within every limit.

    Raises
    ------
    SolverFault
        Naming the solver and what is wrong: every solver promises these routes, so this
        is a bug (exit 70 from the CLI), and no plan may be built from them.
    """
    if len(routes) != problem.route_count:
        raise SolverFault(
            f"solver {solver!r} returned {len(routes)} routes for {problem.route_count} robots"
        )
    visited: list[int] = []
    for r, route in enumerate(routes):
        if len(route) < 2 or route[0] != problem.starts[r] or route[-1] != problem.ends[r]:
            raise SolverFault(f"solver {solver!r} returned route {r} with the wrong ends")
        visited.extend(route[1:-1])
    if sorted(visited) != [int(t) for t in problem.tasks]:
        raise SolverFault(f"solver {solver!r} did not visit every task exactly once")
    if not within_limits(problem, route_lengths(problem, routes)):
        raise SolverFault(f"solver {solver!r} returned a route longer than its max_length")


def empty_routes(problem: Problem) -> tuple[Route, ...]:
    """Every robot straight from its start to its end (the routes when there are no tasks)."""
    return tuple((s, e) for s, e in zip(problem.starts, problem.ends, strict=True))


def metric_closure(problem: Problem) -> np.ndarray:
    """Shortest-path lengths over the costs: never above them, and with the triangle
    inequality, so any route is at least as long under them as the closure says.

    F is already its own closure (it is made of shortest paths); costs rounded per arc
    (TSPLIB) may break the triangle inequality by a rounding, which the bounds must not
    assume away. Arcs out of an open route's end are left out: no route uses them. Zero-cost
    arcs (a depot's copies, duplicate points) stay arcs: scipy reads a
    zero of a dense matrix as "no arc", so the graph marks missing arcs by ``inf`` instead.
    """
    from scipy.sparse.csgraph import shortest_path

    return shortest_path(route_graph(problem), method="D" if problem.size > 400 else "FW")


def route_graph(problem: Problem) -> object:
    """The costs as a scipy sparse graph of the arcs a route may use.

    A dense matrix's zeros are no arcs to csgraph: robots at one depot (copies of a point,
    joined at cost 0) would be 2 d apart, so only an infinite cost is no arc here. No route
    leaves an open route's end: those arcs are left out (a dummy end of ``"end": "any"`` is
    reached at cost 0 from everywhere, and a way through it would make every distance 0).
    """
    from scipy.sparse.csgraph import csgraph_from_dense

    cost = problem.cost
    sinks = sorted(set(problem.ends) - set(problem.starts))
    if sinks:
        cost = cost.copy()
        cost[sinks, :] = np.inf
    return csgraph_from_dense(cost, null_value=np.inf)


def reach(problem: Problem, closure: np.ndarray | None = None) -> np.ndarray:
    """``reach[r, i]``: robot ``r``'s shortest way to do task ``problem.tasks[i]``,
    ``start -> task -> end`` in the metric closure: a lower bound on any route of ``r``
    that contains the task (equal to the route doing it alone when costs are metric)."""
    d = metric_closure(problem) if closure is None else closure
    tasks = problem.tasks
    starts = np.asarray(problem.starts)
    ends = np.asarray(problem.ends)
    return d[starts[:, None], tasks[None, :]] + d[tasks[None, :], ends[:, None]]


def unreachable_tasks(problem: Problem) -> list[int]:
    """The tasks (node indices) no robot can do within its limit, in any route: even its
    shortest way through the task (:func:`reach`, in the metric closure) is too long.

    Along the costs themselves ``start -> task -> end`` may be longer than a route that does
    the task among others when the costs are not metric (rounded per arc, asymmetric), so
    only the closure proves a task out of reach.
    """
    if problem.max_lengths is None or len(problem.tasks) == 0:
        return []
    limits = np.array([problem.limit(r) for r in range(problem.route_count)])
    ok = reach(problem) <= limits[:, None] * (1 + LIMIT_TOLERANCE)
    return [int(t) for t, able in zip(problem.tasks, ok.any(axis=0), strict=True) if not able]


def trivial_fleet_result(problem: Problem) -> OrderResult | None:
    """The optimum when there is no task (every robot start -> end), else ``None``.

    Raises
    ------
    InfeasibleLimits
        If some robot cannot even go from its start to its end within its limit.
    """
    if len(problem.tasks):
        return None
    routes = empty_routes(problem)
    if not within_limits(problem, route_lengths(problem, routes)):
        raise InfeasibleLimits("a robot cannot reach its end within its max_length")
    return fleet_result(problem, routes, OPTIMAL)


def greedy_routes(
    problem: Problem,
    allowed: Sequence[np.ndarray] | None = None,
    closure: np.ndarray | None = None,
) -> tuple[Route, ...] | None:
    """The one greedy construction of every fleet solver: cheapest insertion within the
    limits, or ``None`` when some task fits nowhere (feasible routes may still exist).

    The tasks go in farthest first (by their nearest robot's ``start -> task -> end`` in
    ``closure``, the costs when omitted), each where the objective wants it: the smallest
    longest route, then the smallest increase (makespan), or the smallest increase (total).
    When the total's criterion gets stuck (cheapest insertions fill one route up to its limit
    first), the makespan's, which keeps the routes level, is tried too.

    Parameters
    ----------
    problem
        Any fleet problem.
    allowed
        Per robot, the tasks it may do (default: all).
    closure
        Distances to order the tasks by (the metric closure, when the caller has it).
    """
    cost = problem.cost
    d = cost if closure is None else closure
    able = None if allowed is None else [set(map(int, tasks)) for tasks in allowed]
    tasks = problem.tasks
    starts, ends = np.asarray(problem.starts), np.asarray(problem.ends)
    far = (d[starts[:, None], tasks[None, :]] + d[tasks[None, :], ends[:, None]]).min(axis=0)
    order = [int(tasks[i]) for i in np.argsort(-far, kind="stable")]
    if problem.precedence:
        order = _after_predecessors(order, problem.precedence)
    kinds = [problem.objective] if problem.objective == MAKESPAN else [problem.objective, MAKESPAN]
    for kind in kinds:
        routes = _insert_all(problem, order, able, kind == MAKESPAN)
        if routes is not None:
            return routes
    return None


def _insert_all(
    problem: Problem, order: list[int], able: list[set[int]] | None, level: bool
) -> tuple[Route, ...] | None:
    """:func:`greedy_routes` under one criterion (``level``: the makespan's)."""
    cost = problem.cost
    m = problem.route_count
    sequences = [[s, e] for s, e in zip(problem.starts, problem.ends, strict=True)]
    lengths = [float(cost[s, e]) for s, e in zip(problem.starts, problem.ends, strict=True)]
    if not all(fits(problem, r, lengths[r]) for r in range(m)):
        return None
    rules = _GreedyRules(problem) if problem.precedence else None
    for task in order:
        choice: tuple[float, float, int, int] | None = None
        for r in range(m):
            if able is not None and task not in able[r]:
                continue
            seq = np.asarray(sequences[r])
            delta = cost[seq[:-1], task] + cost[task, seq[1:]] - cost[seq[:-1], seq[1:]]
            grown = lengths[r] + delta
            ok = np.flatnonzero(grown <= problem.limit(r) * (1 + LIMIT_TOLERANCE))
            if rules is not None:  # after its predecessors, on its group's route
                ok = ok[ok >= rules.first_position(task, r, sequences[r])]
            if not len(ok):
                continue
            p = int(ok[np.argmin(delta[ok])])
            others = max((lengths[q] for q in range(m) if q != r), default=0.0)
            first = max(float(grown[p]), others) if level else float(delta[p])
            key = (first, float(delta[p]), r, p)
            if choice is None or key < choice:
                choice = key
        if choice is None:
            return None
        _, added, r, p = choice
        sequences[r].insert(p + 1, task)
        lengths[r] += added
        if rules is not None:
            rules.placed(task, r)
    return tuple(tuple(seq) for seq in sequences)


def _after_predecessors(order: list[int], pairs: Sequence[tuple[int, int]]) -> list[int]:
    """``order`` reordered so that every task comes after its predecessors, otherwise as
    given (Kahn's algorithm taking the earliest ready task of ``order`` each time)."""
    import heapq

    rank = {task: i for i, task in enumerate(order)}
    waiting = dict.fromkeys(order, 0)
    after: dict[int, list[int]] = {task: [] for task in order}
    for a, b in pairs:
        waiting[b] += 1
        after[a].append(b)
    ready = [(rank[t], t) for t in order if waiting[t] == 0]
    heapq.heapify(ready)
    result = []
    while ready:
        _, task = heapq.heappop(ready)
        result.append(task)
        for b in after[task]:
            waiting[b] -= 1
            if waiting[b] == 0:
                heapq.heappush(ready, (rank[b], b))
    return result


def single_task_bound(problem: Problem) -> float:
    """The single-task bound on the objective, the one every fleet solver reports when it
    has no stronger one (``O(m)`` shortest-path runs: out of every start, into every end).

    With ``D`` the shortest-path distance over the costs: every route is at least
    ``D(s_r, e_r)``, so the total is at least their sum; some robot does each task ``i``, so
    the makespan is at least ``max_i min_r D(s_r, i) + D(i, e_r)`` over the robots whose
    limit allows it, and at least ``max_r D(s_r, e_r)``.

    Zero-cost arcs (a depot's copies, duplicate points) stay arcs: the graph is built with
    ``inf``, not ``0``, marking the missing ones, so no distance comes out longer than a path
    over the costs.
    """
    from scipy.sparse.csgraph import dijkstra

    graph = route_graph(problem)  # no arc out of an open route's end, as the closure
    starts = np.asarray(problem.starts)
    ends = np.asarray(problem.ends)
    out_of = dijkstra(graph, indices=starts)  # (m, k): from each robot's start
    into = dijkstra(graph.T.tocsr(), indices=ends)  # (m, k): to each robot's end
    m = problem.route_count
    direct = out_of[np.arange(m), ends]
    if problem.objective != MAKESPAN:
        return float(direct.sum())
    bound = float(direct.max(initial=0.0))
    tasks = problem.tasks
    if len(tasks):
        reach = out_of[:, tasks] + into[:, tasks]
        limits = np.array([problem.limit(r) for r in range(m)])
        reach = np.where(reach <= limits[:, None] * (1 + LIMIT_TOLERANCE), reach, np.inf)
        bound = max(bound, float(reach.min(axis=0).max()))
    return bound


class _GreedyRules:
    """What precedence allows :func:`greedy_routes`: a task only once its predecessors are
    routed, after them; every task of a connected group of pairs on one route."""

    def __init__(self, problem: Problem) -> None:
        k = problem.size
        self.before: list[list[int]] = [[] for _ in range(k)]
        group = list(range(k))

        def find(v: int) -> int:
            while group[v] != v:
                group[v] = group[group[v]]
                v = group[v]
            return v

        for a, b in problem.precedence:
            self.before[b].append(a)
            group[find(a)] = find(b)
        self.group = [find(v) for v in range(k)]
        self.route_of: dict[int, int] = {}  # group -> the route that has its tasks

    def first_position(self, task: int, r: int, route: list[int]) -> int:
        """Least insertion position (after ``route[position]``) for ``task`` on route ``r``,
        or ``len(route)`` when none is allowed."""
        if self.route_of.get(self.group[task], r) != r:
            return len(route)
        if not self.before[task]:
            return 0
        where = {v: i for i, v in enumerate(route)}
        if any(a not in where for a in self.before[task]):
            return len(route)
        return max(where[a] for a in self.before[task])

    def placed(self, task: int, r: int) -> None:
        self.route_of[self.group[task]] = r
