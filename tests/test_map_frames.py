"""Where a map lies: far origins (UTM-sized, absurd), and the origin's yaw as Nav2 drives it.

Every test writes a real map (YAML and image) into ``tmp_path`` and reads it as a user would.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from mdpp_opt.geometry.distances import distance_matrix
from mdpp_opt.readers import load_instance

ROOT = Path(__file__).resolve().parents[1]
TURTLEBOT = ROOT / "instances" / "maps" / "turtlebot3_world" / "map.pgm"
TURTLEBOT_TASKS = json.loads((ROOT / "instances" / "turtlebot3-world.json").read_text())

MAP_FIELDS = "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def write_map(
    folder: Path,
    origin: tuple[float, float, float],
    resolution: float = 0.05,
    image: Path = TURTLEBOT,
) -> str:
    """A copy of ``image`` and a YAML placing it at ``origin``; returns the YAML's name."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(image, folder / image.name)
    x, y, yaw = origin
    (folder / "map.yaml").write_text(
        f"image: {image.name}\nresolution: {resolution!r}\norigin: [{x!r}, {y!r}, {yaw!r}]\n"
        + MAP_FIELDS
    )
    return "map.yaml"


def write_instance(
    folder: Path, origin: tuple[float, float], scale: float = 1.0, **extra: object
) -> Path:
    """The bundled turtlebot3 instance on ``folder/map.yaml``, the map's lower-left corner
    moved from (-10, -10) to ``origin`` and its cells scaled by ``scale``."""
    x0, y0 = origin

    def moved(p: list[float]) -> list[float]:
        return [x0 + (p[0] + 10.0) * scale, y0 + (p[1] + 10.0) * scale]

    data = {
        "name": "moved",
        "map": "map.yaml",
        "robot_radius": TURTLEBOT_TASKS["robot_radius"] * scale,
        "start": moved(TURTLEBOT_TASKS["start"]),
        "tasks": [moved(t) for t in TURTLEBOT_TASKS["tasks"]],
        **extra,
    }
    path = folder / "instance.json"
    path.write_text(json.dumps(data))
    return path


# --- fault 3: a UTM-sized origin ------------------------------------------------------------


@pytest.mark.parametrize("resolution", [0.05, 0.03])
def test_a_utm_origin_gives_the_same_distances_as_the_maps_own_origin(
    tmp_path: Path, resolution: float
) -> None:
    # The bundled map at its own origin and at a UTM-sized one (around easting 3.3e6,
    # northing 6.1e6): every point moved by the same offset, so F must not change. 3 cm cells
    # are what made the old transform (differences of to_lattice) 0.06 cells off.
    near, far = tmp_path / "near", tmp_path / "far"
    scale = resolution / 0.05
    utm = (3_300_000.0, 6_100_000.0)
    write_map(near, (-10.0, -10.0, 0.0), resolution)
    write_map(far, (*utm, 0.0), resolution)
    own = distance_matrix(load_instance(write_instance(near, (-10.0, -10.0), scale)))
    moved = distance_matrix(load_instance(write_instance(far, utm, scale)))
    assert np.isfinite(own.distances).all()
    np.testing.assert_allclose(moved.distances, own.distances, rtol=0, atol=1e-6)


# --- fault 9: origins so far that a cell is below the geometry's tolerance -------------------


def wall_map(folder: Path, origin: tuple[float, float, float]) -> Path:
    """A 20 x 20 free map at 5 cm with a one-cell wall down column 10, open at the bottom row;
    start left of the wall, a task right of it."""
    from PIL import Image

    pixels = np.full((20, 20), 254, dtype=np.uint8)
    pixels[:19, 10] = 0
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(pixels, mode="L").save(folder / "wall.pgm")
    x, y, yaw = origin
    (folder / "map.yaml").write_text(
        f"image: wall.pgm\nresolution: 0.05\norigin: [{x!r}, {y!r}, {yaw!r}]\n{MAP_FIELDS}"
    )
    data = {
        "name": "wall",
        "map": "map.yaml",
        "start": [x + 0.25, y + 0.8],
        "tasks": [[x + 0.775, y + 0.8]],
    }
    path = folder / "instance.json"
    path.write_text(json.dumps(data))
    return path


