"""The pipeline: instance -> free space -> F -> order -> plan."""

from __future__ import annotations

import logging
import time

from mdpp_opt.errors import SearchInterrupted, SolverError
from mdpp_opt.fleet_plan import fleet_plan
from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.instance import Instance
from mdpp_opt.ordering.metric import metric_cost
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.registry import Solver, fleet_searches, polishes, prepared_solver
from mdpp_opt.ordering.result import Incumbent
from mdpp_opt.ordering.stop import Stop, check_time_limit
from mdpp_opt.plan import FleetPlan, Plan, build_plan
from mdpp_opt.progress import stage
from mdpp_opt.rules import check_rules_size, open_end_plan, ordering_problem, refuse_broken_pair
from mdpp_opt.seed import check_seed

logger = logging.getLogger(__name__)


DENSE_MAX_TASKS = 5_000
"""Up to this many tasks F is a dense matrix (``8 k^2`` bytes: 0.2 GB here) and every solver
applies; above it one robot's F is sparse (:mod:`mdpp_opt.geometry.sparse_distances`, lengths
computed on demand) and only ``routing`` and ``auto`` order it
(:mod:`mdpp_opt.ordering.sparse_routing`). A fleet's solvers need the matrix, so fleets stop
here."""

MAX_TASKS = DENSE_MAX_TASKS
"""The most tasks any solver takes with a dense F (kept under its old name)."""

SPARSE_SOLVERS = ("auto", "routing")
"""The solvers that order a sparse F."""

MEMORY_SHARE = 0.8
"""Most of the machine's memory a sparse plan may be estimated to need before it is refused."""


