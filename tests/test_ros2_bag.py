"""``-o route.mcap``: the ROS 2 bag read back by an independent reader (rosbags: its own MCAP
reader and CDR deserialiser, with the Humble message types), every message checked."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_typestore

from mdpp_opt import load_instance
from mdpp_opt.cli import main
from mdpp_opt.occupancy import FREE, OCCUPIED
from mdpp_opt.writers.ros2_bag import path_headings, robot_namespaces

ROOT = Path(__file__).resolve().parents[1]
TYPES = get_typestore(Stores.ROS2_HUMBLE)


def read_bag(path: Path) -> dict[str, tuple[str, int, object]]:
    """Every message by topic: ``(type, log time, message)``; each topic holds one."""
    reader = McapReader(path)
    reader.open()
    try:
        messages: dict[str, tuple[str, int, object]] = {}
        for connection, stamp, raw in reader.messages(reader.connections):
            assert connection.topic not in messages
            messages[connection.topic] = (
                connection.msgtype,
                stamp,
                TYPES.deserialize_cdr(raw, connection.msgtype),
            )
        return messages
    finally:
        reader.close()


def yaw_of(orientation: object) -> float:
    q = orientation
    assert q.x == 0.0 and q.y == 0.0  # type: ignore[attr-defined]
    assert math.isclose(q.w**2 + q.z**2, 1.0, rel_tol=1e-12)  # type: ignore[attr-defined]
    return 2.0 * math.atan2(q.z, q.w)  # type: ignore[attr-defined]


def same_heading(a: float, b: float) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) < 1e-9


def test_map_instance_bag_holds_plan_waypoints_and_map(tmp_path: Path) -> None:
    instance_path = ROOT / "instances" / "turtlebot3-world.json"
    plan_file, route, bag = tmp_path / "plan.json", tmp_path / "route.yaml", tmp_path / "r.mcap"
    assert (
        main(
            [
                "solve",
                str(instance_path),
                "-o",
                str(plan_file),
                "-o",
                str(route),
                "-o",
                str(bag),
                "-q",
            ]
        )
        == 0
    )
    plan = json.loads(plan_file.read_text())
    messages = read_bag(bag)
    assert {topic: kind for topic, (kind, _, _) in messages.items()} == {
        "/map": "nav_msgs/msg/OccupancyGrid",
        "/plan": "nav_msgs/msg/Path",
        "/waypoints": "geometry_msgs/msg/PoseArray",
    }
    # /plan: a pose per vertex of the path, frame map, facing along its segment.
    _, _, path_msg = messages["/plan"]
    assert path_msg.header.frame_id == "map"
    points = [(p.pose.position.x, p.pose.position.y) for p in path_msg.poses]
    assert points == [tuple(p) for p in plan["path"]]
    assert all(p.header.frame_id == "map" and p.pose.position.z == 0.0 for p in path_msg.poses)
    for (a, b), pose in zip(itertools.pairwise(points), path_msg.poses, strict=False):
        if a != b:
            assert same_heading(yaw_of(pose.pose.orientation), math.atan2(b[1] - a[1], b[0] - a[0]))
    # /waypoints: the tasks in visiting order, oriented as route.yaml orients them.
    _, _, waypoints = messages["/waypoints"]
    nav2 = list(yaml.safe_load(route.read_text())["waypoints"].values())[:-1]
    assert len(waypoints.poses) == len(plan["order"]) == len(nav2)
    for pose, written in zip(waypoints.poses, nav2, strict=True):
        assert [pose.position.x, pose.position.y] == written["pose"][:2]
        q = pose.orientation
        assert [q.w, q.x, q.y, q.z] == written["orientation"]
    # /map: as map_server publishes it, bottom row first, 0 / 100 / -1.
    _, _, grid_msg = messages["/map"]
    grid = load_instance(instance_path).grid
    rows, cols = grid.shape
    assert (grid_msg.info.width, grid_msg.info.height) == (cols, rows)
    assert grid_msg.info.resolution == pytest.approx(grid.resolution)
    assert (grid_msg.info.origin.position.x, grid_msg.info.origin.position.y) == grid.origin[:2]
    data = np.asarray(grid_msg.data, dtype=np.int8).reshape(rows, cols)[::-1]
    expected = np.where(grid.state == FREE, 0, np.where(grid.state == OCCUPIED, 100, -1))
    assert np.array_equal(data, expected)
    assert set(np.unique(data)) <= {-1, 0, 100}
    # One stamp for all, in the header and as the log time.
    stamps = {stamp for _, stamp, _ in messages.values()}
    assert len(stamps) == 1
    (stamp,) = stamps
    assert path_msg.header.stamp.sec * 10**9 + path_msg.header.stamp.nanosec == stamp


def test_fleet_bag_has_a_plan_per_robot_and_no_map_without_one(tmp_path: Path) -> None:
    bag, plan_file = tmp_path / "fleet.mcap", tmp_path / "plan.json"
    instance = ROOT / "instances" / "warehouse-fleet.json"
    argv = ["solve", str(instance), "-o", str(bag), "-o", str(plan_file), "-q"]
    assert main([*argv, "--time-limit", "1"]) == 0  # any plan will do: the bag is checked
    plan = json.loads(plan_file.read_text())
    messages = read_bag(bag)
    names = robot_namespaces([route["robot"] for route in plan["routes"]])
    assert sorted(messages) == sorted(
        [f"/{n}/plan" for n in names] + [f"/{n}/waypoints" for n in names]
    )
    for name, route in zip(names, plan["routes"], strict=True):
        _, _, path_msg = messages[f"/{name}/plan"]
        assert [[p.pose.position.x, p.pose.position.y] for p in path_msg.poses] == route["path"]
        _, _, waypoints = messages[f"/{name}/waypoints"]
        assert len(waypoints.poses) == len(route["order"])


def test_graph_instance_bag(tmp_path: Path) -> None:
    bag = tmp_path / "g.mcap"
    instance = ROOT / "instances" / "turtlebot3-graph.json"
    assert main(["solve", str(instance), "-o", str(bag), "-q"]) == 0
    assert sorted(read_bag(bag)) == ["/plan", "/waypoints"]


def test_headings_at_standstill_and_at_the_end() -> None:
    points = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 2], [1, 2]], dtype=float)
    yaw = path_headings(points)
    assert yaw.tolist() == pytest.approx([0.0, 0.0, math.pi / 2, math.pi / 2, math.pi / 2,
                                          math.pi / 2])  # fmt: skip
    assert path_headings(np.array([[3.0, 3.0]])).tolist() == [0.0]
    assert path_headings(np.array([[3.0, 3.0], [3.0, 3.0]])).tolist() == [0.0, 0.0]


def test_robot_namespaces_are_valid_and_distinct() -> None:
    ids = ["a b", "a/b", "a_b_1", "7up", "", "r__x", "ok"]
    names = robot_namespaces(ids)
    assert len(set(names)) == len(names)
    for name in names:
        assert name[0].isalpha() and "__" not in name
        assert all(c.isalnum() or c == "_" for c in name)
    assert names[0] == "a_b" and names[3] == "robot_7up" and names[-1] == "ok"
