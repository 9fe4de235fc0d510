"""The user's own waypoints as the task list: the RViz panel's saved file, CSV, instances built
from flags, the orientations kept in ``-o route.yaml``, and the refusals."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mdpp_opt import load_instance, solve
from mdpp_opt.cli import main
from mdpp_opt.readers.task_files import tasks_from_nav2_yaml
from tests.cli_support import one_error_line

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "instances" / "maps" / "turtlebot3_world" / "map.yaml"
SAVED = ROOT / "instances" / "nav2" / "turtlebot3_saved_waypoints.yaml"
START = "-0.166,-1.361"

# What the panel's "Save WPs" writes (yaml-cpp block style, handleGoalSaver in nav2_panel.cpp).
PANEL_FILE = """waypoints:
  waypoint0:
    pose: [1.221, 1.84, 0]
    orientation: [0.7071068, 0, 0, 0.7071068]
  waypoint1:
    pose: [-1.483, -0.394, 0]
    orientation: [1, 0, 0, 0]
  waypoint2:
    pose: [0.356, 0.614, 0]
    orientation: [0, 0, 0, 1]
"""


def read_waypoints(path: Path) -> list[tuple[tuple[float, float], list[float]]]:
    data = yaml.safe_load(path.read_text())["waypoints"]
    return [((w["pose"][0], w["pose"][1]), w["orientation"]) for w in data.values()]


def test_panel_file_is_read_in_file_order_with_keys_and_orientations() -> None:
    tasks = tasks_from_nav2_yaml(PANEL_FILE, "saved.yaml")
    assert [t.id for t in tasks] == ["waypoint0", "waypoint1", "waypoint2"]
    assert [t.xy for t in tasks] == [(1.221, 1.84), (-1.483, -0.394), (0.356, 0.614)]
    assert tasks[2].orientation == (0.0, 0.0, 0.0, 1.0)
    # Normalised when not quite unit (7 digits, as RViz users copy them).
    w, _, _, z = tasks[0].orientation
    assert math.isclose(w * w + z * z, 1.0, rel_tol=1e-12)


def test_instance_with_nav2_tasks_keeps_orientations_in_route_yaml(tmp_path: Path) -> None:
    (tmp_path / "saved.yaml").write_text(PANEL_FILE)
    instance_file = tmp_path / "round.json"
    instance_file.write_text(
        json.dumps(
            {
                "name": "round",
                "map": str(MAP),
                "robot_radius": 0.1,
                "start": [-0.166, -1.361],
                "tasks": {"nav2": "saved.yaml"},
            }
        )
    )
    route = tmp_path / "route.yaml"
    assert main(["solve", str(instance_file), "-o", str(route), "-q"]) == 0
    given = {t.xy: t.orientation for t in load_instance(instance_file).tasks}
    written = read_waypoints(route)
    assert len(written) == 4  # three tasks, then the end
    for point, orientation in written[:-1]:
        assert orientation == pytest.approx(list(given[point]), abs=0)
    # The end is not a task: it faces the way the route arrives (a unit quaternion).
    assert math.isclose(sum(v * v for v in written[-1][1]), 1.0, rel_tol=1e-12)
    # The panel can load it again: it is a waypoint file mdpp reads as tasks too.
    again = tasks_from_nav2_yaml(route.read_text(), "route.yaml")
    assert [t.xy for t in again[:-1]] == [p for p, _ in written[:-1]]


def test_flags_build_the_instance_and_negative_coordinates_work(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    route = tmp_path / "route.yaml"
    result = subprocess.run(
        [
            sys.executable, "-m", "mdpp_opt", "solve",
            "--map", str(MAP), "--tasks", str(SAVED), "--start", START,
            "--robot-radius", "0.15", "-o", str(plan), "-o", str(route),
        ],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "instance  map  (8 tasks, map map.yaml, closed tour)" in result.stdout
    data = json.loads(plan.read_text())
    assert sorted(data["order"]) == list(range(8))
    assert data["path"][0] == [-0.166, -1.361] == data["path"][-1]
    saved = {t.xy: t.orientation for t in tasks_from_nav2_yaml(SAVED.read_text(), "s")}
    for point, orientation in read_waypoints(route)[:-1]:
        assert orientation == list(saved[point])


def test_flags_match_the_same_instance_as_a_file(tmp_path: Path) -> None:
    (tmp_path / "tasks.csv").write_text("x,y,id\n1.221,1.84,a\n-1.483,-0.394,b\n0.356,0.614,c\n")
    plan_flags, plan_file = tmp_path / "flags.json", tmp_path / "file.json"
    flags = ["--map", str(MAP), "--tasks", str(tmp_path / "tasks.csv"), "--start", START]
    assert main(["solve", *flags, "--end", "0.5,-1.0", "-o", str(plan_flags), "-q"]) == 0
    (tmp_path / "same.json").write_text(
        json.dumps(
            {
                "map": str(MAP),
                "start": [-0.166, -1.361],
                "end": [0.5, -1.0],
                "tasks": [{"id": "a", "xy": [1.221, 1.84]}, {"id": "b", "xy": [-1.483, -0.394]},
                          {"id": "c", "xy": [0.356, 0.614]}],
            }
        )
    )  # fmt: skip
    assert main(["solve", str(tmp_path / "same.json"), "-o", str(plan_file), "-q"]) == 0
    a, b = json.loads(plan_flags.read_text()), json.loads(plan_file.read_text())
    assert a["order"] == b["order"] and a["length"] == b["length"]


def test_csv_without_header_and_ids() -> None:
    from mdpp_opt.readers.task_files import tasks_from_csv

    tasks = tasks_from_csv("# my points\n1,2\n\n3.5,-4,dock\n", "t.csv")
    assert [(t.xy, t.id) for t in tasks] == [((1.0, 2.0), None), ((3.5, -4.0), "dock")]
    swapped = tasks_from_csv("id,y,x\nq,2,1\n", "t.csv")
    assert [(t.xy, t.id) for t in swapped] == [((1.0, 2.0), "q")]


BAD_TASK_FILES = {
    "no_waypoints.yaml": ("points: []\n", "has no 'waypoints'"),
    "pose_two_numbers.yaml": (
        "waypoints:\n  w0: {pose: [1, 2], orientation: [1, 0, 0, 0]}\n",
        "waypoint w0 pose must be 3 numbers, got [1, 2]",
    ),
    "pose_not_numbers.yaml": (
        "waypoints:\n  w0: {pose: [a, 2, 0]}\n",
        "waypoint w0 pose must be 3 numbers",
    ),
    "no_pose.yaml": (
        "waypoints:\n  w0: {orientation: [1, 0, 0, 0]}\n",
        "waypoint w0 has no 'pose'",
    ),
    "zero_orientation.yaml": (
        "waypoints:\n  w0: {pose: [1, 2, 0], orientation: [0, 0, 0, 0]}\n",
        "zero quaternion",
    ),
    "aliases.yaml": (
        "waypoints:\n  w0: &p {pose: [1, 2, 0]}\n  w1: *p\n",
        "anchors and aliases",
    ),
    "tagged.yaml": ("waypoints: !!python/object:os.system {}\n", "YAML tag"),
    "twice.yaml": (
        "waypoints:\n  w0: {pose: [1, 2, 0]}\n  w0: {pose: [1, 2, 0]}\n",
        "key 'w0' appears twice",
    ),
    "one_number.csv": ("x,y\n1.0\n", "tasks.csv line 2: expected x,y[,id]"),
    "not_numbers.csv": ("1,2\nfoo,bar\n", "line 2: 'foo' is not a number"),
    "empty.csv": ("# nothing\n", "holds no tasks"),
}


@pytest.mark.parametrize("case", sorted(BAD_TASK_FILES))
def test_bad_task_files_are_refused_by_name(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, fragment = BAD_TASK_FILES[case]
    name = "tasks.csv" if case.endswith(".csv") else "saved.yaml"
    (tmp_path / name).write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    code = main(
        ["solve", "--map", str(MAP), "--tasks", str(tmp_path / name), "--start", START,
         "-o", str(out / "route.yaml")]
    )  # fmt: skip
    assert code == 2
    assert fragment in one_error_line(capsys)
    assert list(out.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--map", str(MAP), "--tasks", str(SAVED)], "needs --start"),
        (["--tasks", str(SAVED), "--start", START], "needs --map"),
        ([str(ROOT / "instances" / "paper.json"), "--tasks", str(SAVED)], "not both"),
        ([], "give an INSTANCE file, or --map"),
        (["--map", str(MAP), "--tasks", "x.txt", "--start", START], "must be Nav2 waypoints"),
        (["--map", str(MAP), "--tasks", str(SAVED), "--start", "1;2"], "expected X,Y"),
    ],
)
def test_flag_misuse_is_one_line(
    args: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["solve", *args]) == 2
    assert fragment in one_error_line(capsys)


def test_output_never_overwrites_the_saved_waypoints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = tmp_path / "saved.yaml"
    saved.write_text(PANEL_FILE)
    code = main(
        ["solve", "--map", str(MAP), "--tasks", str(saved), "--start", START, "-o", str(saved)]
    )
    assert code == 2
    assert "is the input file 'saved.yaml' itself" in one_error_line(capsys)
    assert saved.read_text() == PANEL_FILE


def test_a_waypoint_in_a_wall_is_named(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "saved.yaml").write_text("waypoints:\n  shelf: {pose: [-10.0, -10.0, 0]}\n")
    code = main(
        ["solve", "--map", str(MAP), "--tasks", str(tmp_path / "saved.yaml"), "--start", START]
    )
    assert code == 2
    assert "task 0 at (-10, -10)" in one_error_line(capsys)


def test_library_solve_of_a_nav2_instance_keeps_ids(tmp_path: Path) -> None:
    (tmp_path / "saved.yaml").write_text(PANEL_FILE)
    (tmp_path / "i.json").write_text(
        json.dumps({"map": str(MAP), "start": [-0.166, -1.361], "tasks": {"nav2": "saved.yaml"}})
    )
    instance = load_instance(tmp_path / "i.json")
    plan = solve(instance, solver="held-karp")
    assert sorted(instance.tasks[i].id for i in plan.order) == [
        "waypoint0",
        "waypoint1",
        "waypoint2",
    ]
