"""The paper's ordering method: try every order of the intermediate tasks (eqs. 6 and 7)."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.problem import Problem
from mdpp_opt.ordering.result import (
    FEASIBLE,
    OPTIMAL,
    Incumbent,
    OrderResult,
    offered,
    trivial_result,
)
from mdpp_opt.ordering.stop import Stop

MAX_TASKS = 10
"""Above this many tasks enumeration refuses: 11! orders take minutes, 12! hours."""

# The last ``_SUFFIX`` positions of every order are scored together as one numpy block of
# ``_SUFFIX!`` rows; the loop in Python runs only over the prefixes in front of them. 7! = 5040
# rows x 7 columns keeps every block a few hundred kilobytes whatever the number of tasks.
_SUFFIX = 7


def _order_count(t: int) -> str:
    """``t!`` for a message: exact while short, else its magnitude (it has ~t log t digits)."""
    if t <= 15:
        return f"{math.factorial(t):,}"
    exponent = math.lgamma(t + 1) / math.log(10)
    return f"about {10 ** (exponent % 1):.1f}e{int(exponent)}"


def _suffix_table(m: int) -> np.ndarray:
    """All orders of ``range(m)`` as an ``(m!, m)`` array, in lexicographic order."""
    return np.array(list(itertools.permutations(range(m))), dtype=np.intp).reshape(-1, m)


def _kept_orders(
    prefix: tuple[int, ...],
    rest: np.ndarray,
    table: np.ndarray,
    rows: np.ndarray,
    pairs: tuple[tuple[int, int], ...],
) -> np.ndarray:
    """Which rows of ``rest[table]`` after ``prefix`` keep every precedence pair (all
    ``False`` when the prefix itself breaks one)."""
    keep = np.ones(len(table), dtype=bool)
    in_prefix = {v: i for i, v in enumerate(prefix)}
    slot = {int(v): i for i, v in enumerate(rest)}
    # position[r, i]: where rest[i] stands in row r.
    position = np.empty_like(table)
    position[rows, table] = np.arange(table.shape[1])
    for a, b in pairs:
        if b in in_prefix:
            if a not in in_prefix or in_prefix[a] > in_prefix[b]:
                keep[:] = False
                return keep
        elif a in slot:  # both in the suffix
            keep &= position[:, slot[a]] < position[:, slot[b]]
    return keep


def enumerate_orders(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
) -> OrderResult:
    """Shortest order of the tasks by trying all ``t!`` of them (the source paper's method).

    Parameters
    ----------
    problem
        One route (any non-negative finite matrix; need not be symmetric).
    stop
        Deadline (none by default; at most ``10!`` orders take about a second) and stop
        requests, polled every 0.2 s: either ends the search early with the best order so far
        as ``"feasible"``.
    seed
        Ignored: the method is deterministic.
    incumbent
        Receives the result.

    Returns
    -------
    OrderResult
        The first shortest order in lexicographic order of the task indices, status ``"optimal"``
        (``"feasible"`` if a stop request cut the search short).

    Raises
    ------
    SolverError
        If there are more than :data:`MAX_TASKS` tasks.

    Notes
    -----
    With tasks ``i_1 .. i_t`` between ``i_0 = start`` and ``i_{t+1} = end``, every permutation
    ``j`` of the tasks (a row of the paper's matrix P) has length (eq. 6)

    .. math:: q_j = \\sum_{k=0}^{t} f(i_k, i_{k+1})

    and the answer is ``L = min_j q_j`` (eq. 7). The permutations are scored in blocks: every
    prefix of the first ``t - 7`` tasks is extended by one vectorised block holding all ``7!``
    orders of the remaining tasks, so memory stays bounded. See ``models/enumeration.md``.

    Precedence pairs filter the orders: a prefix that breaks one is skipped, and the rows of a
    block that break one score ``inf`` (``models/ordering_rules.md``).
    """
    del seed  # deterministic by definition
    stop = stop or Stop()
    trivial = trivial_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    matrix, start, end = problem.cost, problem.start, problem.end
    tasks = problem.tasks
    t = len(tasks)
    if t > MAX_TASKS:
        raise SolverError(
            f"enumerate tries all t! orders and refuses more than {MAX_TASKS} tasks "
            f"(got {t}: {_order_count(t)} orders); use held-karp, cp-sat or routing"
        )
    suffix_len = min(t, _SUFFIX)
    table = _suffix_table(suffix_len)
    pairs = problem.precedence
    rows = np.arange(len(table))[:, None]
    best_length = math.inf
    best_sequence: tuple[int, ...] = ()
    stopped = False
    last_poll = time.monotonic()
    for prefix in itertools.permutations(tasks.tolist(), t - suffix_len):
        rest = np.array(sorted(set(tasks.tolist()) - set(prefix)), dtype=np.intp)
        keep = _kept_orders(prefix, rest, table, rows, pairs) if pairs else None
        if keep is not None and not keep.any():
            continue  # the prefix itself breaks a pair
        head = (start, *prefix)
        head_length = float(sum(matrix[a, b] for a, b in itertools.pairwise(head)))
        orders = rest[table]  # (m!, m) node indices
        q = head_length + matrix[head[-1], orders[:, 0]] + matrix[orders[:, -1], end]
        if suffix_len > 1:
            q = q + matrix[orders[:, :-1], orders[:, 1:]].sum(axis=1)
        if keep is not None:
            q = np.where(keep, q, np.inf)
        j = int(np.argmin(q))  # first minimum: ties go to the lexicographically first order
        if q[j] < best_length:
            best_length = float(q[j])
            best_sequence = (*head, *map(int, orders[j]), end)
        if time.monotonic() - last_poll > 0.2:
            last_poll = time.monotonic()
            if stop.expired():
                stopped = True
                break
    if stopped:
        if not best_sequence:  # every order scored so far broke a pair: the greedy route
            best_sequence = problem.nearest_neighbour()
            best_length = problem.length(best_sequence)
        return offered(OrderResult.single(best_sequence, best_length, FEASIBLE), incumbent)
    return offered(
        OrderResult.single(best_sequence, best_length, OPTIMAL, lower_bound=best_length),
        incumbent,
    )
