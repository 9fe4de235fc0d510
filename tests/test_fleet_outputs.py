"""A fleet's generated output names (issue 22, item 11): never colliding with each other or with
an input, and refused before the search, naming the file."""

from __future__ import annotations

import importlib
import json
import os
import shutil
from pathlib import Path

import pytest

from mdpp_opt.cli import main
from mdpp_opt.writers.nav2 import robot_file_names
from tests.cli_support import one_error_line

ROOMS = Path(__file__).parent / "data" / "maps"


@pytest.mark.parametrize(
    "ids",
    [
        ["a_b-2", "a b", "a/b"],
        ["a b", "a/b", "a_b-1"],
        ["x", "X", "x-1", "x-1"],
        ["", "robot", "?", "robot-2"],
    ],
)
def test_robot_file_names_never_collide(ids: list[str]) -> None:
    names = robot_file_names("out/route.yaml", ids)
    assert len({name.lower() for name in names}) == len(ids)
    assert all(name.startswith("out/route.") and name.endswith(".yaml") for name in names)


def fleet_instance(tmp_path: Path, ids: list[str], extra: dict | None = None) -> Path:
    document = {
        "name": "names",
        "robots": [{"id": robot, "start": [float(i), 0.0]} for i, robot in enumerate(ids)],
        "tasks": [[5.0, 5.0], [6.0, 1.0], [2.0, 7.0]],
        **(extra or {}),
    }
    path = tmp_path / "fleet.json"
    path.write_text(json.dumps(document))
    return path


def test_ids_that_sanitise_alike_each_get_a_waypoint_file(tmp_path: Path) -> None:
    path = fleet_instance(tmp_path, ["a_b-2", "a b", "a/b"])
    out = tmp_path / "out"
    out.mkdir()
    assert main(["solve", str(path), "-o", str(out / "route.yaml"), "-q"]) == 0
    assert len(os.listdir(out)) == 3


def no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    def refused(*args, **kwargs):
        raise AssertionError("the search ran before the outputs were checked")

    monkeypatch.setattr(importlib.import_module("mdpp_opt.solve"), "solve", refused)


def test_a_fleet_waypoint_file_over_the_instance_map_is_refused_before_the_search(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The map is site.r1.yaml; "-o site.yaml" for robot r1 would write site.r1.yaml.
    shutil.copy(ROOMS / "rooms.pgm", tmp_path / "rooms.pgm")
    (tmp_path / "site.r1.yaml").write_text((ROOMS / "rooms.yaml").read_text())
    before = (tmp_path / "site.r1.yaml").read_bytes()
    document = {
        "name": "site",
        "map": "site.r1.yaml",
        "robots": [{"id": "r1", "start": [0.25, 5.25]}, {"id": "r2", "start": [0.75, 5.25]}],
        "tasks": [[-0.25, 4.25], [1.75, 5.75]],
    }
    path = tmp_path / "site.json"
    path.write_text(json.dumps(document))
    no_search(monkeypatch)
    assert main(["solve", str(path), "-o", str(tmp_path / "site.yaml")]) == 2
    line = one_error_line(capsys)
    assert "site.r1.yaml" in line and "map file" in line
    assert (tmp_path / "site.r1.yaml").read_bytes() == before


def test_generated_names_that_meet_through_a_link_are_refused_before_the_search(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # "-o route.yaml -o other.yaml" writes route.a.yaml and other.a.yaml (among others), and
    # other.a.yaml is a link to route.a.yaml: the given names differ, the generated do not.
    path = fleet_instance(tmp_path, ["a", "b"])
    os.symlink(tmp_path / "route.a.yaml", tmp_path / "other.a.yaml")
    no_search(monkeypatch)
    outputs = ["-o", str(tmp_path / "route.yaml"), "-o", str(tmp_path / "other.yaml")]
    assert main(["solve", str(path), *outputs]) == 2
    line = one_error_line(capsys)
    assert "other.a.yaml" in line and "same file" in line
