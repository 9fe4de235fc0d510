"""The circuit model both CP-SAT searches build: the exact ordering model and the tour merge.

One literal ``x_ij`` per arc the caller allows, ``AddCircuit`` over them, and for an open path
the closing arc ``end -> start`` fixed to 1 (an open path from ``start`` to ``end`` is a circuit
through that arc, so no other arc may leave ``end`` or enter ``start``); the objective is
``sum c_ij x_ij`` in integer units. A known route becomes the hint: ``x_ij = 1`` exactly on its
arcs. See ``models/cp_sat.md``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from ortools.sat.python import cp_model

from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.search.worker import run_cancellable
from mdpp_opt.ordering.stop import Stop


@dataclass(frozen=True, eq=False)
class Circuit:
    """A built circuit model.

    Attributes
    ----------
    model
        The CP-SAT model, objective set.
    arcs
        ``(i, j, x_ij)`` for every allowed arc.
    objective
        ``sum c_ij x_ij`` in integer units (the caller may bound it).
    start, end, size
        The route's ends and the number of nodes.
    """

    model: cp_model.CpModel
    arcs: list[tuple[int, int, cp_model.IntVar]]
    objective: cp_model.LinearExpr
    start: int
    end: int
    size: int

    def route(self, value: Callable[[cp_model.IntVar], bool]) -> Route:
        """The route a solution gives; ``value(x_ij)`` reads a literal."""
        successor = {i: j for i, j, lit in self.arcs if value(lit)}
        return route_from_successors(successor, self.start, self.end, self.size)


def arcs_allowed(pairs: Iterable[tuple[int, int]], start: int, end: int) -> list[tuple[int, int]]:
    """The arcs of ``pairs`` a route from ``start`` to ``end`` may use: no loops, and for an
    open path none that leaves ``end`` or enters ``start`` (only the fixed closing arc does)."""
    return [(i, j) for i, j in pairs if i != j and (start == end or (i != end and j != start))]


def circuit_model(
    pairs: list[tuple[int, int]],
    costs: np.ndarray,
    start: int,
    end: int,
    size: int,
    *,
    hint: Route | None = None,
    give_up: Callable[[], bool] | None = None,
) -> Circuit | None:
    """The circuit model over the arcs ``pairs`` (from :func:`arcs_allowed`).

    Parameters
    ----------
    pairs
        Allowed arcs ``(i, j)``.
    costs
        Integer cost of each arc of ``pairs``, in the same order.
    start, end
        The route's ends (equal for a closed tour).
    size
        Nodes of the problem; the circuit visits every one.
    hint
        A route ``start .. end`` over the allowed arcs, given to CP-SAT as a hint.
    give_up
        Polled while the model is built (it takes seconds for hundreds of nodes); ``True``
        abandons the build and returns ``None``.
    """
    model = cp_model.CpModel()
    arcs: list[tuple[int, int, cp_model.IntVar]] = []
    block = max(1, size)
    for n, (i, j) in enumerate(pairs):
        if n % block == 0 and give_up is not None and give_up():
            return None
        arcs.append((i, j, model.new_bool_var(f"x_{i}_{j}")))
    circuit = list(arcs)
    if start != end:
        circuit.append((end, start, model.new_constant(1)))
    model.add_circuit(circuit)
    if give_up is not None and give_up():
        return None
    if size > 2:
        # A 2-cycle i -> j -> i is a subtour when there are more than two nodes; stating it
        # helps the LP relaxation.
        literal = {(i, j): lit for i, j, lit in arcs}
        for (i, j), lit in literal.items():
            if i < j and (j, i) in literal:
                model.add_bool_or([lit.Not(), literal[j, i].Not()])
    objective = cp_model.LinearExpr.weighted_sum(
        [lit for _, _, lit in arcs], [int(c) for c in costs]
    )
    model.minimize(objective)
    if hint is not None:
        # The hint's arcs by consecutive pairs, not by positions: a closed tour visits its start
        # twice, so a position table would keep only the last visit and lose the first arc.
        used = set(itertools.pairwise(hint))
        for i, j, lit in arcs:
            model.add_hint(lit, (i, j) in used)
    if give_up is not None and give_up():
        return None
    return Circuit(model, arcs, objective, start, end, size)


def solve_circuit(
    circuit: Circuit,
    stop: Stop,
    *,
    seed: int,
    workers: int,
    callback: cp_model.CpSolverSolutionCallback | None = None,
    name: str = "mdpp-cp-sat",
) -> tuple[int, cp_model.CpSolver]:
    """Run CP-SAT on ``circuit`` until ``stop`` (its deadline, or a stop request).

    The search runs in a worker thread (:func:`~mdpp_opt.ordering.search.worker.run_cancellable`) so
    that this thread stays free for Python's Ctrl-C handler and watches the stop requests.

    Returns
    -------
    status, solver
        CP-SAT's status and the solver, to read the solution and bound from.
    """
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.01, min(stop.remaining(), 1e9))
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = int(seed)
    # CP-SAT's own SIGINT handler aborts the process (std::bad_function_call) when the search
    # runs in a worker thread, and elsewhere swallows Ctrl-C; Python's handler and the stop
    # request end the search instead.
    solver.parameters.catch_sigint_signal = False
    status = run_cancellable(
        lambda: solver.solve(circuit.model, callback),
        solver.stop_search,
        lambda: stop.requested,
        name,
    )
    return status, solver


def route_from_successors(successor: dict[int, int], start: int, end: int, k: int) -> Route:
    """The route ``start .. end`` through ``k`` nodes that a circuit's ``successor`` map gives
    (the closing arc ``end -> start`` not followed; a closed tour returns to ``start``)."""
    sequence = [start]
    for _ in range(k - (1 if start == end else 2)):
        sequence.append(successor[sequence[-1]])
    sequence.append(end)
    return tuple(sequence)


def add_precedence(
    circuit: Circuit, pairs: Iterable[tuple[int, int]], hint: Route | None = None
) -> None:
    """Order variables for precedence pairs: ``a`` before ``b`` on the circuit's route.

    ``rank[start] = 0`` and every arc ``i -> j`` taken sets ``rank[j] = rank[i] + 1`` (arcs
    into the start excepted: a closed tour's last arc), so ``rank`` is each node's position;
    each pair adds ``rank[a] < rank[b]``. ``hint`` (the route) hints the ranks too. See
    ``models/ordering_rules.md``.
    """
    pairs = list(pairs)
    if not pairs:
        return
    model, k = circuit.model, circuit.size
    rank = [model.new_int_var(0, k - 1, f"rank_{v}") for v in range(k)]
    model.add(rank[circuit.start] == 0)
    for i, j, lit in circuit.arcs:
        if j != circuit.start:
            model.add(rank[j] == rank[i] + 1).only_enforce_if(lit)
    for a, b in pairs:
        model.add(rank[a] < rank[b])
    if hint is not None:
        stops = hint[:-1] if circuit.start == circuit.end else hint
        for position, v in enumerate(stops):
            model.add_hint(rank[v], position)
