"""The one objective rule: what "better", "tied" and "proven optimal" mean, for every solver.

Every comparison of two solutions' values in mdpp-opt goes through this module, as PyVRP's
``CostEvaluator`` decides every comparison of its solutions: the incumbent, every single-route
and fleet solver (the searches' best plan, the exact solvers' tie band, CP-SAT's rounding),
``auto`` choosing between two answers, and ``mdpp compare`` judging whether two proofs
contradict. The compiled fleet moves (:mod:`~mdpp_opt.ordering.fleet.moves`) cannot call
Python and hold a copy of :func:`ties` and :meth:`Objective.better`, tested equal to these.

Notes
-----
**Ties.** Two values tie when they differ by at most :data:`TIE` of the larger:
``|a - b| <= TIE max(|a|, |b|)``. The same arcs summed in another order differ in the last
bits, and CP-SAT proves optimality only through its integer units
(:data:`~mdpp_opt.ordering.problem.CP_SAT_RESOLUTION` per longest arc, half a unit per arc at
most): its bound and its plan's value may lie ``(n + 1) / 1e8`` of the longest arc apart,
and a proof counts only when that is within a tie. Ten parts in a million (10 µm per metre
of route) lets CP-SAT prove tens of tasks even when one far robot makes the longest arc two
hundred times a route, and is far below anything a robot can tell apart.

**Order.** The key of a solution is ``(makespan, total)`` (one route: its length twice).
Under the ``total`` objective ``a`` is better than ``b`` when its total is smaller beyond a
tie. Under the ``makespan`` objective ``a`` is better when its makespan is smaller beyond a
tie, or the makespans tie and its total is smaller beyond a tie (lexicographic).

**The optimum** of the makespan objective is the least total among the solutions whose
makespan is within :func:`band` of the least makespan ``M*``, ``M* (1 + TIE)``: every such
solution ties with ``M*``. The exact solvers compute exactly that (the subset programme caps
each route at ``band(M*)``; enumeration keeps the Pareto front within that band).

**Proofs.** A value is *proven optimal* by a lower bound when :func:`proves`: the bound is
not below it beyond a tie, so no solution can be better by the rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mdpp_opt.ordering.problem import MAKESPAN, TOTAL

TIE = 1e-5
"""Relative difference up to which two objective values count as equal (module Notes)."""

LIMIT_TOLERANCE = 1e-9
"""Relative slack on a route length limit (feasibility, not the objective's order): a route of
exactly the limit, summed in another order, may come out a few ulps above it."""


def ties(a: float, b: float) -> bool:
    """Whether ``a`` and ``b`` are equal up to :data:`TIE` of the larger (``inf`` ties ``inf``)."""
    if a == b:
        return True
    return abs(a - b) <= TIE * max(abs(a), abs(b))


def below(a: float, b: float) -> bool:
    """Whether ``a`` is smaller than ``b`` beyond a tie."""
    return a < b and not ties(a, b)


def band(least: float) -> float:
    """The top of the values that tie with ``least`` from above, ``least (1 + TIE)``: every
    value up to it ties (with a margin of ``TIE^2`` for the rounding of the product; the
    values in the sliver up to ``least / (1 - TIE)`` tie too and are left out)."""
    return least * (1.0 + TIE)


def proves(value: float, bound: float | None) -> bool:
    """Whether the lower ``bound`` proves ``value`` optimal: it is not below it beyond a tie."""
    return bound is not None and not below(bound, value)


@dataclass(frozen=True)
class Objective:
    """The comparison of solutions under one objective (``"makespan"`` or ``"total"``).

    Parameters
    ----------
    kind
        ``"makespan"``: the longest route, then the total; ``"total"``: the sum of the routes
        (one route: its length).
    """

    kind: str = TOTAL

    def key(self, lengths: Sequence[float] | np.ndarray) -> tuple[float, float]:
        """``(makespan, total)`` of routes of these ``lengths``."""
        lengths = np.asarray(lengths, dtype=np.float64)
        return float(lengths.max(initial=0.0)), float(lengths.sum())

    def value(self, key: tuple[float, float]) -> float:
        """The objective's value of a ``key``: the makespan, or the total."""
        return key[0] if self.kind == MAKESPAN else key[1]

    def better(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether key ``a`` is better than key ``b`` (module Notes, Order)."""
        if self.kind == MAKESPAN and not ties(a[0], b[0]):
            return a[0] < b[0]
        return below(a[1], b[1])

    def best(self, keys: Sequence[tuple[float, float]]) -> int:
        """Index of the best of ``keys`` (the first of equals): the least total among those
        whose makespan is within :func:`band` of the least (the total: the least total)."""
        if not keys:
            raise ValueError("no keys to choose from")
        candidates = range(len(keys))
        if self.kind == MAKESPAN:
            cap = band(min(k[0] for k in keys))
            candidates = [i for i in candidates if keys[i][0] <= cap]
        return min(candidates, key=lambda i: (keys[i][1], i))


def key_of(makespan: float | None, total: float) -> tuple[float, float]:
    """A result's key: one route has no makespan of its own (its length is both)."""
    return (total if makespan is None else makespan, total)


__all__ = [
    "LIMIT_TOLERANCE",
    "MAKESPAN",
    "TIE",
    "TOTAL",
    "Objective",
    "band",
    "below",
    "key_of",
    "proves",
    "ties",
]
