"""Fleet benchmarks: mdpp's fleet routing against plain OR-Tools and PyVRP, and on mTSPLib.

Run by hand, never from the tests (about 40 minutes on 2 cores)::

    pip install -e ".[bench]"
    python benchmarks/fleet.py > benchmarks/results/fleet.txt

Parts (``--part``):

``peers``
    150 random tasks (1000 x 1000 square), 4 robots at 4 different depots, each returning to
    its own depot; mdpp ``routing`` against plain OR-Tools (its guide's settings:
    path-cheapest-arc, guided local search, a distance dimension with global span cost 100)
    and, for the total, PyVRP (multi-depot, one vehicle per depot), 10 s each, on 3 instances;
    medians of the ratios to mdpp.
``mtsplib``
    The min-max mTSP benchmark of Necula et al. (eil51, berlin52, eil76, rat99 with
    m = 2, 3, 5, 7; every salesman starts and ends at node 1; Euclidean distances not rounded)
    at 60 s against the best known values of ``mtsplib_bks.csv`` (with their sources), and plain
    OR-Tools at the same 60 s for reference.
``exact``
    The optimum, proven, on small instances (up to 8 tasks, up to 3 robots) by the registry's
    fleet ``held-karp`` and ``enumerate``, and mdpp routing's value and bound on each.

Lengths are recomputed from the float matrix for every solver and every plan is checked to be
one route per robot from its start to its end through every task once. Seconds on the shared
machines are noise; compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from mdpp_opt.errors import SolverError
from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.fleet.objective import check_routes, route_lengths
from mdpp_opt.readers.tsplib import read_tsplib

# ../shared/tsplib beside the repository (a worktree sits one folder deeper: look upwards).
TSPLIB = next(
    (p / "shared" / "tsplib" for p in Path(__file__).resolve().parents if (p / "shared").is_dir()),
    Path(__file__).resolve().parents[2] / "shared" / "tsplib",
)
BKS_FILE = Path(__file__).resolve().parent / "mtsplib_bks.csv"
MTSPLIB = ("eil51", "berlin52", "eil76", "rat99")
SALESMEN = (2, 3, 5, 7)
# Integer matrices for the peers: coordinates lie in [0, 1000] (random) or [0, 2000] (TSPLIB),
# so this keeps 3 decimals and stays far inside int64 (OR-Tools, PyVRP).
PEER_SCALE = 1_000

Routes = list[tuple[int, ...]]


def say(text: str = "") -> None:
    print(text, flush=True)


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def lengths_of(problem: Problem, routes: Routes, solver: str) -> np.ndarray:
    check_routes(problem, routes, solver)  # one route per robot, every task once
    return route_lengths(problem, routes)


# --------------------------------------------------------------------------- instances


def mtsp_problem(cost: np.ndarray, depot: int, m: int, objective: str = "makespan") -> Problem:
    """``m`` salesmen all starting and ending at ``depot``.

    A :class:`Problem` needs distinct start and end nodes per robot, so the depot is copied
    ``m - 1`` times (nodes ``k .. k + m - 2``), at distance 0 from it and from each other and at
    its distances from everything else; robot ``r`` starts and ends at its own copy. The CLI's
    ``--robots N`` makes a fleet of one depot the same way.
    """
    k = cost.shape[0]
    order = np.concatenate([np.arange(k), np.full(m - 1, depot)])
    grown = cost[np.ix_(order, order)]
    copies = [depot, *range(k, k + m - 1)]
    grown[np.ix_(copies, copies)] = 0.0
    return Problem(grown, copies, copies, objective=objective)


def tsplib_points(name: str) -> np.ndarray:
    """The instance's nodes in file order (node 1 first): the reader's start and tasks."""
    instance = read_tsplib((TSPLIB / f"{name}.tsp").read_text(), name)
    return np.array([instance.start, *instance.task_points], float)


def random_depots_problem(seed: int, objective: str, tasks: int = 150, robots: int = 4) -> Problem:
    """Random points; nodes ``0 .. robots - 1`` are the depots (closed tours)."""
    points = np.random.default_rng(seed).uniform(0, 1000, size=(tasks + robots, 2))
    depots = tuple(range(robots))
    return Problem(euclidean(points), depots, depots, objective=objective)


def read_bks() -> dict[tuple[str, int], tuple[float, str]]:
    with BKS_FILE.open() as handle:
        rows = [line for line in handle if not line.startswith("#")]
    return {
        (row["instance"], int(row["m"])): (float(row["bks"]), row["source"])
        for row in csv.DictReader(rows)
    }


# --------------------------------------------------------------------------- solvers


def run_mdpp(problem: Problem, seconds: float, seed: int = 0) -> Routes:
    return list(get_solver("routing", fleet=True)(problem, Stop.within(seconds), seed=seed).routes)


def run_ortools_plain(problem: Problem, seconds: float, seed: int = 0) -> Routes:
    """OR-Tools as its routing guide teaches: a transit callback over integer distances, a
    distance dimension with a global span cost of 100 (makespan), path-cheapest-arc and guided
    local search."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    k, m = problem.size, problem.route_count
    ints = np.rint(problem.cost * PEER_SCALE).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(k, m, list(problem.starts), list(problem.ends))
    model = pywrapcp.RoutingModel(manager)

    def distance(i: int, j: int) -> int:
        return int(ints[manager.IndexToNode(i), manager.IndexToNode(j)])

    transit = model.RegisterTransitCallback(distance)
    model.SetArcCostEvaluatorOfAllVehicles(transit)
    model.AddDimension(transit, 0, int(ints.sum()), True, "Distance")
    if problem.objective == "makespan":
        model.GetDimensionOrDie("Distance").SetGlobalSpanCostCoefficient(100)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    solution = model.SolveWithParameters(params)
    routes = []
    for vehicle in range(m):
        index, route = model.Start(vehicle), []
        while not model.IsEnd(index):
            route.append(manager.IndexToNode(index))
            index = solution.Value(model.NextVar(index))
        routes.append((*route, manager.IndexToNode(index)))
    return routes


