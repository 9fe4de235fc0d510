"""Tour merging: the shortest route that uses only arcs of a few given routes, by CP-SAT.

Independent local-search runs end in different local optima that share most of their arcs and
differ in a few places, each run right in some of them. The union of their arcs is a sparse
graph (about ``1.2 k`` arcs for ``k`` nodes) in which the best route, found exactly by the
circuit model (:mod:`mdpp_opt.ordering.exact.circuit`), takes the better choice in every place at
once (Cook and Seymour's tour merging). See ``models/routing.md`` ("Merging polished routes").
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from ortools.sat.python import cp_model

from mdpp_opt.ordering.exact.circuit import arcs_allowed, circuit_model, solve_circuit
from mdpp_opt.ordering.objective import below
from mdpp_opt.ordering.problem import CP_SAT_RESOLUTION, Problem, scaled_integer_costs
from mdpp_opt.ordering.result import Route
from mdpp_opt.ordering.stop import Stop


def merge_routes(
    problem: Problem, routes: Sequence[Sequence[int]], stop: Stop, *, seed: int = 0
) -> Route:
    """The shortest route over the union of the arcs of ``routes`` (both directions).

    Parameters
    ----------
    problem
        One route, symmetric costs.
    routes
        Routes of the problem, each visiting every node once.
    stop
        Deadline for building the model and CP-SAT together (building takes about 0.3 s at
        5,000 nodes; the union graph is small, so CP-SAT usually proves its optimum within a
        small fraction of a second, 0.02-0.1 s at 150-200 nodes) and stop requests.
    seed
        CP-SAT's ``random_seed``; one worker, so a search that ends before the limit repeats.

    Returns
    -------
    tuple of int
        The merged route, never longer than the best of ``routes`` (which it returns when
        CP-SAT finds nothing better in time).
    """
    routes = [tuple(int(v) for v in route) for route in routes]
    lengths = [problem.length(route) for route in routes]
    best_length = min(lengths)
    best = routes[lengths.index(best_length)]
    start, end = problem.start, problem.end
    if len(routes) < 2 or len(best) < 5:
        return best
    edges = {
        (min(a, b), max(a, b)) for route in routes for a, b in itertools.pairwise(route) if a != b
    }
    pairs = arcs_allowed((arc for a, b in sorted(edges) for arc in ((a, b), (b, a))), start, end)
    rows, cols = (np.fromiter((arc[n] for arc in pairs), dtype=np.intp) for n in (0, 1))
    # Integer costs of the union's arcs only (not of the whole matrix): the longest of them
    # sets the scale, which is all the model compares.
    costs, _ = scaled_integer_costs(problem.cost[rows, cols], CP_SAT_RESOLUTION)
    circuit = circuit_model(pairs, costs, start, end, problem.size, hint=best, give_up=stop.expired)
    if circuit is None:
        return best
    status, solver = solve_circuit(circuit, stop, seed=seed, workers=1, name="mdpp-merge")
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return best
    merged = circuit.route(solver.boolean_value)
    return merged if below(problem.length(merged), best_length) else best
