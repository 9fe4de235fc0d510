"""Exact CP-SAT model of the ordering: a circuit through every node, proven optimal or bounded."""

from __future__ import annotations

import math
import time

import numpy as np
from ortools.sat.python import cp_model

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.base import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    check_problem,
    route_from_successors,
    scaled_integer_costs,
    sequence_length,
    trivial_result,
)
from mdpp_opt.ordering.worker import run_cancellable

COST_RESOLUTION = 100_000_000
"""A non-integer matrix is scaled so that its longest arc is this many integer units."""

DEFAULT_TIME_LIMIT = 60.0
"""Seconds when the caller gives no limit."""

NUM_WORKERS = 8
"""CP-SAT portfolio size (see ``models/cp_sat.md`` for the measurement on 2 cores)."""

MAX_NODES = 500
"""Above this many nodes cp-sat refuses: the model holds one literal per arc (``k^2``), about
2 kB each while it is built in Python, so 500 nodes already take ~0.5 GB and ten seconds."""


def integer_costs(matrix: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`~mdpp_opt.ordering.base.scaled_integer_costs` with the longest arc at
    :data:`COST_RESOLUTION` units.

    The rounding moves a route of ``k`` arcs by at most ``k / (2 scale)``; with
    ``scale = COST_RESOLUTION / max`` that is below ``k * 5e-9`` of the longest arc, far under
    the ``1e-6`` relative agreement the exact solvers are held to.
    """
    return scaled_integer_costs(matrix, COST_RESOLUTION)


class _Recorder(cp_model.CpSolverSolutionCallback):
    """Offers every improving CP-SAT solution to the incumbent; stops on its request."""

    def __init__(self, arcs: list[tuple[int, int, cp_model.IntVar]], decode, incumbent):
        super().__init__()
        self._arcs = arcs
        self._decode = decode
        self._incumbent = incumbent

    def on_solution_callback(self) -> None:
        if self._incumbent.stop_requested:
            self.stop_search()
            return
        chosen = [(i, j) for i, j, lit in self._arcs if self.boolean_value(lit)]
        self._incumbent.offer(self._decode(chosen, FEASIBLE))


def cp_sat(
    cost: np.ndarray,
    start: int,
    end: int,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    hint: tuple[int, ...] | None = None,
    hint_time: float | None = None,
    bound_time: float | None = None,
    num_workers: int = NUM_WORKERS,
) -> OrderResult:
    """Shortest order of the tasks by an exact CP-SAT model.

    Parameters
    ----------
    cost
        ``(k, k)`` distance matrix F (need not be symmetric).
    start, end
        Fixed first and last nodes; equal for a closed tour.
    time_limit
        Wall-clock seconds for everything (hint, bound and search); ``None`` gives
        :data:`DEFAULT_TIME_LIMIT`.
    seed
        CP-SAT's ``random_seed``. With several workers the search is not repeatable even for a
        fixed seed unless it is bounded by something other than wall time.
    incumbent
        Receives every improving solution; a stop request stops the search (within about
        ``0.1`` s) and the best solution so far is returned as ``"feasible"``.
    hint
        A known route (``start .. end``) given to CP-SAT as a hint; if omitted, the routing
        heuristic is run for ``hint_time`` seconds to make one.
    hint_time, bound_time
        Seconds for the routing hint and for the Held-Karp bound (defaults sized by ``k``).
    num_workers
        CP-SAT worker threads.

    Returns
    -------
    OrderResult
        ``"optimal"`` when CP-SAT proves it; otherwise the best route found with
        ``lower_bound`` (the larger of CP-SAT's bound and the Held-Karp bound).

    Notes
    -----
    One literal ``x_ij`` per arc, ``AddCircuit`` over all of them, the closing arc
    ``end -> start`` forced (an open path is a circuit through it), objective
    ``sum c_ij x_ij`` in integer units, and ``objective >= HK`` from the 1-tree bound.
    See ``models/cp_sat.md``.
    """
    from mdpp_opt.ordering.lower_bound import lower_bound, routing_bound_time
    from mdpp_opt.ordering.routing import routing

    matrix = check_problem(cost, start, end)
    trivial = trivial_result(matrix, start, end)
    if trivial is not None:
        if incumbent is not None:
            incumbent.offer(trivial)
        return trivial
    k = matrix.shape[0]
    if k > MAX_NODES:
        raise SolverError(
            f"cp-sat builds one variable per arc and refuses more than {MAX_NODES - 2} tasks "
            f"(got {k - 2}: {k * (k - 1):,} arcs); use routing"
        )
    limit = DEFAULT_TIME_LIMIT if time_limit is None else float(time_limit)
    if limit <= 0:
        raise SolverError(f"time limit must be positive, got {limit:g}")
    began = time.monotonic()
    deadline = began + limit
    integers, scale = integer_costs(matrix)
    # Rounding each arc to integer units moves a route by at most k/2 units (none when the
    # matrix is integral): every bound carried between the two scales allows for it.
    rounding_units = 0.0 if scale == 1.0 else k / 2
    rounding = rounding_units / scale

    if hint is None:
        hint_seconds = min(0.1 * limit, 0.2 + k / 100) if hint_time is None else hint_time
        # With the incumbent, a stop request (Ctrl-C) also cuts the hint search short.
        hint = routing(
            matrix, start, end, time_limit=hint_seconds, bound=False, incumbent=incumbent
        ).sequence
    upper = sequence_length(matrix, hint)
    bound_seconds = min(0.15 * limit, routing_bound_time(k)) if bound_time is None else bound_time
    held_karp_bound = lower_bound(
        matrix,
        start,
        end,
        time_limit=bound_seconds,
        upper=upper,
        should_stop=(lambda: incumbent.stop_requested) if incumbent is not None else None,
    )

    def give_up() -> bool:
        # Building the model takes seconds for hundreds of nodes: it must fit in the limit
        # and yield to a stop request (Ctrl-C) like the search does.
        return time.monotonic() > deadline or (incumbent is not None and incumbent.stop_requested)

    def hint_result() -> OrderResult:
        result = OrderResult(tuple(hint), upper, FEASIBLE, lower_bound=held_karp_bound)
        if incumbent is not None:
            incumbent.offer(result)
        return result

    if give_up():
        return hint_result()
    model = cp_model.CpModel()
    arcs: list[tuple[int, int, cp_model.IntVar]] = []
    literal: dict[tuple[int, int], cp_model.IntVar] = {}
    for i in range(k):
        if give_up():
            return hint_result()
        for j in range(k):
            if i == j:
                continue
            if start != end and (i == end or j == start):
                continue  # only the closing arc leaves end or enters start
            lit = model.new_bool_var(f"x_{i}_{j}")
            literal[i, j] = lit
            arcs.append((i, j, lit))
    circuit = [(i, j, lit) for i, j, lit in arcs]
    if start != end:
        circuit.append((end, start, model.new_constant(1)))
    model.add_circuit(circuit)
    if give_up():
        return hint_result()
    # A 2-cycle i -> j -> i is a subtour for k > 2; stating it helps the LP relaxation.
    if k > 2:
        for (i, j), lit in literal.items():
            if i < j and (j, i) in literal:
                model.add_bool_or([lit.Not(), literal[j, i].Not()])
    if give_up():
        return hint_result()
    objective = sum(int(integers[i, j]) * lit for i, j, lit in arcs)
    if math.isfinite(scale):  # not when every arc is below about 1e-300 (scale overflows)
        floor_units = math.ceil(held_karp_bound * scale - rounding_units - 1e-6)
        model.add(objective >= max(0, floor_units))
    model.minimize(objective)
    if give_up():
        return hint_result()
    position = {node: n for n, node in enumerate(hint)}
    for i, j, lit in arcs:
        model.add_hint(lit, position.get(j, -1) == position[i] + 1 and j != hint[0])

    solver = cp_model.CpSolver()
    remaining = max(0.05, limit - (time.monotonic() - began))
    solver.parameters.max_time_in_seconds = remaining
    solver.parameters.num_workers = num_workers
    solver.parameters.random_seed = int(seed)
    # CP-SAT's own SIGINT handler aborts the process (std::bad_function_call) when the search
    # runs in a worker thread, and elsewhere swallows Ctrl-C; Python's handler and
    # _solve_interruptibly stop the search instead.
    solver.parameters.catch_sigint_signal = False

    def decode(chosen: list[tuple[int, int]], status: str) -> OrderResult:
        sequence = route_from_successors(dict(chosen), start, end, k)
        return OrderResult(sequence, sequence_length(matrix, sequence), status)

    recorder = _Recorder(arcs, decode, incumbent) if incumbent is not None else None
    status = _solve_interruptibly(solver, model, recorder, incumbent)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        # No solution in time (or stopped before the first): the hint is still a route.
        result = OrderResult(tuple(hint), upper, FEASIBLE, lower_bound=held_karp_bound)
    else:
        chosen = [(i, j) for i, j, lit in arcs if solver.boolean_value(lit)]
        found = decode(chosen, FEASIBLE)
        cp_bound = solver.best_objective_bound / scale - rounding
        bound = min(found.length, max(held_karp_bound, cp_bound))
        if status == cp_model.OPTIMAL:
            found = OrderResult(found.sequence, found.length, OPTIMAL, lower_bound=bound)
        else:
            found = OrderResult(found.sequence, found.length, FEASIBLE, lower_bound=bound)
        if upper < found.length:  # CP-SAT stopped before even matching its hint
            found = OrderResult(tuple(hint), upper, FEASIBLE, lower_bound=bound)
        result = found
    if incumbent is not None:
        incumbent.offer(result)
    return result


def _solve_interruptibly(
    solver: cp_model.CpSolver,
    model: cp_model.CpModel,
    recorder: _Recorder | None,
    incumbent: Incumbent | None,
) -> int:
    """Solve in a worker thread so this one can watch the stop request (and take Ctrl-C).

    Without an incumbent too: a KeyboardInterrupt raised here while waiting stops the search
    and waits for the worker before it propagates, so no search outlives the caller.
    """
    return run_cancellable(
        lambda: solver.solve(model, recorder),
        solver.stop_search,
        lambda: incumbent is not None and incumbent.stop_requested,
        "mdpp-cp-sat",
    )
