"""The bundled real maps end to end: every route keeps the robot's radius from every raw cell,
and the map commands (``map``, ``generate --map``, ``solve -o route.yaml``) do what they say.

The clearance is measured against the raw grid, independently of the polygons the planner
built: every blocked cell (occupied, unknown, and a frame of cells outside the image) next to
a free cell is a full square, and the route's distance to the nearest square must be at least
the robot radius (the squares deeper inside a blocked region are farther).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml

from mdpp_opt.cli import main
from mdpp_opt.occupancy import FREE, OCCUPIED, OccupancyGrid
from mdpp_opt.readers import load_instance
from mdpp_opt.readers.rosmap import read_map
from mdpp_opt.solve import solve
from tests.grid_support import clearance

ROOT = Path(__file__).resolve().parents[1]
INSTANCES = ROOT / "instances"
MAP_INSTANCES = ["turtlebot3-world.json", "aws-small-warehouse.json", "freiburg-intel.json"]
MAPS = sorted(str(p) for p in (INSTANCES / "maps").glob("*/*.yaml"))


def edge_squares(grid: OccupancyGrid, unknown_free: bool = False) -> np.ndarray:
    """Blocked cells (and outside cells) with a free cell among their 8 neighbours, as squares."""
    blocked = grid.state == OCCUPIED if unknown_free else grid.state != FREE
    padded = np.pad(blocked, 2, constant_values=True)
    free = ~padded
    near_free = np.zeros_like(free)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            near_free |= np.roll(np.roll(free, di, axis=0), dj, axis=1)
    i, j = np.nonzero(padded & near_free)
    i, j = i - 2.0, j - 2.0
    corners = [grid.to_map(i + di, j + dj) for di, dj in ((0, 0), (0, 1), (1, 1), (1, 0))]
    return shapely.polygons(np.stack([np.column_stack(c) for c in corners], axis=1))


@pytest.mark.parametrize("name", MAP_INSTANCES)
def test_bundled_map_route_keeps_the_radius_from_every_raw_cell(name: str) -> None:
    instance = load_instance(INSTANCES / name)
    assert instance.grid is not None and instance.robot_radius > 0
    plan = solve(instance, time_limit=2.0)
    path = np.asarray(plan.path, dtype=float)
    squares = edge_squares(instance.grid, instance.unknown_free)
    gap = clearance(shapely.LineString(path), squares)
    assert gap >= instance.robot_radius - 1e-9
    # The route is tight: somewhere it runs within a cell (plus the radius) of a wall.
    assert gap <= instance.robot_radius + 2 * instance.grid.resolution
    assert path[0] == pytest.approx(instance.start) and path[-1] == pytest.approx(instance.end)
    assert sorted(plan.order) == list(range(len(instance.tasks)))


@pytest.mark.parametrize("yaml_path", MAPS)
def test_map_command_obstacles_contain_every_blocked_cell(
    yaml_path: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "map.geojson"
    assert main(["map", yaml_path, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "vertices" in printed and "simplified" in printed
    data = json.loads(out.read_text())
    stats = data["properties"]["statistics"]
    assert stats["vertices_after"] < stats["vertices_before"]
    obstacles = [
        shapely.Polygon(f["geometry"]["coordinates"][0], f["geometry"]["coordinates"][1:])
        for f in data["features"]
        if f["properties"]["role"] == "obstacle"
    ]
    blocked = shapely.union_all(obstacles).buffer(1e-9)
    shapely.prepare(blocked)
    grid = read_map(Path(yaml_path))
    inside = edge_squares(grid)
    image = shapely.Polygon(grid.corners()).buffer(1e-9)
    # Squares of the outside frame are covered by "outside the image", the rest by obstacles.
    in_image = shapely.covers(image, inside)
    assert shapely.covers(blocked, inside[in_image]).all()


def test_map_command_json_and_radius(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    yaml_path = str(INSTANCES / "maps" / "turtlebot3_world" / "map.yaml")
    plain, wide = tmp_path / "plain.json", tmp_path / "wide.json"
    assert main(["map", yaml_path, "-o", str(plain), "-q"]) == 0
    assert main(["map", yaml_path, "-o", str(wide), "--robot-radius", "0.2", "-q"]) == 0
    assert capsys.readouterr().out == ""
    first, second = json.loads(plain.read_text()), json.loads(wide.read_text())
    area = [
        sum(shapely.Polygon(o["exterior"], o["holes"]).area for o in d["obstacles"])
        for d in (first, second)
    ]
    assert area[1] > area[0] > 0
    assert second["robot_radius"] == 0.2 and second["map"] == "map.yaml"


def test_map_command_bad_inputs_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "map.geojson"
    assert main(["map", str(tmp_path / "missing.yaml"), "-o", str(out)]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    yaml_path = str(INSTANCES / "maps" / "turtlebot3_world" / "map.yaml")
    assert main(["map", yaml_path, "-o", str(tmp_path / "map.png")]) == 2
    assert "must end in .geojson or .json" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_generate_on_a_map_is_valid_and_deterministic(tmp_path: Path) -> None:
    yaml_path = str(INSTANCES / "maps" / "aws_small_warehouse" / "map.yaml")
    files = [tmp_path / f"{k}.json" for k in ("a", "b", "c")]
    for file, seed in zip(files, (4, 4, 5), strict=True):
        arguments = ["generate", "--map", yaml_path, "--tasks", "15", "--seed", str(seed)]
        assert main([*arguments, "--robot-radius", "0.25", "-o", str(file), "-q"]) == 0
    a, b, c = (json.loads(f.read_text()) for f in files)
    assert a == b and a["tasks"] != c["tasks"]
    # The map is written relative to the instance file, so the file reads from anywhere.
    assert not Path(a["map"]).is_absolute()
    assert (tmp_path / a["map"]).resolve() == Path(yaml_path).resolve()
    instance = load_instance(files[0])  # the reader's check: every terminal free and reachable
    assert len(instance.tasks) == 15 and instance.closed


def test_generate_refuses_map_with_obstacles(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = str(INSTANCES / "maps" / "aws_small_warehouse" / "map.yaml")
    out = tmp_path / "x.json"
    arguments = ["generate", "--map", yaml_path, "--obstacles", "3", "--tasks", "2"]
    code = main([*arguments, "-o", str(out)])
    assert code == 2 and "exclude each other" in capsys.readouterr().err
    assert main(["generate", "--tasks", "2", "-o", str(out)]) == 2
    assert "--obstacles N, or --map" in capsys.readouterr().err
    assert not out.exists()


def test_solve_map_instance_writes_nav2_waypoints_and_plan(tmp_path: Path) -> None:
    route, plan_file = tmp_path / "route.yaml", tmp_path / "plan.json"
    instance = INSTANCES / "turtlebot3-world.json"
    assert main(["solve", str(instance), "-o", str(plan_file), "-o", str(route), "-q"]) == 0
    waypoints = yaml.safe_load(route.read_text())["waypoints"]
    plan = json.loads(plan_file.read_text())
    loaded = load_instance(instance)
    assert len(waypoints) == len(loaded.tasks) + 1
    first = waypoints["waypoint0"]["pose"]
    assert first[:2] == pytest.approx(loaded.tasks[plan["order"][0]].xy)


def test_map_instance_terminal_in_a_wall_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = INSTANCES / "maps" / "turtlebot3_world" / "map.yaml"
    grid = read_map(yaml_path)
    row, col = np.argwhere(grid.state == OCCUPIED)[0]
    x, y = grid.to_map(np.array(row + 0.5), np.array(col + 0.5))
    data = {
        "map": str(yaml_path),
        "start": json.loads((INSTANCES / "turtlebot3-world.json").read_text())["start"],
        "tasks": [[float(x), float(y)]],
    }
    file = tmp_path / "wall.json"
    file.write_text(json.dumps(data))
    assert main(["solve", str(file), "-o", str(tmp_path / "plan.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: task 0 at (") and "occupied cell of map map.yaml" in err
    assert not (tmp_path / "plan.json").exists()


def test_all_nodes_matrix_refuses_a_map_instance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid_instance = str(INSTANCES / "turtlebot3-world.json")
    out = tmp_path / "E.csv"
    assert main(["matrix", grid_instance, "--all-nodes", "-o", str(out)]) == 2
    assert "takes its obstacles from map map.yaml" in capsys.readouterr().err
    assert not out.exists()


def test_plan_geojson_of_a_map_instance_reads_back_with_its_map(tmp_path: Path) -> None:
    instance_file = INSTANCES / "turtlebot3-world.json"
    out_dir = tmp_path / "deeper" / "plans"
    out_dir.mkdir(parents=True)
    plan_file = out_dir / "plan.geojson"
    assert main(["solve", str(instance_file), "-o", str(plan_file), "-q"]) == 0
    properties = json.loads(plan_file.read_text())["properties"]
    assert not Path(properties["map"]).is_absolute()
    again = load_instance(plan_file)
    original = load_instance(instance_file)
    assert again.grid is not None and again.grid.name == "map.yaml"
    assert again.robot_radius == original.robot_radius
    assert again.task_points == original.task_points
    assert np.array_equal(again.grid.state, original.grid.state)
