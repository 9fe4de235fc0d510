"""``auto``, the solver that measured best for the size, and the routing-hinted ``cp-sat``.

The crossovers are measured in ``models/routing.md``. Both compose other solvers, so they live
above them: no solver module imports another solver.
"""

from __future__ import annotations

from dataclasses import replace

from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult, Route
from mdpp_opt.ordering.stop import Stop

ENUMERATE_MAX_TASKS = 6
"""Up to here enumeration (the paper's method) is the fastest exact solver; Held-Karp
overtakes it at 7 tasks (figures: ``benchmarks/results/constants.md``)."""

HELD_KARP_MAX_TASKS = 17
"""Up to here Held-Karp is the fastest exact solver; above it CP-SAT with its routing hint,
whose time hardly grows with the size, is faster."""

CP_SAT_MAX_NODES = 200
"""Up to here ``auto`` runs routing and then tries to prove its route optimal with CP-SAT;
above it CP-SAT rarely improves on the hint within minutes, so routing gets all the time."""

PROOF_DEFAULT_TIME = 30.0
"""Seconds ``auto`` allows for routing plus proof when the caller gives no limit."""

ROUTING_SHARE = 0.1
"""Part of the time limit the routing run gets before CP-SAT starts from its route, up to
:data:`PROOF_LIKELY_NODES` nodes, where CP-SAT usually proves optimality within 10 s and needs the
time for it."""

PROOF_LIKELY_NODES = 80

ROUTING_SHARE_LARGE = 0.5
"""The routing share above :data:`PROOF_LIKELY_NODES`: there CP-SAT's own improvements are slower
than routing's, so routing gets half and CP-SAT the rest, for its bound and any improvement."""

PROOF_RARE_NODES = 110
"""Above this many nodes CP-SAT proved none of the TSPLIB instances (<= 200 nodes) in the time
it had at 10 s, so routing gets :data:`ROUTING_SHARE_RARE` of the time to find the optimum, and
CP-SAT the rest for its bound."""

ROUTING_SHARE_RARE = 0.8

HINT_SHARE = 0.1
"""Most of the time limit the registry's ``cp-sat`` gives its routing hint."""


def auto(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    initial: Route | None = None,
) -> OrderResult:
    """Solve with the solver measured best for the size.

    Parameters
    ----------
    problem, stop, seed, incumbent
        As for every solver; without a deadline the routing-then-proof path gets
        :data:`PROOF_DEFAULT_TIME` seconds.
    initial
        A route to start from (a re-plan's old order): routing's first route, and through
        it the polish and CP-SAT's hint; the exact solvers of small sizes just solve.

    Returns
    -------
    OrderResult
        With :attr:`~mdpp_opt.ordering.result.OrderResult.solver` naming what ran.

    Notes
    -----
    ``t`` tasks, ``k`` nodes:

    - ``t <= 6``: ``enumerate``; ``t <= 17``: ``held-karp`` (both exact, well under a second);
    - ``k <= 200``: ``routing`` for a tenth of the time (half above 80 nodes, 80% above 110),
      then ``cp-sat`` hinted with that route for the rest: ``"optimal"`` when CP-SAT proves
      it, else the better route with the better bound;
    - larger: ``routing`` (with its Held-Karp lower bound).
    """
    stop = stop or Stop()
    k, t = problem.size, len(problem.tasks)
    if t <= ENUMERATE_MAX_TASKS:
        from mdpp_opt.ordering.exact.enumeration import enumerate_orders

        result = enumerate_orders(problem, stop, seed=seed, incumbent=incumbent)
        return replace(result, solver="enumerate")
    if t <= HELD_KARP_MAX_TASKS:
        from mdpp_opt.ordering.exact.held_karp import held_karp

        result = held_karp(problem, stop, seed=seed, incumbent=incumbent)
        return replace(result, solver="held-karp")
    from mdpp_opt.ordering.search.routing import routing

    if k > CP_SAT_MAX_NODES:
        result = routing(problem, stop, seed=seed, incumbent=incumbent, initial=initial)
        return replace(result, solver="routing")
    return _routing_then_proof(
        problem, stop.or_within(PROOF_DEFAULT_TIME), routing_share(k), seed, incumbent, initial
    )


def hinted_cp_sat(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    initial: Route | None = None,
) -> OrderResult:
    """The registry's ``cp-sat``: :func:`~mdpp_opt.ordering.exact.cp_sat.cp_sat` hinted with a short
    routing run (:data:`HINT_SHARE` of the time, at most ``0.2 + k / 100`` seconds), which
    starts from ``initial`` when given.

    Without a deadline CP-SAT's default limit applies
    (:data:`~mdpp_opt.ordering.exact.cp_sat.DEFAULT_TIME_LIMIT`).
    """
    from mdpp_opt.ordering.exact.cp_sat import DEFAULT_TIME_LIMIT, refuse_too_large

    refuse_too_large(problem)  # at once, not after the routing hint
    stop = (stop or Stop()).or_within(DEFAULT_TIME_LIMIT)
    share = min(HINT_SHARE, (0.2 + problem.size / 100) / max(stop.remaining(), 1e-9))
    result = _routing_then_proof(problem, stop, share, seed, incumbent, initial)
    return replace(result, solver=None)


def _routing_then_proof(
    problem: Problem,
    stop: Stop,
    share: float,
    seed: int,
    incumbent: Incumbent | None,
    initial: Route | None = None,
) -> OrderResult:
    """``routing`` for ``share`` of the time (from ``initial`` when given), then ``cp-sat``
    from its route for the rest."""
    from mdpp_opt.ordering.exact.cp_sat import cp_sat
    from mdpp_opt.ordering.search.routing import routing

    routed = routing(
        problem, stop.share(share), seed=seed, incumbent=incumbent, bound=False, initial=initial
    )
    if stop.requested:
        return replace(routed, solver="routing")
    proved = cp_sat(problem, stop, seed=seed, incumbent=incumbent, hint=routed.sequence)
    if proved.status == OPTIMAL or not routed.better_than(proved):
        return replace(proved, solver="cp-sat")
    return OrderResult(
        routed.routes, routed.length, FEASIBLE, lower_bound=proved.lower_bound, solver="routing"
    )


def uses_routing(k: int) -> bool:
    """Whether ``auto`` runs the routing solver (and CP-SAT) on ``k`` nodes with two ends."""
    return k - 2 > HELD_KARP_MAX_TASKS


def routing_share(k: int) -> float:
    """Part of the time limit ``auto`` gives routing before CP-SAT, for ``k`` nodes."""
    if k <= PROOF_LIKELY_NODES:
        return ROUTING_SHARE
    return ROUTING_SHARE_LARGE if k <= PROOF_RARE_NODES else ROUTING_SHARE_RARE
