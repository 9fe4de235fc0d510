"""What an ordering solver returns, and the incumbent that collects results while it runs."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mdpp_opt.ordering.objective import Objective, key_of

if TYPE_CHECKING:
    from mdpp_opt.ordering.problem import Problem

OPTIMAL = "optimal"
FEASIBLE = "feasible"

Route = tuple[int, ...]


@dataclass(frozen=True)
class OrderResult:
    """Routes through the nodes found by an ordering solver.

    Attributes
    ----------
    routes
        One route per route of the problem, each from its start to its end (a closed tour's
        start appears first and last), together visiting every task once.
    length
        Sum of the costs along every route (float, from the float matrix).
    status
        ``"optimal"`` when proven, else ``"feasible"``.
    lower_bound
        A proven lower bound on the optimal length, when one is known.
    solver
        The solver that produced the routes, when a dispatcher (``auto``) chose it; ``None``
        means the solver that was called.
    makespan
        The longest route's length, for results of several routes (``None`` for one route,
        where it is the length).
    objective
        What the routes minimise: ``"total"`` (their sum; one route's length) or
        ``"makespan"`` (the longest, then the total). ``lower_bound`` bounds this objective's
        value (:attr:`value`).
    """

    routes: tuple[Route, ...]
    length: float
    status: str
    lower_bound: float | None = None
    solver: str | None = None
    makespan: float | None = None
    objective: str = "total"

    @property
    def value(self) -> float:
        """The objective's value: the makespan, or the total length."""
        if self.objective == "makespan" and self.makespan is not None:
            return self.makespan
        return self.length

    def better_than(self, other: OrderResult) -> bool:
        """Whether this result is better than ``other`` by the one objective rule
        (:meth:`mdpp_opt.ordering.objective.Objective.better`: for the makespan a shorter
        makespan beyond a tie, or tied makespans and a shorter total; else a shorter length,
        beyond a tie)."""
        rule = Objective(self.objective if self.makespan is not None else "total")
        return rule.better(key_of(self.makespan, self.length), key_of(other.makespan, other.length))

    @property
    def key(self) -> tuple[float, ...]:
        """The values the objective looks at: ``(makespan, total)`` or ``(total,)`` (data for
        reports and tests; comparisons go through :meth:`better_than`)."""
        if self.objective == "makespan" and self.makespan is not None:
            return (self.makespan, self.length)
        return (self.length,)

    @classmethod
    def single(
        cls,
        sequence: Route | list[int],
        length: float,
        status: str = FEASIBLE,
        lower_bound: float | None = None,
    ) -> OrderResult:
        """The result of a one-route problem."""
        return cls((tuple(int(v) for v in sequence),), float(length), status, lower_bound)

    @property
    def sequence(self) -> Route:
        """The only route (one-route problems)."""
        if len(self.routes) != 1:
            raise ValueError(f"the result has {len(self.routes)} routes, not one")
        return self.routes[0]


class Incumbent:
    """The best result found so far, shared between a running search and whoever waits for it.

    Thread-safe: solvers :meth:`offer` from their worker threads while another thread may
    read :attr:`best` (a signal handler, a progress display).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._searching = threading.Event()
        self.best: OrderResult | None = None

    def offer(self, result: OrderResult) -> None:
        """Keep ``result`` if it is better than the best so far
        (:meth:`OrderResult.better_than`)."""
        with self._lock:
            if self.best is None or result.better_than(self.best):
                self.best = result

    def start_search(self) -> None:
        """Mark that the ordering search has begun (set by :func:`mdpp_opt.solve.solve`).

        Before it, there is nothing to keep: an interrupt should abort outright rather than
        ask a search that has not started to return its best order.
        """
        self._searching.set()

    @property
    def searching(self) -> bool:
        return self._searching.is_set()


def offered(result: OrderResult, incumbent: Incumbent | None) -> OrderResult:
    """``result``, after offering it to ``incumbent`` (when there is one)."""
    if incumbent is not None:
        incumbent.offer(result)
    return result


def trivial_result(problem: Problem) -> OrderResult | None:
    """The optimum when there is at most one task (no choice to make), else ``None``."""
    route = problem.trivial()
    if route is None:
        return None
    length = problem.length(route)
    return OrderResult.single(route, length, OPTIMAL, lower_bound=length)
