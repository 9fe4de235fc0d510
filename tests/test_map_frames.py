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
