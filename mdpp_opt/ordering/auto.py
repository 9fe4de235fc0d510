"""``auto``: the solver that measured best for the size (crossovers in ``models/routing.md``)."""

from __future__ import annotations

import time

import numpy as np

from mdpp_opt.ordering.base import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    check_problem,
    task_nodes,
)
from mdpp_opt.ordering.cp_sat import cp_sat
from mdpp_opt.ordering.enumeration import enumerate_orders
from mdpp_opt.ordering.held_karp import held_karp
from mdpp_opt.ordering.routing import routing

ENUMERATE_MAX_TASKS = 6
"""Up to here enumeration (the paper's method) is the fastest exact solver (0.6 ms at 6 tasks;
Held-Karp overtakes it at 7: 1.4 ms against 4 ms)."""

HELD_KARP_MAX_TASKS = 17
"""Up to here Held-Karp is the fastest exact solver (0.12 s at 16 tasks, 0.68 s at 18, when
CP-SAT with its routing hint needs about 0.5-0.6 s whatever the size)."""

CP_SAT_MAX_NODES = 200
"""Up to here ``auto`` runs routing and then tries to prove its route optimal with CP-SAT
(random 60-node problems are proven in 3-8 s, TSPLIB kroA100 in 36 s); above it CP-SAT rarely
improves on the hint within minutes, so routing gets all the time."""

PROOF_DEFAULT_TIME = 30.0
"""Seconds ``auto`` allows for routing plus proof when the caller gives no limit."""

ROUTING_SHARE = 0.1
"""Part of the time limit the routing run gets before CP-SAT starts from its route, up to
:data:`PROOF_LIKELY_NODES` nodes, where CP-SAT usually proves optimality within 10 s and needs the
time for it."""

PROOF_LIKELY_NODES = 80

ROUTING_SHARE_LARGE = 0.5
"""The routing share above :data:`PROOF_LIKELY_NODES`: there CP-SAT's own improvements are slower
than routing's (random 80 nodes, 10 s: CP-SAT from a 1 s hint 7,215, routing alone 7,095), so
routing gets half and CP-SAT the rest, for its bound and any improvement."""

PROOF_RARE_NODES = 110
"""Above this many nodes CP-SAT proved none of the TSPLIB instances (<= 200 nodes) in the 5 s it
had at 10 s (the largest it proved were rd100, eil101, lin105 and pr107), so routing gets
:data:`ROUTING_SHARE_RARE` of the time to find the optimum, and CP-SAT the rest for its bound."""

ROUTING_SHARE_RARE = 0.8


def auto(
    cost: np.ndarray,
    start: int,
    end: int,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Solve with the solver measured best for the size.

    Parameters
    ----------
    cost, start, end, time_limit, seed, incumbent
        As for every solver (:mod:`mdpp_opt.ordering.base`).

    Returns
    -------
    OrderResult
        With :attr:`~mdpp_opt.ordering.base.OrderResult.solver` naming what ran.

    Notes
    -----
    ``t`` tasks, ``k`` nodes:

    - ``t <= 6``: ``enumerate``; ``t <= 17``: ``held-karp`` (both exact, well under a second);
    - ``k <= 200``: ``routing`` for a tenth of the time (half above 80 nodes, 80% above 110),
      then ``cp-sat`` hinted with that route for the rest: ``"optimal"`` when CP-SAT proves
      it, else the better route with the better bound;
    - larger: ``routing`` (with its Held-Karp lower bound).
    """
    matrix = check_problem(cost, start, end)
    k = matrix.shape[0]
    t = len(task_nodes(k, start, end))
    if t <= ENUMERATE_MAX_TASKS:
        return _named(
            enumerate_orders(
                matrix, start, end, time_limit=time_limit, seed=seed, incumbent=incumbent
            ),
            "enumerate",
        )
    if t <= HELD_KARP_MAX_TASKS:
        return _named(
            held_karp(matrix, start, end, time_limit=time_limit, seed=seed, incumbent=incumbent),
            "held-karp",
        )
    if k > CP_SAT_MAX_NODES:
        return _named(
            routing(matrix, start, end, time_limit=time_limit, seed=seed, incumbent=incumbent),
            "routing",
        )
    limit = PROOF_DEFAULT_TIME if time_limit is None else float(time_limit)
    began = time.monotonic()
    routed = routing(
        matrix,
        start,
        end,
        time_limit=routing_share(k) * limit,
        seed=seed,
        incumbent=incumbent,
        bound=False,
    )
    if incumbent is not None and incumbent.stop_requested:
        return _named(routed, "routing")
    remaining = max(0.1, limit - (time.monotonic() - began))
    proved = cp_sat(
        matrix,
        start,
        end,
        time_limit=remaining,
        seed=seed,
        incumbent=incumbent,
        hint=routed.sequence,
    )
    if proved.status == OPTIMAL or proved.length <= routed.length:
        return _named(proved, "cp-sat")
    return _named(
        OrderResult(routed.sequence, routed.length, FEASIBLE, lower_bound=proved.lower_bound),
        "routing",
    )


def routing_share(k: int) -> float:
    """Part of the time limit ``auto`` gives routing before CP-SAT, for ``k`` nodes."""
    if k <= PROOF_LIKELY_NODES:
        return ROUTING_SHARE
    return ROUTING_SHARE_LARGE if k <= PROOF_RARE_NODES else ROUTING_SHARE_RARE


def _named(result: OrderResult, solver: str) -> OrderResult:
    from dataclasses import replace

    return replace(result, solver=solver)
