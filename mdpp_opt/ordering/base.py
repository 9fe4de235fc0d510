"""What every ordering solver shares: the result type, the incumbent, the common checks.

An ordering solver sees only a square cost matrix and the fixed start and end indices; it knows
nothing of polygons, so maps and TSPLIB files share it unchanged.

Every solver has the signature::

    solver(cost, start, end, *, time_limit=None, seed=0, incumbent=None) -> OrderResult

- ``cost``: ``(k, k)`` float array, symmetric or not, finite, non-negative.
- ``start``, ``end``: node indices; every other node is a task that must be visited once.
  ``start == end`` asks for a closed tour.
- ``time_limit``: seconds for the search (``None``: the solver's own default).
- ``seed``: makes randomised or bounded searches repeatable.
- ``incumbent``: receives every improving solution (so an interrupted search loses nothing) and
  carries a stop request (Ctrl-C) that the solver must honour within about a second.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from mdpp_opt.errors import SolverError

OPTIMAL = "optimal"
FEASIBLE = "feasible"


@dataclass(frozen=True)
class OrderResult:
    """An order of the nodes found by an ordering solver.

    Attributes
    ----------
    sequence
        Every node once, from ``start`` to ``end`` (for a closed tour ``start`` appears first and
        last).
    length
        Sum of ``cost`` along ``sequence`` (float, from the float matrix).
    status
        ``"optimal"`` when proven, else ``"feasible"``.
    lower_bound
        A proven lower bound on the optimal length, when one is known.
    solver
        The solver that produced the order, when a dispatcher (``auto``) chose it; ``None``
        means the solver that was called.
    """

    sequence: tuple[int, ...]
    length: float
    status: str
    lower_bound: float | None = None
    solver: str | None = None


class Incumbent:
    """The best order found so far, shared between a running search and whoever may stop it.

    Thread-safe: a signal handler or another thread may call :meth:`request_stop` while a solver
    calls :meth:`offer`.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._searching = threading.Event()
        self.best: OrderResult | None = None

    def offer(self, result: OrderResult) -> None:
        """Keep ``result`` if it is shorter than the best so far."""
        with self._lock:
            if self.best is None or result.length < self.best.length:
                self.best = result

    def request_stop(self) -> None:
        self._stop.set()

    def start_search(self) -> None:
        """Mark that the ordering search has begun (set by :func:`mdpp_opt.solve.solve`).

        Before it, there is nothing to keep: an interrupt should abort outright rather than
        ask a search that has not started to return its best order.
        """
        self._searching.set()

    @property
    def searching(self) -> bool:
        return self._searching.is_set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()


def check_problem(cost: np.ndarray, start: int, end: int) -> np.ndarray:
    """Validate a solver's input and return ``cost`` as a float64 array.

    Raises
    ------
    SolverError
        If the matrix is not square, has negative or non-finite entries, or an index is out of
        range.
    """
    matrix = np.asarray(cost, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise SolverError(f"cost matrix must be square, got shape {matrix.shape}")
    k = matrix.shape[0]
    for name, index in (("start", start), ("end", end)):
        if not 0 <= index < k:
            raise SolverError(f"{name} index {index} is outside the {k}-node matrix")
    if not np.all(np.isfinite(matrix)):
        raise SolverError("cost matrix has non-finite entries (unreachable nodes)")
    if np.any(matrix < 0):
        raise SolverError("cost matrix has negative entries")
    return matrix


def task_nodes(k: int, start: int, end: int) -> np.ndarray:
    """The nodes to visit between ``start`` and ``end``, in increasing order."""
    mask = np.ones(k, dtype=bool)
    mask[[start, end]] = False
    return np.flatnonzero(mask)


def scaled_integer_costs(matrix: np.ndarray, resolution: int) -> tuple[np.ndarray, float]:
    """``rint(matrix * scale)`` as int64, and ``scale``, for the solvers that need integers.

    Parameters
    ----------
    matrix
        Non-negative finite ``(k, k)`` costs.
    resolution
        Integer units the longest arc becomes.

    Returns
    -------
    costs, scale
        An integer-valued matrix no longer than ``resolution`` keeps ``scale = 1``, so a model
        over it is exact. Otherwise ``scale = resolution / longest``; the matrix is divided by
        its longest arc first, so the costs stay right even when every arc is so short (below
        about ``1e-300``) that ``scale`` itself overflows to infinity.
    """
    longest = float(matrix.max(initial=0.0))
    if longest == 0.0:
        return np.zeros(matrix.shape, dtype=np.int64), 1.0
    if np.array_equal(matrix, np.rint(matrix)) and longest <= resolution:
        return matrix.astype(np.int64), 1.0
    costs = np.rint(matrix / longest * resolution).astype(np.int64)
    with np.errstate(over="ignore"):
        return costs, float(np.float64(resolution) / longest)


def sequence_length(cost: np.ndarray, sequence: tuple[int, ...] | list[int]) -> float:
    """Sum of ``cost`` along consecutive pairs of ``sequence``."""
    seq = np.asarray(sequence, dtype=np.intp)
    return float(cost[seq[:-1], seq[1:]].sum()) if len(seq) > 1 else 0.0


def route_from_successors(
    successor: dict[int, int], start: int, end: int, k: int
) -> tuple[int, ...]:
    """The route ``start .. end`` through ``k`` nodes that a circuit's ``successor`` map gives
    (the closing arc ``end -> start`` not followed; a closed tour returns to ``start``)."""
    sequence = [start]
    for _ in range(k - (1 if start == end else 2)):
        sequence.append(successor[sequence[-1]])
    sequence.append(end)
    return tuple(sequence)


def trivial_result(cost: np.ndarray, start: int, end: int) -> OrderResult | None:
    """The answer when there are at most one task (no choice to make), else ``None``."""
    tasks = task_nodes(cost.shape[0], start, end)
    if len(tasks) > 1:
        return None
    sequence = (start, *map(int, tasks), end)
    length = sequence_length(cost, sequence)
    return OrderResult(sequence, length, OPTIMAL, lower_bound=length)
