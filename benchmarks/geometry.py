"""Geometry benchmark: mdpp-opt's F against pyvisgraph and extremitypathfinder, side by side.

Run by hand (never part of the test run)::

    python benchmarks/geometry.py                 # everything, about 20 minutes
    python benchmarks/geometry.py --quick         # no pyvisgraph, fewer sizes
    python benchmarks/geometry.py -o benchmarks/results/geometry.txt

Every timing is one whole measurement in a fresh worker process: the map is generated first,
then the clock runs over the tool's whole job, building its graph and answering every
terminal pair (for mdpp-opt: F plus the expansion of every pair's path; for the peers: one
shortest-path query per pair, which returns the path and its length). The process's wall time,
imports included, is reported too. Medians of ``--runs`` runs; ratios are taken between tools
measured in the same run of this script, because absolute seconds on a shared machine are noise.

Peak memory: ``ru_maxrss`` of the worker (whole process, imports included, and the increase over
the imports) and, in a separate run, the ``tracemalloc`` peak of the Python/numpy allocations.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.mapgen import random_field  # noqa: E402
from mdpp_opt.instance import Instance  # noqa: E402

CELL = 10.0


def boxed(instance: Instance) -> Instance:
    """The field inside a boundary one cell beyond its obstacles (extremitypathfinder needs
    one; no shortest path comes near it, so the other tools solve the same problem)."""
    xy = np.asarray([p for ring in instance.obstacles for p in ring] + list(instance.terminals))
    (x0, y0), (x1, y1) = xy.min(axis=0) - CELL, xy.max(axis=0) + CELL
    box = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
    return Instance(
        instance.name,
        instance.start,
        instance.end,
        instance.tasks,
        instance.obstacles,
        box,
        instance.robot_radius,
    )


def make_map(
    obstacles: int, terminals: int, seed: int, nonconvex: float = 0.5, radius: float = 0.0
) -> Instance:
    """The benchmark map: a random field in a box."""
    return boxed(
        random_field(obstacles, terminals, seed=seed, nonconvex=nonconvex, robot_radius=radius)
    )


# --------------------------------------------------------------------------- the tools


def run_mdpp(instance: Instance) -> np.ndarray:
    """F by mdpp-opt, with every pair's path expanded (what a peer's query returns)."""
    from mdpp_opt.geometry.distances import distance_matrix

    matrix = distance_matrix(instance)
    for i in range(matrix.size):
        for j in range(i + 1, matrix.size):
            matrix.path(i, j)
    return np.array(matrix.distances)


def run_pyvisgraph(instance: Instance) -> np.ndarray:
    """F by pyvisgraph: build the visibility graph, then one query per terminal pair."""
    import pyvisgraph as vg

    graph = vg.VisGraph()
    graph.build([[vg.Point(x, y) for x, y in ring] for ring in instance.obstacles], status=False)
    points = [vg.Point(x, y) for x, y in instance.terminals]
    k = len(points)
    f = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            path = graph.shortest_path(points[i], points[j])
            xy = np.array([(p.x, p.y) for p in path])
            f[i, j] = f[j, i] = np.hypot(*np.diff(xy, axis=0).T).sum()
    return f


def run_extremitypathfinder(instance: Instance) -> np.ndarray:
    """F by extremitypathfinder: store and prepare the map, then one query per pair."""
    import shapely
    from extremitypathfinder import PolygonEnvironment

    boundary = list(instance.boundary)
    if not shapely.LinearRing(boundary).is_ccw:
        boundary.reverse()
    holes = []
    for ring in instance.obstacles:
        # Its convention: boundary counter-clockwise, holes clockwise.
        holes.append(list(ring)[::-1] if shapely.LinearRing(ring).is_ccw else list(ring))
    env = PolygonEnvironment()
    env.store(boundary, holes, validate=False)
    env.prepare()
    points = instance.terminals
    k = len(points)
    f = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            _, length = env.find_shortest_path(points[i], points[j])
            f[i, j] = f[j, i] = length
    return f


TOOLS = {
    "mdpp-opt": run_mdpp,
    "pyvisgraph": run_pyvisgraph,
    "extremitypathfinder": run_extremitypathfinder,
}


def worker(args: argparse.Namespace) -> None:
    """One measurement in this process; prints a JSON line, saves F next to it."""
    import tracemalloc

    # extremitypathfinder warns on every query that its map is already prepared.
    warnings.simplefilter("ignore")
    instance = make_map(args.obstacles, args.terminals, args.seed, radius=args.radius)
    baseline = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.trace:
        tracemalloc.start()
    started, cpu = time.perf_counter(), time.process_time()
    f = TOOLS[args.tool](instance)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    traced = tracemalloc.get_traced_memory()[1] / 2**20 if args.trace else None
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    np.save(args.save, f)
    print(json.dumps({"seconds": seconds, "cpu": cpu, "rss_mb": rss,
                      "rss_delta_mb": rss - baseline, "traced_mb": traced}))  # fmt: skip


def measure(
    tool: str, obstacles: int, terminals: int, seed: int, trace: bool = False, radius: float = 0.0
) -> dict:
    """Run one worker process; its report plus the whole process's wall time and F."""
    with tempfile.TemporaryDirectory() as tmp:
        save = os.path.join(tmp, "f.npy")
        command = [
            *(sys.executable, __file__, "--worker", tool, str(obstacles), str(terminals)),
            *(str(seed), "--save", save, "--radius", str(radius)),
            *(["--trace"] if trace else []),
        ]
        started = time.perf_counter()
        out = subprocess.run(command, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - started
        report = json.loads(out.stdout.strip().splitlines()[-1])
        report["wall"] = wall
        report["f"] = np.load(save)
    return report


def median_runs(
    tool: str, obstacles: int, terminals: int, seed: int, runs: int, radius: float = 0.0
) -> dict:
    """Median seconds (in-process and whole-process) over ``runs`` fresh processes."""
    reports = [measure(tool, obstacles, terminals, seed, radius=radius) for _ in range(runs)]
    return {
        "seconds": statistics.median(r["seconds"] for r in reports),
        "cpu": statistics.median(r["cpu"] for r in reports),
        "wall": statistics.median(r["wall"] for r in reports),
        "rss_mb": max(r["rss_mb"] for r in reports),
        "rss_delta_mb": max(r["rss_delta_mb"] for r in reports),
        "runs": runs,
        "f": reports[0]["f"],
    }


def relative_error(f: np.ndarray, g: np.ndarray) -> float:
    """Largest ``|f - g| / max(|g|, 1)`` over the finite entries (inf if patterns differ)."""
    if not np.array_equal(np.isfinite(f), np.isfinite(g)):
        return float("inf")
    finite = np.isfinite(g)
    return float(np.max(np.abs(f[finite] - g[finite]) / np.maximum(np.abs(g[finite]), 1.0)))


# --------------------------------------------------------------------------- the report


def brute_force(instance: Instance) -> np.ndarray:
    """Reference F: every free-space vertex, every pair tested by shapely, dense Dijkstra."""
    from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

    from mdpp_opt.geometry.freespace import build_free_space
    from mdpp_opt.geometry.reference import brute_force_visibility

    free = build_free_space(instance)
    rings = [
        np.asarray(r.coords)[:-1]
        for p in getattr(free.region, "geoms", [free.region])
        for r in (p.exterior, *p.interiors)
    ]
    terminals = np.asarray(instance.terminals, dtype=float)
    points = np.concatenate([np.unique(np.concatenate(rings), axis=0), terminals])
    e = brute_force_visibility(free, points)
    at = np.arange(len(points) - len(terminals), len(points))
    return dijkstra(csgraph_from_dense(e, null_value=np.inf), directed=False, indices=at)[:, at]


def vertices(instance: Instance) -> int:
    return sum(len(r) for r in instance.obstacles)


def agreement_section(lines: list[str], quick: bool) -> None:
    lines.append("## Same F (max relative error over all terminal pairs)")
    lines.append("")
    lines.append("| field | vertices | terminals | vs brute force | vs extremitypathfinder |")
    lines.append("|---|---:|---:|---:|---:|")
    seeds = [0, 1] if quick else [0, 1, 2]
    for label, nonconvex in (("convex", 0.0), ("non-convex", 1.0), ("mixed", 0.5)):
        for seed in seeds:
            instance = make_map(40, 10, seed, nonconvex)
            f = run_mdpp(instance)
            brute = relative_error(f, brute_force(instance))
            peer = relative_error(f, run_extremitypathfinder(instance))
            lines.append(
                f"| {label} seed {seed} | {vertices(instance)} | 10 | {brute:.1e} | {peer:.1e} |"
            )
    lines.append("")


def head_to_head(lines: list[str], runs: int, pyvisgraph: bool) -> dict:
    obstacles, terminals, seed = 300, 20, 1
    instance = make_map(obstacles, terminals, seed)
    lines.append(
        f"## Head to head: {obstacles} obstacles ({vertices(instance)} vertices), "
        f"{terminals} terminals, all {terminals * (terminals - 1) // 2} pairs"
    )
    lines.append("")
    results = {"mdpp-opt": median_runs("mdpp-opt", obstacles, terminals, seed, runs)}
    # The peers take minutes per run on this map: one run each is enough for the ratio's
    # order of magnitude (ours is the median of several, so noise cannot flatter it).
    results["extremitypathfinder"] = median_runs(
        "extremitypathfinder", obstacles, terminals, seed, 1 if pyvisgraph else runs
    )
    if pyvisgraph:
        results["pyvisgraph"] = median_runs("pyvisgraph", obstacles, terminals, seed, 1)
    ours = results["mdpp-opt"]
    lines.append(
        "| tool | runs | median s in process (wall / CPU) | median s whole process | "
        "ratio to mdpp-opt (in process wall / CPU / whole process) | peak RSS MB | "
        "max rel. error of F vs mdpp-opt |"
    )
    lines.append("|---|---:|---:|---:|---:|---:|---:|")
    for tool, r in results.items():
        ratio = (
            f"{r['seconds'] / ours['seconds']:.0f}x / {r['cpu'] / ours['cpu']:.0f}x / "
            f"{r['wall'] / ours['wall']:.0f}x"
        )
        error = relative_error(r["f"], ours["f"])
        lines.append(
            f"| {tool} | {r['runs']} | {r['seconds']:.3f} / {r['cpu']:.3f} | {r['wall']:.3f} | "
            f"{ratio} | {r['rss_mb']:.0f} | {error:.1e} |"
        )
    lines.append("")
    return results


def scale_target(lines: list[str], runs: int) -> None:
    """The issue's target, measured interleaved so both maps see the same machine load."""
    small, large = [], []
    for _ in range(runs):
        small.append(measure("mdpp-opt", 300, 20, 1))
        large.append(measure("mdpp-opt", 1000, 200, 1))
    lines.append("## Scale target: 1,000 obstacles / 200 terminals vs 300 obstacles / 20 terminals")
    lines.append("")
    lines.append("| map | runs | median s in process (wall / CPU) | median s whole process |")
    lines.append("|---|---:|---:|---:|")
    medians = {}
    for label, reports in (("300 / 20", small), ("1000 / 200", large)):
        wall = statistics.median(r["seconds"] for r in reports)
        cpu = statistics.median(r["cpu"] for r in reports)
        whole = statistics.median(r["wall"] for r in reports)
        medians[label] = (wall, cpu, whole)
        lines.append(f"| {label} | {runs} | {wall:.3f} / {cpu:.3f} | {whole:.3f} |")
    (w0, c0, p0), (w1, c1, p1) = medians["300 / 20"], medians["1000 / 200"]
    paired = statistics.median(b["cpu"] / a["cpu"] for a, b in zip(small, large, strict=True))
    lines.append("")
    lines.append(
        f"Ratio (target at most 12x): in-process wall {w1 / w0:.1f}x, CPU {c1 / c0:.1f}x "
        f"(median of interleaved pairs {paired:.1f}x), whole process {p1 / p0:.1f}x."
    )
    lines.append("")


def growth(lines: list[str], runs: int, quick: bool) -> None:
    lines.append("## Growth of mdpp-opt (build + F + every path), one worker process each")
    lines.append("")
    lines.append(
        "| obstacles | vertices | terminals | median s (wall / CPU) | CPU vs 300/20 | "
        "peak RSS MB (increase over imports) | tracemalloc peak MB | "
        "an n x n float matrix would be MB |"
    )
    lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|")
    by_vertices = [(100, 20), (300, 20), (1000, 20)] + ([] if quick else [(2000, 20)])
    by_terminals = [(1000, 50), (1000, 200)] + ([] if quick else [(1000, 100), (300, 200)])
    rows = {}
    for obstacles, terminals in sorted(set(by_vertices + by_terminals)):
        r = median_runs("mdpp-opt", obstacles, terminals, 1, runs)
        r["traced"] = measure("mdpp-opt", obstacles, terminals, 1, trace=True)["traced_mb"]
        rows[obstacles, terminals] = r
    reference = rows[300, 20]["cpu"]
    for (obstacles, terminals), r in rows.items():
        n = vertices(make_map(obstacles, terminals, 1))
        lines.append(
            f"| {obstacles} | {n} | {terminals} | {r['seconds']:.3f} / {r['cpu']:.3f} | "
            f"{r['cpu'] / reference:.1f}x | {r['rss_mb']:.0f} ({r['rss_delta_mb']:.0f}) | "
            f"{r['traced']:.0f} | {8 * n * n / 2**20:.0f} |"
        )
    lines.append("")


def radius_section(lines: list[str], runs: int) -> None:
    """A robot radius multiplies the corners (each obstacle corner becomes a fan)."""
    lines.append("## Robot radius: 300 obstacles, 20 terminals")
    lines.append("")
    lines.append("| robot radius | graph nodes | median s (wall / CPU) | CPU vs radius 0 |")
    lines.append("|---:|---:|---:|---:|")
    from mdpp_opt.geometry.freespace import build_free_space

    reference = None
    for radius in (0.0, 0.1, 0.3):
        r = median_runs("mdpp-opt", 300, 20, 1, runs, radius=radius)
        free = build_free_space(make_map(300, 20, 1, radius=radius))
        reference = reference or r["cpu"]
        lines.append(
            f"| {radius:g} | {len(free.corners) + len(free.pinches) + 20} | "
            f"{r['seconds']:.3f} / {r['cpu']:.3f} | {r['cpu'] / reference:.1f}x |"
        )
    lines.append("")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="skip pyvisgraph, fewer sizes")
    parser.add_argument("-o", "--output", type=Path, help="also write the report here")
    parser.add_argument("--worker", nargs=4, metavar=("TOOL", "OBSTACLES", "TERMINALS", "SEED"))
    parser.add_argument("--save")
    parser.add_argument("--trace", action="store_true")
    parser.add_argument("--radius", type=float, default=0.0)
    args = parser.parse_args()
    if args.worker:
        tool, obstacles, terminals, seed = args.worker
        args.tool, args.obstacles, args.terminals, args.seed = (
            tool, int(obstacles), int(terminals), int(seed)
        )  # fmt: skip
        worker(args)
        return
    import platform
    from importlib.metadata import version

    import shapely

    lines = [
        "# Geometry benchmark (benchmarks/geometry.py)",
        "",
        f"python {platform.python_version()}, shapely {shapely.__version__}, numpy "
        f"{np.__version__}, extremitypathfinder {version('extremitypathfinder')}, pyvisgraph "
        f"{version('pyvisgraph')}, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.1f} at start",
        "",
    ]
    warnings.simplefilter("ignore")  # extremitypathfinder warns on every query
    agreement_section(lines, args.quick)
    print("\n".join(lines), flush=True)
    head = head_to_head(lines, args.runs, pyvisgraph=not args.quick)
    print("\n".join(lines[-len(head) - 4 :]), flush=True)
    scale_target(lines, args.runs)
    print("\n".join(lines[-8:]), flush=True)
    growth(lines, args.runs, args.quick)
    radius_section(lines, args.runs)
    lines.append(f"Load average {os.getloadavg()[0]:.1f} at the end.")
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(report)


if __name__ == "__main__":
    main()
