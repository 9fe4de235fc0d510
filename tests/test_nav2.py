"""Nav2 waypoint files (``solve -o route.yaml``) and ``-o`` given several times.

The file is what the RViz Nav2 panel's "Load WPs" reads (``waypoints`` -> ``waypointN`` ->
``pose: [x, y, z]``, ``orientation: [w, x, y, z]``): one waypoint per task in visiting order,
then the end, each facing the way the route leaves it (the end: the way it arrives).
"""

from __future__ import annotations

import importlib
import itertools
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from mdpp_opt import load_instance, solve
from mdpp_opt.cli import main
from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.instance import Instance, Point, Task
from mdpp_opt.plan import Leg, Plan
from mdpp_opt.readers.plan_json import load_plan
from mdpp_opt.writers.nav2 import Waypoint, plan_to_nav2, plan_waypoints
from tests.cli_support import one_error_line

INSTANCES = Path(__file__).resolve().parents[1] / "instances"
PAPER = str(INSTANCES / "paper.json")


def read_waypoints(text: str) -> list[tuple[str, list[float], list[float]]]:
    """What the panel's loader takes from the file: names in file order, pose, orientation."""
    data = yaml.safe_load(text)
    assert list(data) == ["waypoints"]
    return [(name, w["pose"], w["orientation"]) for name, w in data["waypoints"].items()]


def independent_yaws(instance: Instance, plan: Plan) -> list[float]:
    """Leaving headings found without the plan's legs: by distance along ``plan.path``.

    Stop ``k`` lies at the sum of the shortest distances F (computed afresh) of the legs before
    it; its heading is the first segment of non-zero length from there on, or, when nothing
    after it moves (and for the end), the last one before it; yaw 0 for a route that never moves.
    """
    matrix = distance_matrix(instance)
    sequence = [0, *(i + 1 for i in plan.order), matrix.size - 1]
    reached = np.cumsum([matrix.distances[a, b] for a, b in itertools.pairwise(sequence)])
    xy = np.asarray(plan.path, dtype=float)
    steps = np.diff(xy, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])[:-1]
    moving = lengths > 0
    tolerance = 1e-9 * max(1.0, float(reached[-1]))
    yaws = []
    for k, at in enumerate(reached):
        after = np.flatnonzero(moving & (starts >= at - tolerance))
        before = np.flatnonzero(moving & (starts + lengths <= at + tolerance))
        last_stop = k == len(reached) - 1
        if len(after) and not last_stop:
            i = after[0]
        elif len(before):
            i = before[-1]
        else:
            yaws.append(0.0)
            continue
        yaws.append(math.atan2(steps[i, 1], steps[i, 0]))
    return yaws


def yaw_of(orientation: list[float]) -> float:
    w, x, y, z = orientation
    assert x == 0.0 and y == 0.0
    return 2 * math.atan2(z, w)


def same_angle(a: float, b: float) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) < 1e-9


def write_instance(path: Path, data: dict) -> str:
    path.write_text(json.dumps(data))
    return str(path)


def hand_plan(instance: Instance, order: tuple[int, ...], legs: list[list[Point]]) -> Plan:
    """A plan with the given leg paths (each starting at its from-stop), for exact edge cases."""
    stops = ["start", *order, "end"]
    built = tuple(
        Leg(a, b, float(sum(map(math.dist, path, path[1:]))), tuple(path))
        for (a, b), path in zip(itertools.pairwise(stops), legs, strict=True)
    )
    path: list[Point] = []
    for leg in built:
        path.extend(leg.path if not path else leg.path[1:])
    length = sum(leg.length for leg in built)
    return Plan(instance.name, "hand", "feasible", length, None, order, tuple(path), built)


# --- the file ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper.json", "maze.json", "warehouse.json"])
def test_waypoints_follow_the_visiting_order_and_face_the_route(name: str) -> None:
    instance = load_instance(INSTANCES / name)
    plan = solve(instance, seed=0)
    waypoints = read_waypoints(plan_to_nav2(plan, instance))
    t = len(instance.tasks)
    assert [w[0] for w in waypoints] == [f"waypoint{i}" for i in range(t + 1)]
    expected = [instance.tasks[i].xy for i in plan.order] + [instance.end]
    assert [tuple(pose) for _, pose, _ in waypoints] == [(x, y, 0.0) for x, y in expected]
    for (_, _, orientation), yaw in zip(waypoints, independent_yaws(instance, plan), strict=True):
        assert len(orientation) == 4 and all(isinstance(v, float) for v in orientation)
        assert math.isclose(math.hypot(*orientation), 1.0, rel_tol=1e-15, abs_tol=1e-15)
        assert same_angle(yaw_of(orientation), yaw)


def test_closed_tour_ends_at_the_start_facing_the_way_it_arrives() -> None:
    instance = load_instance(INSTANCES / "warehouse.json")
    assert instance.closed
    plan = solve(instance, seed=0)
    *_, (_, pose, orientation) = read_waypoints(plan_to_nav2(plan, instance))
    assert pose == [*instance.start, 0.0]
    (x0, y0), (x1, y1) = plan.path[-2], plan.path[-1]  # the tour's last straight piece
    assert same_angle(yaw_of(orientation), math.atan2(y1 - y0, x1 - x0))


