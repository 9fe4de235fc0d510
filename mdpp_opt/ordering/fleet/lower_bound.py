"""A proven lower bound on a fleet's objective: the Held-Karp 1-tree bound on a chained graph.

Every plan of the fleet routing solver carries it (status ``"feasible"`` with a certified gap).
See ``models/fleet.md`` ("Routing, moves between routes, and the lower bound").

Notes
-----
**Total.** Build a graph ``G'`` on the tasks and two nodes per robot, a start copy ``S_r`` and
an end copy ``E_r`` (a closed tour's depot is split into both), with edge costs

- task - task, ``S_r`` - task, task - ``E_r``: the costs themselves (on asymmetric costs
  ``min(c_ij, c_ji)``, never above either direction);
- ``S_r - E_r``: ``c(s_r, e_r)`` (robot ``r`` doing nothing);
- ``E_r - S_{r+1}`` (robots in a cycle, ``E_m - S_1``): ``0``;
- every other pair of robot nodes (start - start, end - end, ``S_r - E_q`` otherwise): a
  cost ``B`` larger than any arc.

A fleet solution, robot ``r`` going ``s_r, t_1, ..., t_j, e_r``, is the Hamiltonian cycle
``S_1 ... E_1 S_2 ... E_2 ... E_m S_1`` of ``G'``: every edge it uses costs what the route's arc
costs (or less, asymmetric), and the chaining edges cost ``0``; so the cheapest Hamiltonian
cycle of ``G'`` is no longer than the best fleet solution's total. Edges of the third kind are
used by no fleet solution, and any cost is allowed on them (lowering a cost can only lower the
cheapest cycle, which keeps the bound valid; ``B`` just keeps them out of the 1-trees). The
Held-Karp bound of ``G'`` (:func:`mdpp_opt.ordering.lower_bound.lower_bound`: subgradient
optimisation of the 1-tree bound, valid at every iterate) is then a lower bound on the total.
It needs no triangle inequality: it bounds cycles over the given edge costs.

**Makespan.** The longest route is at least the mean route, so at least ``total bound / m``;
and it is at least the single-task bound of
:func:`~mdpp_opt.ordering.fleet.objective.simple_lower_bound` (some robot does each task:
``max_i min_r D(s_r, i) + D(i, e_r)`` over the robots whose limit allows it, and
``max_r D(s_r, e_r)``, with ``D`` the shortest-path distance over the costs), computed by
:func:`single_task_bound` from shortest paths out of the starts and into the ends only (``2m``
Dijkstra runs instead of the whole closure, which takes seconds at 1,000 nodes). The bound is
the larger of the two; for the total, the single-task bound ``sum_r D(s_r, e_r)`` joins too.
"""

from __future__ import annotations

import numpy as np

from mdpp_opt.ordering.fleet.objective import LIMIT_TOLERANCE
from mdpp_opt.ordering.lower_bound import bound_time, lower_bound
from mdpp_opt.ordering.problem import MAKESPAN, Problem
from mdpp_opt.ordering.stop import Stop


def chained_costs(problem: Problem) -> np.ndarray:
    """The symmetric costs of the graph ``G'`` of the module's Notes.

    Nodes ``0 .. t - 1`` are the tasks (in :attr:`~mdpp_opt.ordering.problem.Problem.tasks`
    order), ``t + 2r`` robot ``r``'s start copy and ``t + 2r + 1`` its end copy.
    """
    cost = problem.cost
    symmetric = cost if problem.symmetric else np.minimum(cost, cost.T)
    tasks = np.asarray(problem.tasks)
    t, m = len(tasks), problem.route_count
    size = t + 2 * m
    # Larger than any arc (and an integer when the costs are, so the bound may round up).
    big = float(np.ceil(symmetric.max(initial=0.0))) * 4.0 + 1.0
    out = np.full((size, size), big)
    out[:t, :t] = symmetric[np.ix_(tasks, tasks)]
    for r in range(m):
        start, end = t + 2 * r, t + 2 * r + 1
        s, e = problem.starts[r], problem.ends[r]
        out[start, :t] = out[:t, start] = symmetric[s, tasks]
        out[end, :t] = out[:t, end] = symmetric[e, tasks]
        out[start, end] = out[end, start] = symmetric[s, e]
        following = t + 2 * ((r + 1) % m)  # the next robot's start copy
        out[end, following] = out[following, end] = 0.0
    np.fill_diagonal(out, 0.0)
    return out


def single_task_bound(problem: Problem) -> float:
    """:func:`~mdpp_opt.ordering.fleet.objective.simple_lower_bound`'s value from ``2m``
    shortest-path runs: out of every start and into every end.

    Zero-cost arcs (a depot's copies, duplicate points) stay arcs: the graph is built with
    ``inf``, not ``0``, marking the missing ones, so no distance comes out longer than a path
    over the costs.
    """
    from scipy.sparse.csgraph import dijkstra

    from mdpp_opt.ordering.fleet.objective import route_graph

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


def fleet_lower_bound(
    problem: Problem, stop: Stop | None = None, *, upper_total: float | None = None
) -> float:
    """A proven lower bound on the objective's value (the makespan, or the total).

    Parameters
    ----------
    problem
        A fleet problem (one route or several; symmetric costs or not).
    stop
        Deadline of the subgradient iterations (default
        :func:`~mdpp_opt.ordering.lower_bound.bound_time` of the chained graph's size) and
        stop requests; any stopping point gives a valid bound.
    upper_total
        The total length of a known fleet solution (sharpens the subgradient steps).

    Returns
    -------
    float
        Never above the optimum (see the module's Notes); ``0`` or more.
    """
    simple = single_task_bound(problem)
    if len(problem.tasks) == 0:
        return simple
    chained = chained_costs(problem)
    size = chained.shape[0]
    stop = (stop or Stop()).or_within(bound_time(size))
    start = size - 2 * problem.route_count  # robot 0's start copy: the tour's fixed node
    total = lower_bound(Problem.single(chained, start, start), stop, upper=upper_total)
    if problem.objective == MAKESPAN:
        return max(simple, total / problem.route_count)
    return max(simple, total)
