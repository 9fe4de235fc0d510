"""Ordering solvers: the visiting order of the tasks from a distance matrix F.

The data, the solver and the result are kept apart: a :class:`Problem` (validated costs, the
start and end of each route, and what solvers derive from them, computed once), a :class:`Stop`
(deadline, solution limit, stop requests), and an :class:`OrderResult`. Solvers are found by
name through :mod:`mdpp_opt.ordering.registry` (the names the CLI offers as ``--solver``),
which imports a solver's module only when it is first asked for; the solver functions live in
their modules (``mdpp_opt.ordering.routing.routing``). Importing this package imports numpy
and nothing of OR-Tools or numba.
"""

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.registry import EXACT_SOLVERS, SOLVER_NAMES, Solver, get_solver
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult
from mdpp_opt.ordering.stop import Stop, StopRequest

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
