"""Ordering solvers: the visiting order of the tasks from a distance matrix F.

The data, the solver and the result are kept apart: a :class:`Problem` (validated costs, the
start and end of each route, and what solvers derive from them, computed once), a :class:`Stop`
(deadline, solution limit, stop requests), and an :class:`OrderResult`. Solvers are found by
name through :mod:`mdpp_opt.ordering.registry` (the names the CLI offers as ``--solver``),
which imports a solver's module only when it is first asked for; the solver functions live in
their modules (``mdpp_opt.ordering.search.routing.routing``).

The names below are imported on first use (PEP 562), so that importing the registry, as the
CLI's parser does, imports nothing but the registry: not numpy, OR-Tools or numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpp_opt._lazy import lazy_attributes

if TYPE_CHECKING:
    from mdpp_opt.ordering.problem import Problem
    from mdpp_opt.ordering.registry import EXACT_SOLVERS, SOLVER_NAMES, Solver, get_solver
    from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult
    from mdpp_opt.ordering.stop import Stop, StopRequest

_SOURCES: dict[str, str] = {
    # One line per public name: the module that defines it.
    "Problem": "mdpp_opt.ordering.problem",
    "EXACT_SOLVERS": "mdpp_opt.ordering.registry",
    "SOLVER_NAMES": "mdpp_opt.ordering.registry",
    "Solver": "mdpp_opt.ordering.registry",
    "get_solver": "mdpp_opt.ordering.registry",
    "FEASIBLE": "mdpp_opt.ordering.result",
    "OPTIMAL": "mdpp_opt.ordering.result",
    "Incumbent": "mdpp_opt.ordering.result",
    "OrderResult": "mdpp_opt.ordering.result",
    "Stop": "mdpp_opt.ordering.stop",
    "StopRequest": "mdpp_opt.ordering.stop",
}

__all__ = [
    "EXACT_SOLVERS",
    "FEASIBLE",
    "OPTIMAL",
    "SOLVER_NAMES",
    "Incumbent",
    "OrderResult",
    "Problem",
    "Solver",
    "Stop",
    "StopRequest",
    "get_solver",
]


__getattr__, __dir__ = lazy_attributes(__name__, _SOURCES, __all__)
