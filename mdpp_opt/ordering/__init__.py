"""Ordering solvers: the visiting order of the tasks from a distance matrix F.

Every solver has the signature of :mod:`mdpp_opt.ordering.base` and is registered in
:data:`SOLVERS` under the name the CLI offers (``--solver``).
"""

from __future__ import annotations

from collections.abc import Callable

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.auto import auto
from mdpp_opt.ordering.base import FEASIBLE, OPTIMAL, Incumbent, OrderResult
from mdpp_opt.ordering.cp_sat import cp_sat
from mdpp_opt.ordering.enumeration import enumerate_orders
from mdpp_opt.ordering.held_karp import held_karp
from mdpp_opt.ordering.lower_bound import lower_bound
from mdpp_opt.ordering.routing import routing

Solver = Callable[..., OrderResult]

SOLVERS: dict[str, Solver] = {
    "auto": auto,
    "enumerate": enumerate_orders,
    "cp-sat": cp_sat,
    "held-karp": held_karp,
    "routing": routing,
}
"""Every solver by its CLI name."""

EXACT_SOLVERS: tuple[str, ...] = ("enumerate", "held-karp", "cp-sat")
"""Solvers whose ``"optimal"`` result is proven (they must agree with each other)."""


def get_solver(name: str) -> Solver:
    """The solver registered as ``name``.

    Raises
    ------
    SolverError
        If no solver has that name.
    """
    try:
        return SOLVERS[name]
    except KeyError:
        raise SolverError(f"unknown solver {name!r} (choose from {', '.join(SOLVERS)})") from None


__all__ = [
    "EXACT_SOLVERS",
    "FEASIBLE",
    "OPTIMAL",
    "SOLVERS",
    "Incumbent",
    "OrderResult",
    "Solver",
    "auto",
    "cp_sat",
    "enumerate_orders",
    "get_solver",
    "held_karp",
    "lower_bound",
    "routing",
]
