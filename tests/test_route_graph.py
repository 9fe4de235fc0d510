"""Route graphs (nav2_route GeoJSON): the reader's rules, F over directed edges, legs with ids,
every solver on the asymmetric F, and the refusals."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt import load_instance, solve
from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from mdpp_opt.geometry.distances import distance_matrix
from tests.cli_support import one_error_line

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "instances" / "turtlebot3-graph.json"


def graph_document(
    points: list[tuple[float, float]],
    edges: list[tuple[int, int] | tuple[int, int, float]],
    node_ids: list[int] | None = None,
) -> dict:
    """A nav2_route GeoJSON document: nodes ``node_ids`` (default 100 + index) at ``points``,
    edges ``(tail, head[, cost])`` by node position, edge ids 1000 + index."""
    ids = node_ids or [100 + i for i in range(len(points))]
    features = [
        {
            "type": "Feature",
            "properties": {"id": ids[i]},
            "geometry": {"type": "Point", "coordinates": list(p)},
        }
        for i, p in enumerate(points)
    ]
    for number, edge in enumerate(edges):
        tail, head = edge[0], edge[1]
        properties = {"id": 1000 + number, "startid": ids[tail], "endid": ids[head]}
        if len(edge) == 3:
            properties["cost"] = edge[2]
        features.append(
            {
                "type": "Feature",
                "properties": properties,
                "geometry": {
                    "type": "MultiLineString",
                    "coordinates": [[list(points[tail]), list(points[head])]],
                },
            }
        )
    return {"type": "FeatureCollection", "name": "test", "features": features}


def write_instance(folder: Path, graph: dict, **fields: object) -> Path:
    (folder / "graph.geojson").write_text(json.dumps(graph))
    path = folder / "instance.json"
    path.write_text(json.dumps({"name": "g", "graph": "graph.geojson", **fields}))
    return path


def random_directed_graph(rng: np.random.Generator, n: int) -> tuple[list, list]:
    """A strongly connected directed graph: a one-way ring (so every node reaches every other)
    plus random one-way chords, some parallel, some of zero or explicit cost."""
    points = [(float(x), float(y)) for x, y in rng.uniform(0, 10, size=(n, 2))]
    edges: list = [(i, (i + 1) % n) for i in range(n)]
    for _ in range(2 * n):
        a, b = (int(v) for v in rng.integers(0, n, size=2))
        if a == b:
            continue
        kind = rng.integers(0, 3)
        if kind == 0:
            edges.append((a, b))
        elif kind == 1:
            edges.append((a, b, float(rng.uniform(0, 3))))
        else:
            edges.append((a, b, 0.0))
    return points, edges


def floyd_warshall(n: int, points: list, edges: list) -> np.ndarray:
    """All-pairs shortest directed distances, independently of scipy."""
    d = np.full((n, n), math.inf)
    np.fill_diagonal(d, 0.0)
    for edge in edges:
        a, b = edge[0], edge[1]
        w = edge[2] if len(edge) == 3 else math.dist(points[a], points[b])
        d[a, b] = min(d[a, b], w)
    for k in range(n):
        d = np.minimum(d, d[:, k : k + 1] + d[k : k + 1, :])
    return d


# --- the reader ----------------------------------------------------------------------------


BAD_GRAPHS = {
    "no nodes": (
        {"type": "FeatureCollection", "features": []},
        "has no nodes",
    ),
    "no edges": (
        graph_document([(0, 0), (1, 0)], []),
        "has no edges",
    ),
    "edge names a missing node": (
        {
            **graph_document([(0, 0), (1, 0)], [(0, 1)]),
            "features": [
                *graph_document([(0, 0), (1, 0)], [(0, 1)])["features"],
                {
                    "type": "Feature",
                    "properties": {"id": 7, "startid": 100, "endid": 555},
                    "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]},
                },
            ],
        },
        "edge 7 ends at node 555, which the graph does not have",
    ),
    "duplicate node id": (
        graph_document([(0, 0), (1, 0), (2, 0)], [(0, 1)], node_ids=[4, 5, 4]),
        "node id 4 appears twice (features 0 and 2)",
    ),
    "duplicate edge id": (
        {
            "type": "FeatureCollection",
            "features": [
                *graph_document([(0, 0), (1, 0)], [(0, 1)])["features"],
                {
                    "type": "Feature",
                    "properties": {"id": 1000, "startid": 101, "endid": 100},
                    "geometry": {"type": "LineString", "coordinates": [[1, 0], [0, 0]]},
                },
            ],
        },
        "edge id 1000 appears twice",
    ),
    "node id is a bool": (
        graph_document([(0, 0), (1, 0)], [(0, 1)], node_ids=[True, 3]),  # type: ignore[list-item]
        "id must be a whole number",
    ),
    "negative cost": (
        graph_document([(0, 0), (1, 0)], [(0, 1, -1.0)]),
        "edge 1000 cost must be a finite number of at least 0",
    ),
    "edge without startid": (
        {
            "type": "FeatureCollection",
            "features": [
                *graph_document([(0, 0), (1, 0)], [(0, 1)])["features"][:2],
                {
                    "type": "Feature",
                    "properties": {"id": 9, "endid": 100},
                    "geometry": {"type": "LineString", "coordinates": [[1, 0], [0, 0]]},
                },
            ],
        },
        "edge 9 has no 'startid'",
    ),
    "node in another frame": (
        {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {"id": 1, "frame": "odom"},
                    "geometry": {"type": "Point", "coordinates": [0, 0]},
                },
                *graph_document([(0, 0), (1, 0)], [(0, 1)])["features"],
            ],
        },
        "node 1 is in frame 'odom'",
    ),
    "not a feature collection": ({"type": "Feature"}, "must be a GeoJSON FeatureCollection"),
}


@pytest.mark.parametrize("case", sorted(BAD_GRAPHS))
def test_bad_graphs_are_refused_by_name(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document, fragment = BAD_GRAPHS[case]
    path = write_instance(tmp_path, document, start=[0, 0], tasks=[[1, 0]])
    out = tmp_path / "out"
    out.mkdir()
    assert main(["solve", str(path), "-o", str(out / "plan.json")]) == 2
    line = one_error_line(capsys)
    assert "graph graph.geojson" in line and fragment in line, line
    assert list(out.iterdir()) == []


def test_other_geometries_are_ignored_as_upstream(tmp_path: Path) -> None:
    document = graph_document([(0, 0), (1, 0)], [(0, 1), (1, 0)])
    document["features"].append(
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": []}}
    )
    instance = load_instance(write_instance(tmp_path, document, start=[0, 0], tasks=[[1, 0]]))
    assert instance.graph is not None and len(instance.graph.node_ids) == 2


@pytest.mark.parametrize(
    ("fields", "fragment"),
    [
        ({"map": "m.yaml"}, "an instance on a route graph has no 'map'"),
        ({"obstacles": [[[0, 0], [1, 0], [1, 1]]]}, "has no 'obstacles'"),
        ({"robot_radius": 0.2}, "robot_radius has no meaning on a route graph"),
        ({"tasks": [{"node": 999}]}, "task 0: node 999 is not in graph graph.geojson"),
        ({"start": {"node": 100, "x": 1}}, "start: unknown field 'x' beside 'node'"),
    ],
)
def test_graph_instance_refusals(
    fields: dict, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document = graph_document([(0, 0), (1, 0)], [(0, 1), (1, 0)])
    path = write_instance(tmp_path, document, **{"start": [0, 0], "tasks": [[1, 0]], **fields})
    assert main(["validate", str(path)]) == 2
    assert fragment in one_error_line(capsys)


# --- F over directed edges -----------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_f_equals_floyd_warshall_on_random_directed_graphs(seed: int, tmp_path: Path) -> None:
    rng = np.random.default_rng(seed)
    n = 14
    points, edges = random_directed_graph(rng, n)
    terminals = [int(v) for v in rng.choice(n, size=7, replace=False)]
    path = write_instance(
        tmp_path,
        graph_document(points, edges),
        start={"node": 100 + terminals[0]},
        end={"node": 100 + terminals[1]},
        tasks=[{"node": 100 + t} for t in terminals[2:]],
    )
    instance = load_instance(path)
    matrix = distance_matrix(instance)
    expected = floyd_warshall(n, points, edges)
    order = [terminals[0], *terminals[2:], terminals[1]]
    want = expected[np.ix_(order, order)]
    # Arcs into the start and out of the end are never driven: F only needs to be finite there.
    used = np.ones_like(want, dtype=bool)
    used[:, 0] = False
    used[-1, :] = False
    np.fill_diagonal(used, True)
    np.testing.assert_allclose(matrix.distances[used], want[used], rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(matrix.distances))
    # Every leg is a chain of the graph's own edges, tail to head, whose lengths sum to F.
    lengths = {
        1000 + i: (e[2] if len(e) == 3 else math.dist(points[e[0]], points[e[1]]))
        for i, e in enumerate(edges)
    }
    ends = {1000 + i: (100 + e[0], 100 + e[1]) for i, e in enumerate(edges)}
    for i, j in itertools.permutations(range(len(order)), 2):
        if not used[i, j]:
            continue
        nodes, leg_edges = matrix.leg_ids(i, j)
        assert nodes[0] == 100 + order[i] and nodes[-1] == 100 + order[j]
        assert [ends[e] for e in leg_edges] == list(itertools.pairwise(nodes))
        assert math.isclose(
            sum(lengths[e] for e in leg_edges),
            matrix.distances[i, j],
            rel_tol=1e-12,
            abs_tol=1e-12,
        )


def test_two_way_graph_gives_exactly_symmetric_f() -> None:
    instance = load_instance(BUNDLED)
    matrix = distance_matrix(instance)
    assert np.array_equal(matrix.distances, matrix.distances.T)


def test_one_way_corridor_makes_f_asymmetric(tmp_path: Path) -> None:
    # A square driven one way round: going back to the previous corner takes three sides.
    points = [(0, 0), (1, 0), (1, 1), (0, 1)]
    path = write_instance(
        tmp_path,
        graph_document(points, [(0, 1), (1, 2), (2, 3), (3, 0)]),
        start={"node": 100},
        tasks=[{"node": 101}, {"node": 102}, {"node": 103}],
    )
    matrix = distance_matrix(load_instance(path))
    assert matrix.distances[1, 2] == pytest.approx(1.0)
    assert matrix.distances[2, 1] == pytest.approx(3.0)
    plan = solve(load_instance(path), solver="enumerate")
    assert plan.order == (0, 1, 2) and plan.length == pytest.approx(4.0)


# --- every solver on the asymmetric F --------------------------------------------------------


def brute_force(cost: np.ndarray, start: int, end: int, tasks: list[int]) -> float:
    return min(
        sum(cost[a, b] for a, b in itertools.pairwise([start, *order, end]))
        for order in itertools.permutations(tasks)
    )


@pytest.mark.parametrize("seed", range(2))
def test_every_solver_reaches_the_optimum_on_a_directed_graph(seed: int, tmp_path: Path) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 16
    points, edges = random_directed_graph(rng, n)
    picks = [int(v) for v in rng.choice(n, size=9, replace=False)]
    closed = seed % 2 == 0
    fields: dict = {
        "start": {"node": 100 + picks[0]},
        "tasks": [{"node": 100 + p} for p in picks[2:]],
    }
    if not closed:
        fields["end"] = {"node": 100 + picks[1]}
    instance = load_instance(write_instance(tmp_path, graph_document(points, edges), **fields))
    matrix = distance_matrix(instance)
    k = matrix.size
    optimum = brute_force(matrix.distances, 0, k - 1, list(range(1, k - 1)))
    for solver in ("enumerate", "held-karp", "cp-sat", "routing", "auto"):
        plan = solve(instance, solver=solver, time_limit=1, seed=0)
        assert plan.length == pytest.approx(optimum, rel=1e-9), solver
        # The plan's legs chain along the graph: each starts where the last ended.
        for before, after in itertools.pairwise(plan.legs):
            assert before.nodes[-1] == after.nodes[0]
        assert sum(leg.length for leg in plan.legs) == pytest.approx(plan.length)


def test_fleet_solvers_agree_on_a_directed_graph(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    n = 14
    points, edges = random_directed_graph(rng, n)
    picks = [int(v) for v in rng.choice(n, size=8, replace=False)]
    path = write_instance(
        tmp_path,
        graph_document(points, edges),
        robots=[
            {"id": "a", "start": {"node": 100 + picks[0]}},
            {"id": "b", "start": {"node": 100 + picks[1]}, "end": {"node": 100 + picks[2]}},
        ],
        tasks=[{"node": 100 + p} for p in picks[3:]],
    )
    instance = load_instance(path)
    values = {}
    for solver in ("enumerate", "held-karp", "cp-sat", "routing"):
        plan = solve(instance, solver=solver, time_limit=1, seed=0)
        values[solver] = (plan.makespan, plan.length)
        for route in plan.routes:
            for before, after in itertools.pairwise(route.legs):
                assert before.nodes[-1] == after.nodes[0]
    exact = values["enumerate"]
    for solver, value in values.items():
        assert value[0] == pytest.approx(exact[0], rel=1e-9), (solver, values)


# --- reachability and snapping --------------------------------------------------------------


def test_a_task_that_cannot_reach_the_end_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Node 102 is a dead end: edges lead into it, none out.
    points = [(0, 0), (1, 0), (2, 0)]
    path = write_instance(
        tmp_path,
        graph_document(points, [(0, 1), (1, 0), (1, 2)]),
        start={"node": 100},
        tasks=[{"node": 101}, {"node": 102}],
    )
    assert main(["solve", str(path)]) == 2
    line = one_error_line(capsys)
    assert "(node 100) cannot be reached from task 1 (node 102)" in line, line


def test_a_task_nobody_can_reach_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    points = [(0, 0), (1, 0), (2, 0)]
    path = write_instance(
        tmp_path,
        graph_document(points, [(0, 1), (1, 0), (2, 1)]),
        start={"node": 100},
        tasks=[{"node": 102}],
    )
    assert main(["validate", str(path)]) == 2
    assert "task 0 (node 102) cannot be reached from start (node 100)" in one_error_line(capsys)


def test_points_snap_to_the_nearest_node_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    points = [(0, 0), (1, 0), (1, 1)]
    path = write_instance(
        tmp_path,
        graph_document(points, [(0, 1), (1, 0), (1, 2), (2, 1)]),
        start=[0.1, -0.1],
        tasks=[[1, 1], [0.9, 0.2]],
    )
    assert main(["solve", str(path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "warning: start at (0.1, -0.1) is 0.141 from the nearest node of graph graph.geojson:"
        " planned from node 100 at (0, 0)",
        "warning: task 1 at (0.9, 0.2) is 0.224 from the nearest node of graph graph.geojson:"
        " planned from node 101 at (1, 0)",
    ]
    instance = load_instance(path)
    assert instance.start == (0.0, 0.0) and instance.tasks[1].xy == (1.0, 0.0)


def test_bundled_graph_instance_plans_with_ids_on_every_leg(tmp_path: Path) -> None:
    plan_file = tmp_path / "plan.json"
    assert main(["solve", str(BUNDLED), "-o", str(plan_file), "-q"]) == 0
    plan = json.loads(plan_file.read_text())
    graph = json.loads((ROOT / "instances" / "graphs" / "turtlebot3_graph.geojson").read_text())
    edge_ends = {
        f["properties"]["id"]: (f["properties"]["startid"], f["properties"]["endid"])
        for f in graph["features"]
        if f["geometry"]["type"] != "Point"
    }
    assert plan["status"] == "optimal"
    for leg in plan["legs"]:
        assert [edge_ends[e] for e in leg["edges"]] == list(itertools.pairwise(leg["nodes"]))
    assert plan["legs"][0]["nodes"][0] == 3 and plan["legs"][-1]["nodes"][-1] == 3
    # The plan reads back with its ids (mdpp plot --plan uses this reader).
    from mdpp_opt.readers.plan_json import load_plan

    again = load_plan(plan_file, load_instance(BUNDLED))
    assert [leg.nodes for leg in again.legs] == [tuple(leg["nodes"]) for leg in plan["legs"]]


def test_graph_file_cannot_be_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document = graph_document([(0, 0), (1, 0)], [(0, 1), (1, 0)])
    path = write_instance(tmp_path, document, start=[0, 0], tasks=[[1, 0]])
    before = (tmp_path / "graph.geojson").read_text()
    assert main(["solve", str(path), "-o", str(tmp_path / "graph.geojson")]) == 2
    assert "is the input file 'graph.geojson' itself" in one_error_line(capsys)
    assert (tmp_path / "graph.geojson").read_text() == before


def test_reader_rejects_huge_ids() -> None:
    from mdpp_opt.readers.route_graph import route_graph_from_mapping

    document = graph_document([(0, 0), (1, 0)], [(0, 1)], node_ids=[2**40, 1])
    with pytest.raises(InstanceError, match="from 0 to 4294967295"):
        route_graph_from_mapping(document, "g.geojson")
