"""Ordering-rule benchmarks (issue 27): precedence pairs and ``"end": "any"``.

Run by hand, never from the tests (about 25 minutes on 2 shared cores)::

    python benchmarks/rules.py > benchmarks/results/rules.txt

Parts (``--part``, default all):

``small``
    Random instances up to 9 tasks (one robot) and 7 tasks (2-3 robots), with precedence
    pairs, ``end`` any, or both, against an independent brute force (every assignment, every
    order, filtered by the pairs): how many instances every registry solver ends at the
    optimum.
``medium``
    60-200 random tasks with 20-50 pairs, one robot, ``end`` any: ``routing`` at 20 s against
    the registry's ``cp-sat`` at 60 s (proven optimum, or the best bound either has).
``medium-fleet``
    The same for 3 robots (two ending anywhere, one closed), 30 and 60 tasks.
``sop``
    The sequential ordering problem: TSPLIB95 SOP instances (``benchmarks/data/sop``, see its
    README) against their published best known values; ``auto`` and ``routing`` with a time
    limit, ``held-karp`` where its table fits.

Every route is checked to keep every pair; lengths are recomputed from the matrix. Seconds on
the shared machines are noise; compare values and gaps.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.problem import MAKESPAN, TOTAL
from mdpp_opt.ordering.registry import prepared_solver
from mdpp_opt.ordering.rules import broken_pair

SOP_DIR = Path(__file__).resolve().parent / "data" / "sop"

SOP_BEST = {
    # TSPLIB95's SOP best known values (all proven optimal by now), as listed on the TSPLIB
    # page and reproduced with the instances in public SOP solver repositories.
    "ESC07": 2125,
    "ESC11": 2075,
    "ESC12": 1675,
    "ESC25": 1681,
    "ESC47": 1288,
    "p43.1": 28140,
    "p43.4": 83005,
    "ry48p.1": 15805,
    "ry48p.4": 31446,
    "ft53.1": 7531,
    "ft53.4": 14425,
    "ft70.1": 39313,
    "rbg048a": 351,
    "kro124p.1": 39420,
}

SOLVERS = ("enumerate", "held-karp", "cp-sat", "routing", "auto")


def say(text: str = "") -> None:
    print(text, flush=True)


# --- instances ---------------------------------------------------------------------------


def random_instance(
    seed: int,
    t: int,
    robots: Sequence[str],
    pairs: int,
    objective: str = MAKESPAN,
) -> Problem:
    """``t`` uniform random tasks in a 100 x 100 square, one robot per entry of ``robots``
    (``closed``, ``open`` or ``any``: its end a dummy at cost 0), ``pairs`` random pairs
    that follow a hidden random order (no cycle; chains and shared tasks included)."""
    rng = np.random.default_rng(seed)
    m = len(robots)
    ends, following = [], m
    for r, kind in enumerate(robots):
        if kind == "closed":
            ends.append(r)
        else:
            ends.append(following)
            following += 1
    k = following + t
    points = rng.uniform(0, 100, size=(k, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    for r, kind in enumerate(robots):
        if kind == "any":
            cost[ends[r], :] = 0.0
            cost[:, ends[r]] = 0.0
    hidden = list(rng.permutation(range(following, k)))
    candidates = list(itertools.combinations(hidden, 2))
    picked = rng.choice(len(candidates), size=min(pairs, len(candidates)), replace=False)
    precedence = [(int(candidates[i][0]), int(candidates[i][1])) for i in sorted(picked)]
    return Problem(cost, list(range(m)), ends, objective=objective, precedence=precedence)


def read_sop(path: Path) -> Problem:
    """A TSPLIB SOP file as a one-route problem: node 0 the start, the last node the end,
    ``c[i][j] = -1`` meaning ``j`` before ``i`` (a pair, unless it involves the start or the
    end, which every route keeps anyway); such arcs can never be driven and cost ``10^7``."""
    numbers = [
        int(x)
        for line in path.read_text().splitlines()
        if line.strip() and not any(ch.isalpha() for ch in line)
        for x in line.split()
    ]
    n = math.isqrt(len(numbers))
    if n * n != len(numbers):  # a lone DIMENSION number in front of the matrix
        numbers = numbers[1:]
        n = math.isqrt(len(numbers))
    matrix = np.array(numbers, dtype=np.float64).reshape(n, n)
    pairs = [
        (int(j), int(i))
        for i, j in zip(*np.nonzero(matrix == -1), strict=True)
        if 0 < i < n - 1 and 0 < j < n - 1
    ]
    matrix[matrix == -1] = 1e7
    np.fill_diagonal(matrix, 0.0)
    return Problem.single(matrix, 0, n - 1, pairs)


# --- the reference -----------------------------------------------------------------------


def brute_force(problem: Problem) -> float:
    """The objective's optimum (makespan, or total) by every assignment and every order."""
    cost, m = problem.cost, problem.route_count
    tasks = [int(v) for v in problem.tasks]
    pairs = problem.precedence

    def keeps(order: Sequence[int]) -> bool:
        where = {v: i for i, v in enumerate(order)}
        return all(
            (a in where) == (b in where) and (a not in where or where[a] < where[b])
            for a, b in pairs
        )

    @functools.cache
    def best(r: int, subset: tuple[int, ...]) -> float:
        s, e = problem.starts[r], problem.ends[r]
        return min(
            (
                float(sum(cost[a, b] for a, b in itertools.pairwise((s, *order, e))))
                for order in itertools.permutations(subset)
                if keeps(order)
            ),
            default=math.inf,
        )

    values = []
    for owner in itertools.product(range(m), repeat=len(tasks)):
        lengths = [
            best(r, tuple(x for x, o in zip(tasks, owner, strict=True) if o == r)) for r in range(m)
        ]
        values.append(max(lengths) if problem.objective == MAKESPAN else sum(lengths))
    return min(values)


