"""Large-neighbourhood search for long routes: OR-Tools re-routes one small region at a time.

On a single route of ``k`` nodes OR-Tools' local search pays ``O(k)`` per move it evaluates
(measured: about 400,000 moves/s at 200 nodes but 31,000/s at 1,000), so guided local search on
the whole route stalls far from the optimum once ``k`` reaches the hundreds. Here the route is
improved piecewise instead: each step picks the ``region_size`` nodes nearest to a centre node,
hands OR-Tools the small problem of re-routing them while every stretch of the route outside the
region is kept as one unbreakable chain (which may be traversed in either direction and moved
as a whole), and accepts the answer only if it is shorter. See ``models/routing.md``.

The chain trick needs a symmetric matrix (reversing a chain must not change its length).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from mdpp_opt.ordering.candidates import nearest
from mdpp_opt.ordering.objective import below
from mdpp_opt.ordering.problem import ROUTING_RESOLUTION, Problem
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.stop import Stop

REGION_SIZE = 80
"""Most nodes freed per step: large enough for OR-Tools to find moves a local search misses,
small enough for a step of :data:`SUB_TIME` (the best of 30-200 on 1,000 random points)."""

SUB_TIME = 0.03
"""Seconds of guided local search per region."""


@dataclass(frozen=True)
class Subproblem:
    """A region of the route as a small fixed-endpoint path problem.

    Attributes
    ----------
    positions
        Route positions of the subproblem's nodes, in route order: the fixed first and last
        node, the free region nodes, and both ends of every outside chain.
    chains
        Pairs of subproblem indices ``(u, v)``: the ends of one outside chain, which must stay
        adjacent in the new order.
    first, last
        Route positions where the subproblem begins and ends; everything before ``first`` and
        after ``last`` stays as it is.
    """

    positions: np.ndarray
    chains: tuple[tuple[int, int], ...]
    first: int
    last: int


def subproblem(length: int, free_positions: np.ndarray) -> Subproblem:
    """Contract the route around the free positions (sorted, unique) into a subproblem.

    Between the first and last free position, each maximal run of non-free positions becomes a
    chain (its two end positions; a run of one node is simply an ordinary, movable node). The
    node just before the first free position and the one just after the last stay fixed as the
    subproblem's start and end (the route's own ends when the region reaches them).
    """
    free = np.zeros(length, dtype=bool)
    free[free_positions] = True
    lo, hi = int(free_positions[0]), int(free_positions[-1])
    first = lo - 1 if lo > 0 else lo
    last = hi + 1 if hi < length - 1 else hi
    positions: list[int] = [first] if first < lo else []
    chains: list[tuple[int, int]] = []
    p = lo
    while p <= hi:
        if free[p]:
            positions.append(p)
            p += 1
            continue
        q = p
        while not free[q]:
            q += 1
        if q - p == 1:
            positions.append(p)
        else:
            positions.extend((p, q - 1))
            chains.append((len(positions) - 2, len(positions) - 1))
        p = q
    if last > hi:
        positions.append(last)
    return Subproblem(np.array(positions, dtype=np.intp), tuple(chains), first, last)


def solve_subproblem(
    integers: np.ndarray,
    route: np.ndarray,
    sub: Subproblem,
    *,
    time_limit: float,
    solution_limit: int | None = None,
) -> np.ndarray | None:
    """Re-route ``sub`` with OR-Tools; the new whole route, or ``None`` if nothing was found.

    Chains are kept whole by pricing: their two ends are joined by a free arc, and every other
    arc at a chain end costs an extra ``M / 2``, with ``M`` above any route of the subproblem.
    The given order (which uses every chain arc) is the starting solution, so local search only
    ever moves to orders that use them all too.
    """
    nodes = route[sub.positions]
    size = len(nodes)
    costs = integers[np.ix_(nodes, nodes)].copy()
    if sub.chains:
        is_end = np.zeros(size, dtype=bool)
        for u, v in sub.chains:
            is_end[[u, v]] = True
        half = int(costs.max(initial=0)) * (size + 2) // 2 + 1
        costs += half * is_end[:, None] + half * is_end[None, :]
        for u, v in sub.chains:
            costs[u, v] = costs[v, u] = 0
    manager = pywrapcp.RoutingIndexManager(size, 1, [0], [size - 1])
    model = pywrapcp.RoutingModel(manager)
    model.SetArcCostEvaluatorOfAllVehicles(model.RegisterTransitMatrix(costs.tolist()))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    if math.isfinite(time_limit):
        params.time_limit.FromMilliseconds(max(1, int(time_limit * 1000)))
    if solution_limit is not None:
        params.solution_limit = int(solution_limit)
    model.CloseModelWithParameters(params)
    initial = model.ReadAssignmentFromRoutes(
        [[manager.NodeToIndex(i) for i in range(1, size - 1)]], True
    )
    if initial is None:
        return None
    solution = model.SolveFromAssignmentWithParameters(initial, params)
    if solution is None:
        return None
    order = []
    index = model.Start(0)
    while not model.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(model.NextVar(index))
    order.append(size - 1)
    partner = {u: v for u, v in sub.chains} | {v: u for u, v in sub.chains}
    pieces: list[np.ndarray] = [route[: sub.first]]
    i = 0
    while i < len(order):
        here = order[i]
        if here in partner:
            if i + 1 >= len(order) or order[i + 1] != partner[here]:
                return None  # a chain was broken: cannot happen with the pricing above
            a, b = sub.positions[here], sub.positions[order[i + 1]]
            pieces.append(route[a : b + 1] if a < b else route[b : a + 1][::-1])
            i += 2
        else:
            pieces.append(route[sub.positions[here] : sub.positions[here] + 1])
            i += 1
    pieces.append(route[sub.last + 1 :])
    return np.concatenate(pieces)


def improve_by_regions(
    problem: Problem,
    route: Route,
    stop: Stop,
    *,
    seed: int = 0,
    region_size: int = REGION_SIZE,
    sub_time: float = SUB_TIME,
    sub_solution_limit: int | None = None,
    on_improvement: Callable[[Route, float], None] | None = None,
) -> Route:
    """Shorten ``route`` region by region until ``stop``.

    Parameters
    ----------
    problem
        One open route (every node once), symmetric costs; lengths are compared in the float
        costs, OR-Tools searches the :data:`~mdpp_opt.ordering.problem.ROUTING_RESOLUTION`
        integers.
    route
        The route to improve (fixed first and last node).
    stop
        Deadline and stop requests (polled between steps, each lasts about ``sub_time``);
        ``solution_limit``: stop after that many steps. With ``sub_solution_limit`` too (each
        step bounded by a number of solutions instead of ``sub_time``) and no deadline, the
        whole search is repeatable.
    seed
        Order in which region centres are visited (a fresh random permutation each round).
    region_size, sub_time
        Nodes freed per step and seconds of search per step.
    sub_solution_limit
        Bound each step by this many OR-Tools solutions instead of by ``sub_time``.
    on_improvement
        Called with the new route and its length after each improvement.

    Returns
    -------
    tuple of int
        The improved route (never longer than ``route``).
    """
    matrix = problem.cost
    integers, _ = problem.integer_costs(ROUTING_RESOLUTION)
    max_steps = stop.solution_limit
    route = np.asarray(route, dtype=np.intp)
    k = len(route)
    size = min(region_size, k - 2)
    if size < 3:
        return tuple(map(int, route))
    # Each node, then its size - 1 nearest others, nearest first (so prefixes are nearest).
    near = np.column_stack([np.arange(k), nearest(matrix, size - 1)])
    position = np.empty(k, dtype=np.intp)
    position[route] = np.arange(k)
    current = float(matrix[route[:-1], route[1:]].sum())
    rng = np.random.default_rng(seed)
    centres = rng.permutation(k)
    step = 0
    while not stop.expired() and (max_steps is None or step < max_steps):
        centre = centres[step % k]
        step += 1
        if step % k == 0:
            centres = rng.permutation(k)
        free = np.unique(position[near[centre]])
        free = free[(free > 0) & (free < k - 1)]  # the route's own ends never move
        if len(free) < 2:
            continue
        sub = subproblem(k, free)
        remaining = stop.remaining()
        candidate = solve_subproblem(
            integers,
            route,
            sub,
            time_limit=min(sub_time, max(remaining, 0.001))
            if sub_solution_limit is None
            else max(remaining, 0.001),
            solution_limit=sub_solution_limit,
        )
        if candidate is None:
            continue
        length = float(matrix[candidate[:-1], candidate[1:]].sum())
        if below(length, current):
            route, current = candidate, length
            position[route] = np.arange(k)
            if on_improvement is not None:
                on_improvement(tuple(map(int, route)), current)
    return tuple(map(int, route))
