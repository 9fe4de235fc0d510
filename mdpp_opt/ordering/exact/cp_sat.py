"""Exact CP-SAT model of the ordering: a circuit through every node, proven optimal or bounded."""

from __future__ import annotations

import math
import time

from ortools.sat.python import cp_model

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.bounds.lower_bound import bound_time, lower_bound
from mdpp_opt.ordering.exact.circuit import (
    Circuit,
    add_precedence,
    arcs_allowed,
    circuit_model,
    solve_circuit,
)
from mdpp_opt.ordering.objective import proves
from mdpp_opt.ordering.problem import CP_SAT_RESOLUTION, Problem
from mdpp_opt.ordering.result import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    Route,
    offered,
    trivial_result,
)
from mdpp_opt.ordering.stop import Stop

DEFAULT_TIME_LIMIT = 60.0
"""Seconds when the caller gives no limit."""

NUM_WORKERS = 8
"""CP-SAT portfolio size (see ``models/cp_sat.md`` for the measurement on 2 cores)."""

MAX_NODES = 500
"""Above this many nodes cp-sat refuses: the model holds one literal per arc (``k^2``), about
2 kB each while it is built in Python, so 500 nodes already take ~0.5 GB and ten seconds."""

BOUND_SHARE = 0.15
"""Most of the time limit the Held-Karp bound may take before the model is built."""


class _Recorder(cp_model.CpSolverSolutionCallback):
    """Offers every improving CP-SAT solution to the incumbent; stops on a stop request."""

    def __init__(self, circuit: Circuit, problem: Problem, incumbent: Incumbent, stop: Stop):
        super().__init__()
        self._circuit = circuit
        self._problem = problem
        self._incumbent = incumbent
        self._stop = stop

    def on_solution_callback(self) -> None:
        if self._stop.requested:
            self.stop_search()
            return
        route = self._circuit.route(self.boolean_value)
        self._incumbent.offer(OrderResult.single(route, self._problem.length(route)))


def refuse_too_large(problem: Problem) -> None:
    """Refuse, before any work, a problem of more than :data:`MAX_NODES` nodes.

    Raises
    ------
    SolverError
        If the model would have more than :data:`MAX_NODES` nodes.
    """
    k = problem.size
    if k > MAX_NODES:
        raise SolverError(
            f"cp-sat builds one variable per arc and refuses more than {MAX_NODES - 2} tasks "
            f"(got {k - 2}: {k * (k - 1):,} arcs); use routing"
        )


def cp_sat(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    hint: Route | None = None,
    num_workers: int = NUM_WORKERS,
) -> OrderResult:
    """Shortest order of the tasks by an exact CP-SAT model.

    Parameters
    ----------
    problem
        One route (the costs need not be symmetric).
    stop
        Deadline (default :data:`DEFAULT_TIME_LIMIT` seconds, for the bound, the build and the
        search together) and stop requests; a request ends the search within about ``0.1`` s
        with the best route so far as ``"feasible"``.
    seed
        CP-SAT's ``random_seed``. With several workers the search is not repeatable even for a
        fixed seed unless it is bounded by something other than wall time.
    incumbent
        Receives every improving solution.
    hint
        A known route (``start .. end``) given to CP-SAT as a hint and returned if CP-SAT finds
        nothing better; the nearest-neighbour route when omitted (the ``cp-sat`` of the
        registry hints with a short routing run, :func:`~mdpp_opt.ordering.auto.hinted_cp_sat`).
    num_workers
        CP-SAT worker threads.

    Returns
    -------
    OrderResult
        ``"optimal"`` when CP-SAT proves it; otherwise the best route found with
        ``lower_bound`` (the larger of CP-SAT's bound and the Held-Karp bound).

    Notes
    -----
    The circuit model of :mod:`mdpp_opt.ordering.exact.circuit` over every arc, with
    ``objective >= HK`` from the 1-tree bound. See ``models/cp_sat.md``. Precedence pairs
    add order variables (:func:`~mdpp_opt.ordering.exact.circuit.add_precedence`); the 1-tree bound
    of the problem without them still bounds it (``models/ordering_rules.md``).
    """
    stop = (stop or Stop()).or_within(DEFAULT_TIME_LIMIT)
    trivial = trivial_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    k, start, end = problem.size, problem.start, problem.end
    refuse_too_large(problem)
    hint = problem.nearest_neighbour() if hint is None else tuple(hint)
    upper = problem.length(hint)
    integers, scale = problem.integer_costs(CP_SAT_RESOLUTION)
    # Rounding each arc to integer units moves a route by at most k/2 units (none when the
    # matrix is integral): every bound carried between the two scales allows for it.
    rounding_units = 0.0 if scale == 1.0 else k / 2
    rounding = rounding_units / scale
    bound_stop = stop.until(time.monotonic() + min(BOUND_SHARE * stop.remaining(), bound_time(k)))
    held_karp_bound = lower_bound(problem, bound_stop, upper=upper)
    fallback = OrderResult.single(hint, upper, FEASIBLE, lower_bound=held_karp_bound)

    pairs = arcs_allowed(((i, j) for i in range(k) for j in range(k)), start, end)
    rows, cols = zip(*pairs, strict=True)
    circuit = circuit_model(
        pairs, integers[list(rows), list(cols)], start, end, k, hint=hint, give_up=stop.expired
    )
    if circuit is None:  # out of time, or stopped, while building
        return offered(fallback, incumbent)
    add_precedence(circuit, problem.precedence, hint)
    if math.isfinite(scale):  # not when every arc is below about 1e-300 (scale overflows)
        floor_units = math.ceil(held_karp_bound * scale - rounding_units - 1e-6)
        circuit.model.add(circuit.objective >= max(0, floor_units))
    recorder = _Recorder(circuit, problem, incumbent, stop) if incumbent is not None else None
    status, solver = solve_circuit(circuit, stop, seed=seed, workers=num_workers, callback=recorder)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        # No solution in time (or stopped before the first): the hint is still a route.
        return offered(fallback, incumbent)
    route = circuit.route(solver.boolean_value)
    length = problem.length(route)
    cp_bound = solver.best_objective_bound / scale - rounding
    bound = min(length, max(held_karp_bound, cp_bound))
    if upper < length:  # CP-SAT stopped before even matching its hint
        return offered(OrderResult.single(hint, upper, FEASIBLE, bound), incumbent)
    # "optimal" by the one objective rule: the bound, through the rounding, meets the length.
    proven = OPTIMAL if proves(length, max(held_karp_bound, cp_bound)) else FEASIBLE
    return offered(OrderResult.single(route, length, proven, bound), incumbent)
