"""Tour merging: the shortest route that uses only arcs of a few given routes, by CP-SAT.

Independent local-search runs end in different local optima that share most of their arcs and
differ in a few places, each run right in some of them. The union of their arcs is a sparse
graph (about ``1.2 k`` arcs for ``k`` nodes) in which the best route, found exactly by a
circuit model, takes the better choice in every place at once (Cook and Seymour's tour merging).
See ``models/routing.md`` ("Merging polished routes").
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence

import numpy as np
from ortools.sat.python import cp_model

from mdpp_opt.ordering.base import route_from_successors, scaled_integer_costs, sequence_length
from mdpp_opt.ordering.cp_sat import COST_RESOLUTION
from mdpp_opt.ordering.worker import run_cancellable


def merge_routes(
    matrix: np.ndarray,
    routes: Sequence[Sequence[int]],
    *,
    time_limit: float,
    seed: int = 0,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[int, ...]:
    """The shortest route over the union of the arcs of ``routes`` (both directions).

    Parameters
    ----------
    matrix
        Symmetric ``(k, k)`` costs.
    routes
        Routes with the same ends (``start .. end``; a closed tour starts and ends at ``start``),
        each visiting every node once.
    time_limit
        Seconds for building the model and CP-SAT together (building takes about 0.3 s at
        5,000 nodes); the union graph is small, so CP-SAT usually proves its optimum within a
        small fraction of a second (0.02-0.1 s at 150-200 nodes).
    seed
        CP-SAT's ``random_seed``; one worker, so a search that ends before the limit repeats.
    should_stop
        Polled while CP-SAT runs; ``True`` stops it with the best route so far.

    Returns
    -------
    tuple of int
        The merged route, never longer than the best of ``routes`` (which it returns when
        CP-SAT finds nothing better in time).
    """
    began = time.monotonic()
    routes = [tuple(int(v) for v in route) for route in routes]
    lengths = [sequence_length(matrix, route) for route in routes]
    best_length = min(lengths)
    best = routes[lengths.index(best_length)]
    start, end = best[0], best[-1]
    if len(routes) < 2 or len(best) < 5:
        return best
    pairs = {
        (min(a, b), max(a, b)) for route in routes for a, b in itertools.pairwise(route) if a != b
    }
    model = cp_model.CpModel()
    arcs: list[tuple[int, int, cp_model.IntVar]] = []
    for a, b in sorted(pairs):
        for i, j in ((a, b), (b, a)):
            if start != end and (i == end or j == start):
                continue  # only the closing arc leaves end or enters start
            arcs.append((i, j, model.new_bool_var(f"x_{i}_{j}")))
    circuit = list(arcs)
    if start != end:
        circuit.append((end, start, model.new_constant(1)))
    model.add_circuit(circuit)
    # Integer costs of the union's arcs only (not of the whole matrix): the longest of them
    # sets the scale, which is all the model compares.
    rows, cols = (np.fromiter((arc[n] for arc in arcs), dtype=np.intp) for n in (0, 1))
    costs, _ = scaled_integer_costs(matrix[rows, cols], COST_RESOLUTION)
    model.minimize(sum(int(c) * lit for c, (_, _, lit) in zip(costs, arcs, strict=True)))
    position = {node: n for n, node in enumerate(best)}
    for i, j, lit in arcs:
        model.add_hint(lit, position[j] == position[i] + 1 and j != best[0])

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.01, time_limit - (time.monotonic() - began))
    solver.parameters.num_workers = 1
    solver.parameters.random_seed = int(seed)
    solver.parameters.catch_sigint_signal = False  # see cp_sat.py: Python handles Ctrl-C
    status = run_cancellable(
        lambda: solver.solve(model),
        solver.stop_search,
        should_stop or (lambda: False),
        "mdpp-merge",
    )
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return best
    successor = {i: j for i, j, lit in arcs if solver.boolean_value(lit)}
    merged = route_from_successors(successor, start, end, len(matrix))
    return merged if sequence_length(matrix, merged) < best_length else best
