"""mdpp-opt: shortest collision-free robot routes through many destination points.

Public API::

    instance = load_instance("instances/paper.json")
    plan = solve(instance, solver="auto", time_limit=10, seed=0)
    matrix = distance_matrix(instance)
"""

from mdpp_opt.errors import InstanceError, MdppError, SolverError, UnreachableError
from mdpp_opt.geometry.distances import DistanceMatrix, distance_matrix
from mdpp_opt.instance import Instance, Task
from mdpp_opt.plan import Leg, Plan
from mdpp_opt.readers import load_instance
from mdpp_opt.solve import solve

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
    "solve",
]
