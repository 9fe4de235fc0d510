"""Ordering benchmarks: TSPLIB gaps, and routing against peers at equal wall time.

Run by hand, never from the tests (it takes about 15 minutes on 2 cores)::

    pip install -e ".[bench]"
    python benchmarks/ordering.py > benchmarks/results/ordering.txt

Parts (``--part``): ``tsplib`` (EUC_2D/CEIL_2D instances up to 200 nodes with ``auto`` at 10 s;
pr439, rat575, rat783 with ``routing`` at 30 s), ``peers`` (a random 1,000-task open path with
fixed, different start and end: mdpp routing against LKH-3 via elkai, fast-tsp, PyVRP and plain
OR-Tools settings, 10 s each), ``large`` (5,000 tasks, 60 s each). Peers that need a closed tour
get the usual dummy node: joined at cost 0 to the start and the end and at a prohibitive cost to
everything else, so that every good tour through it is the wanted path plus two free edges.
Lengths are compared as ratios to the best result in the same run; seconds on shared machines
are noise.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mdpp_opt.ordering import Problem, Stop, get_solver
from mdpp_opt.ordering.bounds.lower_bound import lower_bound
from mdpp_opt.ordering.metric import metric_cost
from mdpp_opt.readers.tsplib import read_optima, read_tsplib

TSPLIB = Path(__file__).resolve().parents[2] / "shared" / "tsplib"
LARGE_TSPLIB = ("pr439", "rat575", "rat783")
# Peers get integer matrices; coordinates lie in [0, 1000], so this keeps 3 decimals (LKH-3
# multiplies by its PRECISION of 100 and must stay inside 32-bit integers).
PEER_SCALE = 1_000


def say(text: str = "") -> None:
    print(text, flush=True)


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def path_length(cost: np.ndarray, sequence: list[int] | tuple[int, ...]) -> float:
    seq = np.asarray(sequence)
    return float(cost[seq[:-1], seq[1:]].sum())


# --------------------------------------------------------------------------- TSPLIB


def published() -> dict[str, int]:
    return read_optima((TSPLIB / "solutions").read_text())


def tsplib_problem(name: str) -> tuple[np.ndarray, int, int]:
    instance = read_tsplib((TSPLIB / f"{name}.tsp").read_text(), name)
    cost = metric_cost(euclidean(np.array(instance.terminals)), instance.metric)
    return cost, 0, cost.shape[0] - 1


def tsplib_part(quick: bool) -> None:
    optima = published()
    rows = []
    names = sorted(
        (n for n in optima if (TSPLIB / f"{n}.tsp").exists()),
        key=lambda n: (tsplib_problem(n)[0].shape[0], n),
    )
    small = [n for n in names if tsplib_problem(n)[0].shape[0] - 1 <= 200]
    if quick:
        small = small[:4]
    say("## TSPLIB, up to 200 nodes: auto, 10 s each (length in the file's own metric)")
    say(
        f"{'name':10} {'n':>4} {'optimum':>8} {'found':>8} {'gap %':>6} {'status':>8} "
        f"{'bound':>8} {'solver':>10} {'s':>5}"
    )
    for name, solver, limit in [(n, "auto", 10.0) for n in small] + [
        (n, "routing", 30.0) for n in ([] if quick else LARGE_TSPLIB)
    ]:
        if name == LARGE_TSPLIB[0]:
            say("## TSPLIB 439-783 nodes: routing, 30 s each")
        cost, start, end = tsplib_problem(name)
        began = time.perf_counter()
        result = get_solver(solver)(Problem.single(cost, start, end), Stop.within(limit))
        seconds = time.perf_counter() - began
        gap = 100 * (result.length - optima[name]) / optima[name]
        rows.append((name, gap, result.status, seconds))
        say(
            f"{name:10} {cost.shape[0] - 1:4d} {optima[name]:8d} {result.length:8.0f} "
            f"{gap:6.2f} {result.status:>8} {result.lower_bound or float('nan'):8.0f} "
            f"{result.solver or solver:>10} {seconds:5.1f}"
        )
    at_optimum = sum(1 for _, gap, _, _ in rows if abs(gap) < 1e-9)
    proven = sum(1 for _, _, status, _ in rows if status == "optimal")
    worst = max(rows, key=lambda row: row[1])
    say(
        f"summary: {at_optimum}/{len(rows)} at the published optimum, {proven} proven optimal, "
        f"worst gap {worst[1]:.2f}% ({worst[0]})"
    )
    say()


# --------------------------------------------------------------------------- peers


def dummy_closed(cost: np.ndarray, start: int, end: int, scale: float = PEER_SCALE) -> np.ndarray:
    """Integer matrix with node ``k`` joined at 0 to start and end, prohibitively to the rest."""
    k = cost.shape[0]
    ints = np.rint(cost * scale).astype(np.int64)
    big = int(ints.max()) * 4 + 1
    out = np.full((k + 1, k + 1), big, dtype=np.int64)
    out[:k, :k] = ints
    out[k, k] = 0
    for node in (start, end):
        out[k, node] = out[node, k] = 0
    return out


def path_from_tour(tour: list[int], start: int, end: int, dummy: int) -> list[int]:
    """Open a closed tour at the dummy node and orient it from ``start`` to ``end``."""
    if tour[0] == tour[-1]:
        tour = tour[:-1]
    at = tour.index(dummy)
    path = tour[at + 1 :] + tour[:at]
    if path[0] != start:
        path = path[::-1]
    if path[0] != start or path[-1] != end:
        raise RuntimeError("peer tour does not use the dummy node's two free edges")
    return path


def run_elkai(cost: np.ndarray, start: int, end: int, seconds: float) -> list[int]:
    elkai = importlib.import_module("elkai")
    matrix = dummy_closed(cost, start, end)
    # elkai exposes no time limit: one LKH-3 run (``runs=1``) whatever it takes.
    tour = elkai.DistanceMatrix(matrix.tolist()).solve_tsp(runs=1)
    return path_from_tour(list(tour), start, end, cost.shape[0])


def run_fast_tsp(cost: np.ndarray, start: int, end: int, seconds: float) -> list[int]:
    fast_tsp = importlib.import_module("fast_tsp")
    # fast-tsp takes 16-bit distances: the longest arc becomes 16,000, the dummy's 64,001.
    matrix = dummy_closed(cost, start, end, scale=16_000 / float(cost.max()))
    tour = fast_tsp.find_tour(matrix.tolist(), duration_seconds=seconds)
    return path_from_tour(list(tour), start, end, cost.shape[0])


def run_pyvrp(cost: np.ndarray, start: int, end: int, seconds: float) -> list[int]:
    pyvrp = importlib.import_module("pyvrp")
    stop = importlib.import_module("pyvrp.stop")
    k = cost.shape[0]
    tasks = [n for n in range(k) if n not in (start, end)]
    order = [start, end, *tasks]  # PyVRP wants depots first
    ints = np.rint(cost[np.ix_(order, order)] * PEER_SCALE).astype(np.int64)
    data = pyvrp.ProblemData(
        locations=[pyvrp.Location(0.0, 0.0) for _ in order],
        clients=[pyvrp.Client(location=i) for i in range(2, k)],
        depots=[pyvrp.Depot(location=0), pyvrp.Depot(location=1)],
        vehicle_types=[pyvrp.VehicleType(1, capacity=[], start_depot=0, end_depot=1)],
        distance_matrices=[ints],
        duration_matrices=[np.zeros_like(ints)],
    )
    result = pyvrp.solve(data, stop.MaxRuntime(seconds), display=False)
    # Client activities are numbered among the clients; the two depots come first.
    visits = [int(a.idx) + 2 for a in result.best.routes()[0] if a.is_client()]
    return [start, *(order[v] for v in visits), end]


def run_ortools_plain(
    cost: np.ndarray, start: int, end: int, seconds: float, guided: bool
) -> list[int]:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    from mdpp_opt.ordering.problem import ROUTING_RESOLUTION

    k = cost.shape[0]
    manager = pywrapcp.RoutingIndexManager(k, 1, [start], [end])
    model = pywrapcp.RoutingModel(manager)
    model.SetArcCostEvaluatorOfAllVehicles(
        model.RegisterTransitMatrix(
            Problem.single(cost, start, end).integer_costs(ROUTING_RESOLUTION)[0].tolist()
        )
    )
    params = pywrapcp.DefaultRoutingSearchParameters()
    if guided:  # the settings OR-Tools' TSP guide recommends
        params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
        params.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
        )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    solution = model.SolveWithParameters(params)
    index, path = model.Start(0), []
    while not model.IsEnd(index):
        path.append(manager.IndexToNode(index))
        index = solution.Value(model.NextVar(index))
    return [*path, end]


def run_mdpp(cost: np.ndarray, start: int, end: int, seconds: float) -> list[int]:
    problem = Problem.single(cost, start, end)
    return list(get_solver("routing")(problem, Stop.within(seconds), bound=False).sequence)


PEERS: dict[str, Callable[[np.ndarray, int, int, float], list[int]]] = {
    "mdpp routing": run_mdpp,
    "LKH-3 (elkai, 1 run)": run_elkai,
    "fast-tsp": run_fast_tsp,
    "PyVRP": run_pyvrp,
    "OR-Tools defaults": lambda c, s, e, t: run_ortools_plain(c, s, e, t, guided=False),
    "OR-Tools PCA+GLS": lambda c, s, e, t: run_ortools_plain(c, s, e, t, guided=True),
}


def peers_part(k: int, seconds: float, skip: set[str], seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = euclidean(rng.uniform(0, 1000, size=(k, 2)))
    start, end = 0, k - 1
    say(f"## random {k - 2}-task open path (start {start}, end {end}), {seconds:g} s each")
    results = {}
    for name, run in PEERS.items():
        if name in skip:
            say(f"{name:24} skipped")
            continue
        began = time.perf_counter()
        try:
            path = run(cost, start, end, seconds)
        except ImportError as exc:
            say(f"{name:24} not installed ({exc})")
            continue
        took = time.perf_counter() - began
        assert sorted(path) == list(range(k)) and path[0] == start and path[-1] == end, name
        results[name] = (path_length(cost, path), took)
    best = min(length for length, _ in results.values())
    bound_began = time.perf_counter()
    bound = lower_bound(Problem.single(cost, start, end), Stop.within(seconds), upper=best)
    bound_took = time.perf_counter() - bound_began
    say(f"{'solver':24} {'length':>10} {'/ best':>7} {'/ mdpp':>7} {'gap to bound %':>14} {'s':>6}")
    ours = results.get("mdpp routing", (float("nan"), 0))[0]
    for name, (length, took) in results.items():
        say(
            f"{name:24} {length:10.1f} {length / best:7.4f} {length / ours:7.4f} "
            f"{100 * (length - bound) / length:14.2f} {took:6.1f}"
        )
    say(f"Held-Karp lower bound {bound:.1f} ({bound_took:.1f} s)")
    say()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["tsplib", "peers", "large", "all"], default="all")
    parser.add_argument("--quick", action="store_true", help="a few instances, short limits")
    parser.add_argument(
        "--lkh-large",
        action="store_true",
        help="also run elkai on 5,000 tasks (one LKH-3 run takes many minutes)",
    )
    args = parser.parse_args(argv)
    # Steady state: the polish compiled (or loaded from numba's cache) before any clock runs,
    # as on every run after the first one after installation.
    from mdpp_opt.ordering.search import polish_kernel

    polish_kernel.ready()
    say(
        f"# mdpp-opt ordering benchmarks ({time.strftime('%Y-%m-%d %H:%M')}, "
        f"python {sys.version.split()[0]})"
    )
    say()
    if args.part in ("tsplib", "all"):
        tsplib_part(args.quick)
    if args.part in ("peers", "all"):
        peers_part(202 if args.quick else 1002, 2.0 if args.quick else 10.0, set(), seed=1)
    if args.part in ("large", "all"):
        skip = set() if args.lkh_large else {"LKH-3 (elkai, 1 run)"}
        peers_part(502 if args.quick else 5002, 5.0 if args.quick else 60.0, skip, seed=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
