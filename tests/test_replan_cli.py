"""``mdpp replan``: files in and out, chains of re-plans, ``keep``, and bad input (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mdpp_opt.cli import main
from mdpp_opt.readers import load_instance
from mdpp_opt.readers.plan_json import load_plan

ROOT = Path(__file__).resolve().parents[1]
WAREHOUSE = ROOT / "instances" / "warehouse.json"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replan")
    plan = folder / "plan.json"
    assert main(["solve", str(WAREHOUSE), "-o", str(plan), "-q"]) == 0
    return folder, plan, json.loads(plan.read_text())


def write(folder: Path, name: str, data: object) -> str:
    path = folder / name
    path.write_text(json.dumps(data))
    return str(path)


def test_replan_writes_a_plan_and_an_instance_that_replan_again(planned, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    _, plan_file, plan = planned
    order = plan["order"]
    leg = plan["legs"][2]["path"]
    events = {
        "position": leg[len(leg) // 2],
        "done": order[:2],
        "remove": [order[-1]],
        "add": [{"id": "n1", "xy": [20.0, 15.0]}],
        "keep": 2,
    }
    new_plan, new_inst = tmp_path / "new.json", tmp_path / "new-inst.json"
    code = main(
        [
            "replan",
            str(WAREHOUSE),
            str(plan_file),
            write(tmp_path, "ev.json", events),
            "-o",
            str(new_plan),
            "-o",
            str(tmp_path / "new.geojson"),
            "-o",
            str(tmp_path / "route.yaml"),
            "--instance-out",
            str(new_inst),
            "-q",
        ]
    )
    assert code == 0
    instance = load_instance(new_inst)
    assert instance.start == tuple(events["position"])
    assert len(instance.tasks) == 10 - 2 - 1 + 1
    again = load_plan(new_plan, instance)
    ids = [task.id for task in instance.tasks]
    old_ids = [task.id or str(i) for i, task in enumerate(load_instance(WAREHOUSE).tasks)]
    assert [ids[i] for i in again.order[:2]] == [old_ids[i] for i in order[2:4]]  # keep 2
    assert (tmp_path / "new.geojson").exists() and (tmp_path / "route.yaml").exists()
    assert list((tmp_path / "cache" / "mdpp-opt").glob("*.bin"))  # the cache was written
    # A re-plan of the re-plan names the tasks by the ids the first one gave them.
    second = {"done": [ids[again.order[0]]], "remove": ["n1"]}
    code = main(
        [
            "replan",
            str(new_inst),
            str(new_plan),
            write(tmp_path, "ev2.json", second),
            "-o",
            str(tmp_path / "new2.json"),
            "--instance-out",
            str(tmp_path / "i2.json"),
            "-q",
        ]
    )
    assert code == 0
    assert "n1" not in [t.id for t in load_instance(tmp_path / "i2.json").tasks]


@pytest.mark.parametrize(
    ("events", "message"),
    [
        ({"done": ["ghost"]}, "error: events: done names task id 'ghost', which no task has"),
        ({"done": [1], "remove": [1]}, "error: events: task 'A2-5' is both done and removed"),
        ({"keep": 11}, "error: events: keep 11 is more than the 10 tasks left in the order"),
        ({"position": [6.0, 5.5]}, "error: events: position at (6, 5.5) lies inside obstacle 0"),
        (
            {"position": [200.0, 10.0]},
            "error: events: position at (200, 10) lies outside the boundary",
        ),
        ({"add": [[6.0, 5.5]]}, "error: events: add 0 at (6, 5.5) lies inside obstacle 0"),
        ({"position": "here"}, "error: events"),
    ],
)
def test_bad_events_exit_2_naming_it_and_write_nothing(planned, tmp_path, capsys, events, message):
    _, plan_file, _ = planned
    out, inst = tmp_path / "new.json", tmp_path / "inst.json"
    code = main(
        [
            "replan",
            str(WAREHOUSE),
            str(plan_file),
            write(tmp_path, "ev.json", events),
            "-o",
            str(out),
            "--instance-out",
            str(inst),
            "--no-cache",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(message), err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not inst.exists()


def test_a_plan_of_another_instance_exits_2(planned, tmp_path, capsys):
    _, plan_file, _ = planned
    other = ROOT / "instances" / "maze.json"
    code = main(
        [
            "replan",
            str(other),
            str(plan_file),
            write(tmp_path, "ev.json", {}),
            "-o",
            str(tmp_path / "x.json"),
            "--no-cache",
        ]
    )
    assert code == 2
    assert "plan" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_a_position_walled_in_is_cut_off(tmp_path, capsys):
    instance = {
        "name": "walled",
        "boundary": [[0, 0], [20, 0], [20, 10], [0, 10]],
        "obstacles": [  # four walls around a room with no door
            [[12, 2], [16, 2], [16, 2.5], [12, 2.5]],
            [[12, 7.5], [16, 7.5], [16, 8], [12, 8]],
            [[12, 2], [12.5, 2], [12.5, 8], [12, 8]],
            [[15.5, 2], [16, 2], [16, 8], [15.5, 8]],
        ],
        "start": [1, 1],
        "end": [1, 9],
        "tasks": [[5, 5], [8, 2]],
    }
    inst = write(tmp_path, "walled.json", instance)
    plan = tmp_path / "plan.json"
    assert main(["solve", inst, "-o", str(plan), "-q"]) == 0
    code = main(
        [
            "replan",
            inst,
            str(plan),
            write(tmp_path, "ev.json", {"position": [14, 5]}),
            "-o",
            str(tmp_path / "x.json"),
            "--no-cache",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "events: position at (14, 5)" in err and "cut off" in err, err


def test_outputs_are_checked_before_any_work(planned, tmp_path, capsys):
    _, plan_file, _ = planned
    ev = write(tmp_path, "ev.json", {})
    assert main(["replan", str(WAREHOUSE), str(plan_file), ev]) == 2
    assert "give -o FILE and/or --instance-out FILE" in capsys.readouterr().err
    assert main(["replan", str(WAREHOUSE), str(plan_file), ev, "-o", str(plan_file)]) == 2
    assert "is an input file" in capsys.readouterr().err
    assert main(["replan", str(WAREHOUSE), str(plan_file), ev, "-o", str(tmp_path / "p.txt")]) == 2
    assert (
        main(
            [
                "replan",
                str(WAREHOUSE),
                str(plan_file),
                ev,
                "--instance-out",
                str(tmp_path / "i.geojson"),
            ]
        )
        == 2
    )


def test_the_library_call_is_exported():
    import mdpp_opt
    import mdpp_opt.replan.events  # binds the package on mdpp_opt: it must stay callable

    assert "replan" in mdpp_opt.__all__
    assert callable(mdpp_opt.replan)
    from mdpp_opt import replan

    assert callable(replan)


def test_a_fleet_replan_writes_a_waypoint_file_per_robot_and_a_bag(tmp_path, monkeypatch):
    """Every -o kind of solve works for replan too: a fleet's route.yaml becomes one file per
    robot, route.mcap a ROS 2 bag with a plan per robot (read back by rosbags)."""
    from rosbags.rosbag2.storage_mcap import McapReader

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    fleet = tmp_path / "fleet.json"
    fleet.write_text(
        json.dumps(
            {
                "name": "two",
                "obstacles": [[[2, 2], [6, 2], [6, 5], [2, 5]]],
                "robots": [{"id": "r1", "start": [0, 0]}, {"id": "r2", "start": [9, 0]}],
                "tasks": [[1, 7], [4, 8], [8, 7], [9, 4], [0, 4]],
            }
        )
    )
    plan = tmp_path / "plan.json"
    assert main(["solve", str(fleet), "--solver", "held-karp", "-o", str(plan), "-q"]) == 0
    events = write(tmp_path, "ev.json", {"robots": {"r1": {"done": []}}, "add": [[5, 9]]})
    code = main(
        ["replan", str(fleet), str(plan), events, "--solver", "held-karp", "-q",
         "-o", str(tmp_path / "route.yaml"), "-o", str(tmp_path / "route.mcap")]
    )  # fmt: skip
    assert code == 0
    assert sorted(p.name for p in tmp_path.glob("route.*")) == [
        "route.mcap",
        "route.r1.yaml",
        "route.r2.yaml",
    ]
    reader = McapReader(tmp_path / "route.mcap")
    reader.open()
    try:
        topics = sorted(c.topic for c in reader.connections)
    finally:
        reader.close()
    assert topics == ["/r1/plan", "/r1/waypoints", "/r2/plan", "/r2/waypoints"]
