"""Map benchmark: mdpp-opt's F on ROS map_server maps against a grid planner, side by side.

Run by hand (never part of the test run)::

    python benchmarks/maps.py -o benchmarks/results/maps.txt    # every map, 5 runs each
    python benchmarks/maps.py --quick                            # 2 runs each
    python benchmarks/maps.py --maps freiburg_intel nav2_depot   # some of the maps

The peer is what a robotics user has today: 8-connected Dijkstra over the grid's cells,
``skimage.graph.MCP_Geometric(costs, fully_connected=True)`` (Nav2's NavFn does the same in
C++), run from every terminal, reading the cost at every other terminal's cell.

Instance per map (``--maps-dir``, default ``../shared/maps``; each folder's YAML):
``generate_map_instance(grid, 30, seed, 0.2)``: start = end (a closed round) and 30 tasks, so F
is 32 x 32 over 31 distinct terminals; robot radius 0.2 m.

Both tools plan in the same configuration space: the peer reads the map with mdpp's own
``read_map`` (same cell classes) and blocks exactly the cells mdpp blocks for the robot
(``_inflate(_raw_blocked(state, False), r / resolution)`` and the corner-contact separation,
which keeps terminal cells free as mdpp does); cost 1 on free cells, inf elsewhere.

Every timing is a fresh process, and the tools alternate within each round (mdpp first in even
rounds, the peer first in odd ones), so both see the same machine load:

- mdpp whole process: ``python -m mdpp_opt matrix inst.json -o F.npy`` (what ``mdpp matrix``
  runs), wall time and ``ru_maxrss`` of that child;
- mdpp in process: a worker that imports what the command imports, then times
  ``load_instance`` (map, grid extraction, free space) and ``distance_matrix``, and saves F;
- peer: a worker that imports skimage and mdpp's reader, then times reading the map, building
  the cost array and one ``find_costs`` per distinct terminal (one ``MCP_Geometric`` object,
  reused), and saves the costs; its whole process is timed from outside. Two ways, both
  timed: each search over the whole component (*every cell*), or stopping once every
  terminal cell is settled (``ends=``, ``find_all_ends=True``: *early stop*). Neither is
  faster on every map (checking the ends costs time on every step), so the ratios are also
  given against the faster one.

Leg quality (see the report's notes): F against the grid geodesic, between the same points.
Extraction: ``grid_free_space`` with the instance's terminals (as ``mdpp matrix`` calls it) for
r = 0 and r = 0.2, in fresh workers; ``tracemalloc`` peak in a separate run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

TASKS = 30
RADIUS = 0.2
SEED = 1
LONGER = 1e-9
"""A leg counts as longer than the geodesic when their ratio exceeds ``1 + LONGER`` (float
rounding of equal straight legs is about 1e-15)."""


# --------------------------------------------------------------------------- workers


def _report(data: dict) -> None:
    import resource

    data["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(data))


def worker_mdpp(instance_path: str, save: str) -> None:
    """mdpp in process: what ``mdpp matrix`` does after its imports."""
    import scipy.ndimage
    import scipy.spatial  # noqa: F401  (imported lazily by the extraction)

    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.readers import load_instance

    started, cpu = time.perf_counter(), time.process_time()
    instance = load_instance(instance_path)
    loaded = time.perf_counter()
    timings: dict[str, float] = {}
    matrix = distance_matrix(instance, timings=timings)
    np.save(save, matrix.distances)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    _report({"seconds": seconds, "cpu": cpu, "load": loaded - started, **timings})


def distinct_terminals(data: dict) -> np.ndarray:
    """Start, tasks and (when it differs from the start) end of an instance JSON."""
    points = [data["start"], *[t if isinstance(t, list) else t["xy"] for t in data["tasks"]]]
    if data["end"] != data["start"]:
        points.append(data["end"])
    return np.asarray(points, dtype=float)


def peer_costs(grid, points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The peer's cost array (padded by one cell, as mdpp's) and the terminals' cells in it."""
    from mdpp_opt.geometry.grid import (
        _inflate,
        _raw_blocked,
        _separate_corner_contacts,
        _terminal_cells,
    )

    blocked = _inflate(_raw_blocked(grid.state, False), radius / grid.resolution)
    lattice = grid.padded_lattice(points)
    _separate_corner_contacts(blocked, _terminal_cells(lattice, blocked.shape))
    cells = np.floor(lattice).astype(np.int64)
    return np.where(blocked, np.inf, 1.0), cells


