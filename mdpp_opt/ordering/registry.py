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
    "enumerate": ("mdpp_opt.ordering.exact.enumeration", "enumerate_orders"),
    "cp-sat": ("mdpp_opt.ordering.auto", "hinted_cp_sat"),
    "held-karp": ("mdpp_opt.ordering.exact.held_karp", "held_karp"),
    "routing": ("mdpp_opt.ordering.search.routing", "routing"),
}

_FLEET_MODULES: dict[str, tuple[str, str]] = {
    "auto": ("mdpp_opt.ordering.fleet.auto", "fleet_auto"),
    "enumerate": ("mdpp_opt.ordering.fleet.enumeration", "enumerate_fleet"),
    "held-karp": ("mdpp_opt.ordering.fleet.subsets", "subset_dp"),
    "cp-sat": ("mdpp_opt.ordering.fleet.cp_sat", "fleet_cp_sat"),
    "routing": ("mdpp_opt.ordering.fleet.routing", "fleet_routing"),
}
"""The fleet solvers under the same names: the registry picks them for problems of several
routes (or any fleet instance), so ``--solver`` means the same method for one robot or many."""

SOLVER_NAMES: tuple[str, ...] = tuple(_MODULES)
"""Every solver's name, as the CLI offers it (``--solver``)."""

EXACT_SOLVERS: tuple[str, ...] = ("enumerate", "held-karp", "cp-sat")
"""Solvers whose ``"optimal"`` result is proven (they must agree with each other)."""


def prepared_solver(name: str, size: int, fleet: bool = False) -> Solver:
    """The solver ``name``, ready to run on ``size`` nodes before its clock starts.

    Everything the solver will import for a problem of that size is imported now (OR-Tools and
    numba take about a second, which a search's time limit should not pay), and when it
    :func:`polishes`, the polish kernel starts compiling, or loading from numba's cache, in the
    background (:func:`~mdpp_opt.ordering.search.polish_kernel.warm_up`): the caller may wait
    for it (:func:`~mdpp_opt.ordering.search.polish_kernel.ready`) before starting the clock.
    Small problems import neither: ``auto`` orders up to 17 tasks by enumeration or Held-Karp.

    Raises
    ------
    SolverError
        If no solver has that name.

    A fleet's solver (``fleet``) imports what it needs itself.
    """
    solver = get_solver(name, fleet=fleet)
    if fleet:
        if fleet_searches(name, size):
            importlib.import_module("mdpp_opt.ordering.fleet.routing")
            importlib.import_module("mdpp_opt.ordering.fleet.warm").warm_up()
            importlib.import_module("mdpp_opt.ordering.search.polish_kernel").warm_up()
        return solver
    if _uses_routing(name, size):
        importlib.import_module("mdpp_opt.ordering.search.routing")
        importlib.import_module("mdpp_opt.ordering.exact.cp_sat")
    if polishes(name, size):
        importlib.import_module("mdpp_opt.ordering.search.polish_kernel").warm_up()
    return solver


FLEET_SEARCH_MIN_NODES = 20
"""From this many nodes on the fleet ``auto`` may run the routing search (below it the exact
solvers answer first), so its compiled kernels are warmed up beforehand."""


def fleet_searches(name: str, size: int) -> bool:
    """Whether the fleet solver ``name`` on ``size`` nodes runs the compiled fleet search
    (:mod:`~mdpp_opt.ordering.fleet.moves`) and the route polish."""
    return name == "routing" or (name == "auto" and size >= FLEET_SEARCH_MIN_NODES)


def polishes(name: str, size: int) -> bool:
    """Whether solver ``name`` polishes routes of ``size`` nodes (when the costs are
    symmetric, as F always is): it then needs the compiled polish kernel."""
    from mdpp_opt.ordering.problem import POLISH_MIN_NODES

    return _uses_routing(name, size) and size >= POLISH_MIN_NODES


def _uses_routing(name: str, size: int) -> bool:
    from mdpp_opt.ordering.auto import uses_routing

    return name in ("routing", "cp-sat") or (name == "auto" and uses_routing(size))


def get_solver(name: str, fleet: bool = False) -> Solver:
    """The solver registered as ``name``, its module imported now if it was not yet.

    Parameters
    ----------
    name
        One of :data:`SOLVER_NAMES`.
    fleet
        The fleet solver of that name (several routes, objectives, length limits).

    Raises
    ------
    SolverError
        If no solver has that name.
    """
    try:
        module, attribute = (_FLEET_MODULES if fleet else _MODULES)[name]
    except KeyError:
        raise SolverError(
            f"unknown solver {name!r} (choose from {', '.join(SOLVER_NAMES)})"
        ) from None
    return getattr(importlib.import_module(module), attribute)


def expected_seconds(
    name: str, size: int, *, sparse: bool = False, fleet: bool = False
) -> float | None:
    """How long solver ``name`` orders ``size`` nodes when the caller gives no time limit.

    Returns
    -------
    float or None
        Seconds (the search and its lower bound); ``None`` where that is not a fixed time:
        the exact ``enumerate`` and ``held-karp`` (and ``auto`` on the sizes it gives them,
        well under a second) run until their proof, and the fleet solvers choose by size.
    """
    if fleet:
        return None
    if sparse:
        from mdpp_opt.ordering.sparse.sparse_routing import expected_seconds as sparse_seconds

        return sparse_seconds(size)
    from mdpp_opt.ordering import auto
    from mdpp_opt.ordering.bounds.lower_bound import bound_time

    if name in ("enumerate", "held-karp") or (name == "auto" and not auto.uses_routing(size)):
        return None
    if name == "cp-sat":
        from mdpp_opt.ordering.exact.cp_sat import DEFAULT_TIME_LIMIT

        return DEFAULT_TIME_LIMIT
    if name == "auto" and size <= auto.CP_SAT_MAX_NODES:
        return auto.PROOF_DEFAULT_TIME
    from mdpp_opt.ordering.search.routing import default_time_limit

    return default_time_limit(size) + bound_time(size)
