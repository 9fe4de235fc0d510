"""The ordering solvers by name: a static list for argument parsers, imports on first use.

Every solver has the signature::

    solver(problem: Problem, stop: Stop | None = None, *, seed: int = 0,
           incumbent: Incumbent | None = None) -> OrderResult

(:mod:`~mdpp_opt.ordering.problem`, :mod:`~mdpp_opt.ordering.stop`,
:mod:`~mdpp_opt.ordering.result`): ``stop`` without a deadline leaves the solver's own
default time limit (none for the exact ``enumerate`` and ``held-karp``); ``incumbent``
receives every improving result, so an interrupted search loses nothing.

Importing this module imports no solver (and so neither OR-Tools nor numba): ``mdpp --help``
and the commands that never order anything stay fast. :func:`get_solver` imports a solver's
module the first time it is asked for.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING

from mdpp_opt.errors import SolverError

if TYPE_CHECKING:
    from mdpp_opt.ordering.result import OrderResult

Solver = Callable[..., "OrderResult"]

_MODULES: dict[str, tuple[str, str]] = {
    "auto": ("mdpp_opt.ordering.auto", "auto"),
    "enumerate": ("mdpp_opt.ordering.enumeration", "enumerate_orders"),
    "cp-sat": ("mdpp_opt.ordering.auto", "hinted_cp_sat"),
    "held-karp": ("mdpp_opt.ordering.held_karp", "held_karp"),
    "routing": ("mdpp_opt.ordering.routing", "routing"),
}

SOLVER_NAMES: tuple[str, ...] = tuple(_MODULES)
"""Every solver's name, as the CLI offers it (``--solver``)."""

EXACT_SOLVERS: tuple[str, ...] = ("enumerate", "held-karp", "cp-sat")
"""Solvers whose ``"optimal"`` result is proven (they must agree with each other)."""


def get_solver(name: str) -> Solver:
    """The solver registered as ``name``, its module imported now if it was not yet.

    Raises
    ------
    SolverError
        If no solver has that name.
    """
    try:
        module, attribute = _MODULES[name]
    except KeyError:
        raise SolverError(
            f"unknown solver {name!r} (choose from {', '.join(SOLVER_NAMES)})"
        ) from None
    return getattr(importlib.import_module(module), attribute)
