"""mdpp-opt: shortest collision-free robot routes through many destination points.

Public API::

    instance = load_instance("instances/paper.json")
    plan = solve(instance, solver="auto", time_limit=10, seed=0)
    matrix = distance_matrix(instance)
    plans = solve_many(["a.json", "b.json"], solver="held-karp")  # on Dask, in input order
    new_instance, new_plan = replan(instance, plan, {"position": [3, 4], "done": [0]})

The names are imported on first use (PEP 562), not with the package: every ``mdpp`` command is
a new process, and ``import mdpp_opt`` (which ``mdpp --help`` does too) would otherwise load
numpy, shapely and scipy before a single argument is read.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING

from mdpp_opt._lazy import lazy_attributes

if TYPE_CHECKING:
    from mdpp_opt.batch.api import solve_many
    from mdpp_opt.errors import InstanceError, MdppError, SolverError, UnreachableError
    from mdpp_opt.geometry.distances import DistanceMatrix, distance_matrix
    from mdpp_opt.instance import Instance, Task
    from mdpp_opt.plan import Leg, Plan
    from mdpp_opt.readers import load_instance
    from mdpp_opt.replan.api import replan
    from mdpp_opt.solve import solve

_SOURCES: dict[str, str] = {
    # One line per public name: the module that defines it (imported on first access).
    "DistanceMatrix": "mdpp_opt.geometry.distances",
    "distance_matrix": "mdpp_opt.geometry.distances",
    "InstanceError": "mdpp_opt.errors",
    "MdppError": "mdpp_opt.errors",
    "SolverError": "mdpp_opt.errors",
    "UnreachableError": "mdpp_opt.errors",
    "Instance": "mdpp_opt.instance",
    "Task": "mdpp_opt.instance",
    "Leg": "mdpp_opt.plan",
    "Plan": "mdpp_opt.plan",
    "load_instance": "mdpp_opt.readers",
    "replan": "mdpp_opt.replan.api",
    "solve": "mdpp_opt.solve",
    "solve_many": "mdpp_opt.batch.api",
}

__all__ = [
    "DistanceMatrix",
    "Instance",
    "InstanceError",
    "Leg",
    "MdppError",
    "Plan",
    "SolverError",
    "Task",
    "UnreachableError",
    "distance_matrix",
    "load_instance",
    "replan",
    "solve",
    "solve_many",
]


__getattr__, __dir__ = lazy_attributes(__name__, _SOURCES, __all__)


class _Package(types.ModuleType):
    """The package module, keeping a public function over a submodule of the same name.

    After importing a submodule, Python binds it on its package (``mdpp_opt.solve = <module>``).
    With the names imported lazily, ``mdpp_opt.solve`` would then be the module, not the
    function, whenever something imported ``mdpp_opt.solve`` (the module) first.
    """

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and _SOURCES.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