def worker_peer(instance_path: str, save: str, full: bool) -> None:
    """The grid planner in process: read, cost array, one Dijkstra per distinct terminal."""
    import scipy.ndimage  # noqa: F401  (imported lazily by the inflation)
    from skimage.graph import MCP_Geometric

    from mdpp_opt.readers.rosmap import read_map

    started, cpu = time.perf_counter(), time.process_time()
    path = Path(instance_path)
    data = json.loads(path.read_text())
    grid = read_map(path.parent / data["map"])
    points = distinct_terminals(data)
    costs, cells = peer_costs(grid, points, float(data.get("robot_radius", 0.0)))
    ends = [tuple(int(v) for v in c) for c in cells]
    setup = time.perf_counter() - started
    mcp = MCP_Geometric(costs, fully_connected=True)
    cost = np.empty((len(cells), len(cells)))
    per_terminal = []
    for a, cell in enumerate(ends):
        at = time.perf_counter()
        if full:
            cumulative, _ = mcp.find_costs([cell])
        else:
            cumulative, _ = mcp.find_costs([cell], ends, find_all_ends=True)
        cost[a] = cumulative[cells[:, 0], cells[:, 1]]
        per_terminal.append(time.perf_counter() - at)
    np.save(save, cost * grid.resolution)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    _report({"seconds": seconds, "cpu": cpu, "setup": setup, "per_terminal": per_terminal})


def worker_extract(instance_path: str, radius: float, trace: bool) -> None:
    """``grid_free_space`` once, with the instance's terminals; its stats."""
    import tracemalloc

    import scipy.ndimage
    import scipy.spatial  # noqa: F401

    from mdpp_opt.geometry.grid import grid_free_space
    from mdpp_opt.readers import load_instance

    instance = load_instance(instance_path, check=False)
    terminals = np.asarray(instance.terminals, dtype=float)
    if trace:
        tracemalloc.start()
    free = grid_free_space(instance.grid, radius, instance.unknown_free, terminals)
    traced = tracemalloc.get_traced_memory()[1] / 2**20 if trace else None
    _report({**free.stats.as_dict(), "traced_mb": traced})


# --------------------------------------------------------------------------- measuring


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


LAUNCHER = """
import json, os, subprocess, sys, time
for line in sys.stdin:
    job = json.loads(line)
    with open(job["out"], "wb") as out, open(job["err"], "wb") as err:
        started = time.perf_counter()
        child = subprocess.Popen(job["command"], stdout=out, stderr=err, env=job["env"])
        _, status, usage = os.wait4(child.pid, 0)
        wall = time.perf_counter() - started
    code = os.waitstatus_to_exitcode(status)
    print(json.dumps({"wall": wall, "rss_kb": usage.ru_maxrss, "code": code}), flush=True)
"""
"""Runs every timed process. On Linux a child's ``ru_maxrss`` starts from the high-water mark
of the process that forked it, so the children are forked by this small process (about 10 MB),
never by the report's own process, which grew past 1 GB (the leg comparison on freiburg_intel)."""


