"""``replan(instance, plan, events) -> (new instance, new plan)``: the library call.

Stages, as the one pipeline has them: the events applied (:mod:`~mdpp_opt.replan.new_instance`)
-> F of the new instance from the cached corner tables, only the new terminals' rows computed
(:mod:`~mdpp_opt.replan.geometry`) -> the ordering problem without the kept tasks
(:mod:`~mdpp_opt.replan.warm_start`) -> the search from the old order -> the plan.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from mdpp_opt.errors import InstanceError, SolverError
from mdpp_opt.instance import Instance, format_point
from mdpp_opt.ordering.problem import POLISH_MIN_NODES, Problem
from mdpp_opt.ordering.result import FEASIBLE, OrderResult, Route
from mdpp_opt.ordering.stop import Stop, check_time_limit
from mdpp_opt.plan import FleetPlan, Plan
from mdpp_opt.progress import stage
from mdpp_opt.replan.disk_cache import DiskCache, GeometryCache
from mdpp_opt.replan.events import Events, events_from_mapping
from mdpp_opt.replan.new_instance import Replanned, apply_events, task_label
from mdpp_opt.replan.warm_start import insert_cheapest, reduce_kept, route_value
from mdpp_opt.seed import check_seed

logger = logging.getLogger(__name__)

EXACT_MAX_TASKS = 17
"""Up to this many free tasks a re-plan's ``auto`` solves exactly (as ``auto`` does)."""

BOUND_SHARE = 0.25
"""Part of a re-plan's search time its lower bound may take."""

SINGLE_RUN_SECONDS_PER_NODE = 0.004
"""Below this many seconds per node the polish portfolio would run one polish anyway (two
lanes of :data:`~mdpp_opt.ordering.search.portfolio.RUN_SECONDS_PER_NODE` each): the re-plan
then calls the polish itself and never imports the portfolio's CP-SAT merge (half a second of
start-up)."""


def default_time_limit(tasks: int) -> float:
    """Seconds a re-plan searches by default: ``0.05 + t / 2000`` (0.125 s at 150 tasks,
    0.55 s at 1,000). It starts from the old order, which needs repair, not a search."""
    return 0.05 + tasks / 2000


def default_cache() -> DiskCache:
    """The disk cache under the user cache directory, holding corner and terminal tables."""
    from mdpp_opt.replan.geometry import BareSpace, CornerTables, TerminalTable

    return DiskCache(kinds=(BareSpace, CornerTables, TerminalTable))


def replan(
    instance: Instance,
    plan: Plan | FleetPlan,
    events: Events | Mapping[str, Any],
    *,
    solver: str = "auto",
    time_limit: float | None = None,
    seed: int = 0,
    cache: GeometryCache | None = None,
    stop: Stop | None = None,
) -> tuple[Instance, Plan | FleetPlan]:
    """Plan again from where the robots stand, after tasks were done, added or removed.

    Parameters
    ----------
    instance
        The instance ``plan`` was made for.
    plan
        Its plan (e.g. :func:`mdpp_opt.readers.plan_json.load_plan`).
    events
        What happened (:class:`~mdpp_opt.replan.events.Events`, or the decoded events JSON).
    solver
        ``auto`` (exact up to 17 tasks; else the polish from the old order), or a solver of
        :data:`~mdpp_opt.ordering.registry.SOLVER_NAMES`, started from the old order where it
        takes a start (routing's first route, CP-SAT's hint through it).
    time_limit
        Seconds for the search; default :func:`default_time_limit`.
    seed
        Seed of the randomised searches.
    cache
        Where the map's corner tables and the terminal tables are kept between calls
        (default: :func:`default_cache`, on disk; pass a
        :class:`~mdpp_opt.replan.disk_cache.MemoryCache` in a long-lived process).
    stop
        More stopping criteria (a stop request ends the search with its best so far).

    Returns
    -------
    instance, plan
        The new instance (start at the position, the tasks left with their ids, then the
        added ones; end, map and radius as before) and its plan. Its timings hold
        ``new_terminals``: how many rows of F were computed.

    Raises
    ------
    InstanceError
        For bad events (naming the element) or a position outside free space or cut off.
    SolverError
        For an unknown solver, a bad time limit or seed.
    """
    started = time.perf_counter()
    seed = check_seed(seed)
    time_limit = check_time_limit(time_limit)
    from mdpp_opt.ordering.registry import SOLVER_NAMES

    if solver not in SOLVER_NAMES:
        raise SolverError(f"unknown solver {solver!r} (choose from {', '.join(SOLVER_NAMES)})")
    if not isinstance(events, Events):
        events = events_from_mapping(events)
    applied = apply_events(instance, plan, events)
    new = applied.instance
    from mdpp_opt.solve import DENSE_MAX_TASKS

    if len(new.tasks) > DENSE_MAX_TASKS:
        raise SolverError(
            f"replan takes up to {DENSE_MAX_TASKS:,} tasks (the dense F); {len(new.tasks):,}"
            " are left: use mdpp solve on the new instance"
        )
    limit = time_limit if time_limit is not None else default_time_limit(len(new.tasks))
    warming = _prepare(solver, len(new.tasks), new.fleet, _single_run(limit, len(new.tasks) + 2))
    timings: dict[str, float] = {}
    stage(logger, "re-planning %d tasks (%d added)...", len(new.tasks), len(events.add))
    matrix = _distances(instance, applied, cache if cache is not None else default_cache(), timings)
    from mdpp_opt.ordering.metric import metric_cost

    cost = metric_cost(matrix.distances, new.metric)
    if new.fleet:
        from mdpp_opt.fleet_plan import fleet_problem

        problem = fleet_problem(new, cost)
    else:
        problem = Problem.single(cost, 0, matrix.size - 1)
    warming.join()
    searching = time.perf_counter()
    result = _order(problem, applied, solver, Stop.within(limit) | (stop or Stop()), seed)
    timings["ordering"] = time.perf_counter() - searching
    if new.fleet:
        from mdpp_opt.fleet_plan import fleet_plan

        new_plan: Plan | FleetPlan = fleet_plan(new, solver, result, problem, matrix, timings)
    else:
        from mdpp_opt.plan import build_plan

        new_plan = build_plan(new.name, solver, result, matrix, cost, timings)
    timings["total"] = time.perf_counter() - started
    from dataclasses import replace

    return new, replace(new_plan, timings=timings)


