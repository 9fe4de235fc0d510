"""``auto`` for fleets: the fleet solver measured best for the size (``models/fleet.md``).

It composes the other fleet solvers, so it lives above them (no solver module imports
another). One robot without a length limit is the single-robot problem: it goes to the
single-robot ``auto``, whose crossovers are measured for exactly that.
"""

from __future__ import annotations

from dataclasses import replace

from mdpp_opt.ordering.fleet.objective import InfeasibleLimits, fleet_result
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult
from mdpp_opt.ordering.stop import Stop

ENUMERATE_MAX_CANDIDATES = 7_000
"""Up to this many candidate solutions (orders times cuts, ``t! C(t+m-1, m-1)``) enumeration
is the fastest exact fleet solver; above it the subset programme is. Measured (medians of 5,
``models/fleet.md``): 4 robots, 5 tasks (6,720 candidates) 0.6 ms against 1.5 ms; 2 robots,
6 tasks (5,040) 2.5 ms against 1.5 ms; 3 robots, 7 tasks (181,440) 45 ms against 6 ms."""

SUBSET_MAX_WORK = 3 * 3**18
"""Up to ``m 3^t`` this large the subset programme (exact) runs: 18 tasks for 3 robots
(6.8 s), 16 for up to 27. CP-SAT proved none of 17 to 40 tasks with 3 or 4 robots (makespan)
within 20 s, so up to here the programme is the faster proof; beyond it routing, then
CP-SAT for whatever it proves."""

SUBSET_SECONDS_PER_WORK = 6e-9
"""Measured seconds per unit of ``m 3^t`` (18 tasks, 3 robots: 6.8 s): the programme runs
only when its estimate fits in half the time limit, since a stopped one has only a greedy
answer or phase 1's."""

PROOF_MAX_NODES = 60
"""Up to this many nodes ``auto`` tries to prove routing's solution optimal with CP-SAT (one
circuit per robot: ``m n^2`` literals); above it routing keeps all the time."""

ROUTING_SHARE = 0.4
"""Part of the time routing gets before CP-SAT starts from its solution."""

PROOF_DEFAULT_TIME = 30.0
"""Seconds for routing plus proof when the caller gives no limit."""


def candidate_count(tasks: int, robots: int) -> int:
    """Enumeration's candidates: ``t!`` orders times ``C(t + m - 1, m - 1)`` cuts."""
    from math import comb, factorial

    return factorial(tasks) * comb(tasks + robots - 1, robots - 1)