class Launcher:
    """The launcher process: one command at a time, its wall time and ``ru_maxrss``."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", LAUNCHER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        self.folder = tempfile.TemporaryDirectory()

    def run(self, command: list[str]) -> dict:
        """Run ``command``; its wall time, ``ru_maxrss`` (MB) and last stdout line as JSON."""
        out, err = Path(self.folder.name, "out"), Path(self.folder.name, "err")
        job = {"command": command, "env": _env(), "out": str(out), "err": str(err)}
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(json.dumps(job) + "\n")
        self.process.stdin.flush()
        done = json.loads(self.process.stdout.readline())
        if done["code"]:
            raise RuntimeError(f"{' '.join(command)} failed ({done['code']}):\n{err.read_text()}")
        lines = out.read_text().strip().splitlines()
        report = json.loads(lines[-1]) if lines and lines[-1].startswith("{") else {}
        report["wall"] = done["wall"]
        report["child_rss_mb"] = done["rss_kb"] / 1024
        return report

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait()
        self.folder.cleanup()


_LAUNCHER: Launcher | None = None


def run_child(command: list[str]) -> dict:
    global _LAUNCHER
    if _LAUNCHER is None:
        _LAUNCHER = Launcher()
    return _LAUNCHER.run(command)


def _self(*args: str) -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), *args]


def mdpp_cli(instance: Path, save: Path) -> dict:
    return run_child([sys.executable, "-m", "mdpp_opt", "matrix", str(instance), "-o", str(save)])


def mdpp_inprocess(instance: Path, save: Path) -> dict:
    return run_child(_self("--worker", "mdpp", str(instance), "--save", str(save)))


def peer(instance: Path, save: Path, full: bool = False) -> dict:
    return run_child(
        _self("--worker", "peer", str(instance), "--save", str(save), *(["--full"] * full))
    )


def extract(instance: Path, radius: float, trace: bool = False) -> dict:
    return run_child(
        _self("--worker", "extract", str(instance), "--radius", str(radius), *(["--trace"] * trace))
    )


def median(values) -> float:
    return statistics.median(list(values))


# --------------------------------------------------------------------------- the report


def find_maps(folder: Path, names: list[str] | None) -> list[tuple[str, Path]]:
    found = {}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        yamls = sorted(sub.glob("*.yaml"))
        if yamls:
            found[sub.name] = yamls[0]
    if names:
        missing = [n for n in names if n not in found]
        if missing:
            raise SystemExit(f"no such map in {folder}: {', '.join(missing)} "
                             f"(have {', '.join(found)})")  # fmt: skip
        return [(n, found[n]) for n in names]
    return list(found.items())


def make_instance(yaml: Path, folder: Path, seed: int) -> tuple[Path, object]:
    from mdpp_opt.generate import generate_map_instance
    from mdpp_opt.readers.rosmap import read_map
    from mdpp_opt.writers.instance_json import instance_to_json

    grid = read_map(yaml)
    instance = generate_map_instance(grid, TASKS, seed, RADIUS)
    path = folder / f"{yaml.parent.name}.json"
    path.write_text(instance_to_json(instance, base=folder))
    return path, instance


def timing_rounds(instance: Path, tmp: Path, runs: int) -> dict:
    """``runs`` interleaved rounds of the four timed processes (reversed every other round)."""
    out: dict[str, list[dict]] = {"cli": [], "in": [], "peer": [], "full": []}
    jobs = {
        "cli": lambda: mdpp_cli(instance, tmp / "F-cli.npy"),
        "in": lambda: mdpp_inprocess(instance, tmp / "F-in.npy"),
        "peer": lambda: peer(instance, tmp / "D.npy"),
        "full": lambda: peer(instance, tmp / "D-full.npy", full=True),
    }
    order = ["cli", "peer", "in", "full"]
    for run in range(runs):
        for key in order if run % 2 == 0 else order[::-1]:
            out[key].append(jobs[key]())
    return {
        **out,
        "F": np.load(tmp / "F-cli.npy"),
        "F_in": np.load(tmp / "F-in.npy"),
        "D": np.load(tmp / "D.npy"),
        "D_full": np.load(tmp / "D-full.npy"),
    }


def leg_quality(instance, F: np.ndarray, D: np.ndarray) -> dict:
    """F against the grid geodesic (see the report's notes)."""
    from mdpp_opt.geometry import grid as grid_module
    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.instance import Task

    grid = instance.grid
    terminals = np.asarray(instance.terminals, dtype=float)
    k = len(terminals) - (1 if instance.closed else 0)  # distinct terminals (F's first k)
    points = terminals[:k]
    lattice = grid.padded_lattice(points)
    cells = np.floor(lattice).astype(np.int64) - 1  # unpadded
    cx, cy = grid.to_map(cells[:, 0] + 0.5, cells[:, 1] + 0.5)
    centres = [(float(x), float(y)) for x, y in zip(cx, cy, strict=True)]
    moved = dataclasses.replace(
        instance,
        start=centres[0],
        end=centres[0] if instance.closed else centres[-1],
        tasks=tuple(Task(p) for p in centres[1 : 1 + len(instance.tasks)]),
    )
    F_centre = distance_matrix(moved).distances[:k, :k]
    # The same, on the exact (unsimplified) outline: what the simplification costs.
    depth = grid_module.SIMPLIFY_DEPTH
    try:
        grid_module.SIMPLIFY_DEPTH = 0.0
        F_exact = distance_matrix(dataclasses.replace(moved)).distances[:k, :k]
    finally:
        grid_module.SIMPLIFY_DEPTH = depth
    offset = np.hypot(points[:, 0] - cx, points[:, 1] - cy)
    driven = D + offset[:, None] + offset[None, :]
    iu = np.triu_indices(k, 1)
    geo = D[iu]
    same_cell = geo == 0
    centre = F_centre[iu][~same_cell] / geo[~same_cell]
    real = F[:k, :k][iu] / driven[iu]
    longer = [
        (int(iu[0][p]), int(iu[1][p]), float(F_centre[iu][p]), float(geo[p]))
        for p in np.flatnonzero(~same_cell)
        if F_centre[iu][p] > geo[p] * (1 + LONGER)
    ]
    return {
        "pairs": len(geo),
        "same_cell": int(same_cell.sum()),
        "centre": centre,
        "real": real,
        "longer": longer,
        "equal": int(np.count_nonzero(np.abs(centre - 1) <= LONGER)),
        "longer_real": int(np.count_nonzero(real > 1 + LONGER)),
        "simplify_cost": float(np.max(F_centre - F_exact)),
        "simplify_gain": float(np.max(F_exact - F_centre)),
        "resolution": grid.resolution,
    }


def extraction(instance: Path, runs: int) -> dict:
    """Per radius: median stats over ``runs`` fresh workers, plus one traced run."""
    out = {}
    for radius in (0.0, RADIUS):
        reports = [extract(instance, radius) for _ in range(runs)]
        traced = extract(instance, radius, trace=True)
        stats = dict(reports[0])
        stats["seconds"] = median(r["seconds"] for r in reports)
        stats["traced_mb"] = traced["traced_mb"]
        out[radius] = stats
    return out


def fmt_s(x: float) -> str:
    return f"{x:.3f}" if x < 10 else f"{x:.2f}"


def build_report(args: argparse.Namespace) -> str:
    import platform
    from importlib.metadata import version

    import scipy
    import shapely
    import skimage

    maps = find_maps(args.maps_dir, args.maps)
    load_start = os.getloadavg()
    lines = [
        "# Map benchmark (benchmarks/maps.py)",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"shapely {shapely.__version__}, scikit-image {skimage.__version__}, Pillow "
        f"{version('pillow')}, {os.cpu_count()} CPUs, load average "
        f"{' / '.join(f'{v:.2f}' for v in load_start)} (1 / 5 / 15 min) at start",
        "",
        f"Instances: `generate_map_instance(grid, {TASKS}, seed={args.seed}, {RADIUS})` on each "
        f"map: start = end and {TASKS} tasks, so F is {TASKS + 2} x {TASKS + 2} over "
        f"{TASKS + 1} distinct terminals ({TASKS * (TASKS + 1) // 2} pairs); robot radius "
        f"{RADIUS} m. {args.runs} interleaved rounds per map (mdpp CLI, mdpp in process, peer; "
        "peer two ways; reversed every other round), each a fresh process. Peer: "
        "`MCP_Geometric(costs, fully_connected=True)`, one object reused, `find_costs([cell])` "
        "from each distinct terminal (*every cell*), or with `ends=` the terminal cells and "
        "`find_all_ends=True` (*early stop*), on the cells mdpp blocks for the robot (mdpp's "
        "`read_map`, `_inflate`, corner-contact separation); cost 1 on free cells, inf "
        "elsewhere.",
        "",
    ]
    print("\n".join(lines), flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for label, yaml in maps:
            path, instance = make_instance(yaml, tmp, args.seed)
            print(f"{label}: timing ({args.runs} rounds)...", file=sys.stderr, flush=True)
            timed = timing_rounds(path, tmp, args.runs)
            if not np.array_equal(timed["F"], timed["F_in"]):
                raise RuntimeError(f"{label}: the CLI's F and the worker's F differ")
            if not np.allclose(timed["D_full"], timed["D"], rtol=0, atol=1e-9):
                raise RuntimeError(f"{label}: the peer's costs depend on the early stop")
            print(f"{label}: legs and extraction...", file=sys.stderr, flush=True)
            legs = leg_quality(instance, timed["F"], timed["D"])
            extracted = extraction(path, args.extract_runs)
            results[label] = {
                "grid": instance.grid,
                "timed": timed,
                "legs": legs,
                "extract": extracted,
            }
    speed_section(lines, results, args.runs)
    scaling_section(lines, results)
    legs_section(lines, results)
    extraction_section(lines, results)
    load_end = os.getloadavg()
    lines.append(
        f"Load average {' / '.join(f'{v:.2f}' for v in load_end)} (1 / 5 / 15 min) at the end."
    )
    return "\n".join(lines) + "\n"


PEERS = {"peer": "early stop", "full": "every cell"}
"""The two ways of running the peer: each search stops once every terminal cell is settled
(``find_all_ends=True``), or runs over the whole component."""


def speed_section(lines: list[str], results: dict, runs: int) -> None:
    lines += [
        "## F over all terminals: mdpp matrix vs the grid planner",
        "",
        "Seconds, medians of the runs; in process as wall / CPU.",
        "",
        "| map | cells | reachable cells (r = 0.2) | mdpp in process (load + graph + "
        "distances) | mdpp whole process | peer, early stop: in process (setup + searches) | "
        "whole process | peer, every cell: in process | whole process |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    ratios = []
    for label, r in results.items():
        t = r["timed"]
        inproc = t["in"]
        m_in = median(x["seconds"] for x in inproc)
        row = [
            f"{label}",
            f"{r['grid'].cells:,}",
            f"{r['extract'][RADIUS]['kept_cells']:,}",
            f"{fmt_s(m_in)} / {fmt_s(median(x['cpu'] for x in inproc))} "
            f"({fmt_s(median(x['load'] for x in inproc))} + "
            f"{fmt_s(median(x['graph'] for x in inproc))} + "
            f"{fmt_s(median(x['distances'] for x in inproc))})",
            fmt_s(median(x["wall"] for x in t["cli"])),
        ]
        for key in PEERS:
            grid = t[key]
            search = median(sum(x["per_terminal"]) for x in grid)
            setup = f" ({fmt_s(median(x['setup'] for x in grid))} + {fmt_s(search)})"
            row += [
                f"{fmt_s(median(x['seconds'] for x in grid))} / "
                f"{fmt_s(median(x['cpu'] for x in grid))}" + (setup if key == "peer" else ""),
                fmt_s(median(x["wall"] for x in grid)),
            ]
        lines.append("| " + " | ".join(row) + " |")
        ratios.append((label, r["grid"].cells, t, m_in))
    lines += [
        "",
        "mdpp whole process: `python -m mdpp_opt matrix inst.json -o F.npy` (imports, reading "
        "the map, extraction, visibility graph, Dijkstra, writing F); in process: the same "
        "calls after the imports, *load* being the map, its extraction and the free space, "
        "*graph* the visibility graph. The F of the CLI equals the worker's. The peer's two "
        "ways give the same costs.",
        "",
        "| map | peer / mdpp in process (early stop / every cell) | peer / mdpp whole process "
        "(early stop / every cell) | faster peer / mdpp whole process, median of paired "
        "rounds | peak RSS MB: mdpp matrix / peer (early stop / every cell) |",
        "|---|---:|---:|---:|---:|",
    ]
    targets = []
    for label, cells, t, m_in in ratios:
        m_whole = median(x["wall"] for x in t["cli"])
        inside = [median(x["seconds"] for x in t[k]) / m_in for k in PEERS]
        whole = [median(x["wall"] for x in t[k]) / m_whole for k in PEERS]
        best = min(PEERS, key=lambda k: median(x["wall"] for x in t[k]))
        paired = median(p["wall"] / c["wall"] for p, c in zip(t[best], t["cli"], strict=True))
        rss = [max(x["child_rss_mb"] for x in t[k]) for k in ("cli", *PEERS)]
        lines.append(
            f"| {label} | {inside[0]:.2f}x / {inside[1]:.2f}x | {whole[0]:.2f}x / "
            f"{whole[1]:.2f}x | {paired:.2f}x ({PEERS[best]}) | {rss[0]:.0f} / {rss[1]:.0f} / "
            f"{rss[2]:.0f} |"
        )
        if cells >= 500_000:
            targets.append((label, cells, min(whole)))
    lines += [
        "",
        f"{runs} runs of each, interleaved. Peak RSS: `ru_maxrss` of each process (largest "
        "over the runs).",
        "",
    ]
    for label, cells, ratio in targets:
        verdict = "met" if ratio >= 5 else "NOT met"
        lines.append(
            f"Target (maps of at least 500,000 cells: mdpp at least 5x faster than the faster "
            f"peer, whole process): {label} ({cells:,} cells) {ratio:.2f}x, {verdict}."
        )
    if targets:
        lines.append("")


def scaling_section(lines: list[str], results: dict) -> None:
    lines += [
        "## How the peer scales per terminal",
        "",
        "| map | reachable cells | setup s | s / terminal, early stop: median (min - max) | "
        "s / terminal, every cell: median (min - max) | us per reachable cell and terminal "
        "(every cell) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, r in results.items():
        t = r["timed"]
        reachable = r["extract"][RADIUS]["kept_cells"]
        cols = []
        for key in PEERS:
            every = [s for x in t[key] for s in x["per_terminal"]]
            cols.append(f"{median(every):.4f} ({min(every):.4f} - {max(every):.4f})")
        full = median(s for x in t["full"] for s in x["per_terminal"])
        lines.append(
            f"| {label} | {reachable:,} | {median(x['setup'] for x in t['peer']):.3f} | "
            f"{cols[0]} | {cols[1]} | {1e6 * full / reachable:.2f} |"
        )
    lines += [
        "",
        "Per terminal: every search of every run. The peer's time is one search per distinct "
        "terminal, each over (nearly) the whole reachable component: it grows linearly with "
        "the terminals and with the map's free cells. mdpp's time is mostly the visibility "
        "graph, built once for all terminals.",
        "",
    ]


def legs_section(lines: list[str], results: dict) -> None:
    lines += [
        "## Leg quality: F against the grid geodesic",
        "",
        "| map | pairs | same cell | F / geodesic, cell centres: median (min - worst) | "
        "equal | longer | F / grid route, real points: median (worst) | "
        "F simplified - F exact outline, max m |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    listed = []
    for label, r in results.items():
        q = r["legs"]
        c, real = q["centre"], q["real"]
        lines.append(
            f"| {label} | {q['pairs']} | {q['same_cell']} | {np.median(c):.4f} "
            f"({c.min():.4f} - {c.max():.4f}) | {q['equal']} | {len(q['longer'])} | "
            f"{np.median(real):.4f} ({real.max():.4f}) | {q['simplify_cost']:.1e} |"
        )
        listed += [(label, q["resolution"], *pair) for pair in q["longer"]]
    lines += [
        "",
        "How the comparison is made fair. MCP measures between cell centres, mdpp between the "
        "sampled points (anywhere in their cells), so two comparisons:",
        "",
        "- *Cell centres* (the requirement): mdpp is run a second time, in process, with every "
        "terminal moved to the centre of its cell (same cells, so the same blocked cells and "
        "corner separation), and that F is divided by the MCP cost times the resolution: both "
        "are distances between the same two points in the same free cells. Any-angle paths "
        "can be shorter than 8-connected ones by at most cos(22.5 deg) = 0.9239 (a straight "
        "leg at 22.5 degrees); a ratio above 1 would mean mdpp's leg is longer than the grid's. "
        "*Equal* (within 1e-9): straight legs along a row, a column or a diagonal, the same "
        "segment for both; *longer*: above 1 + 1e-9.",
        "- *Real points*: the F that `mdpp matrix` wrote, divided by the route a grid planner "
        "user would drive between the same points: from the point straight to its cell centre "
        "(inside one free cell), the 8-connected path, then to the other point.",
        "",
        "Last column: the cell-centre F on the exact outline along the cell edges "
        "(`SIMPLIFY_DEPTH` set to 0 for this one run) against the simplified outline mdpp "
        "plans on: the length the conservative simplification (chords cut at most one cell of "
        "free space) adds to any leg. Pairs of terminals in one cell (geodesic 0) are left out "
        "of the centre ratio.",
        "",
    ]
    if listed:
        lines += [
            "Legs longer than the geodesic (ratio above 1 + 1e-9):",
            "",
            "| map | pair | F m | geodesic m | excess, cells |",
            "|---|---|---:|---:|---:|",
        ]
        for label, resolution, i, j, f, g in listed:
            lines.append(f"| {label} | {i}-{j} | {f:.4f} | {g:.4f} | {(f - g) / resolution:.3f} |")
        lines.append("")
    else:
        lines += ["No leg is longer than the grid geodesic on any map.", ""]


def extraction_section(lines: list[str], results: dict) -> None:
    lines += [
        "## Extraction (grid_free_space with the instance's terminals)",
        "",
        "| map | r m | cells | blocked for the robot | components | kept cells | rings | "
        "vertices before / after | reflex before / after | median s | tracemalloc peak MB | "
        "repaired |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for label, r in results.items():
        for radius, s in r["extract"].items():
            lines.append(
                f"| {label} | {radius:g} | {s['cells']:,} | {s['blocked_for_robot']:,} | "
                f"{s['components']:,} | {s['kept_cells']:,} | {s['rings']:,} | "
                f"{s['vertices_before']:,} / {s['vertices_after']:,} | "
                f"{s['reflex_before']:,} / {s['reflex_after']:,} | {s['seconds']:.3f} | "
                f"{s['traced_mb']:.1f} | {'yes' if s['repaired'] else 'no'} |"
            )
    lines += [
        "",
        "`ExtractionStats.seconds` (reading the map excluded), median over fresh workers; "
        "`tracemalloc` peak of that call in a separate worker. *Repaired*: chords of different "
        "rings met and the outline was intersected with the exact one.",
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, help="timed rounds per map (default 5, --quick 2)")
    parser.add_argument("--quick", action="store_true", help="fewer runs")
    parser.add_argument("--maps", nargs="+", metavar="NAME", help="only these map folders")
    parser.add_argument("--maps-dir", type=Path, default=ROOT.parent / "shared" / "maps")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("-o", "--output", type=Path, help="also write the report here")
    parser.add_argument("--worker", nargs=2, metavar=("KIND", "INSTANCE"), help=argparse.SUPPRESS)
    parser.add_argument("--save", help=argparse.SUPPRESS)
    parser.add_argument("--radius", type=float, default=RADIUS, help=argparse.SUPPRESS)
    parser.add_argument("--trace", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--full", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        kind, instance = args.worker
        if kind == "mdpp":
            worker_mdpp(instance, args.save)
        elif kind == "peer":
            worker_peer(instance, args.save, args.full)
        else:
            worker_extract(instance, args.radius, args.trace)
        return
    args.runs = args.runs or (2 if args.quick else 5)
    args.extract_runs = args.runs
    try:
        report = build_report(args)
    finally:
        if _LAUNCHER is not None:
            _LAUNCHER.close()
    print(report)
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(report)


if __name__ == "__main__":
    main()
