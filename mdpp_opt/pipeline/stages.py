"""The stages of planning, each a function with a typed result.

::

    read_instance -> free_space -> terminal_distances -> ordering_problem -> order -> make_plan
      Instance        FreeSpace      Distances            OrderingProblem     OrderResult  Plan

:func:`run` chains them as :func:`mdpp_opt.solve` does (it is that function's body);
:func:`check` chains them up to the ordering problem, as ``mdpp validate`` does, and
``mdpp compare`` stops there too. The geometry stages take an optional
:class:`~mdpp_opt.pipeline.cache.GeometryCache`: with one, the free space and the corner
visibility graph of a map seen before are reused (keyed by
:func:`~mdpp_opt.pipeline.cache.geometry_key`); without one every stage computes as it always
did, so the figures are the same.

Importing this module imports no numpy, OR-Tools or numba: each stage imports what it needs
when it runs.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mdpp_opt.errors import SearchInterrupted, SolverFault
from mdpp_opt.instance import Instance
from mdpp_opt.ordering.registry import Solver, fleet_searches, polishes, prepared_solver
from mdpp_opt.ordering.result import Incumbent
from mdpp_opt.ordering.stop import Stop, check_time_limit
from mdpp_opt.pipeline.cache import CORNER_GRAPH, FREE_SPACE, GeometryCache, geometry_key
from mdpp_opt.pipeline.limits import check_memory, check_size, uses_sparse_distances
from mdpp_opt.progress import stage
from mdpp_opt.seed import check_seed

if TYPE_CHECKING:
    from mdpp_opt.geometry.distances import DistanceMatrix
    from mdpp_opt.geometry.freespace import FreeSpace
    from mdpp_opt.geometry.sparse_distances import SparseDistances
    from mdpp_opt.ordering.problem import Problem
    from mdpp_opt.ordering.result import OrderResult
    from mdpp_opt.ordering.sparse.sparse_problem import SparseProblem
    from mdpp_opt.plan import FleetPlan, Plan

# The name the planning log has always had (``mdpp solve -v`` prints it).
logger = logging.getLogger("mdpp_opt.solve")


@dataclass(frozen=True, eq=False)
class Distances:
    """The terminal distances of an instance: the dense F or the sparse one.

    Attributes
    ----------
    matrix
        :class:`~mdpp_opt.geometry.distances.DistanceMatrix` (dense) or
        :class:`~mdpp_opt.geometry.sparse_distances.SparseDistances` (sparse): the lengths
        and the paths behind them.
    cost
        What the solvers order by: the dense F rounded per the instance's metric, or the
        sparse F's cost (rounded as it is computed).
    sparse
        Whether F is sparse (one robot above
        :data:`~mdpp_opt.pipeline.limits.DENSE_MAX_TASKS` tasks).
    """

    matrix: DistanceMatrix | SparseDistances
    cost: Any
    sparse: bool

    @property
    def size(self) -> int:
        """Rows of F: start, tasks, end (for a fleet: every robot's start and end)."""
        return int(self.matrix.size)


@dataclass(frozen=True, eq=False)
class OrderingProblem:
    """What the solvers see: the costs with each route's start and end, and the limits.

    Attributes
    ----------
    problem
        A :class:`~mdpp_opt.ordering.problem.Problem` (one route, or a fleet's routes with
        their ``max_length`` limits), or a
        :class:`~mdpp_opt.ordering.sparse.sparse_problem.SparseProblem`.
    distances
        The distances it was made from (a plan expands its legs through them).
    """

    problem: Problem | SparseProblem
    distances: Distances

    @property
    def fleet(self) -> bool:
        """Whether the problem has several routes."""
        return int(getattr(self.problem, "route_count", 1)) > 1


def read_instance(
    source: str | os.PathLike[str] | Instance,
    *,
    robots: int | None = None,
    objective: str | None = None,
    check: bool = True,
    cache: GeometryCache | None = None,
) -> Instance:
    """Stage 1: read the instance and check it (every terminal in free space).

    Parameters
    ----------
    source
        An instance file (``.json``, ``.geojson``, ``.tsp``), or an :class:`Instance`
        already read (by a service from uploaded bytes, a replan): it is checked as a file
        would be.
    robots, objective
        ``--robots N`` / ``--objective``: make the instance a fleet
        (:meth:`~mdpp_opt.instance.Instance.as_fleet`) after the check.
    check
        Check the geometry; structure is always checked when reading a file.
    cache
        Where the free space built for the check is kept (:func:`free_space`).

    Raises
    ------
    InstanceError
        Naming the offending element.
    """
    if isinstance(source, Instance):
        instance = source
        if check and instance.graph is None:  # a route graph has no free space
            free_space(instance, cache)
    else:
        from mdpp_opt.readers import load_instance

        instance = load_instance(source, check=check and cache is None)
        if check and cache is not None and instance.graph is None:
            free_space(instance, cache)
    if robots is None and objective is None:
        return instance
    return instance.as_fleet(robots, objective)


def free_space(instance: Instance, cache: GeometryCache | None = None) -> FreeSpace:
    """Stage 2: the free space (obstacles merged and inflated, terminals checked).

    Without a cache it is the one remembered for this instance object
    (:func:`~mdpp_opt.geometry.freespace.free_space_of`). With one it is looked up under
    :func:`~mdpp_opt.pipeline.cache.geometry_key` (stage
    :data:`~mdpp_opt.pipeline.cache.FREE_SPACE`); a free space found there was built for other
    terminals (the key guarantees it is the same region), so this instance's terminals are
    checked against it.

    Raises
    ------
    InstanceError
        As :func:`~mdpp_opt.geometry.freespace.build_free_space`.
    """
    from mdpp_opt.geometry import freespace

    if cache is None:
        return freespace.free_space_of(instance)
    built = False

    def build() -> FreeSpace:
        nonlocal built
        built = True
        return freespace.build_free_space(instance)

    free = cache.get(geometry_key(instance, FREE_SPACE), build)
    if not built:
        import shapely

        # The check build_free_space ends with (on a map the key holds the terminals: the
        # grid's own checks passed for these very points).
        obstacles = [shapely.Polygon(ring) for ring in instance.obstacles]
        freespace._check_terminals(instance, obstacles, free.tester, free.tolerance)
    return free


def corner_graph(instance: Instance, free: FreeSpace, cache: GeometryCache) -> Any:
    """The visibility graph among ``free``'s corners and pinch points alone, from ``cache``
    (stage :data:`~mdpp_opt.pipeline.cache.CORNER_GRAPH`) or built and stored there; ``None``
    when free space is convex (no graph is needed)."""
    import numpy as np
    import shapely

    from mdpp_opt.geometry.visibility import build_visibility_graph

    if (
        len(free.corners) == 0
        and len(free.pinches) == 0
        and isinstance(free.region, shapely.Polygon)
    ):
        return None
    return cache.get(
        geometry_key(instance, CORNER_GRAPH),
        lambda: build_visibility_graph(free, np.empty((0, 2))),
    )


def terminal_distances(
    instance: Instance,
    cache: GeometryCache | None = None,
    timings: dict[str, float] | None = None,
    sparse: bool | None = None,
) -> Distances:
    """Stage 3: the terminal distances F, dense or sparse by size.

    Parameters
    ----------
    instance
        The instance (checked).
    cache
        Geometry cache for the free space and, for the dense F, the corner visibility graph.
    timings
        Receives ``"graph"`` (free space and visibility graph) and ``"distances"`` seconds.
    sparse
        Force the sparse (``True``) or dense (``False``) F; ``None``: sparse above
        :data:`~mdpp_opt.pipeline.limits.DENSE_MAX_TASKS` tasks for one robot.

    Raises
    ------
    InstanceError, UnreachableError
        For terminals outside free space or cut off from the start.
    """
    sparse = uses_sparse_distances(instance) if sparse is None else sparse
    if instance.graph is not None:
        # A route graph: the robot drives its edges, there is no free space to build.
        from mdpp_opt.geometry.distances import distance_matrix
        from mdpp_opt.ordering.metric import metric_cost

        matrix = distance_matrix(instance, timings=timings)
        return Distances(matrix, metric_cost(matrix.distances, instance.metric), False)
    started = time.perf_counter()
    free = free_space(instance, cache)
    # The memory estimate needs the corners of free space: checked before F is built.
    check_memory(instance, len(free.corners) + len(free.pinches))
    graph = None
    if cache is not None and not sparse:
        graph = corner_graph(instance, free, cache)
    # The distances count the free space in "graph" only when they build it: it was got here,
    # and is added below.
    geometry_seconds = time.perf_counter() - started
    if sparse:
        from mdpp_opt.geometry.sparse_distances import sparse_distances

        matrix: Any = sparse_distances(instance, free=free, timings=timings)
        cost = matrix.cost  # rounded per the instance's metric as it is computed
    else:
        from mdpp_opt.geometry.distances import distance_matrix
        from mdpp_opt.ordering.metric import metric_cost

        matrix = distance_matrix(instance, free=free, timings=timings, corner_graph=graph)
        cost = metric_cost(matrix.distances, instance.metric)
    if timings is not None:
        timings["graph"] = timings.get("graph", 0.0) + geometry_seconds
    return Distances(matrix, cost, sparse)


def ordering_problem(instance: Instance, distances: Distances) -> OrderingProblem:
    """Stage 4: the ordering problem: one route from the start to the end, or a fleet's
    routes (each robot's start and end, its ``max_length``, the objective).

    Raises
    ------
    InstanceError
        A task no robot reaches within its ``max_length``.
    """
    matrix = distances.matrix
    if distances.sparse:
        from mdpp_opt.ordering.sparse.sparse_problem import SparseProblem

        problem: Any = SparseProblem(matrix, 0, matrix.size - 1)
    else:
        # With the rules (mdpp_opt.rules): an "end": "any" end at cost 0, the precedence
        # pairs as nodes; a fleet's limits (and its pairs') checked.
        from mdpp_opt.rules import open_end_cost, precedence_nodes

        cost = open_end_cost(instance, distances.cost)
        if instance.fleet:
            from mdpp_opt.fleet_plan import fleet_problem

            problem = fleet_problem(instance, cost)
        else:
            from mdpp_opt.ordering.problem import Problem

            problem = Problem.single(cost, 0, cost.shape[0] - 1, precedence_nodes(instance))
    return OrderingProblem(problem, distances)


@dataclass(frozen=True, eq=False)
class Checked:
    """What :func:`check` found: the instance, its distances and, for a fleet, its ordering
    problem (its limits checked; one route has none to check)."""

    instance: Instance
    distances: Distances
    problem: OrderingProblem | None


def check(instance: Instance, cache: GeometryCache | None = None) -> Checked:
    """Stages 2 to 4 without a solve: every task reachable, the size and the limits within
    what ``auto`` takes (``mdpp validate``).

    Raises
    ------
    InstanceError, UnreachableError, SolverError
        As :func:`run` would before its search.
    """
    check_size(instance, "auto")
    distances = terminal_distances(instance, cache)
    # The limits too: a task no robot reaches within its max_length is refused here.
    problem = ordering_problem(instance, distances) if instance.fleet else None
    return Checked(instance, distances, problem)


def prepare_solver(instance: Instance, solver: str) -> Solver:
    """The solver for ``instance``, its modules imported and its compiled parts warming up in
    the background (before the geometry: imports are nobody's time limit, and the polish's
    compile, or its load from numba's cache, overlaps building F).

    Raises
    ------
    SolverError
        For an unknown solver.
    """
    size = len(instance.terminals)
    if uses_sparse_distances(instance):
        return _prepared_sparse_solver(solver)
    if instance.fleet:
        return prepared_solver(solver, size, fleet=True)
    return prepared_solver(solver, size)


def order(
    instance: Instance,
    problem: OrderingProblem,
    solver: str,
    order_solver: Solver,
    time_limit: float | None,
    seed: int,
    incumbent: Incumbent | None,
    stop: Stop,
) -> tuple[OrderResult, float]:
    """Stage 5: the search, after waiting (outside its clock) for its compiled parts.

    Returns the result and the moment the search's clock started (``time.perf_counter``).

    Raises
    ------
    SearchInterrupted
        When ``stop`` was requested before the search began.
    """
    if stop.requested:
        # Stopped before any order exists: there is no plan to return.
        raise SearchInterrupted("stopped before the search began; nothing written")
    sparse = problem.distances.sparse
    size = len(instance.terminals)
    if sparse or (not instance.fleet and polishes(solver, size)):
        _wait_for_polish(sparse)
    elif instance.fleet and fleet_searches(solver, size):
        _wait_for_fleet_search()
    began = time.perf_counter()  # the ordering's time starts after the wait
    if incumbent is not None:
        incumbent.start_search()
    stage(
        logger,
        "ordering %s tasks with %s (%s)...",
        f"{len(instance.tasks):,}",
        solver,
        _time_note(solver, problem.problem, sparse, time_limit),
    )
    result = order_solver(
        problem.problem, Stop.within(time_limit) | stop, seed=seed, incumbent=incumbent
    )
    return result, began


def make_plan(
    instance: Instance,
    solver: str,
    result: OrderResult,
    problem: OrderingProblem,
    timings: dict[str, float],
) -> Plan | FleetPlan:
    """Stage 6: the plan: the order expanded into legs and the whole path.

    Raises
    ------
    SolverError
        If the order is not start, every task once, end.
    """
    from mdpp_opt.rules import open_end_plan, refuse_broken_pair

    distances = problem.distances
    refuse_broken_pair(problem.problem, result.routes, solver)
    if instance.fleet:
        from mdpp_opt.fleet_plan import fleet_plan

        plan = fleet_plan(instance, solver, result, problem.problem, distances.matrix, timings)
        return open_end_plan(instance, plan)
    from mdpp_opt.plan import build_plan

    _check_sequence(result.sequence, distances.size, solver)
    # Leg lengths from the problem's costs: an "end": "any" end is reached at cost 0 there.
    cost = distances.cost if distances.sparse else problem.problem.cost
    plan = build_plan(instance.name, solver, result, distances.matrix, cost, timings)
    return open_end_plan(instance, plan)


def run(
    instance: Instance,
    solver: str = "auto",
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    stop: Stop | None = None,
    cache: GeometryCache | None = None,
) -> Plan | FleetPlan:
    """Every stage from a checked instance to its plan: :func:`mdpp_opt.solve` (see there
    for the parameters), with an optional geometry ``cache``.

    Raises
    ------
    InstanceError
        For terminals outside free space or unreachable.
    SolverError
        For an unknown solver, a bad time limit or seed, or a size the solver refuses.
    """
    seed = check_seed(seed)  # before any work: a bad seed would fail deep inside a search
    time_limit = check_time_limit(time_limit)  # before any work, as the seed
    check_size(instance, solver)
    from mdpp_opt.rules import check_rules_size

    check_rules_size(instance)
    order_solver = prepare_solver(instance, solver)
    stop = stop or Stop()
    started = time.perf_counter()
    timings: dict[str, float] = {}
    stage(
        logger,
        "building visibility graph and distances (%d obstacles, %d tasks)...",
        len(instance.obstacles),
        len(instance.tasks),
    )
    distances = terminal_distances(instance, cache, timings)
    problem = ordering_problem(instance, distances)
    result, began = order(
        instance, problem, solver, order_solver, time_limit, seed, incumbent, stop
    )
    timings["ordering"] = time.perf_counter() - began
    plan = make_plan(instance, solver, result, problem, timings)
    timings["total"] = time.perf_counter() - started
    return _with_timings(plan, timings)


def _prepared_sparse_solver(solver: str) -> Solver:
    """The sparse routing solver (what ``auto`` and ``routing`` both run there), with its
    compiled parts warming up in the background."""
    from mdpp_opt.ordering.search import polish_kernel
    from mdpp_opt.ordering.sparse.sparse_routing import sparse_routing

    polish_kernel.warm_up(sparse=True)
    return sparse_routing


def _time_note(solver: str, problem: Any, sparse: bool, time_limit: float | None) -> str:
    """``time limit 60 s``, or how long the search takes by default, when that is known."""
    if time_limit is not None:
        return f"time limit {time_limit:g} s"
    from mdpp_opt.ordering.registry import expected_seconds

    seconds = expected_seconds(solver, problem.size, sparse=sparse, fleet=problem.route_count > 1)
    if seconds is None:
        return "default time limit" if problem.route_count > 1 else "exact, no time limit"
    return f"about {seconds:.0f} s; --time-limit changes it"


def _wait_for_polish(sparse: bool = False) -> None:
    """Wait, outside the search's clock, until the polish kernel is compiled or loaded.

    On the first run after installation numba compiles it, once (a progress line says so and
    about how long); with the wait here the time limit is the search's own and the first plan
    is as good as every later one. (Inside the search it would be waited for only until the
    deadline, and a short limit would go without the polish.)
    """
    from mdpp_opt.ordering.search import polish_kernel

    if polish_kernel.ready(polish_kernel.CACHE_LOAD_SECONDS, sparse=sparse):
        return  # loaded from numba's cache (or compiled while the geometry was built)
    stage(
        logger,
        "compiling the route polish once, about %.0f s (numba, first run after installation)...",
        polish_kernel.seconds_left(sparse),
    )
    polish_kernel.ready(sparse=sparse)


def _wait_for_fleet_search() -> None:
    """As :func:`_wait_for_polish`, for the fleet search's compiled moves and the polish."""
    from mdpp_opt.ordering.fleet import warm
    from mdpp_opt.ordering.search import polish_kernel

    grace = polish_kernel.CACHE_LOAD_SECONDS
    if warm.ready(grace) and polish_kernel.ready(grace):
        return
    stage(
        logger,
        "compiling the fleet search once, about %.0f s (numba, first run after installation)...",
        polish_kernel.seconds_left() + (0.0 if warm.ready(0) else FLEET_COMPILE_SECONDS),
    )
    warm.ready()
    polish_kernel.ready()


FLEET_COMPILE_SECONDS = 19.0
"""CPU seconds the fleet search's moves (:mod:`mdpp_opt.ordering.fleet.moves`) take to compile
on these machines with an empty numba cache, on top of the polish."""


def _check_sequence(sequence: tuple[int, ...], k: int, solver: str) -> None:
    """Refuse to build a plan from an order that is not start, every task once, end.

    Every solver promises this; checking it here (``O(k)``) means an interrupted or faulty
    search can never produce a plan file that silently skips or repeats a task.
    """
    inner = sorted(sequence[1:-1])
    if (
        len(sequence) < 2
        or sequence[0] != 0
        or sequence[-1] != k - 1
        or inner != list(range(1, k - 1))
    ):
        raise SolverFault(f"solver {solver!r} returned an invalid order of the {k - 2} tasks")


def _with_timings(plan: Plan | FleetPlan, timings: dict[str, float]) -> Plan | FleetPlan:
    from dataclasses import replace

    return replace(plan, timings=timings)
