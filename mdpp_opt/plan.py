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
    """The stretch of path between two consecutive stops."""

    origin: Stop
    target: Stop
    length: float
    path: tuple[Point, ...]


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
    for a, b in itertools.pairwise(sequence):
        points = [(float(x), float(y)) for x, y in matrix.path(a, b)]
        legs.append(Leg(_stop(a, k), _stop(b, k), float(cost[a, b]), tuple(points)))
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


def _stop(index: int, k: int) -> Stop:
    if index == 0:
        return "start"
    if index == k - 1:
        return "end"
    return index - 1