def test_tasks_at_one_point_face_the_next_move(tmp_path: Path) -> None:
    # Tasks 0 and 1 share a point: the leg between them has length zero and no direction.
    source = write_instance(
        tmp_path / "twins.json",
        {"start": [0, 0], "tasks": [[2, 0], [2, 0], [2, 2]], "end": [0, 2], "obstacles": []},
    )
    instance = load_instance(source)
    plan = solve(instance, solver="enumerate")
    assert set(plan.order[:2]) == {0, 1}
    assert [leg.length for leg in plan.legs] == [2.0, 0.0, 2.0, 2.0]
    yaws = [yaw_of(o) for _, _, o in read_waypoints(plan_to_nav2(plan, instance))]
    assert yaws == pytest.approx([math.pi / 2, math.pi / 2, math.pi, math.pi])
    assert yaws == pytest.approx(independent_yaws(instance, plan))


def test_a_route_that_never_moves_faces_yaw_zero(tmp_path: Path) -> None:
    source = write_instance(
        tmp_path / "still.json",
        {"start": [1.5, -0.5], "tasks": [[1.5, -0.5], [1.5, -0.5]], "end": [1.5, -0.5]},
    )
    instance = load_instance(source)
    plan = solve(instance)
    assert plan.length == 0
    waypoints = read_waypoints(plan_to_nav2(plan, instance))
    assert [(p, o) for _, p, o in waypoints] == [([1.5, -0.5, 0.0], [1.0, 0.0, 0.0, 0.0])] * 3


def test_tasks_on_the_end_point_keep_the_heading_they_arrive_with(tmp_path: Path) -> None:
    source = write_instance(
        tmp_path / "last.json", {"start": [0, 0], "tasks": [[3, 0], [3, 3]], "end": [3, 3]}
    )
    instance = load_instance(source)
    plan = solve(instance, solver="enumerate")
    assert plan.order == (0, 1)
    yaws = [yaw_of(o) for _, _, o in read_waypoints(plan_to_nav2(plan, instance))]
    # Task 1 lies on the end: nothing moves after it, so it keeps its arrival heading (north).
    assert yaws == pytest.approx([math.pi / 2] * 3)
    assert yaws == pytest.approx(independent_yaws(instance, plan))


def test_a_task_on_a_bend_passed_earlier_faces_its_own_next_leg() -> None:
    # The route passes task 1's point (a bend of leg 0) before it visits task 0, then comes
    # back to task 1. Looking the point up in the path would find the first pass (heading
    # towards task 0); the legs say where the visit really is.
    instance = Instance("bend", (0.0, 0.0), (2.0, 3.0), (Task((4.0, 0.0)), Task((2.0, 1.0))))
    plan = hand_plan(
        instance,
        (0, 1),
        [[(0.0, 0.0), (2.0, 1.0), (4.0, 0.0)], [(4.0, 0.0), (2.0, 1.0)], [(2.0, 1.0), (2.0, 3.0)]],
    )
    waypoints = plan_waypoints(plan, instance)
    assert [(w.x, w.y) for w in waypoints] == [(4.0, 0.0), (2.0, 1.0), (2.0, 3.0)]
    assert [w.yaw for w in waypoints] == pytest.approx(
        [math.atan2(1, -2), math.pi / 2, math.pi / 2]
    )


def test_numbers_read_back_exactly() -> None:
    # 1e-05 is a string to PyYAML (YAML 1.1 floats need a dot); it must come back a float.
    task = (1e-05, -3.0000000000000004e20)
    instance = Instance("tiny", (0.1, 0.2), (0.3 + 1e-16, 7.0), (Task(task),))
    plan = hand_plan(instance, (0,), [[(0.1, 0.2), task], [task, (0.3 + 1e-16, 7.0)]])
    text = plan_to_nav2(plan, instance)
    waypoints = read_waypoints(text)
    assert [p for _, p, _ in waypoints] == [[*task, 0.0], [0.3 + 1e-16, 7.0, 0.0]]
    expected = [list(w.quaternion) for w in plan_waypoints(plan, instance)]
    assert [o for _, _, o in waypoints] == expected
    assert "-0.0" not in text


def test_quaternion_is_the_rotation_about_z() -> None:
    assert Waypoint(0, 0, 0.0).quaternion == (1.0, 0.0, 0.0, 0.0)
    w, x, y, z = Waypoint(0, 0, math.pi / 2).quaternion
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    w, _, _, z = Waypoint(0, 0, -3 * math.pi / 4).quaternion
    assert w > 0 and z < 0 and math.isclose(w * w + z * z, 1.0)


def test_the_file_has_one_waypoint_a_line_under_waypoints() -> None:
    instance = load_instance(PAPER)
    text = plan_to_nav2(solve(instance), instance)
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    assert lines[0] == "waypoints:"
    assert all(
        line.startswith(f"  waypoint{i}: {{pose: [") and ", orientation: [" in line
        for i, line in enumerate(lines[1:])
    )
    assert len(lines) == len(instance.tasks) + 2