def run(
    name: str, problem: Problem, seconds: float | None, fleet: bool
) -> tuple[float, str, float | None, float]:
    """Solver ``name`` on ``problem``: its value (checked), status, bound and seconds."""
    solver = prepared_solver(name, problem.size, fleet=fleet)
    began = time.perf_counter()
    result = solver(problem, Stop.within(seconds), seed=0)
    seconds = time.perf_counter() - began
    pair = broken_pair(result.routes, problem.precedence)
    if pair is not None:
        raise AssertionError(f"{name} broke precedence pair {pair}")
    lengths = [problem.length(route) for route in result.routes]
    value = max(lengths) if fleet and problem.objective == MAKESPAN else sum(lengths)
    return value, result.status, result.lower_bound, seconds


# --- parts -------------------------------------------------------------------------------


def part_small() -> None:
    say("## small: every solver against a brute force (counts at the optimum, rel. 1e-6)")
    say()
    cases: list[tuple[str, Problem, bool]] = []
    for seed in range(3):
        cases.append(
            (
                f"1 robot, 9 tasks, 5 pairs, fixed end #{seed}",
                random_instance(100 + seed, 9, ("open",), 5),
                False,
            )
        )
        cases.append(
            (
                f"1 robot, 9 tasks, end any #{seed}",
                random_instance(110 + seed, 9, ("any",), 0),
                False,
            )
        )
        cases.append(
            (
                f"1 robot, 9 tasks, 6 pairs, end any #{seed}",
                random_instance(120 + seed, 9, ("any",), 6),
                False,
            )
        )
        cases.append(
            (
                f"1 robot, 8 tasks, 4 pairs, closed #{seed}",
                random_instance(130 + seed, 8, ("closed",), 4),
                False,
            )
        )
    for seed in range(2):
        cases.append(
            (
                f"2 robots, 7 tasks, 3 pairs, makespan, any+closed #{seed}",
                random_instance(200 + seed, 7, ("any", "closed"), 3),
                True,
            )
        )
        cases.append(
            (
                f"2 robots, 7 tasks, 4 pairs, total, open+any #{seed}",
                random_instance(210 + seed, 7, ("open", "any"), 4, TOTAL),
                True,
            )
        )
        cases.append(
            (
                f"3 robots, 6 tasks, 3 pairs, makespan, any x3 #{seed}",
                random_instance(220 + seed, 6, ("any", "any", "any"), 3),
                True,
            )
        )
    hits = {name: [0, 0] for name in SOLVERS}
    say(f"| instance | optimum | {' | '.join(SOLVERS)} |")
    say("|---|---:|" + "---:|" * len(SOLVERS))
    for label, problem, fleet in cases:
        optimum = brute_force(problem)
        cells = []
        for name in SOLVERS:
            seconds = {"routing": 2.0, "auto": 3.0}.get(name, 30.0)
            try:
                value, status, _, took = run(name, problem, seconds, fleet)
            except SolverError as exc:
                cells.append(f"refused ({str(exc)[:30]})")
                continue
            ok = math.isclose(value, optimum, rel_tol=1e-6)
            hits[name][0] += ok
            hits[name][1] += 1
            cells.append(f"{'=' if ok else f'{value:.2f}'} {status[:3]} {took:.1f}s")
        say(f"| {label} | {optimum:.2f} | {' | '.join(cells)} |")
    say()
    say("at the optimum: " + ", ".join(f"{n} {h[0]}/{h[1]}" for n, h in hits.items()))
    say()


