"""The one pipeline every command and library entry plans through.

Read and check the instance -> free space -> terminal distances (dense or sparse by size) ->
the ordering problem (one route or a fleet, metric closure, limits) -> the solve -> the plan:
each stage a function with a typed result (:mod:`~mdpp_opt.pipeline.stages`), what each takes
and refuses by size in :mod:`~mdpp_opt.pipeline.limits`, and the geometry cache a long-lived
process passes in :mod:`~mdpp_opt.pipeline.cache`.

:func:`mdpp_opt.solve` is :func:`run`; ``mdpp validate`` is :func:`check`; ``mdpp compare``
runs the stages up to :func:`ordering_problem` and then every solver.
"""

from __future__ import annotations

from mdpp_opt.pipeline.cache import (
    CORNER_GRAPH,
    FREE_SPACE,
    GeometryCache,
    MemoryCache,
    geometry_key,
)
from mdpp_opt.pipeline.limits import check_dense_size, check_size, uses_sparse_distances
from mdpp_opt.pipeline.stages import (
    Checked,
    Distances,
    OrderingProblem,
    check,
    free_space,
    make_plan,
    order,
    ordering_problem,
    prepare_solver,
    read_instance,
    run,
    terminal_distances,
)

__all__ = [
    "CORNER_GRAPH",
    "FREE_SPACE",
    "Checked",
    "Distances",
    "GeometryCache",
    "MemoryCache",
    "OrderingProblem",
    "check",
    "check_dense_size",
    "check_size",
    "free_space",
    "geometry_key",
    "make_plan",
    "order",
    "ordering_problem",
    "prepare_solver",
    "read_instance",
    "run",
    "terminal_distances",
    "uses_sparse_distances",
]
