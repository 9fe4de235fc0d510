"""Every applicable ordering solver on one problem, side by side (``mdpp compare``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import EXACT_SOLVERS, OPTIMAL, SOLVER_NAMES, Problem, Stop
from mdpp_opt.ordering.objective import Objective, below, key_of, ties
from mdpp_opt.ordering.registry import prepared_solver

SKIPPED = "skipped"


@dataclass(frozen=True)
class CompareRow:
    """One solver's outcome.

    Attributes
    ----------
    solver
        Registry name.
    status
        ``"optimal"``, ``"feasible"``, or ``"skipped"`` (the solver refused the size).
    length, lower_bound
        As in :class:`~mdpp_opt.ordering.result.OrderResult` (``None`` when skipped / unknown).
    gap
        ``(length - B) / length`` with ``B`` the best lower bound any solver proved, so every
        row is measured against the same certificate; ``None`` when unknown.
    seconds
        Wall-clock time of the call.
    note
        Why the solver was skipped.
    sequence
        The order found (one route); ``routes`` holds a fleet's.
    makespan
        A fleet's longest route (``length`` is then the total).
    objective
        ``"total"`` (one route's length, or a fleet's sum) or ``"makespan"``: what
        ``lower_bound`` and ``gap`` measure (:attr:`value`).
    broken
        The precedence pair the solver's routes break (``"precedence pair (3, 5)"``, node
        indices), or ``""``: a disagreement in itself.
    """

    solver: str
    status: str
    length: float | None
    lower_bound: float | None
    gap: float | None
    seconds: float
    note: str = ""
    sequence: tuple[int, ...] | None = None
    makespan: float | None = None
    objective: str = "total"
    routes: tuple[tuple[int, ...], ...] | None = None
    broken: str = ""

    @property
    def value(self) -> float | None:
        """The objective's value: the makespan, or the (total) length."""
        return self.makespan if self.objective == "makespan" else self.length


def compare(
    problem: Problem,
    time_limit: float | None = None,
    *,
    solvers: Sequence[str] | None = None,
    seed: int = 0,
    fleet: bool = False,
) -> list[CompareRow]:
    """Run every solver (``auto`` aside, which only dispatches) on the same problem.

    Parameters
    ----------
    problem
        The ordering problem.
    time_limit
        Seconds given to each solver, each counted from its own start (``None``: each
        solver's default).
    solvers
        Names to run, in order; default every registered solver except ``auto``.
    seed
        Passed to every solver.
    fleet
        Run the fleet solvers (for a problem of several routes, or a fleet of one).

    Returns
    -------
    list of CompareRow
        One row per solver, in the order run. A solver that refuses the size (a
        :class:`~mdpp_opt.errors.SolverError` at once, e.g. enumeration beyond 10 tasks) is a
        ``"skipped"`` row whose note gives its reason.
    """
    names = [name for name in SOLVER_NAMES if name != "auto"] if solvers is None else list(solvers)
    outcomes: list[tuple[str, float, object]] = []
    for name in names:
        try:
            solver = prepared_solver(name, problem.size, fleet=fleet)
        except SolverError as exc:
            outcomes.append((name, 0.0, exc))
            continue
        began = time.perf_counter()
        try:
            result = solver(problem, Stop.within(time_limit), seed=seed)
        except SolverError as exc:
            outcomes.append((name, time.perf_counter() - began, exc))
            continue
        outcomes.append((name, time.perf_counter() - began, result))
    bounds = [
        out.lower_bound
        for _, _, out in outcomes
        if not isinstance(out, Exception) and out.lower_bound is not None
    ]
    best_bound = max(bounds) if bounds else None
    rows = []
    for name, seconds, out in outcomes:
        if isinstance(out, Exception):
            rows.append(CompareRow(name, SKIPPED, None, None, None, seconds, note=str(out)))
            continue
        gap = None
        if best_bound is not None and out.value > 0:
            gap = max(0.0, (out.value - best_bound) / out.value)
        elif best_bound is not None:
            gap = 0.0
        rows.append(
            CompareRow(
                name,
                out.status,
                out.length,
                out.lower_bound,
                gap,
                seconds,
                sequence=out.routes[0] if len(out.routes) == 1 and not fleet else None,
                makespan=out.makespan,
                objective=out.objective,
                routes=out.routes,
                broken=_broken(problem, out.routes),
            )
        )
    return rows


def _broken(problem: Problem, routes: Sequence[Sequence[int]]) -> str:
    """The first precedence pair ``routes`` break, as :attr:`CompareRow.broken` says it."""
    from mdpp_opt.ordering.rules import broken_pair

    pair = broken_pair(routes, problem.precedence)
    return "" if pair is None else f"precedence pair {pair}"


def disagreements(rows: Sequence[CompareRow]) -> list[str]:
    """What is inconsistent among the rows: empty when all is well.

    Judged by the one objective rule (:mod:`mdpp_opt.ordering.objective`), as every solver
    judges its own results. Two things cannot both be right: a solution better than one
    another solver proved optimal (so two proven optima that differ beyond a tie, for the
    makespan objective also in the total at tied makespans), and any value below a bound some
    solver proved beyond a tie (a bound above an actual route, or a route "shorter" than a
    proven optimum); and no solution may break a precedence pair.
    """
    problems = [f"{r.solver} breaks {r.broken}" for r in rows if r.broken]
    found = [r for r in rows if r.value is not None and r.length is not None]

    def rule(row: CompareRow) -> Objective:
        return Objective(row.objective if row.makespan is not None else "total")

    def key(row: CompareRow) -> tuple[float, float]:
        return key_of(row.makespan, row.length)

    # Two proofs that contradict each other first, then solutions better than a proof.
    for a, b in [(a, b) for a in found for b in found if a is not b and b.status == OPTIMAL]:
        if a.status != OPTIMAL or not rule(b).better(key(a), key(b)):
            continue
        if a.objective == "makespan" and ties(a.value, b.value):
            what = f"their totals differ at the same makespan: {a.length:.6f} vs {b.length:.6f}"
        else:
            what = f"differ: {a.value:.6f} vs {b.value:.6f}"
        problems.append(f"{a.solver} and {b.solver} both claim optimal but {what}")
    for a, b in [(a, b) for a in found for b in found if a is not b and b.status == OPTIMAL]:
        if a.status != OPTIMAL and rule(b).better(key(a), key(b)):
            problems.append(
                f"{a.solver} found a better solution than {b.solver}'s optimum: "
                f"{a.value:.6f} (total {a.length:.6f}) vs {b.value:.6f} (total {b.length:.6f})"
            )
    for bound_row in rows:
        if bound_row.lower_bound is None:
            continue
        for r in found:
            if below(r.value, bound_row.lower_bound):
                problems.append(
                    f"{r.solver} found {r.value:.6f}, below the lower bound "
                    f"{bound_row.lower_bound:.6f} proven by {bound_row.solver}"
                )
    return problems


def exact_solvers_disagree(rows: Sequence[CompareRow]) -> bool:
    """Whether the rows contradict each other (see :func:`disagreements`)."""
    return bool(disagreements(rows))


__all__ = [
    "EXACT_SOLVERS",
    "SKIPPED",
    "CompareRow",
    "compare",
    "disagreements",
    "exact_solvers_disagree",
]
