"""The answer: visiting order, full geometric path, legs, length, status and timings."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from mdpp_opt.geometry.distances import DistanceMatrix
from mdpp_opt.instance import Point
from mdpp_opt.ordering.result import OrderResult

Stop = int | str
"""A leg end: ``"start"``, ``"end"`` or a 0-based task index."""


@dataclass(frozen=True)
class Leg:
    """The stretch of path between two consecutive stops.

    On a route graph, ``nodes`` and ``edges`` are the graph's own ids along the leg (what
    nav2_route's ComputeAndTrackRoute takes and drives); ``None`` elsewhere.
    """

    origin: Stop
    target: Stop
    length: float
    path: tuple[Point, ...]
    nodes: tuple[int, ...] | None = None
    edges: tuple[int, ...] | None = None


@dataclass(frozen=True)
class Plan:
    """A route through every task from start to end.

    Attributes
    ----------
    instance
        Name of the instance planned.
    solver
        Ordering solver that chose the order (for ``auto``: ``"auto/<solver it ran>"``).
    status
        ``"optimal"`` when the order is proven shortest, else ``"feasible"``.
    length
        Route length: the sum of the legs (in the instance's metric; for TSPLIB files each leg
        is rounded the way the file says, so the published optima compare directly).
    lower_bound
        A proven lower bound on the optimal length, when known.
    order
        Task indices (0-based, file order) in visiting order.
    path
        The whole polyline from start to end.
    legs
        One per consecutive pair of stops.
    timings
        Seconds per stage: ``graph``, ``distances``, ``ordering``, ``total``.
    end_any
        The instance says ``"end": "any"``: path and legs end at the last task (no leg to
        an end).
    """

    instance: str
    solver: str
    status: str
    length: float
    lower_bound: float | None
    order: tuple[int, ...]
    path: tuple[Point, ...]
    legs: tuple[Leg, ...]
    timings: Mapping[str, float] = field(default_factory=dict)
    end_any: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))

    @property
    def gap(self) -> float | None:
        """Relative gap ``(length - lower_bound) / length``, when a bound is known."""
        if self.lower_bound is None:
            return None
        if self.length == 0:
            return 0.0
        return max(0.0, (self.length - self.lower_bound) / self.length)


def build_plan(
    name: str,
    solver: str,
    result: OrderResult,
    matrix: DistanceMatrix,
    cost: np.ndarray,
    timings: Mapping[str, float],
) -> Plan:
    """Expand an order of terminals into the full path and its legs.

    Parameters
    ----------
    result
        Terminal sequence from 0 (start) to ``k - 1`` (end).
    matrix
        F with its paths, for the geometry of each leg.
    cost
        The matrix the order was optimised on (F itself, or F rounded per a TSPLIB metric):
        leg lengths come from it.
    """
    k = matrix.size
    sequence = result.sequence
    legs = []
    path: list[Point] = []
    # All legs' lengths at once: a sparse F computes them, in one compiled call.
    steps = np.asarray(sequence, dtype=np.int64)
    lengths = np.asarray(cost[steps[:-1], steps[1:]], dtype=float).tolist()
    for (a, b), leg_length in zip(itertools.pairwise(sequence), lengths, strict=True):
        points = [(float(x), float(y)) for x, y in matrix.path(a, b)]
        legs.append(Leg(_stop(a, k), _stop(b, k), leg_length, tuple(points), *_ids(matrix, a, b)))
        path.extend(points if not path else points[1:])
    if not path:
        path = [tuple(map(float, matrix.terminals[0]))]
    order = tuple(s - 1 for s in sequence[1:-1])
    length = float(sum(leg.length for leg in legs))
    if result.solver is not None and result.solver != solver:
        solver = f"{solver}/{result.solver}"
    return Plan(
        instance=name,
        solver=solver,
        status=result.status,
        length=length,
        lower_bound=result.lower_bound,
        order=order,
        path=tuple(path),
        legs=tuple(legs),
        timings=timings,
    )


def _ids(matrix: object, a: int, b: int) -> tuple[tuple[int, ...], tuple[int, ...]] | tuple[()]:
    """The graph's node and edge ids along the leg, when F is over a route graph."""
    leg_ids = getattr(matrix, "leg_ids", None)
    return leg_ids(a, b) if leg_ids is not None else ()