def solve(
    instance: Instance,
    solver: str = "auto",
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    stop: Stop | None = None,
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

    Raises
    ------
    InstanceError
        For terminals outside free space or unreachable.
    SolverError
        For an unknown solver, a bad time limit or seed, or a size the solver refuses.
    """
    seed = check_seed(seed)  # before any work: a bad seed would fail deep inside a search
    time_limit = check_time_limit(time_limit)  # before any work, as the seed
    sparse = uses_sparse_distances(instance)
    check_size(instance, solver)
    check_rules_size(instance)
    # Before the geometry: imports are nobody's time limit, and the polish's compile (or its
    # load from numba's cache) overlaps building F.
    size = len(instance.terminals)
    if sparse:
        order_solver = _prepared_sparse_solver(solver)
    elif instance.fleet:
        order_solver = prepared_solver(solver, size, fleet=True)
    else:
        order_solver = prepared_solver(solver, size)
    stop = stop or Stop()
    started = time.perf_counter()
    timings: dict[str, float] = {}
    stage(
        logger,
        "building visibility graph and distances (%d obstacles, %d tasks)...",
        len(instance.obstacles),
        len(instance.tasks),
    )
    if sparse:
        from mdpp_opt.geometry.sparse_distances import sparse_distances
        from mdpp_opt.ordering.sparse_problem import SparseProblem

        matrix = sparse_distances(instance, timings=timings)
        cost = matrix.cost  # rounded per the instance's metric as it is computed
        problem = SparseProblem(matrix, 0, matrix.size - 1)
    else:
        matrix = distance_matrix(instance, timings=timings)
        # The rules: an "end": "any" end at cost 0, the precedence pairs (mdpp_opt.rules).
        problem = ordering_problem(instance, metric_cost(matrix.distances, instance.metric))
        cost = problem.cost
    distances_done = time.perf_counter()
    if stop.requested:
        # Stopped before any order exists: there is no plan to return.
        raise SearchInterrupted("stopped before the search began; nothing written")
    if sparse or (not instance.fleet and polishes(solver, size)):
        _wait_for_polish(sparse)
        distances_done = time.perf_counter()  # the ordering's time starts after the wait
    elif instance.fleet and fleet_searches(solver, size):
        _wait_for_fleet_search()
        distances_done = time.perf_counter()
    if incumbent is not None:
        incumbent.start_search()
    stage(
        logger,
        "ordering %s tasks with %s (%s)...",
        f"{len(instance.tasks):,}",
        solver,
        _time_note(solver, problem, sparse, time_limit),
    )
    result = order_solver(problem, Stop.within(time_limit) | stop, seed=seed, incumbent=incumbent)
    ordering_done = time.perf_counter()
    timings["ordering"] = ordering_done - distances_done
    refuse_broken_pair(problem, result.routes, solver)
    if instance.fleet:
        plan = fleet_plan(instance, solver, result, problem, matrix, timings)
    else:
        _check_sequence(result.sequence, matrix.size, solver)
        plan = build_plan(instance.name, solver, result, matrix, cost, timings)
    plan = open_end_plan(instance, plan)
    timings["total"] = time.perf_counter() - started
    return _with_timings(plan, timings)


def uses_sparse_distances(instance: Instance) -> bool:
    """Whether ``instance`` is planned over a sparse F: one robot, more than
    :data:`DENSE_MAX_TASKS` tasks."""
    return not instance.fleet and len(instance.tasks) > DENSE_MAX_TASKS


def check_size(instance: Instance, solver: str) -> None:
    """Refuse, before any work, what does not fit: a fleet or an exact solver above
    :data:`DENSE_MAX_TASKS` tasks (the dense F's memory in the message), or a sparse plan the
    machine's memory cannot hold.

    Raises
    ------
    SolverError
        Naming the size and the memory it would need.
    """
    t = len(instance.tasks)
    if t <= DENSE_MAX_TASKS:
        return
    if instance.fleet:
        raise SolverError(
            f"{t:,} tasks is more than the {DENSE_MAX_TASKS:,} a fleet plan takes: the fleet"
            f" solvers need the dense distance matrix, {_dense_gib(instance):.1f} GiB here"
        )
    if solver not in SPARSE_SOLVERS:
        check_dense_size(instance, f"solver {solver!r}", "; use auto or routing")
    need = sparse_memory(len(instance.terminals))
    have = _physical_memory()
    if have is not None and need > MEMORY_SHARE * have:
        raise SolverError(
            f"{t:,} tasks would need about {need / 2**30:.1f} GiB of memory, more than"
            f" {MEMORY_SHARE:.0%} of this machine's {have / 2**30:.1f} GiB"
        )


def check_dense_size(instance: Instance, what: str, advice: str = "") -> None:
    """Refuse ``what`` (a solver, a command) that needs the dense F above
    :data:`DENSE_MAX_TASKS` tasks, with the matrix's memory in the message.

    Raises
    ------
    SolverError
        ``what needs the dense distance matrix, 0.7 GiB for 10,000 tasks (...)``.
    """
    t = len(instance.tasks)
    if t > DENSE_MAX_TASKS:
        raise SolverError(
            f"{what} needs the dense distance matrix, {_dense_gib(instance):.1f} GiB for"
            f" {t:,} tasks (it takes at most {DENSE_MAX_TASKS:,}){advice}"
        )


def _dense_gib(instance: Instance) -> float:
    return 8 * len(instance.terminals) ** 2 / 2**30


def sparse_memory(k: int) -> float:
    """Bytes a sparse plan of ``k`` terminals is estimated to need at its peak: about 3 kB per
    terminal (distances, candidates, the polish's cache, the plan and its files), measured at
    100,000 tasks on 8 obstacles (``benchmarks/results/huge.txt``), on top of 0.4 GB."""
    return 0.4 * 2**30 + 3_000.0 * k


def _physical_memory() -> int | None:
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not on a POSIX system that reports it
        return None


def _prepared_sparse_solver(solver: str) -> Solver:
    """The sparse routing solver (what ``auto`` and ``routing`` both run there), with its
    compiled parts warming up in the background."""
    from mdpp_opt.ordering import polish_kernel
    from mdpp_opt.ordering.sparse_routing import sparse_routing

    polish_kernel.warm_up(sparse=True)
    return sparse_routing


def _time_note(solver: str, problem: Problem, sparse: bool, time_limit: float | None) -> str:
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

    On the first run after installation numba compiles it (about 15 s, once); with the wait
    here the time limit is the search's own and the first plan is as good as every later
    one. (Inside the search it would be waited for only until the deadline, and a short limit
    would go without the polish.)
    """
    from mdpp_opt.ordering import polish_kernel

    if not polish_kernel.ready(0, sparse=sparse):
        stage(
            logger,
            "preparing the route polish (numba compiles it once after installation)...",
        )
        polish_kernel.ready(sparse=sparse)


def _wait_for_fleet_search() -> None:
    """As :func:`_wait_for_polish`, for the fleet search's compiled moves and the polish."""
    from mdpp_opt.ordering import polish_kernel
    from mdpp_opt.ordering.fleet import moves

    if not (moves.ready(0) and polish_kernel.ready(0)):
        stage(
            logger,
            "preparing the fleet search (numba compiles it once after installation)...",
        )
        moves.ready()
        polish_kernel.ready()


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
        raise SolverError(f"solver {solver!r} returned an invalid order of the {k - 2} tasks")


def _with_timings(plan: Plan | FleetPlan, timings: dict[str, float]) -> Plan | FleetPlan:
    from dataclasses import replace

    return replace(plan, timings=timings)
