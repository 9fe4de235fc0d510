"""Exact CP-SAT model of a fleet: one circuit per robot, the tasks shared out by literals.

Notes
-----
Robots ``r = 1..m`` with start ``s_r`` and end ``e_r`` (equal for a closed tour), tasks ``T``
(``n = |T|``), integer costs ``c_ij = rint(f_ij * scale)`` (``scale = 1`` for an integer matrix
whose longest arc is at most :data:`~mdpp_opt.ordering.problem.CP_SAT_RESOLUTION`, else that
many units per longest arc). ``T_r`` are the tasks robot ``r`` may do: those with
``d(s_r, t) + d(t, e_r)`` within its limit in the metric closure ``d``, and ``A_r`` its arcs:
every ``i -> j`` (``i != j``) over ``{s_r, e_r} | T_r`` with
``d(s_r, i) + f_ij + d(j, e_r)`` within the limit, none leaving ``e_r`` or entering ``s_r`` of
an open route. Both prunings only drop what no route within the limit can use.

Variables: ``x^r_ij`` per arc of ``A_r``; ``z^r_t`` per ``t`` in ``T_r`` ("``r`` skips
``t``", the self-loop of ``t`` in ``r``'s circuit); for a closed robot ``w_r``, the depot's
self-loop ("``r`` stays at home"); integers ``L_r`` (route lengths) and, for the makespan,
``M``.

Constraints:

1. ``AddCircuit`` per robot over ``x^r``, the loops ``z^r`` and ``w_r``, and for an open route
   the constant arc ``e_r -> s_r = 1`` (the path ``s_r .. e_r`` closed into a circuit, as in
   :mod:`mdpp_opt.ordering.exact.circuit`). CP-SAT accepts a circuit whose nodes are all self-looped
   (an empty circuit), so a closed robot doing nothing is ``w_r = 1`` and every ``z^r_t = 1``;
   ``w_r => z^r_t`` for every ``t`` stops the tasks from forming a circuit of their own while
   the depot loops. An open robot doing nothing uses the arc ``s_r -> e_r``.
2. ``sum_r (1 - z^r_t) = 1`` for every task (``z^r_t = 1`` when ``t`` is not in ``T_r``).
3. ``L_r = sum c_ij x^r_ij (+ c_{s_r s_r} w_r)``, ``L_r <= U_r`` (below).
4. ``x^r_ij + x^r_ji <= 1`` for two tasks ``i < j`` (a 2-cycle of tasks is a subtour; stated
   for the LP relaxation, as in the one-route model).
5. ``M >= L_r``, and the objective at least the a-priori bound ``P`` (below) in integer units.
6. Symmetry: robots ``a < b`` are interchangeable when they have the same limit, both open or
   both closed, and equal costs ``f[s_a, t] = f[s_b, t]``, ``f[t, e_a] = f[t, e_b]`` for every
   task and ``f[s_a, e_a] = f[s_b, e_b]``. Swapping their task sequences then swaps their
   route lengths exactly (the same floats are summed), keeping every limit, the makespan and
   the total. So some optimum has, in every class of interchangeable robots taken in index
   order, each robot's lowest task below the next one's and the empty routes last; the clauses
   ``(1 - z^b_t) => OR_{u < t} (1 - z^a_u)`` for consecutive ``a, b`` of a class say exactly
   that, and cut no objective value. The hint is sorted the same way.

Objective: ``total``: ``min sum_r L_r``. ``makespan`` (lexicographic ``(max, sum)`` by the one
objective rule, :mod:`mdpp_opt.ordering.objective`): phase 1 ``min M``; phase 2 adds
``M <= C`` and ``min sum_r L_r``, hinted with phase 1's solution. ``C`` is *not* phase 1's
integer optimum: a plan whose float makespan ties with the best may round to more units, and
capping it out let phase 2 call a plan optimal that another beat on both makespan and total.
``C`` admits every plan of float makespan up to ``m_1 / (1 - TIE)^2`` (two ties above
``m_1``, the best float makespan after phase 1), plus the rounding.

Scaling. One arc's rounding moves it by at most half a unit, so a route of ``a`` arcs moves by
at most ``a / 2`` units; a route has at most ``n + 1`` arcs, all routes together ``n + m``.
The limits are therefore *relaxed*, never tightened: ``U_r = floor(limit_r (1 + tol) scale +
(n + 1) / 2) + 1`` (``tol`` is :data:`~mdpp_opt.ordering.fleet.objective.LIMIT_TOLERANCE`;
the unit covers floating-point error), so every route within its float limit is within
``U_r``, and the model is a relaxation of the float problem. A model solution is accepted only
after the float check (:func:`~mdpp_opt.ordering.fleet.objective.within_limits`); when the
model's optimum fails it (possible only within ``(n + 1) / (2 scale)`` of a limit) the best
float-feasible solution found is returned, not as optimal. With integer costs (``scale = 1``)
nothing is rounded, ``U_r = floor(limit_r (1 + tol))`` is exact and the model *is* the problem.

Bounds. CP-SAT's objective bound ``B`` bounds every model solution, hence (relaxation) the
integer value of every feasible float solution, whose float value is at least its integer
value minus the rounding over ``scale``: the makespan is at least ``(B - (n + 1) / 2) /
scale``, the total at least ``(B - (n + m) / 2) / scale``. The reported bound is the larger of
that and the a-priori bound ``P``, which holds however little CP-SAT's LP has done: the larger
of :func:`~mdpp_opt.ordering.fleet.objective.single_task_bound` and :func:`arc_bound` (every
task has one arc in and one out, each at least its shortest such distance in ``d``: the total
is at least either sum, the makespan at least that over ``m``). The same allowance makes the
cut in 5 valid.

Proofs. ``"optimal"`` is claimed only when no plan is better than the returned one by the
objective rule, through the rounding: its value is not below the float bound above beyond a
tie (:func:`~mdpp_opt.ordering.objective.proves`), and for the makespan of several robots
also every plan that ties with its makespan lies within phase 2's cap (its makespan up to
``m / (1 - TIE)``, in units with the rounding, at most ``C``) and its total is not above
phase 2's bound ``(B_2 - (n + m) / 2) / scale`` beyond a tie. Integer costs are exact.
Otherwise the plan is ``"feasible"`` with the bound.

See ``models/fleet.md``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from ortools.sat.python import cp_model

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering.fleet.objective import (
    InfeasibleLimits,
    fits,
    fleet_result,
    greedy_routes,
    metric_closure,
    reach,
    route_lengths,
    single_task_bound,
    trivial_fleet_result,
    unreachable_tasks,
    within_limits,
)
from mdpp_opt.ordering.objective import LIMIT_TOLERANCE, TIE, proves
from mdpp_opt.ordering.problem import CP_SAT_RESOLUTION, MAKESPAN, Problem
from mdpp_opt.ordering.result import FEASIBLE, OPTIMAL, Incumbent, OrderResult, Route, offered
from mdpp_opt.ordering.search.worker import run_cancellable
from mdpp_opt.ordering.stop import Stop

DEFAULT_TIME_LIMIT = 60.0
"""Seconds when the caller gives no limit (as the one-route ``cp-sat``)."""

NUM_WORKERS = 8
"""CP-SAT portfolio size (the one-route model's choice, ``models/cp_sat.md``)."""

MAX_ARCS = 250_000
"""Most arc literals, ``m (n + 1)^2``, before the model is refused: the one-route model's
500 nodes; beyond it the build alone takes seconds and half a gigabyte."""

MAKESPAN_SHARE = 0.8
"""Share of the time phase 1 (the makespan) may take; phase 2 (the total under it) gets the
rest, and all of it when phase 1 is proven early."""

PRUNE_SLACK = 2 * LIMIT_TOLERANCE
"""Relative slack of the limit prunings: a closure bound above the limit by more than this is
not a rounding of the route's float length (``n`` ulps at most)."""


class _ProvenInfeasibleError(Exception):
    """CP-SAT proved that the model (a relaxation of the problem) has no solution."""


@dataclass(frozen=True)
class _Units:
    """The integer costs and the conversions between float lengths and integer units."""

    costs: np.ndarray
    longest: float
    exact: bool

    def to_units(self, value: float) -> float:
        """``value`` in integer units (a float: the caller rounds the way it needs)."""
        if self.exact or self.longest == 0.0:
            return value
        # Divided by the longest arc first, as the costs were: scale itself may overflow.
        return value / self.longest * CP_SAT_RESOLUTION

    def to_length(self, units: float) -> float:
        """``units`` as a float length."""
        if self.exact or self.longest == 0.0:
            return units
        return units * self.longest / CP_SAT_RESOLUTION

    def route_error(self, arcs: int) -> float:
        """Most units the rounding moves a sum of ``arcs`` costs."""
        return 0.0 if self.exact else arcs / 2


def _units(problem: Problem) -> _Units:
    costs, _ = problem.integer_costs(CP_SAT_RESOLUTION)
    longest = float(problem.cost.max(initial=0.0))
    # scaled_integer_costs keeps the costs as they are exactly in this case.
    exact = longest == 0.0 or (problem.integral and longest <= CP_SAT_RESOLUTION)
    return _Units(costs, longest, exact)


@dataclass(eq=False)
class _Model:
    """The built model and the literals its routes are read from."""

    model: cp_model.CpModel
    arcs: list[list[tuple[int, int, cp_model.IntVar]]]
    loops: list[dict[int, cp_model.IntVar]]
    stays: list[cp_model.IntVar | None]
    lengths: list[cp_model.IntVar]
    makespan: cp_model.IntVar | None
    starts: tuple[int, ...]
    ends: tuple[int, ...]

    def routes(self, value: Callable[[cp_model.IntVar], bool]) -> tuple[Route, ...]:
        """The routes of a solution; ``value(x)`` reads a literal."""
        routes = []
        for arcs, start, end in zip(self.arcs, self.starts, self.ends, strict=True):
            successor = {i: j for i, j, lit in arcs if value(lit)}
            route = [start]
            if start == end and start not in successor:  # a closed robot at home
                route.append(end)
            while route[-1] != end or len(route) == 1:
                route.append(successor[route[-1]])
            routes.append(tuple(route))
        return tuple(routes)

    def variables(self) -> list[cp_model.IntVar]:
        """Every variable, in the order :meth:`values` gives their values."""
        found = [lit for arcs in self.arcs for _, _, lit in arcs]
        found += [lit for loops in self.loops for lit in loops.values()]
        found += [lit for lit in self.stays if lit is not None]
        found += self.lengths
        return found if self.makespan is None else [*found, self.makespan]

    def values(self, routes: Sequence[Route], costs: np.ndarray) -> list[int]:
        """The value of every variable (:meth:`variables`) when the routes are ``routes``."""
        used = [set(itertools.pairwise(route)) for route in routes]
        done = [set(route[1:-1]) for route in routes]
        found = [int((i, j) in used[r]) for r, arcs in enumerate(self.arcs) for i, j, _ in arcs]
        found += [int(t not in done[r]) for r, loops in enumerate(self.loops) for t in loops]
        found += [int(len(routes[r]) == 2) for r, lit in enumerate(self.stays) if lit is not None]
        lengths = [sum(int(costs[i, j]) for i, j in itertools.pairwise(route)) for route in routes]
        found += lengths
        return found if self.makespan is None else [*found, max(lengths)]

    def hint(self, values: Sequence[int]) -> None:
        """Replace the model's hint by ``values`` (of :meth:`variables`)."""
        self.model.clear_hints()
        for var, value in zip(self.variables(), values, strict=True):
            self.model.add_hint(var, int(value))


class _Recorder(cp_model.CpSolverSolutionCallback):
    """Keeps every improving float-feasible solution (and offers it); stops on a request."""

    def __init__(self, built: _Model, problem: Problem, best: Incumbent, outer: Incumbent | None):
        super().__init__()
        self._built = built
        self._problem = problem
        self._best = best
        self._outer = outer
        self.stop: Stop = Stop()

    def on_solution_callback(self) -> None:
        if self.stop.requested:
            self.stop_search()
            return
        _keep(self._problem, self._built.routes(self.boolean_value), self._best, self._outer)


def _keep(
    problem: Problem, routes: Sequence[Route], best: Incumbent, outer: Incumbent | None
) -> None:
    """Offer ``routes`` to ``best`` and ``outer`` if they keep every limit in floats."""
    if within_limits(problem, route_lengths(problem, routes)) and problem.respects(routes):
        result = fleet_result(problem, routes)
        best.offer(result)
        if outer is not None:
            outer.offer(result)


def arc_count(problem: Problem) -> int:
    """Arc literals of the model before pruning: ``m (n + 1)^2`` (per robot ``n^2`` among
    the tasks with their loops, ``2 n`` to and from the ends, the empty route's arc)."""
    return problem.route_count * (len(problem.tasks) + 1) ** 2


def refuse_too_large(problem: Problem) -> None:
    """Refuse, before any work, a model of more than :data:`MAX_ARCS` arc literals.

    Raises
    ------
    SolverError
        Naming the robots, tasks and arcs.
    """
    arcs = arc_count(problem)
    if arcs > MAX_ARCS:
        raise SolverError(
            f"cp-sat builds one variable per arc and robot and refuses more than {MAX_ARCS:,} "
            f"(got {problem.route_count} robots x {len(problem.tasks) + 1}^2 = {arcs:,}); "
            "use routing"
        )


def fleet_cp_sat(
    problem: Problem,
    stop: Stop | None = None,
    *,
    seed: int = 0,
    incumbent: Incumbent | None = None,
    hint: Sequence[Sequence[int]] | None = None,
    num_workers: int = NUM_WORKERS,
) -> OrderResult:
    """Routes of a fleet by an exact CP-SAT model: proven optimal, or bounded.

    Parameters
    ----------
    problem
        One start and end per robot, the objective, optional limits (costs need not be
        symmetric).
    stop
        Deadline (default :data:`DEFAULT_TIME_LIMIT` seconds for the build and both phases)
        and stop requests; a request ends the search within about ``0.1`` s with the best
        routes so far. The solution limit is not used (CP-SAT's search has no unit it could
        count repeatably).
    seed
        CP-SAT's ``random_seed``; with several workers a run bounded by wall time is not
        repeatable.
    incumbent
        Receives every improving feasible solution.
    hint
        Known routes (one per robot, as a result's ``routes``) given to CP-SAT as its hint and
        returned if nothing better is found; a greedy insertion when omitted. A hint that
        breaks a limit is still a hint, never a result.
    num_workers
        CP-SAT worker threads.

    Returns
    -------
    OrderResult
        ``"optimal"`` when CP-SAT proves it (both phases for the makespan), else the best
        routes found with ``lower_bound`` on the objective's value.

    Raises
    ------
    SolverError
        If the model is too large (:func:`refuse_too_large`) or the hint is not routes of this
        problem.
    InfeasibleLimits
        If a task is out of every robot's reach, CP-SAT proves that no assignment keeps the
        limits, or no feasible routes were found before the stop.
    """
    stop = (stop or Stop()).or_within(DEFAULT_TIME_LIMIT)
    trivial = trivial_fleet_result(problem)
    if trivial is not None:
        return offered(trivial, incumbent)
    refuse_too_large(problem)
    unreachable = unreachable_tasks(problem)
    if unreachable:
        raise InfeasibleLimits(
            f"no robot can reach task node(s) {unreachable} within its max_length"
        )
    if hint is not None:
        hint = _checked_hint(problem, hint)
    units = _units(problem)
    classes = interchangeable_classes(problem)
    closure = metric_closure(problem)
    allowed = allowed_tasks(problem, closure)
    start_hint = hint if hint is not None else greedy_routes(problem, allowed, closure)
    if start_hint is not None and not problem.respects(start_hint):
        start_hint = None  # a hint must keep every precedence pair (the greedy does)
    if start_hint is not None:
        start_hint = canonical(problem, start_hint, classes)
    simple = max(single_task_bound(problem), arc_bound(problem, closure))
    best = Incumbent()  # float-feasible solutions of this call only
    if start_hint is not None:
        _keep(problem, start_hint, best, incumbent)

    built = _build(problem, units, closure, allowed, classes, simple, start_hint, stop)
    proof = _Proof()
    if built is not None:
        try:
            proof = _search(problem, built, units, best, incumbent, stop, seed, num_workers)
        except _ProvenInfeasibleError:
            if best.best is None:
                raise InfeasibleLimits(
                    "no assignment of the tasks keeps every robot within its max_length "
                    "(proven by cp-sat)"
                ) from None
            # A float-feasible hint contradicts the relaxation: keep the hint, prove nothing.
            proof = _Proof()
    if best.best is None:
        raise InfeasibleLimits(
            "no routes within every max_length were found before the stop "
            "(cp-sat found none; none is proven to exist or not)"
        )
    found = best.best
    n, m = len(problem.tasks), problem.route_count
    error = units.route_error(n + 1 if problem.objective == MAKESPAN else n + m)
    bound = max(simple, units.to_length(proof.bound - error))
    proven = _certified(problem, found, units, proof, bound)
    result = fleet_result(problem, found.routes, OPTIMAL if proven else FEASIBLE, bound)
    return offered(result, incumbent)


@dataclass(frozen=True)
class _Proof:
    """What the search proved, in integer units.

    Attributes
    ----------
    bound
        CP-SAT's bound on the first (or only) objective: every model solution, hence (a
        relaxation) every float-feasible plan, has at least this integer value.
    total_bound
        Phase 2 (makespan with several robots): CP-SAT's bound on the integer total of the
        plans of integer makespan at most ``cap`` (``None`` when phase 2 did not run).
    cap
        Phase 2's integer makespan cap.
    """

    bound: float = -math.inf
    total_bound: float | None = None
    cap: float = -math.inf


def _certified(
    problem: Problem, found: OrderResult, units: _Units, proof: _Proof, bound: float
) -> bool:
    """Whether no plan is better than ``found`` by the objective rule, as the proof shows it
    through the rounding of the integer units (module Notes, Proofs).

    ``bound`` (float) bounds the objective's value of every plan. For the makespan of several
    robots also: every plan whose makespan ties with ``found``'s is one of phase 2's (its
    integer makespan is within the cap), whose integer total is at least ``total_bound``.
    """
    if not proves(found.value, bound):
        return False
    if problem.objective != MAKESPAN or problem.route_count == 1:
        return True
    if proof.total_bound is None:
        return False
    n, m = len(problem.tasks), problem.route_count
    tied = found.makespan / (1 - TIE)  # the longest makespan that ties with found's
    if _limit_units(units, tied, n, 0.0) > proof.cap:
        return False  # a plan that ties with found's makespan may lie beyond phase 2's cap
    return proves(found.length, units.to_length(proof.total_bound - units.route_error(n + m)))


def arc_bound(problem: Problem, closure: np.ndarray) -> float:
    """A bound on the objective from the arcs every solution has (module Notes, Bounds).

    Each task has one predecessor, a start or another task, and one successor, a task or an
    end; each open robot's end one predecessor and its start one successor; those arcs are
    distinct and each costs at least the ``closure`` distance. So the total is at least the
    larger of the sums over the arcs in and over the arcs out, and the makespan at least that
    divided by the robot count (the longest route is at least the mean).
    """
    tasks = problem.tasks
    starts, ends = list(problem.starts), list(problem.ends)
    d = closure.copy()
    np.fill_diagonal(d, np.inf)  # no arc from a node to itself
    into = d[np.r_[starts, tasks][:, None], tasks[None, :]].min(axis=0).sum()
    out = d[tasks[:, None], np.r_[tasks, ends][None, :]].min(axis=1).sum()
    for s, e in zip(starts, ends, strict=True):
        if s != e:  # a closed robot may stay at home: its depot has no arc for sure
            into += min(d[s, e], d[tasks, e].min(initial=np.inf))
            out += min(d[s, e], d[s, tasks].min(initial=np.inf))
    total = float(max(into, out))
    return total / problem.route_count if problem.objective == MAKESPAN else total


def _checked_hint(problem: Problem, hint: Sequence[Sequence[int]]) -> tuple[Route, ...]:
    """``hint`` as routes, after checking it is one route per robot over every task once.

    Raises
    ------
    SolverError
        If it is not.
    """
    routes = tuple(tuple(int(v) for v in route) for route in hint)
    if len(routes) != problem.route_count or any(
        len(route) < 2 or route[0] != s or route[-1] != e
        for route, s, e in zip(routes, problem.starts, problem.ends, strict=False)
    ):
        raise SolverError("the cp-sat hint must be one route per robot, from its start to its end")
    inner = sorted(v for route in routes for v in route[1:-1])
    if inner != [int(t) for t in problem.tasks]:
        raise SolverError("the cp-sat hint must visit every task exactly once")
    return routes


def allowed_tasks(problem: Problem, closure: np.ndarray | None = None) -> list[np.ndarray]:
    """Per robot, the tasks it may do within its limit (every task without one): those whose
    shortest way through the task (:func:`~mdpp_opt.ordering.fleet.objective.reach`, in the
    metric ``closure``) is within it."""
    if not problem.limited:
        return [problem.tasks] * problem.route_count
    r = reach(problem, closure)
    return [
        problem.tasks[r[k] <= problem.limit(k) * (1 + PRUNE_SLACK)]
        for k in range(problem.route_count)
    ]


def interchangeable_classes(problem: Problem) -> list[list[int]]:
    """The classes of two or more interchangeable robots (module Notes, 6), each in index
    order: equal limits, both open or both closed, equal costs from the start and to the end
    for every task, and equal start-to-end cost."""
    tasks = problem.tasks
    groups: dict[tuple, list[int]] = {}
    for r, (s, e) in enumerate(zip(problem.starts, problem.ends, strict=True)):
        key = (
            s == e,
            problem.limit(r),
            float(problem.cost[s, e]),
            problem.cost[s, tasks].tobytes(),
            problem.cost[tasks, e].tobytes(),
        )
        groups.setdefault(key, []).append(r)
    return [group for group in groups.values() if len(group) > 1]


def canonical(
    problem: Problem, routes: Sequence[Route], classes: list[list[int]]
) -> tuple[Route, ...]:
    """``routes`` with the task sequences of every interchangeable class ordered as the
    symmetry breaking wants: lowest task first, empty routes last (same lengths, same
    limits)."""
    routes = list(routes)
    for group in classes:
        inner = sorted((routes[r][1:-1] for r in group), key=lambda seq: min(seq, default=math.inf))
        for r, seq in zip(group, inner, strict=True):
            routes[r] = (problem.starts[r], *seq, problem.ends[r])
    return tuple(routes)


def _build(
    problem: Problem,
    units: _Units,
    closure: np.ndarray,
    allowed: list[np.ndarray],
    classes: list[list[int]],
    simple: float,
    hint: tuple[Route, ...] | None,
    stop: Stop,
) -> _Model | None:
    """The model of the module Notes, or ``None`` when the stop comes while it is built."""
    cost, c = problem.cost, units.costs
    n, m = len(problem.tasks), problem.route_count
    most = (n + 1) * int(c.max(initial=0))  # no route is longer in units
    model = cp_model.CpModel()
    arcs_of: list[list[tuple[int, int, cp_model.IntVar]]] = []
    does: list[dict[int, cp_model.IntVar]] = []
    loops_of: list[dict[int, cp_model.IntVar]] = []
    stays: list[cp_model.IntVar | None] = []
    lengths: list[cp_model.IntVar] = []
    for r, (s, e) in enumerate(zip(problem.starts, problem.ends, strict=True)):
        if stop.expired():
            return None
        tasks = [int(t) for t in allowed[r]]
        limit = problem.limit(r)

        def usable(i: int, j: int, s: int = s, e: int = e, limit: float = limit) -> bool:
            # No route within the limit uses an arc whose shortest extension is beyond it.
            if math.isinf(limit):
                return True
            return closure[s, i] + cost[i, j] + closure[j, e] <= limit * (1 + PRUNE_SLACK)

        pairs = [(i, j) for i in tasks for j in tasks if i != j]
        pairs += [(s, t) for t in tasks] + [(t, e) for t in tasks]
        arcs = [(i, j, model.new_bool_var(f"x{r}_{i}_{j}")) for i, j in pairs if usable(i, j)]
        loops = {t: model.new_bool_var(f"z{r}_{t}") for t in tasks}
        circuit = list(arcs) + [(t, t, lit) for t, lit in loops.items()]
        weights = [(lit, int(c[i, j])) for i, j, lit in arcs]
        home = fits(problem, r, float(cost[s, e]))  # may this robot do nothing?
        if not home and not any(i == s for i, _, _ in arcs):
            # Its start would have no arc at all, which AddCircuit ignores: say it here.
            raise InfeasibleLimits(f"robot {r} can neither do a task nor stay within its limit")
        stay = None
        if s != e:
            if home:
                empty = model.new_bool_var(f"x{r}_{s}_{e}")
                arcs.append((s, e, empty))
                circuit.append((s, e, empty))
                weights.append((empty, int(c[s, e])))
            circuit.append((e, s, model.new_constant(1)))
        elif home:
            stay = model.new_bool_var(f"w{r}")
            circuit.append((s, s, stay))
            weights.append((stay, int(c[s, s])))
            for lit in loops.values():
                model.add_implication(stay, lit)
        model.add_circuit(circuit)
        literal = {(i, j): lit for i, j, lit in arcs}
        for (i, j), lit in literal.items():
            if i < j and i in loops and j in loops and (j, i) in literal:
                model.add_bool_or([lit.Not(), literal[j, i].Not()])
        length = model.new_int_var(0, most, f"L{r}")
        model.add(length == sum(weight * lit for lit, weight in weights))
        cap = _limit_units(units, limit, n)
        if cap < most:
            model.add(length <= cap)
        arcs_of.append(arcs)
        loops_of.append(loops)
        stays.append(stay)
        does.append({t: lit.Not() for t, lit in loops.items()})
        lengths.append(length)
    for t in map(int, problem.tasks):
        model.add_exactly_one([d[t] for d in does if t in d])
    _add_precedence(model, problem, arcs_of, does)
    for group in classes:
        for a, b in itertools.pairwise(group):
            # b does t only if a does a lower task: a's lowest task is below b's. (The two
            # robots' prunings may differ through paths via other depots; the rule does not
            # depend on them.)
            for t, lit in does[b].items():
                model.add_bool_or([lit.Not(), *(x for u, x in does[a].items() if u < t)])
    makespan = None
    if problem.objective == MAKESPAN:
        makespan = model.new_int_var(0, most, "M")
        for length in lengths:
            model.add(makespan >= length)
        floor = math.ceil(units.to_units(simple) * (1 - 1e-12) - units.route_error(n + 1) - 1)
        model.add(makespan >= max(0, floor))
        model.minimize(makespan)
    else:
        floor = math.ceil(units.to_units(simple) * (1 - 1e-12) - units.route_error(n + m) - 1)
        model.add(sum(lengths) >= max(0, floor))
        model.minimize(sum(lengths))
    built = _Model(model, arcs_of, loops_of, stays, lengths, makespan, problem.starts, problem.ends)
    if hint is not None:
        built.hint(built.values(hint, c))
    return None if stop.expired() else built


def _add_precedence(
    model: cp_model.CpModel,
    problem: Problem,
    arcs_of: list[list[tuple[int, int, cp_model.IntVar]]],
    does: list[dict[int, cp_model.IntVar]],
) -> None:
    """Precedence pairs ``(a, b)`` (``models/ordering_rules.md``): a robot does ``a`` exactly
    when it does ``b``, and then ``rank_r[a] < rank_r[b]``, where ``rank_r`` counts the
    positions along robot ``r``'s circuit (``rank_r[s_r] = 0``, an arc ``i -> j`` taken sets
    ``rank_r[j] = rank_r[i] + 1``)."""
    if not problem.precedence:
        return
    n = len(problem.tasks)
    for r, (arcs, doing) in enumerate(zip(arcs_of, does, strict=True)):
        s = problem.starts[r]
        rank: dict[int, cp_model.IntVar] = {}

        def rank_of(v: int, r: int = r, rank: dict[int, cp_model.IntVar] = rank) -> cp_model.IntVar:
            if v not in rank:
                rank[v] = model.new_int_var(0, n + 1, f"rank{r}_{v}")
            return rank[v]

        model.add(rank_of(s) == 0)
        for i, j, lit in arcs:
            if j != s:
                model.add(rank_of(j) == rank_of(i) + 1).only_enforce_if(lit)
        for a, b in problem.precedence:
            da, db = doing.get(a), doing.get(b)
            if da is None or db is None:  # r may not do one of them: then neither
                for lit in (da, db):
                    if lit is not None:
                        model.add(lit == 0)
                continue
            model.add(da == db)
            model.add(rank_of(a) < rank_of(b)).only_enforce_if(da)


def _limit_units(units: _Units, limit: float, n: int, slack: float = LIMIT_TOLERANCE) -> float:
    """``U_r`` of the module Notes: every route within ``limit (1 + slack)`` in floats is
    within it (phase 2's makespan cap too, with no slack)."""
    if math.isinf(limit):
        return math.inf
    scaled = units.to_units(limit * (1 + slack))
    if units.exact:
        return math.floor(scaled)
    return math.floor(scaled * (1 + 1e-12) + units.route_error(n + 1)) + 1


def _search(
    problem: Problem,
    built: _Model,
    units: _Units,
    best: Incumbent,
    incumbent: Incumbent | None,
    stop: Stop,
    seed: int,
    workers: int,
) -> _Proof:
    """Both phases; what they proved (:class:`_Proof`).

    Phase 2's cap is not phase 1's integer makespan: a plan whose float makespan ties with the
    best one may round to more units (a route of ``a`` arcs moves by up to ``a / 2``), and
    capping it out let phase 2 call a plan optimal that another beat on both makespan and
    total. The cap admits every plan whose float makespan is within two tie bands
    (``m / (1 - TIE)^2``) of the best float makespan so far, plus the rounding.

    Raises
    ------
    _ProvenInfeasibleError
        If CP-SAT proves the model infeasible.
    """
    recorder = _Recorder(built, problem, best, incumbent)
    two_phases = built.makespan is not None and problem.route_count > 1
    first = stop.share(MAKESPAN_SHARE) if two_phases else stop
    status, solver = _solve(built.model, first, seed, workers, recorder)
    if status == cp_model.INFEASIBLE:
        raise _ProvenInfeasibleError
    if status == cp_model.MODEL_INVALID:
        raise SolverError(f"cp-sat built an invalid fleet model: {built.model.validate()}")
    bound = solver.best_objective_bound
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return _Proof(bound)
    _keep(problem, built.routes(solver.boolean_value), best, incumbent)
    if not two_phases or best.best is None or stop.expired():
        return _Proof(bound)
    # Phase 2: the least total among the plans whose makespan may tie with the best one.
    # Every plan that ties with a plan that ties with the best so far (the plan returned ties
    # with the best, and _certified asks for every plan tied with it).
    reach = best.best.makespan / (1 - TIE) ** 2
    cap = _limit_units(units, reach, len(problem.tasks), 0.0)
    cap = max(cap, int(solver.value(built.makespan)))
    model = built.model
    model.add(built.makespan <= cap)
    model.minimize(sum(built.lengths))
    built.hint([solver.value(var) for var in built.variables()])
    status2, solver2 = _solve(model, stop, seed, workers, recorder)
    if status2 not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return _Proof(bound, cap=cap)
    _keep(problem, built.routes(solver2.boolean_value), best, incumbent)
    return _Proof(bound, solver2.best_objective_bound, cap)


def _solve(
    model: cp_model.CpModel,
    stop: Stop,
    seed: int,
    workers: int,
    recorder: _Recorder,
) -> tuple[int, cp_model.CpSolver]:
    """CP-SAT on ``model`` until ``stop``, in a worker thread the stop requests can end
    (:func:`~mdpp_opt.ordering.search.worker.run_cancellable`, as the one-route model)."""
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.01, min(stop.remaining(), 1e9))
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = int(seed)
    # CP-SAT's own SIGINT handler aborts the process when it runs in a worker thread.
    solver.parameters.catch_sigint_signal = False
    recorder.stop = stop
    status = run_cancellable(
        lambda: solver.solve(model, recorder),
        solver.stop_search,
        lambda: stop.requested,
        "mdpp-fleet-cp-sat",
    )
    return status, solver