def _single_run(seconds: float, k: int) -> bool:
    """Whether a polish of ``seconds`` on ``k`` nodes is one run (no merge of several)."""
    return seconds < SINGLE_RUN_SECONDS_PER_NODE * k


def _prepare(solver: str, tasks: int, fleet: bool, single: bool) -> threading.Thread:
    """Import the search and load the compiled polish in the background, while F is built.

    ``auto`` above :data:`EXACT_MAX_TASKS` tasks polishes the old order and needs neither
    OR-Tools routing nor its first-route model: only the polish and the bound are loaded (and
    the portfolio, unless the polish is a ``single`` run).
    """

    def work() -> None:
        from mdpp_opt.ordering.search import polish_kernel

        if solver == "auto" and not fleet and tasks + 2 >= POLISH_MIN_NODES:
            import mdpp_opt.ordering.bounds.lower_bound
            import mdpp_opt.ordering.search.polish

            if not single:
                import mdpp_opt.ordering.search.portfolio  # noqa: F401
        else:
            from mdpp_opt.ordering.registry import prepared_solver

            prepared_solver(solver, tasks + 2, fleet=fleet)
            if tasks + 2 < POLISH_MIN_NODES:
                return
        polish_kernel.warm_up()
        polish_kernel.ready()

    thread = threading.Thread(target=work, name="mdpp-replan-prepare", daemon=True)
    thread.start()
    return thread


def terminal_labels(instance: Instance) -> tuple[str, ...]:
    """Row names of F, tasks by id: ``start``, ``task 'shelf-3'``, ..., ``end``."""
    first, t = instance.first_task(), len(instance.tasks)
    labels = []
    for i in range(len(instance.terminals)):
        if first <= i < first + t:
            labels.append(task_label(instance.tasks[i - first], i - first))
        else:
            labels.append(instance.terminal_label(i))
    return tuple(labels)


def _distances(
    old: Instance, applied: Replanned, cache: GeometryCache, timings: dict[str, float]
) -> Any:
    """F of the new instance (cached corner tables where the map allows), reachability
    checked; a bad position is named as the events' position."""
    from mdpp_opt.geometry.distances import check_reachable, distance_matrix
    from mdpp_opt.replan.geometry import cacheable, cached_distances

    new = applied.instance
    labels = terminal_labels(new)
    matrix = None
    try:
        if cacheable(new):
            matrix = cached_distances(old, new, cache, labels, timings)
        if matrix is None:
            matrix = distance_matrix(new, timings=timings)  # names what lies outside
            timings["new_terminals"] = float(matrix.size)
        starts, _ = new.route_nodes()
        for r in starts:
            _check_cut_off(new, matrix.distances, r, labels)
        check_reachable(new, matrix.distances[0], labels)
    except InstanceError as exc:
        raise _as_event(exc, applied) from None
    return matrix