def run_pyvrp(problem: Problem, seconds: float, seed: int = 0) -> Routes:
    """PyVRP's multi-depot model: one depot per robot start (closed tours), one vehicle type of
    one vehicle per depot, no capacities; it minimises the total distance."""
    pyvrp = importlib.import_module("pyvrp")
    stop = importlib.import_module("pyvrp.stop")
    depots = list(problem.starts)
    if list(problem.ends) != depots:
        raise SolverError("this PyVRP set-up plans closed tours only")
    tasks = [int(t) for t in problem.tasks]
    order = depots + tasks  # PyVRP wants depots first
    ints = np.rint(problem.cost[np.ix_(order, order)] * PEER_SCALE).astype(np.int64)
    m = len(depots)
    data = pyvrp.ProblemData(
        locations=[pyvrp.Location(0.0, 0.0) for _ in order],
        clients=[pyvrp.Client(location=i) for i in range(m, len(order))],
        depots=[pyvrp.Depot(location=r) for r in range(m)],
        vehicle_types=[
            pyvrp.VehicleType(1, capacity=[], start_depot=r, end_depot=r) for r in range(m)
        ],
        distance_matrices=[ints],
        duration_matrices=[np.zeros_like(ints)],
    )
    result = pyvrp.solve(data, stop.MaxRuntime(seconds), seed=seed, display=False)
    routes: list[tuple[int, ...] | None] = [None] * m
    for route in result.best.routes():
        # Client activities are numbered among the clients; the depots come first.
        visits = [order[m + int(a.idx)] for a in route if a.is_client()]
        r = int(route.start_depot())
        routes[r] = (depots[r], *visits, depots[r])
    return [
        route if route is not None else (depots[r], depots[r]) for r, route in enumerate(routes)
    ]


PEERS: dict[str, Callable[[Problem, float, int], Routes]] = {
    "mdpp routing": run_mdpp,
    "OR-Tools (guide)": run_ortools_plain,
    "PyVRP": run_pyvrp,
}


# --------------------------------------------------------------------------- parts


def peers_part(seeds: Sequence[int], seconds: float) -> None:
    for objective in ("makespan", "total"):
        names = [n for n in PEERS if objective == "total" or n != "PyVRP"]
        say(
            f"## 150 tasks, 4 robots at 4 depots (closed tours), objective {objective}, "
            f"{seconds:g} s each, instances (seeds) {', '.join(map(str, seeds))}"
        )
        say(
            f"{'instance':>8} {'solver':18} {'makespan':>9} {'total':>9} "
            f"{'value / mdpp':>12} {'s':>5}"
        )
        ratios: dict[str, list[float]] = {n: [] for n in names}
        for seed in seeds:
            problem = random_depots_problem(seed, objective)
            values = {}
            for name in names:
                began = time.perf_counter()
                try:
                    routes = PEERS[name](problem, seconds, 0)
                except ImportError as exc:
                    say(f"{seed:8d} {name:18} not installed ({exc})")
                    continue
                took = time.perf_counter() - began
                lengths = lengths_of(problem, routes, name)
                value = lengths.max() if objective == "makespan" else lengths.sum()
                values[name] = (value, lengths, took)
            ours = values["mdpp routing"][0]
            for name, (value, lengths, took) in values.items():
                ratios[name].append(value / ours)
                say(
                    f"{seed:8d} {name:18} {lengths.max():9.1f} {lengths.sum():9.1f} "
                    f"{value / ours:12.4f} {took:5.1f}"
                )
        say(
            f"median {objective} / mdpp: "
            + ", ".join(f"{n} {statistics.median(r):.4f}" for n, r in ratios.items() if r)
        )
        say()