def test_a_one_cell_wall_near_the_origin_is_walked_around(tmp_path: Path) -> None:
    instance = load_instance(wall_map(tmp_path, (0.0, 0.0, 0.0)))
    # Straight across is 0.525 m; around the wall's open bottom end it is much longer.
    assert distance_matrix(instance).distances[0, 1] > 1.0


def test_an_origin_so_far_that_the_tolerance_swallows_a_cell_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = wall_map(tmp_path, (9.99e11, 0.0, 0.0))
    with pytest.raises(InstanceError, match="tolerance") as refused:
        distance_matrix(load_instance(path))
    assert "map.yaml" in str(refused.value)
    out = tmp_path / "plan.json"
    assert main(["solve", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: map map.yaml") and len(err.splitlines()) == 1
    assert not out.exists()


# --- the origin's yaw, as Nav2 drives a map --------------------------------------------------


def rooms_map(folder: Path, yaw: float) -> None:
    """A 10 x 10 map at 0.1 m (as nav2_map_server's test/testmap.yaml, origin [2, 3, yaw]): an
    L-shaped wall, so distances depend on where the cells are."""
    from PIL import Image

    pixels = np.full((10, 10), 254, dtype=np.uint8)
    pixels[2:8, 4] = 0
    pixels[7, 4:8] = 0
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(pixels, mode="L").save(folder / "rooms.pgm")
    (folder / "map.yaml").write_text(
        f"image: rooms.pgm\nresolution: 0.1\norigin: [2.0, 3.0, {yaw!r}]\n{MAP_FIELDS}"
    )


# Cell centres (row, col) in the map's own frame (metres from the origin, unrotated).
ROOM_CELLS = [(1, 1), (5, 2), (8, 8), (4, 7), (0, 9)]


def local(row: int, col: int) -> tuple[float, float]:
    return ((col + 0.5) * 0.1, (10 - row - 0.5) * 0.1)


def placed(yaw: float) -> list[list[float]]:
    """The cells' map-frame centres when the map is rotated by ``yaw`` about (2, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return [
        [2.0 + c * u - s * v, 3.0 + s * u + c * v] for u, v in (local(*rc) for rc in ROOM_CELLS)
    ]


def rooms_instance(
    folder: Path, points: list[list[float]], suffix: str = ".json", **extra: object
) -> Path:
    if suffix == ".json":
        data: dict[str, object] = {
            "map": "map.yaml",
            "start": points[0],
            "tasks": points[1:],
            **extra,
        }
        text = json.dumps(data)
    else:
        features = [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": p},
                "properties": {"role": "start" if i == 0 else "task"},
            }
            for i, p in enumerate(points)
        ]
        properties = {"map": "map.yaml", **extra}
        text = json.dumps(
            {"type": "FeatureCollection", "properties": properties, "features": features}
        )
    path = folder / f"instance{suffix}"
    path.write_text(text)
    return path


def test_the_yaw_is_ignored_as_nav2_does_with_one_warning_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat, turned = tmp_path / "flat", tmp_path / "turned"
    rooms_map(flat, 0.0)
    rooms_map(turned, 1.0)
    # Nav2's static layer puts cell (i, j) at origin x, y plus its unrotated offset.
    same_points = placed(0.0)
    expected = distance_matrix(load_instance(rooms_instance(flat, same_points))).distances
    instance = load_instance(rooms_instance(turned, same_points))
    assert instance.grid is not None
    assert instance.grid.origin == (2.0, 3.0, 0.0) and instance.grid.ignored_yaw == 1.0
    np.testing.assert_allclose(distance_matrix(instance).distances, expected, atol=1e-9)
    # nav2's own test map (10 x 10 cells of 0.1 m, origin [2, 3, 1.0]): map_server's rotated
    # frame puts the top-right cell 1.29 m from where the costmap has it.
    shift = np.hypot(*np.subtract(placed(1.0)[4], placed(0.0)[4]))
    assert ROOM_CELLS[4] == (0, 9) and shift == pytest.approx(1.288, abs=1e-3)
    # The CLI says so once, on stderr, and plans.
    out = tmp_path / "plan.json"
    assert main(["solve", str(rooms_instance(turned, same_points)), "-o", str(out)]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning")]
    assert warnings == [
        "warning: map map.yaml: origin yaw 1 rad (57.3 degrees) ignored, as Nav2's costmap and "
        'AMCL ignore it; "map_yaw": "rotate" in the instance plans in map_server\'s rotated '
        "frame instead"
    ]
    # a closed tour: at least there and back to the farthest task
    assert json.loads(out.read_text())["length"] >= 2 * expected[0].max() - 1e-9
    # --quiet prints nothing, the warning neither.
    assert main(["validate", str(rooms_instance(turned, same_points)), "-q"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("suffix", [".json", ".geojson"])
def test_map_yaw_rotate_opts_in_to_map_servers_rotated_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    flat, turned = tmp_path / "flat", tmp_path / "turned"
    rooms_map(flat, 0.0)
    rooms_map(turned, 1.0)
    expected = distance_matrix(load_instance(rooms_instance(flat, placed(0.0)))).distances
    path = rooms_instance(turned, placed(1.0), suffix, map_yaw="rotate")
    instance = load_instance(path)
    assert instance.grid is not None and instance.grid.origin == (2.0, 3.0, 1.0)
    np.testing.assert_allclose(distance_matrix(instance).distances, expected, atol=1e-9)
    assert main(["validate", str(path)]) == 0
    assert "warning" not in capsys.readouterr().err
    # Written back, the choice stays.
    from mdpp_opt.writers.instance_json import instance_to_dict

    assert instance_to_dict(instance, turned)["map_yaw"] == "rotate"
    assert "map_yaw" not in instance_to_dict(load_instance(rooms_instance(turned, placed(0.0))))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"map_yaw": "turn"}, "map_yaw must be 'ignore' or 'rotate', got 'turn'"),
        ({"map_yaw": 1}, "map_yaw must be 'ignore' or 'rotate', got 1"),
    ],
)
def test_bad_map_yaw_is_refused_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: dict[str, object], message: str
) -> None:
    rooms_map(tmp_path, 1.0)
    path = rooms_instance(tmp_path, placed(0.0), **extra)
    assert main(["validate", str(path)]) == 2
    assert capsys.readouterr().err == f"error: {message}\n"


def test_map_yaw_without_a_map_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "plain.json"
    path.write_text(json.dumps({"start": [0, 0], "tasks": [[1, 1]], "map_yaw": "rotate"}))
    assert main(["validate", str(path)]) == 2
    assert (
        "map_yaw says how a map's origin yaw counts, but there is no map" in capsys.readouterr().err
    )


def test_a_utm_origin_with_a_rotated_map_keeps_the_distances(tmp_path: Path) -> None:
    # The old raster transform was 0.08 cells off here (5 cm cells, yaw 0.3, origin 6e6).
    yaw = 0.3
    near, far = tmp_path / "near", tmp_path / "far"
    utm = (3_300_000.0, 6_100_000.0)
    write_map(near, (-10.0, -10.0, yaw))
    write_map(far, (*utm, yaw))
    c, s = np.cos(yaw), np.sin(yaw)

    def turned(folder: Path, origin: tuple[float, float]) -> Path:
        path = write_instance(folder, origin, map_yaw="rotate")
        data = json.loads(path.read_text())
        x0, y0 = origin

        def rotate(p: list[float]) -> list[float]:
            u, v = p[0] - x0, p[1] - y0
            return [x0 + c * u - s * v, y0 + s * u + c * v]

        data["start"] = rotate(data["start"])
        data["tasks"] = [rotate(t) for t in data["tasks"]]
        path.write_text(json.dumps(data))
        return path

    own = distance_matrix(load_instance(turned(near, (-10.0, -10.0)))).distances
    moved = distance_matrix(load_instance(turned(far, utm))).distances
    assert np.isfinite(own).all()
    np.testing.assert_allclose(moved, own, rtol=0, atol=1e-6)
