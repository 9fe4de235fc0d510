"""What every fleet solver shares: route lengths, the objective's order, feasibility, results.

A fleet solution is a tuple of routes, one per robot in problem order, route ``r`` running
from ``problem.starts[r]`` to ``problem.ends[r]`` (a closed tour's start appears first and
last), the routes together visiting every task exactly once. It is *feasible* when no route
is longer than its robot's limit. Solutions are compared by :func:`score`: ``(makespan,
total)`` lexicographically for the makespan objective, ``(total,)`` for the total.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.problem import MAKESPAN, Problem, sequence_length
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, OrderResult, Route

LIMIT_TOLERANCE = 1e-9
"""Relative slack on a route length limit: a route of exactly the limit, summed in another
order, may come out a few ulps above it."""


class InfeasibleLimits(SolverError):  # noqa: N818 - named for what the user must change
    """No assignment of the tasks keeps every robot within its ``max_length`` (proven, or
    none was found in the time the search had: the message says which)."""


def route_lengths(problem: Problem, routes: Sequence[Route]) -> np.ndarray:
    """Each route's length along the problem's costs (float64, one per route)."""
    return np.array([sequence_length(problem.cost, route) for route in routes], dtype=np.float64)


def score(problem: Problem, lengths: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """The objective's comparison key of routes of these ``lengths`` (smaller is better)."""
    total = float(np.sum(lengths))
    if problem.objective == MAKESPAN:
        return (float(np.max(lengths)), total)
    return (total,)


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
    SolverError
        Naming the solver and what is wrong: every solver promises these routes, so this
        means a fault, and no plan may be built from them.
    """
    if len(routes) != problem.route_count:
        raise SolverError(
            f"solver {solver!r} returned {len(routes)} routes for {problem.route_count} robots"
        )
    visited: list[int] = []
    for r, route in enumerate(routes):
        if len(route) < 2 or route[0] != problem.starts[r] or route[-1] != problem.ends[r]:
            raise SolverError(f"solver {solver!r} returned route {r} with the wrong ends")
        visited.extend(route[1:-1])
    if sorted(visited) != [int(t) for t in problem.tasks]:
        raise SolverError(f"solver {solver!r} did not visit every task exactly once")
    if not within_limits(problem, route_lengths(problem, routes)):
        raise SolverError(f"solver {solver!r} returned a route longer than its max_length")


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


def simple_lower_bound(problem: Problem) -> float:
    """A bound on the objective from single tasks (valid for any solution, ``O(m t)``).

    In the metric closure ``d`` (:func:`metric_closure`):

    - makespan: some robot does each task ``i``, so the makespan is at least
      ``max_i min_r reach[r, i]`` (over the robots whose limit allows it), and every robot
      at least goes from its start to its end: ``max_r d[s_r, e_r]``;
    - total: every robot's route is at least ``d[s_r, e_r]``.
    """
    closure = metric_closure(problem)
    direct = closure[list(problem.starts), list(problem.ends)]
    if problem.objective != MAKESPAN:
        return float(direct.sum())
    bound = float(direct.max(initial=0.0))
    if len(problem.tasks):
        r = reach(problem, closure)
        if problem.max_lengths is not None:
            limits = np.array([problem.limit(k) for k in range(problem.route_count)])
            r = np.where(r <= limits[:, None] * (1 + LIMIT_TOLERANCE), r, np.inf)
        bound = max(bound, float(r.min(axis=0).max()))
    return bound