def mtsplib_part(
    seconds: float, names: Sequence[str], salesmen: Sequence[int], ortools: bool
) -> None:
    bks = read_bks()
    say(
        f"## mTSPLib min-max (all salesmen from node 1, unrounded Euclidean), {seconds:g} s "
        "each; BKS sources in benchmarks/mtsplib_bks.csv"
    )
    say(
        f"{'instance':10} {'m':>2} {'BKS':>9} {'mdpp':>9} {'gap %':>6} {'bound':>9} "
        f"{'OR-Tools':>9} {'gap %':>6} {'s':>5}"
    )
    gaps = []
    for name in names:
        cost = euclidean(tsplib_points(name))
        for m in salesmen:
            problem = mtsp_problem(cost, 0, m)
            best, source = bks[(name, m)]
            began = time.perf_counter()
            result = get_solver("routing", fleet=True)(problem, Stop.within(seconds))
            took = time.perf_counter() - began
            ours = lengths_of(problem, list(result.routes), "mdpp").max()
            gap = 100 * (ours - best) / best
            if not np.isnan(gap) and not source.startswith("ref"):
                gaps.append((gap, f"{name}-m{m}"))
            peer = float("nan")
            if ortools:
                peer = lengths_of(problem, run_ortools_plain(problem, seconds), "OR-Tools").max()
            say(
                f"{name:10} {m:2d} {best:9.2f} {ours:9.2f} {gap:6.2f} "
                f"{result.lower_bound or float('nan'):9.2f} {peer:9.2f} "
                f"{100 * (peer - best) / best:6.2f} {took:5.1f}"
                + ("  (BKS column: upper reference only)" if source.startswith("ref") else "")
            )
    within = sum(1 for gap, _ in gaps if gap <= 1.0)
    worst = max(gaps)
    say(
        f"summary: {within}/{len(gaps)} with a published value within 1% of it; "
        f"worst {worst[0]:.2f}% ({worst[1]})"
    )
    say()


def exact_part(seconds: float) -> None:
    say("## the optimum, proven, up to 8 tasks and 3 robots: held-karp, enumerate, mdpp routing")
    try:
        exact = {name: get_solver(name, fleet=True) for name in ("held-karp", "enumerate")}
    except (ImportError, SolverError) as exc:
        say(f"skipped: the exact fleet solvers are not importable yet ({exc})")
        say()
        return
    say(f"{'instance':24} {'optimum':>9} {'enumerate':>9} {'routing':>9} {'bound':>9}")
    worst = 0.0
    for tasks in range(1, 9):
        for robots in (1, 2, 3):
            for objective in ("makespan", "total"):
                seed = 100 * tasks + 10 * robots
                points = np.random.default_rng(seed).uniform(0, 100, size=(tasks + 2 * robots, 2))
                starts = tuple(range(robots))
                ends = tuple(range(robots, 2 * robots))
                problem = Problem(euclidean(points), starts, ends, objective=objective)
                proven = exact["held-karp"](problem, Stop.within(60.0))
                listed = exact["enumerate"](problem, Stop.within(60.0))
                ours = get_solver("routing", fleet=True)(problem, Stop.within(seconds))
                worst = max(worst, ours.value / proven.value - 1)
                say(
                    f"{tasks} tasks {robots} robots {objective:8} {proven.value:9.3f} "
                    f"{listed.value:9.3f} {ours.value:9.3f} {ours.lower_bound or 0:9.3f}"
                )
    say(f"summary: routing at most {100 * worst:.3f}% above the proven optimum")
    say()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["peers", "mtsplib", "exact", "all"], default="all")
    parser.add_argument("--quick", action="store_true", help="fewer instances, short limits")
    parser.add_argument("--no-ortools-mtsplib", action="store_true", help="skip the reference")
    args = parser.parse_args(argv)
    # Steady state: the kernels compiled (or loaded from numba's cache) before any clock runs.
    from mdpp_opt.ordering.fleet import warm
    from mdpp_opt.ordering.search import polish_kernel

    polish_kernel.ready()
    warm.ready()
    say(
        f"# mdpp-opt fleet benchmarks ({time.strftime('%Y-%m-%d %H:%M')}, "
        f"python {sys.version.split()[0]})"
    )
    say()
    if args.part in ("peers", "all"):
        peers_part((1,) if args.quick else (1, 2, 3), 3.0 if args.quick else 10.0)
    if args.part in ("mtsplib", "all"):
        mtsplib_part(
            10.0 if args.quick else 60.0,
            MTSPLIB[:2] if args.quick else MTSPLIB,
            SALESMEN,
            not args.no_ortools_mtsplib,
        )
    if args.part in ("exact", "all"):
        exact_part(1.0 if args.quick else 5.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