def _check_cut_off(
    instance: Instance, distances: np.ndarray, start: int, labels: tuple[str, ...]
) -> None:
    """A start that reaches neither any task nor its end is cut off: say so of the position."""
    starts, ends = instance.route_nodes()
    end = ends[starts.index(start)]
    first, t = instance.first_task(), len(instance.tasks)
    targets = [end, *range(first, first + t)]
    targets = [j for j in targets if j != start]
    if targets and not np.isfinite(distances[start, targets]).any():
        raise InstanceError(
            f"{labels[start]} at {format_point(instance.terminals[start])} is cut off:"
            " obstacles wall it in",
            labels[start],
        )


def _as_event(exc: InstanceError, applied: Replanned) -> InstanceError:
    """An error about a route's start is one about the events' position; one about an added
    task, about the events' ``add`` entry."""
    message, element = str(exc), exc.element or ""
    if element == "start" or element.endswith(" start"):
        who = "position" if element == "start" else f"{element[: -len(' start')]} position"
        return InstanceError(message.replace(element, f"events: {who}", 1), "position")
    tasks = applied.instance.tasks
    for i, old in enumerate(applied.old_index):
        if old is None and element in (task_label(tasks[i], i), f"task {i}"):
            j = i - applied.old_index.index(None)
            return InstanceError(message.replace(element, f"events: add {j}", 1), f"add {j}")
    return exc


def _order(problem: Problem, applied: Replanned, solver: str, stop: Stop, seed: int) -> OrderResult:
    """The search from the warm start, on the problem without the kept tasks; the full routes."""
    warm = _warm_routes(problem, applied)
    kept = [list(route[1 : 1 + keep]) for route, keep in zip(warm, applied.keeps, strict=True)]
    reduced = reduce_kept(problem, kept)
    search = reduced.problem if reduced is not None else problem
    start = [reduced.reduced_route(route, r) for r, route in enumerate(warm)] if reduced else warm
    if problem.route_count > 1:
        result = _fleet_search(search, solver, stop, seed)
    else:
        result = _single_search(search, tuple(start[0]), solver, stop, seed)
    floor = route_value(search, start)
    if floor.better_than(result):  # never worse than the old order repaired
        from dataclasses import replace

        result = replace(floor, lower_bound=result.lower_bound, solver=result.solver)
    return reduced.full_result(result) if reduced is not None else result


def _warm_routes(problem: Problem, applied: Replanned) -> list[Route]:
    """The old orders on the new nodes, added tasks inserted where they cost least."""
    first = applied.instance.first_task()
    routes = [
        [s, *(first + i for i in order), e]
        for s, e, order in zip(problem.starts, problem.ends, applied.orders, strict=True)
    ]
    added = [first + i for i, old in enumerate(applied.old_index) if old is None]
    insert_cheapest(problem.cost, routes, added, applied.keeps)
    return [tuple(route) for route in routes]


def _single_search(
    problem: Problem, start: Route, solver: str, stop: Stop, seed: int
) -> OrderResult:
    from dataclasses import replace

    from mdpp_opt.ordering.registry import get_solver

    tasks = len(problem.tasks)
    if solver in ("enumerate", "held-karp") or (solver == "auto" and tasks <= EXACT_MAX_TASKS):
        return get_solver(solver)(problem, stop, seed=seed)
    if solver == "auto" and problem.polishable:
        return replace(_warm_polish(problem, start, stop, seed), solver="warm-polish")
    return get_solver(solver)(problem, stop, seed=seed, initial=start)


def _warm_polish(problem: Problem, start: Route, stop: Stop, seed: int) -> OrderResult:
    """The polish portfolio from ``start``, then the Held-Karp bound in what is left."""
    from mdpp_opt.ordering.bounds.lower_bound import lower_bound

    bound_at = stop.deadline - BOUND_SHARE * stop.remaining() if stop.timed else None
    search = stop.until(bound_at) if bound_at is not None else stop
    if search.timed and _single_run(search.remaining(), problem.size):
        from mdpp_opt.ordering.search import polish_kernel
        from mdpp_opt.ordering.search.polish import polish

        ready = polish_kernel.ready(search.remaining())
        route = polish(problem, start, search, seed=seed) if ready else start
    else:
        from mdpp_opt.ordering.search.portfolio import polish_portfolio

        route = polish_portfolio(problem, start, search, seed=seed)
    length = problem.length(route)
    bound = None
    if not stop.requested:
        bound = min(length, lower_bound(problem, stop, upper=length))
    return OrderResult.single(route, length, FEASIBLE, bound)


def _fleet_search(problem: Problem, solver: str, stop: Stop, seed: int) -> OrderResult:
    from mdpp_opt.ordering.registry import get_solver

    # The fleet solvers take no start (their modules are others' to change): they search
    # afresh; the old routes repaired are the floor (_order).
    return get_solver(solver, fleet=True)(problem, stop, seed=seed)
