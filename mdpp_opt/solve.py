"""The library's planning entry, :func:`solve`: the whole pipeline (:mod:`mdpp_opt.pipeline`).

The size rules it applies live in :mod:`mdpp_opt.pipeline.limits`; their names are kept here
too, where they were first defined.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mdpp_opt.instance import Instance
from mdpp_opt.pipeline.limits import (
    DENSE_MAX_TASKS,
    MAX_TASKS,
    MEMORY_SHARE,
    SPARSE_SOLVERS,
    check_dense_size,
    check_memory,
    check_size,
    memory_estimate,
    sparse_memory,
    uses_sparse_distances,
)
from mdpp_opt.pipeline.stages import run

if TYPE_CHECKING:
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import Stop
    from mdpp_opt.pipeline.cache import GeometryCache
    from mdpp_opt.plan import FleetPlan, Plan

__all__ = [
    "DENSE_MAX_TASKS",
    "MAX_TASKS",
    "MEMORY_SHARE",
    "SPARSE_SOLVERS",
    "check_dense_size",
    "check_memory",
    "check_size",
    "memory_estimate",
    "solve",
    "sparse_memory",
    "uses_sparse_distances",
]


def solve(
    instance: Instance,
    solver: str = "auto",
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    stop: Stop | None = None,
    cache: GeometryCache | None = None,
) -> Plan | FleetPlan:
    """Plan the shortest route from start through every task to end (for a fleet: every
    robot's route, together through every task, minimising the instance's objective).

    Parameters
    ----------
    instance
        The problem, e.g. from :func:`mdpp_opt.load_instance`.
    solver
        Name of an ordering solver (see :data:`mdpp_opt.ordering.registry.SOLVER_NAMES`).
    time_limit
        Seconds for the ordering search, counted from its start (after the geometry); ``None``
        leaves the solver's default.
    seed
        Seed for randomised searches: a whole number from 0 to ``2**31 - 1``.
    incumbent
        Receives every improving order while the search runs.
    stop
        More stopping criteria, combined with ``time_limit``: e.g. ``Stop(requests=(r,))``
        with a :class:`~mdpp_opt.ordering.stop.StopRequest` ``r`` that a Ctrl-C handler sets;
        the solver then returns its best order so far with status ``"feasible"``. A request
        set before the search begins raises :class:`~mdpp_opt.errors.SearchInterrupted`.
    cache
        A geometry cache (:class:`~mdpp_opt.pipeline.cache.MemoryCache`, or any
        :class:`~mdpp_opt.pipeline.cache.GeometryCache`): a process planning many instances
        on one map reuses its free space and corner visibility graph. ``None``: nothing is
        kept beyond the instance object's own free space.

    Raises
    ------
    InstanceError
        For terminals outside free space or unreachable.
    SolverError
        For an unknown solver, a bad time limit or seed, or a size the solver refuses.
    """
    return run(instance, solver, time_limit, seed, incumbent, stop, cache)
