"""An instance's ordering rules, between the instance and its ordering problem and plan.

``"end": "any"`` becomes a dummy end terminal that every task reaches at cost 0 (its row and
column of the cost matrix are zero, so the matrix stays symmetric), and its leg is dropped
from the plan; ``"precedence"`` becomes pairs of task nodes on the
:class:`~mdpp_opt.ordering.problem.Problem`. See ``models/ordering_rules.md``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from mdpp_opt.errors import InstanceError, SolverError, SolverFault

if TYPE_CHECKING:
    import numpy as np

    from mdpp_opt.instance import Instance
    from mdpp_opt.ordering.problem import Problem
    from mdpp_opt.plan import FleetPlan, Plan, RoutePlan

RULES_MAX_TASKS = 5_000
"""Above this many tasks (the sparse path, :data:`mdpp_opt.solve.DENSE_MAX_TASKS`) the rules
are refused: the sparse routing solver's region search and polish move any task anywhere
and have no way to keep a pair, nor a zero-cost end in their on-demand lengths."""


def open_end_cost(instance: Instance, cost: np.ndarray) -> np.ndarray:
    """``cost`` with the row and column of every ``end_any`` route's end set to zero (a copy;
    ``cost`` itself when no route ends anywhere).

    The end terminal is then a dummy reached from every task at cost 0: the shortest route to
    it is the shortest open path that ends at any task. Its row (arcs that leave it) is never
    used by a route, which ends there; zero keeps the matrix symmetric for the solvers that
    need it.
    """
    ends = instance.open_ends()
    if not ends:
        return cost
    out = cost.copy()
    out[list(ends), :] = 0.0
    out[:, list(ends)] = 0.0
    return out


def rules_note(instance: Instance) -> str:
    """``, end any, 3 precedence pairs``: the rules as the summary's instance line names
    them (empty without rules). A fleet names how many robots end anywhere."""
    notes = []
    if instance.fleet:
        free = sum(robot.end_any for robot in instance.robots)
        if free:
            notes.append(
                f"{free} ending at their last task" if free > 1 else "1 ending at its last task"
            )
    elif instance.end_any:
        notes.append("end any: stops at its last task")
    pairs = len(instance.precedence)
    if pairs:
        notes.append(f"{pairs} precedence pair{'s' if pairs != 1 else ''}")
    return "".join(f", {note}" for note in notes)


def precedence_nodes(instance: Instance) -> tuple[tuple[int, int], ...]:
    """The instance's precedence pairs as terminal (node) indices."""
    first = instance.first_task()
    return tuple((first + a, first + b) for a, b in instance.precedence)


def check_rules_size(instance: Instance) -> None:
    """Refuse the rules above :data:`RULES_MAX_TASKS` tasks, before any work.

    Raises
    ------
    SolverError
        Naming the rule and the size.
    """
    t = len(instance.tasks)
    if t > RULES_MAX_TASKS and instance.has_rules:
        rule = "precedence" if instance.precedence else '"end": "any"'
        raise SolverError(
            f"{rule} is planned up to {RULES_MAX_TASKS:,} tasks (got {t:,}): above that the"
            " sparse routing solver cannot keep the rules"
        )


def check_pair_limits(instance: Instance, problem: Problem, distances: np.ndarray) -> None:
    """Refuse a precedence pair no robot can serve within its ``max_length``: the shortest
    route ``start -> a -> b -> end`` of every robot breaks its limit.

    Raises
    ------
    InstanceError
        Naming the pair, its tasks and the nearest robot's need.
    """
    if problem.max_lengths is None or not problem.precedence:
        return
    import numpy as np

    from mdpp_opt.ordering.fleet.objective import LIMIT_TOLERANCE

    starts, ends = np.asarray(problem.starts), np.asarray(problem.ends)
    limit = np.array([problem.limit(r) for r in range(problem.route_count)])
    first = instance.first_task()
    for n, (a, b) in enumerate(problem.precedence):
        need = distances[starts, a] + distances[a, b] + distances[b, ends]
        if np.any(need <= limit * (1 + LIMIT_TOLERANCE)):
            continue
        r = int(np.argmin(need - limit))
        robot = instance.robots[r]
        raise InstanceError(
            f"precedence pair {n} (task {a - first} before task {b - first}) is out of every"
            f" robot's max_length (nearest: {robot.name} needs {need[r]:g} >"
            f" {robot.max_length:g})",
            f"precedence pair {n}",
        )


def open_end_plan(instance: Instance, plan: Plan | FleetPlan) -> Plan | FleetPlan:
    """``plan`` without the zero-length leg to the dummy end of every ``end_any`` route: its
    path and legs end at the route's last task (at its start when it has none)."""
    from mdpp_opt.plan import FleetPlan

    if isinstance(plan, FleetPlan):
        routes = tuple(
            _open_route(route) if robot.end_any else route
            for route, robot in zip(plan.routes, instance.robots, strict=True)
        )
        return replace(plan, routes=routes)
    if not instance.end_any:
        return plan
    return _open_route(plan)


def _open_route(route: Plan | RoutePlan) -> Plan | RoutePlan:
    legs = route.legs[:-1]
    # The legs share their junction points: the last leg added all its points but the first.
    cut = len(route.path) - (len(route.legs[-1].path) - 1) if legs else 1
    path = route.path[:cut]
    return replace(route, legs=legs, path=path, end_any=True)


def refuse_broken_pair(problem: Problem, routes: tuple[tuple[int, ...], ...], solver: str) -> None:
    """Refuse to plan from routes that break a precedence pair (every solver promises to keep
    them; checked here as the order's other promises are).

    Raises
    ------
    SolverFault
        Naming the solver and the pair.
    """
    if not problem.precedence:
        return
    from mdpp_opt.ordering.rules import broken_pair

    pair = broken_pair(routes, problem.precedence)
    if pair is not None:  # a solver's fault, not the input's: exit 70 (mdpp_opt.errors)
        raise SolverFault(f"solver {solver!r} returned routes that break precedence pair {pair}")
