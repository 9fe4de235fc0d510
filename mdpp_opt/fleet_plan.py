"""A fleet instance as an ordering problem, and its routes back as a plan."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mdpp_opt.errors import InstanceError
from mdpp_opt.geometry.distances import DistanceMatrix
from mdpp_opt.instance import Instance, format_point
from mdpp_opt.ordering.fleet.objective import check_routes, metric_closure
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import OrderResult
from mdpp_opt.plan import FleetPlan, build_fleet_plan
from mdpp_opt.rules import check_pair_limits, precedence_nodes


def fleet_problem(instance: Instance, cost: np.ndarray) -> Problem:
    """The ordering problem of a fleet instance, after checking every limit can be kept alone.

    Raises
    ------
    InstanceError
        Naming the robot that cannot even drive from its start to its end within its
        ``max_length``, or the first task no robot can do (there and to its end) within its
        ``max_length``, with the shortest such route and the limit it would break.
    """
    starts, ends = instance.route_nodes()
    limits = [robot.max_length for robot in instance.robots]
    problem = Problem(
        cost,
        starts,
        ends,
        objective=instance.objective,
        max_lengths=limits,
        precedence=precedence_nodes(instance),
    )
    if problem.max_lengths is None:
        return problem
    slack = 1 + LIMIT_TOLERANCE
    for r, robot in enumerate(instance.robots):
        direct = float(cost[starts[r], ends[r]])
        if robot.max_length is not None and direct > robot.max_length * slack:
            raise InstanceError(
                f"{robot.name} cannot reach its end within its max_length"
                f" ({direct:g} > {robot.max_length:g})",
                robot.name,
            )
    limit = np.array([problem.limit(r) for r in range(problem.route_count)])
    tasks = problem.tasks
    # F is a shortest-path metric; costs rounded per arc (TSPLIB) may not be, and then a way
    # through other tasks can be shorter than the direct arcs: judge by the metric closure.
    d = cost if instance.metric == "euclidean" else metric_closure(problem)
    reach = d[np.asarray(starts)[:, None], tasks] + d[tasks][:, np.asarray(ends)].T
    able = reach <= limit[:, None] * slack
    for column in np.flatnonzero(~able.any(axis=0)):
        r = int(np.argmin(reach[:, column] - limit))
        index = int(tasks[column]) - instance.first_task()
        robot = instance.robots[r]
        raise InstanceError(
            f"task {index} at {format_point(instance.tasks[index].xy)} is out of every robot's"
            f" max_length (nearest: {robot.name} needs {reach[r, column]:g} >"
            f" {robot.max_length:g})",
            f"task {index}",
        )
    check_pair_limits(instance, problem, d)
    return problem


def fleet_plan(
    instance: Instance,
    solver: str,
    result: OrderResult,
    problem: Problem,
    matrix: DistanceMatrix,
    timings: Mapping[str, float],
) -> FleetPlan:
    """Check a fleet solver's routes (:func:`check_routes`) and expand them into paths.

    Every fleet plan carries a bound: a search stopped before its own (Ctrl-C in the first
    second) gets the single-task bound, ``O(m)`` shortest-path runs.
    """
    check_routes(problem, result.routes, solver)
    if result.lower_bound is None:
        from dataclasses import replace

        from mdpp_opt.ordering.fleet.objective import single_task_bound

        result = replace(result, lower_bound=min(single_task_bound(problem), result.value))
    return build_fleet_plan(
        instance.name,
        solver,
        result,
        matrix,
        problem.cost,
        tuple(robot.id for robot in instance.robots),
        instance.first_task(),
        len(instance.tasks),
        timings,
    )