def part_medium() -> None:
    say("## medium: routing against cp-sat's proven optimum or bound (one robot, end any)")
    say()
    say(
        "| tasks | pairs | routing (20 s) | cp-sat (60 s) | cp-sat status | best bound"
        " | routing gap |"
    )
    say("|---:|---:|---:|---:|---|---:|---:|")
    for seed, (t, pairs) in enumerate(((60, 20), (100, 30), (150, 40), (200, 50))):
        problem = random_instance(300 + seed, t, ("any",), pairs)
        routed, _, routed_bound, _ = run("routing", problem, 20.0, False)
        proved, status, bound, _ = run("cp-sat", problem, 60.0, False)
        best_bound = max(b for b in (bound, routed_bound, 0.0) if b is not None)
        gap = (routed - best_bound) / routed
        say(
            f"| {t} | {pairs} | {routed:.2f} | {proved:.2f} | {status} | {best_bound:.2f} |"
            f" {100 * gap:.2f}% |"
        )
    say()


def part_medium_fleet() -> None:
    say("## medium-fleet: 3 robots (any, any, closed), makespan, routing against cp-sat")
    say()
    say(
        "| tasks | pairs | routing (20 s) | cp-sat (60 s) | cp-sat status | best bound"
        " | routing gap |"
    )
    say("|---:|---:|---:|---:|---|---:|---:|")
    for seed, (t, pairs) in enumerate(((30, 10), (60, 20))):
        problem = random_instance(400 + seed, t, ("any", "any", "closed"), pairs)
        routed, _, routed_bound, _ = run("routing", problem, 20.0, True)
        proved, status, bound, _ = run("cp-sat", problem, 60.0, True)
        best_bound = max(b for b in (bound, routed_bound, 0.0) if b is not None)
        gap = (routed - best_bound) / routed
        say(
            f"| {t} | {pairs} | {routed:.2f} | {proved:.2f} | {status} | {best_bound:.2f} |"
            f" {100 * gap:.2f}% |"
        )
    say()


def part_sop(names: Sequence[str]) -> None:
    say("## sop: TSPLIB95 SOP against the published best known values")
    say()
    say(
        "| instance | nodes | pairs | best known | held-karp | auto (30 s) | gap"
        " | routing (15 s) | gap |"
    )
    say("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in names:
        problem = read_sop(SOP_DIR / f"{name}.sop")
        best = SOP_BEST[name]
        cells = []
        if len(problem.tasks) <= 17:
            value, status, _, took = run("held-karp", problem, None, False)
            cells.append(f"{value:.0f} ({status[:3]}, {took:.1f} s)")
        else:
            cells.append("-")
        for solver, seconds in (("auto", 30.0), ("routing", 15.0)):
            value, status, _, _ = run(solver, problem, seconds, False)
            cells.append(f"{value:.0f} ({status[:3]})")
            cells.append(f"{100 * (value - best) / best:.2f}%")
        say(
            f"| {name} | {problem.size} | {len(problem.precedence)} | {best} |"
            f" {' | '.join(cells)} |"
        )
    say()


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--part", choices=("small", "medium", "medium-fleet", "sop"), action="append"
    )
    parser.add_argument("--sop", nargs="*", default=list(SOP_BEST), help="SOP instances to run")
    args = parser.parse_args(argv)
    parts = args.part or ["small", "medium", "medium-fleet", "sop"]
    say("# mdpp-opt ordering rules: precedence and end any (benchmarks/rules.py)")
    say()
    if "small" in parts:
        part_small()
    if "medium" in parts:
        part_medium()
    if "medium-fleet" in parts:
        part_medium_fleet()
    if "sop" in parts:
        part_sop(args.sop)


if __name__ == "__main__":
    main()
