"""The public API end to end: load_instance -> solve -> Plan, on the bundled examples."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from mdpp_opt import distance_matrix, load_instance, solve
from mdpp_opt.errors import SolverError
from mdpp_opt.writers.plan_json import plan_to_dict

INSTANCES = Path(__file__).resolve().parent.parent / "instances"


def polyline_length(points: tuple[tuple[float, float], ...]) -> float:
    xy = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


@pytest.mark.parametrize("name", ["paper.json", "warehouse.json"])
def test_plan_is_a_complete_route(name: str) -> None:
    instance = load_instance(INSTANCES / name)
    plan = solve(instance, time_limit=2)
    assert sorted(plan.order) == list(range(len(instance.tasks)))
    assert plan.path[0] == instance.start
    assert plan.path[-1] == instance.end
    assert plan.length == pytest.approx(polyline_length(plan.path), rel=1e-9)
    assert plan.length == pytest.approx(sum(leg.length for leg in plan.legs), rel=1e-12)
    stops = ["start", *plan.order, "end"]
    assert [leg.origin for leg in plan.legs] == stops[:-1]
    assert [leg.target for leg in plan.legs] == stops[1:]
    for leg in plan.legs:
        assert leg.length == pytest.approx(polyline_length(leg.path), rel=1e-9, abs=1e-12)
    for index in plan.order:
        assert instance.tasks[index].xy in plan.path
    assert set(plan.timings) == {"graph", "distances", "ordering", "total"}


def test_paper_like_map_matches_brute_force_over_all_orders() -> None:
    """The paper's own method: F by Dijkstra, then the shortest of all t! orders."""
    instance = load_instance(INSTANCES / "paper.json")
    matrix = distance_matrix(instance)
    import itertools

    f = matrix.distances
    t = len(instance.tasks)
    best = min(
        f[0, order[0] + 1]
        + sum(f[a + 1, b + 1] for a, b in itertools.pairwise(order))
        + f[order[-1] + 1, t + 1]
        for order in itertools.permutations(range(t))
    )
    plan = solve(instance, solver="enumerate")
    assert plan.status == "optimal"
    assert plan.length == pytest.approx(best, rel=1e-12)


def test_path_avoids_obstacle_interiors_and_keeps_the_radius() -> None:
    instance = load_instance(INSTANCES / "warehouse.json")
    plan = solve(instance, time_limit=2)
    path = shapely.LineString(plan.path)
    for ring in instance.obstacles:
        assert path.distance(shapely.Polygon(ring)) >= instance.robot_radius * (1 - 1e-9)


def test_plan_json_follows_the_contract() -> None:
    plan = solve(load_instance(INSTANCES / "paper.json"))
    data = json.loads(json.dumps(plan_to_dict(plan)))
    for key in ("instance", "solver", "status", "length", "lower_bound", "order", "path", "legs"):
        assert key in data
    assert data["status"] in {"optimal", "feasible"}
    assert data["legs"][0]["from"] == "start"
    assert data["legs"][-1]["to"] == "end"
    assert data["path"][0] == list(plan.path[0])


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(SolverError, match="unknown solver 'nope'"):
        solve(load_instance(INSTANCES / "paper.json"), solver="nope")


def test_non_positive_time_limit_is_refused() -> None:
    with pytest.raises(SolverError, match="time limit"):
        solve(load_instance(INSTANCES / "paper.json"), time_limit=-1)
