"""Nav2 both ways: F over a route graph against scipy's Dijkstra, and writing a ROS 2 bag.

1. **F on a route graph** of 10,000 nodes (a 100 x 100 street lattice, 0.5 m blocks, each
   street two-way except every seventh one-way, some streets missing) with 100 terminals: the
   whole distance stage of a graph instance (:func:`mdpp_opt.geometry.graph_distances.
   graph_distance_matrix`: the adjacency from the graph's edges, Dijkstra from the terminal
   nodes, the reachability checks, F) against the bare peer, ``scipy.sparse.csgraph.dijkstra``
   from the same 100 nodes on a CSR matrix built beforehand. Target: within 2x.
2. **A 100,000-pose bag**: :func:`mdpp_opt.writers.ros2_bag.plan_to_mcap` of a plan whose path
   has 100,000 vertices (1,000 tasks), beside writing the same plan's JSON in the same run.
   Target: under 5 s.

Medians of ``--runs`` runs; the ratios are the figures to compare (the machines are shared)::

    python benchmarks/nav2.py > benchmarks/results/nav2.txt
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from mdpp_opt.geometry.graph_distances import graph_distance_matrix
from mdpp_opt.instance import Instance, Task
from mdpp_opt.plan import Leg, Plan
from mdpp_opt.readers import load_instance
from mdpp_opt.writers.plan_json import plan_to_json
from mdpp_opt.writers.ros2_bag import plan_to_mcap


def street_graph(side: int, rng: np.random.Generator) -> dict:
    """A ``side x side`` lattice of nodes as nav2_route GeoJSON (see the module notes)."""
    features = []
    for r in range(side):
        for c in range(side):
            features.append(
                {
                    "type": "Feature",
                    "properties": {"id": r * side + c},
                    "geometry": {"type": "Point", "coordinates": [0.5 * c, 0.5 * r]},
                }
            )
    edge = 0

    def add(a: int, b: int) -> None:
        nonlocal edge
        features.append(
            {
                "type": "Feature",
                "properties": {"id": edge, "startid": a, "endid": b},
                "geometry": {"type": "LineString", "coordinates": []},
            }
        )
        edge += 1

    for r in range(side):
        for c in range(side):
            here = r * side + c
            for neighbour, street in ((here + 1, r), (here + side, c)):
                if (neighbour == here + 1 and c == side - 1) or neighbour >= side * side:
                    continue
                if rng.random() < 0.05:
                    continue  # a missing street
                add(here, neighbour)
                if street % 7 != 3:
                    add(neighbour, here)
    return {"type": "FeatureCollection", "features": features}


def median_seconds(run: object, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        run()  # type: ignore[operator]
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def graph_benchmark(runs: int, folder: Path) -> tuple[str, float]:
    rng = np.random.default_rng(0)
    side = 100
    (folder / "streets.geojson").write_text(json.dumps(street_graph(side, rng)))
    for attempt in range(100):
        picks = rng.choice(side * side, size=100, replace=False)
        (folder / "round.json").write_text(
            json.dumps(
                {
                    "name": "streets",
                    "graph": "streets.geojson",
                    "start": {"node": int(picks[0])},
                    "tasks": [{"node": int(p)} for p in picks[1:]],
                }
            )
        )
        instance = load_instance(folder / "round.json")
        try:
            graph_distance_matrix(instance)
            break
        except Exception:  # a terminal on a dead-end one-way street: draw again
            if attempt == 99:
                raise
    graph = instance.graph
    assert graph is not None
    n = len(graph.node_ids)
    order = np.lexsort((graph.heads, graph.tails))
    tails, heads = graph.tails[order], graph.heads[order]
    adjacency = csr_array(
        (graph.lengths[order], heads, np.searchsorted(tails, np.arange(n + 1))), shape=(n, n)
    )
    nodes = np.unique([instance.graph_node(p) for p in instance.terminals])
    ours = median_seconds(lambda: graph_distance_matrix(instance), runs)
    peer = median_seconds(lambda: dijkstra(adjacency, directed=True, indices=nodes), runs)
    line = (
        f"F on a route graph: {n:,} nodes, {len(graph.edge_ids):,} directed edges,"
        f" {len(instance.terminals)} terminals\n"
        f"  mdpp graph_distance_matrix  {ours * 1e3:8.1f} ms (median of {runs})\n"
        f"  scipy dijkstra (peer)       {peer * 1e3:8.1f} ms\n"
        f"  ratio mdpp / scipy          {ours / peer:8.2f}  (target <= 2)\n"
    )
    return line, ours / peer


def bag_benchmark(runs: int) -> tuple[str, float]:
    rng = np.random.default_rng(1)
    vertices, tasks = 100_000, 1_000
    path = np.cumsum(rng.normal(scale=0.3, size=(vertices, 2)), axis=0)
    cuts = np.linspace(0, vertices - 1, tasks + 2).astype(int)
    points = [(float(x), float(y)) for x, y in path]
    legs = []
    stops: list[int | str] = ["start", *range(tasks), "end"]
    for k in range(tasks + 1):
        piece = tuple(points[cuts[k] : cuts[k + 1] + 1])
        legs.append(Leg(stops[k], stops[k + 1], 1.0, piece))
    instance = Instance(
        name="bag",
        start=points[0],
        end=points[-1],
        tasks=tuple(Task(points[c]) for c in cuts[1:-1]),
    )
    plan = Plan(
        "bag", "routing", "feasible", float(tasks + 1), None, tuple(range(tasks)), tuple(points),
        tuple(legs),
    )  # fmt: skip
    bag = median_seconds(lambda: plan_to_mcap(plan, instance, stamp_ns=0), runs)
    plain = median_seconds(lambda: plan_to_json(plan), runs)
    size = len(plan_to_mcap(plan, instance, stamp_ns=0))
    line = (
        f"ROS 2 bag of a {vertices:,}-vertex path and {tasks:,} waypoints"
        f" ({size / 2**20:.1f} MiB)\n"
        f"  plan_to_mcap                {bag:8.2f} s (median of {runs}; target < 5 s)\n"
        f"  plan JSON of the same plan  {plain:8.2f} s\n"
        f"  ratio bag / JSON            {bag / plain:8.2f}\n"
    )
    return line, bag


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        graph_line, ratio = graph_benchmark(args.runs, Path(folder))
    bag_line, seconds = bag_benchmark(max(1, args.runs // 2))
    sys.stdout.write(graph_line + "\n" + bag_line)
    return 0 if ratio <= 2 and seconds < 5 else 1


if __name__ == "__main__":
    raise SystemExit(main())