def _stop(index: int, k: int) -> Stop:
    if index == 0:
        return "start"
    if index == k - 1:
        return "end"
    return index - 1


@dataclass(frozen=True)
class RoutePlan:
    """One robot's route in a fleet plan.

    Attributes
    ----------
    robot
        The robot's id.
    order
        Its tasks (0-based, file order) in visiting order; empty when it has none.
    length
        Its route's length: the sum of its legs.
    path
        Its polyline from its start to its end.
    legs
        One per consecutive pair of its stops (``"start"``, task indices, ``"end"``).
    end_any
        The robot's ``"end": "any"``: path and legs end at its last task.
    """

    robot: str
    order: tuple[int, ...]
    length: float
    path: tuple[Point, ...]
    legs: tuple[Leg, ...]
    end_any: bool = False


@dataclass(frozen=True)
class FleetPlan:
    """Routes of several robots that together visit every task once.

    Attributes
    ----------
    instance, solver, status, timings
        As for :class:`Plan`.
    objective
        ``"makespan"`` or ``"total"``: what the routes minimise.
    makespan
        The longest route's length.
    length
        The total: the sum of every route's length.
    lower_bound
        A proven lower bound on the objective's value (the makespan, or the total).
    routes
        One per robot, in the instance's robot order.
    """

    instance: str
    solver: str
    status: str
    objective: str
    makespan: float
    length: float
    lower_bound: float | None
    routes: tuple[RoutePlan, ...]
    timings: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))

    @property
    def value(self) -> float:
        """The objective's value: the makespan or the total."""
        return self.makespan if self.objective == "makespan" else self.length

    @property
    def gap(self) -> float | None:
        """Relative gap ``(value - lower_bound) / value``, when a bound is known."""
        if self.lower_bound is None:
            return None
        if self.value == 0:
            return 0.0
        return max(0.0, (self.value - self.lower_bound) / self.value)


def build_fleet_plan(
    name: str,
    solver: str,
    result: OrderResult,
    matrix: DistanceMatrix,
    cost: np.ndarray,
    robots: tuple[str, ...],
    first_task: int,
    task_count: int,
    timings: Mapping[str, float],
) -> FleetPlan:
    """Expand a fleet's routes of terminals into every robot's path and legs.

    Parameters
    ----------
    result
        One terminal route per robot, from its start to its end.
    robots
        The robots' ids, in route order.
    first_task, task_count
        Tasks are terminals ``first_task .. first_task + task_count - 1``.
    """
    routes = []
    for robot, sequence in zip(robots, result.routes, strict=True):
        legs = []
        path: list[Point] = []
        for position, (a, b) in enumerate(itertools.pairwise(sequence)):
            points = [(float(x), float(y)) for x, y in matrix.path(a, b)]
            origin = "start" if position == 0 else a - first_task
            target = "end" if position == len(sequence) - 2 else b - first_task
            legs.append(Leg(origin, target, float(cost[a, b]), tuple(points), *_ids(matrix, a, b)))
            path.extend(points if not path else points[1:])
        if not path:
            path = [tuple(map(float, matrix.terminals[sequence[0]]))]
        order = tuple(s - first_task for s in sequence[1:-1])
        assert all(0 <= task < task_count for task in order)
        length = float(sum(leg.length for leg in legs))
        routes.append(RoutePlan(robot, order, length, tuple(path), tuple(legs)))
    lengths = [route.length for route in routes]
    if result.solver is not None and result.solver != solver:
        solver = f"{solver}/{result.solver}"
    return FleetPlan(
        instance=name,
        solver=solver,
        status=result.status,
        objective=result.objective,
        makespan=max(lengths),
        length=float(sum(lengths)),
        lower_bound=result.lower_bound,
        routes=tuple(routes),
        timings=timings,
    )