def fleet_auto(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Solve a fleet problem with the solver measured best for its size.

    Notes
    -----
    ``t`` tasks, ``m`` robots, ``n`` nodes:

    - one robot, no limit: the single-robot ``auto``;
    - ``t! C(t+m-1, m-1) <= ENUMERATE_MAX_CANDIDATES``: ``enumerate``;
    - ``m 3^t <= SUBSET_MAX_WORK`` and its estimated time within half the limit:
      ``held-karp`` (the subset programme);
    - ``n <= PROOF_MAX_NODES``: ``routing`` for :data:`ROUTING_SHARE` of the time, then
      ``cp-sat`` hinted with its solution: ``"optimal"`` when CP-SAT proves it, else the better
      solution with the better bound;
    - larger: ``routing`` with its lower bound.

    When routing finds no plan within the limits, which proves nothing, the subset programme
    or CP-SAT decides before the limits are called infeasible (:func:`_exact_after_routing`).
    """
    stop = stop or Stop()
    t, m = len(problem.tasks), problem.route_count
    if m == 1 and not problem.limited:
        return _single_robot(problem, stop, seed, incumbent)
    if candidate_count(t, m) <= ENUMERATE_MAX_CANDIDATES:
        from mdpp_opt.ordering.fleet.enumeration import enumerate_fleet

        return replace(
            enumerate_fleet(problem, stop, seed=seed, incumbent=incumbent), solver="enumerate"
        )
    work = m * 3**t
    if work <= SUBSET_MAX_WORK and work * SUBSET_SECONDS_PER_WORK <= stop.remaining() / 2:
        from mdpp_opt.ordering.fleet.subsets import subset_dp

        return replace(subset_dp(problem, stop, seed=seed, incumbent=incumbent), solver="held-karp")
    from mdpp_opt.ordering.fleet.routing import fleet_routing

    if problem.size > PROOF_MAX_NODES:
        try:
            return replace(
                fleet_routing(problem, stop, seed=seed, incumbent=incumbent), solver="routing"
            )
        except InfeasibleLimits:
            return _exact_after_routing(problem, stop, seed, incumbent)
    return _routing_then_proof(problem, stop.or_within(PROOF_DEFAULT_TIME), seed, incumbent)


def _exact_after_routing(
    problem: Problem, stop: Stop, seed: int, incumbent: Incumbent | None
) -> OrderResult:
    """Routing found no plan within the limits (its integer capacities may cut a route that
    is feasible by a rounding, and it may just not find one): that is no proof, so an exact
    solver decides, with the time left: the subset programme when its table fits, else CP-SAT
    when its model does. Only a size neither takes keeps routing's ``InfeasibleLimits``.

    Raises
    ------
    InfeasibleLimits
        From the exact solver (proven, or none found before the stop) or, above both sizes,
        routing's.
    """
    from mdpp_opt.ordering.fleet.cp_sat import MAX_ARCS, arc_count, fleet_cp_sat
    from mdpp_opt.ordering.fleet.subsets import subset_dp

    if problem.route_count * 3 ** len(problem.tasks) <= SUBSET_MAX_WORK:
        return replace(subset_dp(problem, stop, seed=seed, incumbent=incumbent), solver="held-karp")
    if arc_count(problem) <= MAX_ARCS:
        return replace(fleet_cp_sat(problem, stop, seed=seed, incumbent=incumbent), solver="cp-sat")
    raise InfeasibleLimits(
        "no plan that keeps every robot within its max_length was found in the time "
        f"(routing; {len(problem.tasks)} tasks are too many for an exact solver to decide)"
    )


def _routing_then_proof(
    problem: Problem, stop: Stop, seed: int, incumbent: Incumbent | None
) -> OrderResult:
    from mdpp_opt.ordering.fleet.cp_sat import fleet_cp_sat
    from mdpp_opt.ordering.fleet.routing import fleet_routing

    try:
        routed = fleet_routing(problem, stop.share(ROUTING_SHARE), seed=seed, incumbent=incumbent)
    except InfeasibleLimits:
        return _exact_after_routing(problem, stop, seed, incumbent)
    if stop.requested or routed.status == OPTIMAL:
        return replace(routed, solver="routing")
    proved = fleet_cp_sat(problem, stop, seed=seed, incumbent=incumbent, hint=routed.routes)
    bound = max(b for b in (routed.lower_bound, proved.lower_bound, 0.0) if b is not None)
    if proved.status == OPTIMAL or not routed.better_than(proved):
        return replace(
            proved,
            lower_bound=bound if proved.status != OPTIMAL else proved.lower_bound,
            solver="cp-sat",
        )
    return replace(routed, status=FEASIBLE, lower_bound=bound, solver="routing")


def _single_robot(
    problem: Problem, stop: Stop, seed: int, incumbent: Incumbent | None
) -> OrderResult:
    """One robot without a limit: the single-robot ``auto`` (its results are one route)."""
    from mdpp_opt.ordering.auto import auto

    single = Problem.single(problem.cost, problem.starts[0], problem.ends[0], problem.precedence)
    result = auto(single, stop, seed=seed, incumbent=None)
    fleet = fleet_result(problem, result.routes, result.status, result.lower_bound)
    if incumbent is not None:
        incumbent.offer(fleet)
    return replace(fleet, solver=result.solver)
