"""Ordering solvers: the visiting order of the tasks from a distance matrix F.

Solvers are found by name through :mod:`mdpp_opt.ordering.registry` (the names the CLI
offers as ``--solver``), which imports a solver's module only when it is first asked for;
the solver functions themselves live in their modules (``mdpp_opt.ordering.cp_sat.cp_sat``).
"""

from mdpp_opt.ordering.base import FEASIBLE, OPTIMAL, Incumbent, OrderResult
from mdpp_opt.ordering.registry import EXACT_SOLVERS, SOLVER_NAMES, Solver, get_solver

__all__ = [
    "EXACT_SOLVERS",
    "FEASIBLE",
    "OPTIMAL",
    "SOLVER_NAMES",
    "Incumbent",
    "OrderResult",
    "Solver",
    "get_solver",
]
