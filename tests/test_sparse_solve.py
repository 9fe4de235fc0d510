"""Long task lists end to end: the sparse F, its ordering, the plan contract and the refusals.

Most cases lower the sparse threshold (``DENSE_MAX_TASKS``) so that a few hundred tasks take
the sparse path and can be compared with the dense one on the same instance; one runs a list
above the real threshold through the command line.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import threading
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.cli import main
from mdpp_opt.errors import SolverError
from mdpp_opt.generate import generate_instance
from mdpp_opt.ordering.result import Incumbent
from mdpp_opt.ordering.stop import Stop, StopRequest
from mdpp_opt.solve import solve

limits = importlib.import_module("mdpp_opt.pipeline.limits")  # the size rules solve() applies


@pytest.fixture
def low_threshold(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "DENSE_MAX_TASKS", 100)


def polyline_length(points: object) -> float:
    array = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(array, axis=0).T).sum()) if len(array) > 1 else 0.0


@pytest.mark.usefixtures("low_threshold")
def test_a_long_list_is_planned_over_the_sparse_f_as_well_as_over_the_dense_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    instance = generate_instance(8, 300, seed=3, kind="nonconvex")
    plan = solve(instance, time_limit=3.0)
    assert plan.solver == "auto/routing"
    assert sorted(plan.order) == list(range(300))
    assert plan.path[0] == instance.start and plan.path[-1] == instance.end
    # Every leg's geometry has the length the plan gives it, and they add up.
    for leg in plan.legs:
        assert polyline_length(leg.path) == pytest.approx(leg.length, rel=1e-9)
    assert plan.length == pytest.approx(sum(leg.length for leg in plan.legs), rel=1e-12)
    assert polyline_length(plan.path) == pytest.approx(plan.length, rel=1e-9)
    # The dense pipeline on the same instance: the sparse route is as good, and the sparse
    # bound stays below the dense route (which is no shorter than the optimum).
    monkeypatch.setattr(limits, "DENSE_MAX_TASKS", 5_000)
    dense = solve(instance, time_limit=3.0)
    assert dense.solver == "auto/routing" and dense.lower_bound is not None
    assert plan.length <= 1.02 * dense.length
    assert plan.lower_bound is not None and plan.lower_bound <= dense.length
    assert plan.lower_bound >= 0.9 * dense.lower_bound


@pytest.mark.usefixtures("low_threshold")
def test_a_closed_round_over_the_sparse_f() -> None:
    instance = generate_instance(8, 200, seed=4, kind="warehouse", robot_radius=0.2)
    instance = dataclasses.replace(instance, end=instance.start)
    plan = solve(instance, time_limit=2.0)
    assert sorted(plan.order) == list(range(200))
    assert plan.path[0] == plan.path[-1] == instance.start
    assert plan.lower_bound is not None and plan.lower_bound <= plan.length


@pytest.mark.usefixtures("low_threshold")
def test_a_stop_request_returns_the_best_route_so_far() -> None:
    instance = generate_instance(8, 400, seed=5, kind="nonconvex")
    request = StopRequest()
    incumbent = Incumbent()
    timer = threading.Timer(1.5, request.set)
    timer.start()
    try:
        plan = solve(instance, time_limit=60.0, stop=Stop(requests=(request,)), incumbent=incumbent)
    finally:
        timer.cancel()
    assert plan.status == "feasible"
    assert sorted(plan.order) == list(range(400))
    assert plan.timings["ordering"] < 30.0  # stopped, not run to its 60 s
    best = incumbent.best
    assert best is not None and best.length == pytest.approx(plan.length, rel=1e-9)


@pytest.mark.usefixtures("low_threshold")
def test_the_progress_says_how_long_the_search_takes_before_it_starts(
    caplog: pytest.LogCaptureFixture,
) -> None:
    from mdpp_opt.ordering.sparse.sparse_routing import default_time_limit

    instance = generate_instance(4, 150, seed=6, kind="convex")
    with caplog.at_level(logging.INFO, logger="mdpp_opt"):
        solve(instance, time_limit=1.0)
        note = [r.getMessage() for r in caplog.records if "ordering" in r.getMessage()]
        assert any("time limit 1 s" in message for message in note), note
    seconds = default_time_limit(152)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="mdpp_opt"):
        request = StopRequest()
        timer = threading.Timer(0.5, request.set)
        timer.start()
        try:
            solve(instance, stop=Stop(requests=(request,)))
        finally:
            timer.cancel()
        note = [r.getMessage() for r in caplog.records if "ordering" in r.getMessage()]
    assert any(f"about {seconds:.0f} s" in message for message in note), note


def test_a_list_above_the_dense_size_is_solved_through_the_command_line(tmp_path: Path) -> None:
    source = tmp_path / "long.json"
    args = ["--obstacles", "6", "--tasks", "5200", "--seed", "7", "--kind", "nonconvex"]
    assert main(["generate", *args, "-o", str(source), "-q"]) == 0
    plan_file = tmp_path / "plan.json"
    code = main(["solve", str(source), "--time-limit", "3", "-o", str(plan_file), "-q"])
    assert code == 0
    plan = json.loads(plan_file.read_text())
    assert sorted(plan["order"]) == list(range(5_200))
    assert plan["lower_bound"] is not None and plan["lower_bound"] <= plan["length"]
    assert plan["gap"] is not None
    assert polyline_length(plan["path"]) == pytest.approx(plan["length"], rel=1e-9)


def _refused(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    data: dict,
    *options: str,
) -> str:
    """Run ``solve`` on ``data``; check it is refused before any geometry, nothing written."""

    def no_geometry(*args: object, **kwargs: object) -> None:
        raise AssertionError("distances were started for a refused instance")

    dense = importlib.import_module("mdpp_opt.geometry.distances")
    monkeypatch.setattr(dense, "distance_matrix", no_geometry)
    sparse = importlib.import_module("mdpp_opt.geometry.sparse_distances")
    monkeypatch.setattr(sparse, "sparse_distances", no_geometry)
    (tmp_path / "long.json").write_text(json.dumps(data))
    out = tmp_path / "plan.json"
    code = main(["solve", str(tmp_path / "long.json"), "-o", str(out), *options])
    err = capsys.readouterr().err.splitlines()
    assert code == 2
    assert len(err) == 1, err
    assert not out.exists()
    return err[0]


def _tasks(count: int) -> list[list[float]]:
    return np.random.default_rng(0).uniform(1, 1000, (count, 2)).round(3).tolist()


def test_a_fleet_above_the_dense_size_is_refused_with_the_memory_it_needs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    data = {"robots": [{"start": [0, 0]}, {"start": [1000, 1000]}], "tasks": _tasks(5_001)}
    error = _refused(tmp_path, capsys, monkeypatch, data)
    assert "5,001 tasks is more than the 5,000 a fleet plan takes" in error
    assert "0.2 GiB" in error


def test_an_exact_solver_above_the_dense_size_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    data = {"start": [0, 0], "tasks": _tasks(5_001)}
    error = _refused(tmp_path, capsys, monkeypatch, data, "--solver", "held-karp")
    assert "solver 'held-karp' needs the dense distance matrix" in error
    assert "use auto or routing" in error


def test_a_list_the_memory_cannot_hold_is_refused_with_the_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "_physical_memory", lambda: 2**30)  # a 1 GiB machine
    data = {"start": [0, 0], "tasks": _tasks(200_000)}
    error = _refused(tmp_path, capsys, monkeypatch, data)
    need = limits.sparse_memory(200_002) / 2**30
    assert f"200,000 tasks would need about {need:.1f} GiB of memory" in error
    assert "this machine's 1.0 GiB" in error


def test_check_size_lets_what_fits_through() -> None:
    instance = generate_instance(2, 20, seed=1)
    limits.check_size(instance, "held-karp")  # dense: any solver
    with pytest.raises(SolverError, match="unknown solver"):
        solve(instance, solver="no-such-solver")


def euclidean_mst(points: np.ndarray) -> float:
    """The minimum spanning tree of the points by straight-line distance (Delaunay edges hold
    it): no route through them is shorter, whatever the obstacles."""
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import Delaunay

    simplices = Delaunay(points).simplices
    edges = np.concatenate([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    lengths = np.hypot(*(points[edges[:, 0]] - points[edges[:, 1]]).T)
    graph = coo_array((lengths + 1e-300, (edges[:, 0], edges[:, 1])), shape=(len(points),) * 2)
    return float(minimum_spanning_tree(graph.tocsr()).sum())


@pytest.mark.slow
def test_twenty_thousand_tasks_within_a_minute_of_ordering() -> None:
    """The issue's 20,000-task case (there with 120 s): a full plan, a bound, a short route."""
    instance = generate_instance(8, 20_000, seed=1, kind="nonconvex")
    plan = solve(instance, time_limit=60.0)
    assert sorted(plan.order) == list(range(20_000))
    assert plan.lower_bound is not None and plan.lower_bound <= plan.length
    assert plan.length <= 1.14 * euclidean_mst(np.asarray(instance.terminals, dtype=float))
    assert polyline_length(plan.path) == pytest.approx(plan.length, rel=1e-9)