def test_a_plan_without_legs_is_refused() -> None:
    instance = load_instance(PAPER)
    plan = solve(instance)
    legless = Plan(
        plan.instance, plan.solver, plan.status, plan.length, None, plan.order, plan.path, ()
    )
    with pytest.raises(ValueError, match="legs"):
        plan_to_nav2(legless, instance)


# --- the command line ----------------------------------------------------------------------


def test_one_run_writes_plan_waypoints_and_geojson(tmp_path: Path, capsys) -> None:
    files = [tmp_path / "plan.json", tmp_path / "route.yaml", tmp_path / "plan.geojson"]
    argv = ["solve", PAPER, "-q"]
    for file in files:
        argv += ["-o", str(file)]
    assert main(argv) == 0
    assert capsys.readouterr() == ("", "")
    assert sorted(os.listdir(tmp_path)) == ["plan.geojson", "plan.json", "route.yaml"]
    instance = load_instance(PAPER)
    # The waypoints are those of the very plan written beside them.
    assert files[1].read_text() == plan_to_nav2(load_plan(files[0], instance), instance)
    assert json.loads(files[2].read_text())["type"] == "FeatureCollection"


def test_yml_and_json_summary_still_work(tmp_path: Path, capsys) -> None:
    route = tmp_path / "route.yml"
    assert main(["solve", PAPER, "-o", str(route), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    waypoints = read_waypoints(route.read_text())
    assert len(waypoints) == len(printed["order"]) + 1


@pytest.mark.parametrize(
    ("second", "expected"),
    [
        ("route.txt", "must end in .json, .geojson, .yaml, .yml or .mcap"),
        ("missing/route.yaml", "does not exist"),
        ("folder.yaml", "is a directory"),
    ],
)
def test_a_bad_second_output_writes_nothing_and_is_found_before_solving(
    tmp_path: Path, capsys, monkeypatch, second: str, expected: str
) -> None:
    (tmp_path / "folder.yaml").mkdir()
    solve_module = importlib.import_module("mdpp_opt.solve")

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("solved although an output path was bad")

    monkeypatch.setattr(solve_module, "solve", never)
    argv = ["solve", PAPER, "-o", str(tmp_path / "plan.json"), "-o", str(tmp_path / second)]
    assert main(argv) == 2
    assert expected in one_error_line(capsys)
    assert os.listdir(tmp_path) == ["folder.yaml"]
    assert not any((tmp_path / "folder.yaml").iterdir())


@pytest.mark.parametrize("alias", ["./plan.yaml", "link.yaml"])
def test_the_same_file_twice_is_refused(tmp_path: Path, capsys, alias: str) -> None:
    (tmp_path / "link.yaml").symlink_to("plan.yaml")
    argv = ["solve", PAPER, "-o", str(tmp_path / "plan.yaml"), "-o", str(tmp_path / alias)]
    assert main(argv) == 2
    assert "is the same file as" in one_error_line(capsys)
    assert os.listdir(tmp_path) == ["link.yaml"]


def test_write_all_refusing_a_file_twice_is_one_clean_line(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    # Should a duplicate get past the early check, the writer's own refusal is clean too.
    from mdpp_opt import cli

    monkeypatch.setattr(cli, "_check_solve_outputs", lambda args: None)
    target = str(tmp_path / "route.yaml")
    assert main(["solve", PAPER, "-o", target, "-o", target]) == 2
    assert "same file" in one_error_line(capsys)
    assert os.listdir(tmp_path) == []


def test_a_map_yaml_output_over_the_map_is_refused(tmp_path: Path) -> None:
    from mdpp_opt import cli
    from mdpp_opt.occupancy import OccupancyGrid

    cells = np.zeros((2, 2), dtype=np.uint8)
    image = str(tmp_path / "maps" / "site.pgm")
    grid = OccupancyGrid("maps/site.yaml", image, 1.0, (0.0, 0.0, 0.0), cells, cells)
    source = str(tmp_path / "site.json")
    instance = Instance("site", (0.5, 0.5), (1.5, 1.5), (), grid=grid, source=source)
    with pytest.raises(cli.UsageError, match=r"input file 'site\.yaml'"):
        cli._refuse_map_files([str(tmp_path / "maps" / "site.yaml")], instance)
    cli._refuse_map_files([str(tmp_path / "route.yaml")], instance)


def test_ctrl_c_during_the_search_still_writes_every_output(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    # A stop request that arrives during the search: the best plan goes to every -o file.
    solve_module = importlib.import_module("mdpp_opt.solve")
    real = solve_module.solve

    def solve_then_press(*args: object, **kwargs: object) -> object:
        plan = real(*args, **kwargs)
        kwargs["stop"].requests[0].set()  # type: ignore[attr-defined]
        return plan

    monkeypatch.setattr(solve_module, "solve", solve_then_press)
    argv = ["solve", PAPER, "-q", "-o", str(tmp_path / "p.json"), "-o", str(tmp_path / "r.yaml")]
    assert main(argv) == 130
    assert "wrote the best plan" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["p.json", "r.yaml"]
