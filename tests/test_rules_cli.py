"""Ordering rules on the command line (issue 27): the refusals (exit 2, one line, nothing
written) and the plan files of ``"end": "any"`` instances."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from mdpp_opt.cli import main
from mdpp_opt.errors import SolverError
from mdpp_opt.instance import Instance, Task
from mdpp_opt.rules import RULES_MAX_TASKS, check_rules_size
from tests.cli_support import one_error_line

BOX = [[[2, 2], [6, 2], [6, 5], [2, 5]]]
TASKS = [{"id": "shelf", "xy": [10, 3]}, [8, 8], [1, 9], [7, 1], {"id": "dock", "xy": [3, 7]}]


def write(tmp_path: Path, data: dict, name: str = "inst.json") -> str:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return str(path)


def single(**rules: object) -> dict:
    return {"name": "r", "obstacles": BOX, "start": [0, 0], "tasks": TASKS, **rules}


@pytest.mark.parametrize(
    ("rules", "message"),
    [
        (
            {"precedence": [[0, 1], [1, "dock"], ["dock", 0]]},
            'error: precedence has a cycle: task 0 ("shelf") -> task 1 -> task 4 ("dock")'
            ' -> task 0 ("shelf")',
        ),
        ({"precedence": [["nope", 1]]}, "error: precedence pair 0 names unknown task id 'nope'"),
        (
            {"precedence": [[0, 1], [2, 5]]},
            "error: precedence pair 1 names task 5, but there are 5 tasks (0 to 4)",
        ),
        (
            {"precedence": [["shelf", 0]]},
            'error: precedence pair 0 names task 0 ("shelf") twice: a task cannot come'
            " before itself",
        ),
        ({"precedence": [[1]]}, "error: precedence pair 0 must be a list of two tasks"),
        ({"precedence": {"a": 1}}, "error: precedence must be a list of [before, after] pairs"),
        ({"precedence": [[True, 1]]}, "error: precedence pair 0: a task is an index or an id"),
    ],
)
@pytest.mark.parametrize("command", ["solve", "validate"])
def test_bad_rules_are_one_line_exit_2_and_nothing_written(
    tmp_path, capsys, rules, message, command
) -> None:
    path = write(tmp_path, single(**rules))
    out = tmp_path / "plan.json"
    args = [command, path] + (["-o", str(out)] if command == "solve" else [])
    assert main(args) == 2
    assert one_error_line(capsys).startswith(message)
    assert not out.exists()


def test_an_ambiguous_task_id_is_refused(tmp_path, capsys) -> None:
    tasks = [{"id": "a", "xy": [10, 3]}, {"id": "a", "xy": [8, 8]}, [1, 9]]
    path = write(tmp_path, {**single(), "tasks": tasks, "precedence": [["a", 2]]})
    assert main(["solve", path]) == 2
    assert "names task id 'a', which several tasks have" in one_error_line(capsys)


def test_a_pair_no_robot_can_serve_within_its_limit(tmp_path, capsys) -> None:
    """Each task alone is within the limit, the two together are not."""
    data = {
        "name": "far",
        "robots": [{"id": "r1", "start": [0, 0], "max_length": 45}],
        "tasks": [[20, 0], [0, 20]],
        "precedence": [[0, 1]],
    }
    path = write(tmp_path, data)
    out = tmp_path / "plan.json"
    assert main(["solve", path, "-o", str(out)]) == 2
    assert one_error_line(capsys).startswith(
        "error: precedence pair 0 (task 0 before task 1) is out of every robot's max_length"
        " (nearest: robot r1 needs 68.2843 > 45)"
    )
    assert not out.exists()
    assert main(["validate", path]) == 2
    assert "precedence pair 0" in one_error_line(capsys)


def test_geojson_end_any_with_an_end_point_is_refused(tmp_path, capsys) -> None:
    features = [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": c}, "properties": p}
        for c, p in (
            ([0, 0], {"role": "start"}),
            ([5, 5], {"role": "end"}),
            ([1, 1], {"role": "task"}),
        )
    ]
    data = {"type": "FeatureCollection", "properties": {"end": "any"}, "features": features}
    path = write(tmp_path, data, "inst.geojson")
    assert main(["solve", path]) == 2
    assert "'end': 'any'" in one_error_line(capsys)


def test_rules_above_the_dense_size_are_refused_before_any_work() -> None:
    tasks = tuple(Task((float(i), 1.0)) for i in range(RULES_MAX_TASKS + 1))
    for rules in ({"end_any": True}, {"precedence": ((0, 1),)}):
        instance = Instance("big", (0.0, 0.0), (0.0, 0.0), tasks, **rules)
        with pytest.raises(SolverError, match="planned up to 5,000 tasks"):
            check_rules_size(instance)
    check_rules_size(Instance("big", (0.0, 0.0), (0.0, 0.0), tasks))  # no rules: no refusal


def test_end_any_plan_files(tmp_path, capsys) -> None:
    path = write(tmp_path, single(end="any", precedence=[["shelf", "dock"], [1, 3]]))
    plan_path, route_path, geo = tmp_path / "p.json", tmp_path / "r.yaml", tmp_path / "p.geojson"
    args = ["solve", path, "-o", str(plan_path), "-o", str(route_path), "-o", str(geo)]
    assert main([*args, "--quiet"]) == 0
    plan = json.loads(plan_path.read_text())
    order = plan["order"]
    assert plan["end"] == "any"
    assert order.index(0) < order.index(4) and order.index(1) < order.index(3)
    last = TASKS[order[-1]]
    last_xy = last["xy"] if isinstance(last, dict) else last
    assert plan["path"][-1] == last_xy  # ends at its last task, not at a point of its own
    legs = plan["legs"]
    assert [leg["to"] for leg in legs] == order  # no leg to an end
    assert math.isclose(sum(leg["length"] for leg in legs), plan["length"])
    waypoints = yaml.safe_load(route_path.read_text())["waypoints"]
    assert len(waypoints) == len(TASKS)  # the tasks only: no end waypoint
    assert waypoints[f"waypoint{len(TASKS) - 1}"]["pose"][:2] == last_xy
    # The plan reads back (plot) and the GeoJSON plan is its instance again, rules and all.
    assert main(["plot", path, "--plan", str(plan_path), "-o", str(tmp_path / "f.png")]) == 0
    again = tmp_path / "again.json"
    assert main(["solve", str(geo), "-o", str(again), "--quiet"]) == 0
    replanned = json.loads(again.read_text())
    assert replanned["end"] == "any" and math.isclose(replanned["length"], plan["length"])
    capsys.readouterr()
    assert main(["solve", path]) == 0
    summary = capsys.readouterr().out
    assert "end any" in summary and "2 precedence pairs" in summary
    assert not summary.splitlines()[3].endswith("-> end")


def test_end_any_is_never_longer_than_a_fixed_end(tmp_path) -> None:
    fixed = write(tmp_path, single(end=[0, 0]), "fixed.json")
    free = write(tmp_path, single(end="any"), "free.json")
    lengths = []
    for path in (fixed, free):
        out = Path(path).with_suffix(".plan.json")
        assert main(["solve", path, "-o", str(out), "--quiet"]) == 0
        lengths.append(json.loads(out.read_text())["length"])
    assert lengths[1] < lengths[0]


def test_fleet_end_any_plan(tmp_path) -> None:
    data = {
        "name": "two",
        "obstacles": BOX,
        "robots": [
            {"id": "a", "start": [0, 0], "end": "any"},
            {"id": "b", "start": [12, 0], "end": "any"},
            {"id": "idle", "start": [30, 30], "end": "any"},
        ],
        "objective": "total",
        "tasks": TASKS,
        "precedence": [[0, 2]],
    }
    path = write(tmp_path, data)
    out, route = tmp_path / "p.json", tmp_path / "r.yaml"
    assert main(["solve", path, "-o", str(out), "-o", str(route), "--quiet"]) == 0
    plan = json.loads(out.read_text())
    by_robot = {r["robot"]: r for r in plan["routes"]}
    holder = next(r for r in plan["routes"] if 0 in r["order"])
    assert 2 in holder["order"] and holder["order"].index(0) < holder["order"].index(2)
    for r in plan["routes"]:
        assert r["end"] == "any"
        assert len(r["legs"]) == len(r["order"])
    assert by_robot["idle"]["order"] == [] and by_robot["idle"]["path"] == [[30, 30]]
    idle = yaml.safe_load((tmp_path / "r.idle.yaml").read_text())
    assert idle["waypoints"] == {}
    assert main(["plot", path, "--plan", str(out), "-o", str(tmp_path / "f.png")]) == 0


def test_compare_cross_checks_the_rules(tmp_path, capsys) -> None:
    path = write(tmp_path, single(end="any", precedence=[[4, 0], [2, 1]]))
    assert main(["compare", path, "--time-limit", "2"]) == 0
    out = capsys.readouterr().out
    assert "enumerate" in out and "held-karp" in out and "cp-sat" in out
