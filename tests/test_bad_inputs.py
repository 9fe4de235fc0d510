"""Every kind of bad input is refused the same way: exit 2, one ``error:`` line, nothing written.

One file per kind lives in ``tests/data/bad/``; the table below pairs each with a fragment of
the message it must produce (the element at fault). Inputs that cannot live in git (a FIFO, a
directory, a device, a missing file) and bad command lines are built here. Every case runs
through ``mdpp_opt.cli.main`` with ``-o`` pointing into an empty directory that must still be
empty afterwards (no plan, no temporary file); a sample also runs as a real subprocess.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdpp_opt.cli import main

BAD = Path(__file__).parent / "data" / "bad"
INSTANCES = Path(__file__).parents[1] / "instances"
GOOD = INSTANCES / "paper.json"

# file in tests/data/bad -> (extra solve arguments, fragment the one error line must contain)
FILE_CASES: dict[str, tuple[tuple[str, ...], str]] = {
    # the file itself
    "empty.json": ((), "is empty"),
    "whitespace_only.json": ((), "is empty"),
    "not_utf8.json": ((), "is not UTF-8 text"),
    "unknown_extension.txt": ((), "unknown instance format '.txt'"),
    # JSON syntax
    "invalid_json.json": ((), "invalid JSON at line 2"),
    "trailing_garbage.json": ((), "invalid JSON at line 2 column 1: Extra data"),
    "single_quotes.json": ((), "invalid JSON at line 1"),
    "deep_nesting_arrays.json": ((), "nested too deeply"),
    "deep_nesting_objects.json": ((), "nested too deeply"),
    # document shape
    "top_level_array.json": ((), "instance must be a JSON object, got an array"),
    "top_level_string.json": ((), "instance must be a JSON object, got a string"),
    "top_level_null.json": ((), "instance must be a JSON object, got null"),
    "missing_start.json": ((), "no 'start'"),
    "missing_tasks.json": ((), "no 'tasks'"),
    "unknown_field.json": ((), "unknown field 'obstacle'"),
    "name_not_string.json": ((), "name must be a string"),
    "tasks_not_list.json": ((), "tasks must be a list"),
    "obstacles_not_list.json": ((), "obstacles must be a list"),
    "start_is_string.json": ((), "start must be a point"),
    "end_three_coordinates.json": ((), "end must be a point [x, y], got [19, 19, 0]"),
    "coordinate_is_bool.json": ((), "task 1 x must be a number, got True"),
    "coordinate_is_string.json": ((), "task 0 y must be a number"),
    "task_object_without_xy.json": ((), "task 1 has no 'xy'"),
    "task_id_is_list.json": ((), "task 0 id must be a string"),
    "obstacle_vertex_not_point.json": ((), "obstacle 0 vertex 2 must be a point"),
    "radius_is_string.json": ((), "robot_radius must be a number"),
    # numbers
    "nan_coordinate.json": ((), "task 0 x must be finite, got nan"),
    "infinity_coordinate.json": ((), "obstacle 0 vertex 2 y must be finite, got inf"),
    "negative_infinity_end.json": ((), "end x must be finite, got -inf"),
    "nan_radius.json": ((), "robot_radius must be finite"),
    "overflowing_number.json": ((), "start x must be finite"),
    "huge_coordinate.json": ((), "task 2 x is too large"),
    "negative_radius.json": ((), "robot_radius must not be negative, got -0.5"),
    # polygons
    "obstacle_two_vertices.json": ((), "obstacle 1 has fewer than 3 distinct vertices"),
    "obstacle_repeated_vertices.json": ((), "obstacle 0 has fewer than 3 distinct vertices"),
    "obstacle_collinear.json": ((), "obstacle 0 has zero area"),
    "obstacle_self_intersecting.json": ((), "obstacle 0 is not a simple polygon"),
    "boundary_self_intersecting.json": ((), "boundary is not a simple polygon"),
    "boundary_two_vertices.json": ((), "boundary has fewer than 3 distinct vertices"),
    "obstacle_thinner_than_tolerance.json": ((), "obstacle 1 is about 0.001"),
    # terminals outside free space
    "start_inside_obstacle.json": ((), "start at (6, 6) lies inside obstacle 0"),
    "task_inside_obstacle.json": ((), "task 2 at (14, 12) lies inside obstacle 1"),
    "end_inside_obstacle.json": ((), "end at (5, 7) lies inside obstacle 0"),
    "start_outside_boundary.json": ((), "start at (-3, 1) lies outside the boundary"),
    "task_outside_boundary.json": ((), "task 1 at (25, 12) lies outside the boundary"),
    "task_within_robot_radius.json": ((), "task 1 at (8.5, 6) is 0.5 from obstacle 0, closer"),
    "end_within_robot_radius_of_boundary.json": ((), "end at (19.8, 19) is 0.2 from the boundary"),
    "unreachable_task_pocket.json": ((), "task 2 at (13, 13) cannot be reached"),
    "unreachable_end_wall.json": ((), "end at (19, 19) cannot be reached"),
    # GeoJSON instances
    "geojson_without_start.geojson": ((), "GeoJSON has no start point"),
    "geojson_two_starts.geojson": ((), "feature 13: a second start point"),
    "geojson_not_a_feature_collection.geojson": ((), "must be a FeatureCollection"),
    "geojson_unknown_role.geojson": ((), "feature 1: unknown role 'wall'"),
    "geojson_feature_without_role.geojson": ((), "feature 1 has no 'role' property"),
    "geojson_line_as_obstacle.geojson": ((), "feature 1 (obstacle) needs a Polygon"),
    "geojson_polygon_with_hole.geojson": ((), "feature 1 (obstacle): polygons with holes"),
    "geojson_nan_vertex.geojson": ((), "feature 1 (obstacle) vertex 0 x must be finite"),
    # TSPLIB files
    "tsplib_truncated.tsp": ((), "NODE_COORD_SECTION line 8: expected 'node x y'"),
    "tsplib_header_only.tsp": ((), "no NODE_COORD_SECTION"),
    "tsplib_not_tsplib.tsp": ((), "TSPLIB line 1: cannot read"),
    "tsplib_unsupported_metric_geo.tsp": ((), "unsupported EDGE_WEIGHT_TYPE GEO"),
    "tsplib_unsupported_type_atsp.tsp": ((), "unsupported TSPLIB TYPE ATSP"),
    "tsplib_negative_dimension.tsp": ((), "DIMENSION must be an integer of at least 2"),
    "tsplib_node_beyond_dimension.tsp": ((), "node 3 outside 1..2"),
    "tsplib_nan_coordinate.tsp": ((), "line 7: bad coordinate 'nan'"),
    "tsplib_huge_coordinate.tsp": ((), "line 7: coordinate '1e300' is too large"),
    "tsplib_two_fixed_edges.tsp": ((), "FIXED_EDGES_SECTION with 2 edges"),
    "tsplib_fixed_edge_out_of_range.tsp": ((), "FIXED_EDGES_SECTION node 9 outside 1..3"),
    # fleets (DESIGN.md "Fleets")
    "fleet_robots_and_start.json": ((), "both 'robots' and a top-level 'start'"),
    "fleet_empty_robots.json": ((), "robots is empty"),
    "fleet_robots_not_list.json": ((), "robots must be a list of robots, got an object"),
    "fleet_duplicate_robot_ids.json": ((), "robot 1 has the id 'r1' of robot 0"),
    "fleet_robot_without_start.json": ((), "robot 1 has no 'start'"),
    "fleet_robot_unknown_field.json": ((), "unknown field 'battery' in robot 1"),
    "fleet_robot_start_inside_obstacle.json": (
        (),
        "robot r2 start at (6, 6) lies inside obstacle 0",
    ),
    "fleet_robot_end_inside_obstacle.json": ((), "robot r2 end at (14, 12) lies inside obstacle 1"),
    "fleet_robot_start_cut_off.json": (
        (),
        "robot r2 start at (19, 19) cannot be reached from robot r1",
    ),
    "fleet_unknown_objective.json": ((), "objective must be one of makespan, total, got 'fastest'"),
    "fleet_objective_without_robots.json": ((), "there are no robots"),
    "fleet_zero_max_length.json": ((), "robot 1 max_length must be positive, got 0"),
    "fleet_negative_max_length.json": ((), "robot 0 max_length must be positive, got -5"),
    "fleet_max_length_is_string.json": ((), "robot 0 max_length must be a number"),
    "fleet_task_beyond_max_length.json": (
        (),
        "task 1 at (2, 12) is out of every robot's max_length",
    ),
    "fleet_end_beyond_max_length.json": ((), "robot r2 cannot reach its end within its max_length"),
    "fleet_too_many_robots.json": ((), "1,001 robots is more than the 1,000"),
    # sizes an exact solver refuses
    "enumerate_eleven_tasks.json": (("--solver", "enumerate"), "refuses more than 10 tasks"),
    "held_karp_forty_tasks.json": (("--solver", "held-karp"), "held-karp needs"),
}

# bad command lines on a good instance: (arguments after the instance, fragment)
ARGUMENT_CASES: dict[str, tuple[tuple[str, ...], str]] = {
    "unknown_solver": (("--solver", "magic"), "invalid choice: 'magic'"),
    "negative_time_limit": (("--time-limit", "-1"), "--time-limit: must be a positive"),
    "zero_time_limit": (("--time-limit", "0"), "--time-limit: must be a positive"),
    "nan_time_limit": (("--time-limit", "nan"), "--time-limit: must be a positive"),
    "infinite_time_limit": (("--time-limit", "inf"), "--time-limit: must be a positive"),
    "text_time_limit": (("--time-limit", "soon"), "--time-limit: not a number"),
    "text_seed": (("--seed", "x"), "--seed: invalid int value"),
    "unknown_option": (("--fast",), "unrecognized arguments: --fast"),
    "zero_robots": (("--robots", "0"), "--robots: must be from 1 to 1000, got 0"),
    "too_many_robots": (("--robots", "1001"), "--robots: must be from 1 to 1000, got 1001"),
    "text_robots": (("--robots", "two"), "--robots: not a whole number: 'two'"),
    "unknown_objective": (("--robots", "2", "--objective", "fastest"), "invalid choice: 'fastest'"),
    "objective_without_robots": (("--objective", "total"), "there are no robots"),
}

# a fleet file with a bad command line: (arguments after the instance, fragment)
FLEET = BAD.parent / "fleet" / "two_robots.json"
FLEET_ARGUMENT_CASES: dict[str, tuple[tuple[str, ...], str]] = {
    "robots_on_a_fleet_file": (("--robots", "3"), "the instance states its robots already"),
}


def run_cli(
    capsys: pytest.CaptureFixture[str], argv: list[str], out_dir: Path, expected: str
) -> None:
    """Run ``mdpp`` in-process and check the whole refusal contract."""
    before = set(os.listdir(out_dir))
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: "), lines[0]
    assert expected in lines[0], lines[0]
    assert "Traceback" not in captured.err
    assert captured.out == ""
    assert set(os.listdir(out_dir)) == before, "an output or temporary file was left behind"


def test_the_corpus_has_one_file_per_kind_and_every_file_is_in_the_table() -> None:
    files = {p.name for p in BAD.iterdir() if p.is_file()}
    assert files == set(FILE_CASES)
    assert len(FILE_CASES) + len(ARGUMENT_CASES) >= 25


@pytest.mark.parametrize("name", sorted(FILE_CASES))
def test_bad_file_is_refused(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    extra, expected = FILE_CASES[name]
    plan = tmp_path / "plan.json"
    run_cli(capsys, ["solve", str(BAD / name), "-o", str(plan), *extra], tmp_path, expected)
    assert not plan.exists()


@pytest.mark.parametrize("name", sorted(n for n, (extra, _) in FILE_CASES.items() if not extra))
def test_validate_gives_the_same_message(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_cli(capsys, ["validate", str(BAD / name)], tmp_path, FILE_CASES[name][1])


@pytest.mark.parametrize("name", sorted(ARGUMENT_CASES))
def test_bad_argument_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra, expected = ARGUMENT_CASES[name]
    plan = tmp_path / "plan.json"
    run_cli(capsys, ["solve", str(GOOD), "-o", str(plan), *extra], tmp_path, expected)


@pytest.mark.parametrize("name", sorted(FLEET_ARGUMENT_CASES))
def test_bad_fleet_argument_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra, expected = FLEET_ARGUMENT_CASES[name]
    plan = tmp_path / "plan.json"
    run_cli(capsys, ["solve", str(FLEET), "-o", str(plan), *extra], tmp_path, expected)


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    argv = ["solve", str(tmp_path / "nowhere.json"), "-o", str(out / "plan.json")]
    run_cli(capsys, argv, out, "nowhere.json: no such file")


def test_directory_instead_of_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Unreadable even for root (tests may run as root, so file permissions prove nothing).
    folder = tmp_path / "instance.json"
    folder.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    run_cli(capsys, ["solve", str(folder), "-o", str(out / "plan.json")], out, "is a directory")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_is_refused_without_blocking(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Reading a FIFO with no writer would block forever: it must be refused before opening.
    fifo = tmp_path / "instance.json"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    out.mkdir()
    run_cli(capsys, ["solve", str(fifo), "-o", str(out / "plan.json")], out, "not a regular file")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_endless_device_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # /dev/zero has size 0 but never ends: reading it would exhaust memory.
    run_cli(capsys, ["solve", "/dev/zero", "-o", str(tmp_path / "p.json")], tmp_path, "regular")


def test_name_with_nul_byte(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_cli(capsys, ["validate", "a\0b.json"], tmp_path, "not a valid file name")


def test_name_with_a_newline_stays_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_cli(capsys, ["validate", str(tmp_path / "a\nb.json")], tmp_path, "a\\nb.json': no such")
    broken = tmp_path / "c\nd.json"
    broken.write_text("")
    run_cli(capsys, ["validate", str(broken)], tmp_path, "d.json' is empty")


@pytest.mark.parametrize(
    ("output", "expected"),
    [
        ("plan.txt", "must end in .json, .geojson, .yaml, .yml or .mcap"),
        ("missing/plan.json", "does not exist"),
        ("folder.json", "is a directory"),
    ],
)
def test_bad_output_path(
    output: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "folder.json").mkdir()
    run_cli(capsys, ["solve", str(GOOD), "-o", str(tmp_path / output)], tmp_path, expected)
    assert not any((tmp_path / "folder.json").iterdir())


def test_plan_over_the_instance_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    instance = tmp_path / "map.geojson"
    shutil.copy(INSTANCES / "paper.geojson", instance)
    before = instance.read_bytes()
    argv = ["solve", str(instance), "-o", str(tmp_path / "." / "map.geojson")]
    run_cli(capsys, argv, tmp_path, "is the instance file itself")
    assert instance.read_bytes() == before


def test_unwritable_output_is_one_line(tmp_path: Path) -> None:
    """A write that fails after solving (target turned into a directory) is one line too."""
    from mdpp_opt.errors import OutputError
    from mdpp_opt.writers.atomic import write_atomic

    target = tmp_path / "plan.json"
    target.mkdir()
    with pytest.raises(OutputError, match="is a directory"):
        write_atomic(target, "{}")
    with pytest.raises(OutputError, match="cannot write"):
        write_atomic(tmp_path / "gone" / "plan.json", "{}")
    assert sorted(os.listdir(tmp_path)) == ["plan.json"]


SUBPROCESS_SAMPLE = [  # each real process spends ~1.5 s importing OR-Tools: a sample only
    "geojson_without_start.geojson",
    "tsplib_truncated.tsp",
    "unreachable_task_pocket.json",
]


@pytest.mark.parametrize("name", SUBPROCESS_SAMPLE)
def test_bad_file_in_a_real_process(name: str, tmp_path: Path) -> None:
    extra, expected = FILE_CASES[name]
    plan = tmp_path / "plan.json"
    done = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "solve", str(BAD / name), "-o", str(plan), *extra],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], lines
    assert done.stdout == ""
    assert os.listdir(tmp_path) == []


def test_bad_argument_in_a_real_process(tmp_path: Path) -> None:
    mdpp = shutil.which("mdpp", path=str(Path(sys.executable).parent))
    command = [mdpp] if mdpp else [sys.executable, "-m", "mdpp_opt"]
    done = subprocess.run(
        [*command, "solve", str(GOOD), "--time-limit", "-3", "-o", str(tmp_path / "p.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "--time-limit" in done.stderr
    assert os.listdir(tmp_path) == []


# --- fuzzing: whatever the document holds, the readers raise InstanceError or succeed ---------

JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=5)
        | st.dictionaries(st.sampled_from(["xy", "id", "x", "type"]), children, max_size=3)
    ),
    max_leaves=12,
)
POINTS = st.lists(st.floats(-30, 30, allow_nan=False), min_size=2, max_size=2)
FIELDS = ["name", "boundary", "obstacles", "robot_radius", "start", "end", "tasks"]


@st.composite
def mangled_instances(draw: st.DrawFn) -> dict[str, object]:
    """A plausible instance with one to three fields replaced by arbitrary JSON values."""
    data: dict[str, object] = {
        "boundary": [[0, 0], [20, 0], [20, 20], [0, 20]],
        "obstacles": [[[4, 4], [8, 4], [8, 8], [4, 8]]],
        "start": draw(POINTS),
        "tasks": draw(st.lists(POINTS | st.fixed_dictionaries({"xy": POINTS}), max_size=4)),
    }
    for field in draw(st.lists(st.sampled_from(FIELDS), min_size=1, max_size=3, unique=True)):
        if draw(st.booleans()):
            data[field] = draw(JSON_VALUES)
        else:
            data.pop(field, None)
    return data


@settings(max_examples=150, deadline=None)
@given(data=mangled_instances())
def test_mangled_json_instances_raise_only_instance_errors(data: dict[str, object]) -> None:
    from mdpp_opt.errors import InstanceError
    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.readers.json_instance import instance_from_mapping

    text = json.dumps(data)  # NaN and infinities become the JSON literals Python accepts
    try:
        instance = instance_from_mapping(json.loads(text))
        distance_matrix(instance)
    except InstanceError as exc:
        assert "\n" not in str(exc)


TSPLIB_LINES = [
    "NAME : x",
    "TYPE : TSP",
    "DIMENSION : 3",
    "DIMENSION : x",
    "EDGE_WEIGHT_TYPE : EUC_2D",
    "EDGE_WEIGHT_TYPE : GEO",
    "NODE_COORD_SECTION",
    "FIXED_EDGES_SECTION",
    "-1",
    "EOF",
    "1 0 0",
    "2 3 4",
    "3 1e400 2",
    "3 -5 2.5",
    "1 2",
    "4 1 1",
    "COMMENT : a : b",
    "",
]


@settings(max_examples=100, deadline=None)
@given(lines=st.lists(st.sampled_from(TSPLIB_LINES), max_size=14))
def test_random_tsplib_text_raises_only_instance_errors(lines: list[str]) -> None:
    from mdpp_opt.errors import InstanceError
    from mdpp_opt.readers.tsplib import read_tsplib

    try:
        read_tsplib("\n".join(lines), "fuzz")
    except InstanceError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=100, deadline=None)
@given(
    features=st.lists(
        st.fixed_dictionaries(
            {
                "type": st.sampled_from(["Feature", "Feature", "Thing"]),
                "geometry": st.one_of(
                    JSON_VALUES,
                    st.fixed_dictionaries(
                        {"type": st.sampled_from(["Point", "Polygon"]), "coordinates": JSON_VALUES}
                    ),
                    st.fixed_dictionaries({"type": st.just("Point"), "coordinates": POINTS}),
                ),
                "properties": st.one_of(
                    JSON_VALUES,
                    st.fixed_dictionaries(
                        {"role": st.sampled_from(["start", "end", "task", "obstacle", "x"])}
                    ),
                ),
            }
        ),
        max_size=5,
    )
)
def test_random_geojson_raises_only_instance_errors(features: list[object]) -> None:
    from mdpp_opt.errors import InstanceError
    from mdpp_opt.readers.geojson_instance import read_geojson_instance

    text = json.dumps({"type": "FeatureCollection", "features": features})
    try:
        read_geojson_instance(text, "fuzz")
    except InstanceError as exc:
        assert "\n" not in str(exc)


# --- ROS maps: the instance names a map, and the map is at fault --------------------------
#
# Each YAML in tests/data/bad/maps/ is one kind of bad map; the images beside them are what
# those YAMLs name. Inputs that must be generated (16-bit PNGs, a PNG header that promises a
# decompression bomb, a YAML holding a path of this run) are built in tmp_path. The instance
# file is written in tmp_path for every case; its start and tasks are anywhere (nothing here
# gets as far as checking terminals against the map).

BAD_MAPS = BAD / "maps"
BAD_MAP_IMAGES = {
    "tiny.pgm",
    "truncated.pgm",
    "zero_size.pgm",
    "not_an_image.pgm",
}

# YAML in tests/data/bad/maps -> fragment the one error line must contain
MAP_CASES: dict[str, str] = {
    # the YAML file
    "empty.yaml": "map empty.yaml is empty",
    "not_utf8.yaml": "map not_utf8.yaml is not UTF-8 text",
    "only_comments.yaml": "map only_comments.yaml holds no YAML document",
    "invalid_syntax.yaml": "map invalid_syntax.yaml: invalid YAML at line 3",
    "top_level_list.yaml": "map top_level_list.yaml must be a YAML mapping",
    "python_tag.yaml": "YAML tag '!!python/object/apply:os.getcwd' at line 1 column 8 is not",
    # fields
    "no_image.yaml": "map no_image.yaml has no 'image'",
    "no_resolution.yaml": "map no_resolution.yaml has no 'resolution'",
    "no_origin.yaml": "map no_origin.yaml has no 'origin'",
    "no_free_thresh.yaml": "map no_free_thresh.yaml has no 'free_thresh'",
    "resolution_zero.yaml": "map resolution_zero.yaml: resolution must be positive, got 0",
    "resolution_negative.yaml": "resolution must be positive, got -0.05",
    "resolution_not_a_number.yaml": "resolution must be a number, got 'fine'",
    "origin_two_numbers.yaml": "origin must be [x, y, yaw], got [0.0, 0.0]",
    "origin_nan.yaml": "origin y must be finite",
    "occupied_thresh_above_one.yaml": "occupied_thresh must be between 0 and 1, got 1.5",
    "free_thresh_negative.yaml": "free_thresh must be between 0 and 1, got -0.1",
    "free_thresh_above_occupied.yaml": "free_thresh 0.7 must be below occupied_thresh 0.65",
    "free_thresh_equals_occupied.yaml": "free_thresh 0.5 must be below occupied_thresh 0.5",
    "negate_two.yaml": "negate must be 0 or 1",
    "unknown_mode.yaml": "mode must be trinary, scale or raw, got 'ternary'",
    # the image it names
    "image_empty_name.yaml": "map image_empty_name.yaml: image is empty",
    "image_file_missing.yaml": "map image_file_missing.yaml: no such image file 'nowhere.pgm'",
    "image_is_a_directory.yaml": "image . is a directory",
    "image_not_an_image.yaml": "image not_an_image.pgm is not a PNG, PGM or BMP image",
    "image_zero_size_pgm.yaml": "image zero_size.pgm is not a PNG, PGM or BMP image",
    "image_truncated_pgm.yaml": "image truncated.pgm cannot be decoded (image file is truncated",
}


def png_header_only(width: int, height: int, mode: str = "L") -> bytes:
    """A valid 1 x 1 PNG whose IHDR is patched to claim ``width`` x ``height``."""
    import io
    import struct
    import zlib

    from PIL import Image

    buffer = io.BytesIO()
    Image.new(mode, (1, 1)).save(buffer, format="PNG")
    data = bytearray(buffer.getvalue())
    assert data[12:16] == b"IHDR"
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return bytes(data)


def png_16_bit_rgb() -> bytes:
    """A 1 x 1 RGB PNG with 16-bit samples (Pillow reads it as 8-bit RGB without a word)."""
    import struct
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    header = struct.pack(">IIBBBBB", 1, 1, 16, 2, 0, 0, 0)
    pixels = zlib.compress(b"\x00" + b"\x12\x34" * 3)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", pixels) + chunk(b"IEND", b"")
    )


MAP_YAML = (
    "image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def _map_with_image(folder: Path, name: str, data: bytes) -> Path:
    (folder / name).write_bytes(data)
    path = folder / f"{Path(name).stem}.yaml"
    path.write_text(MAP_YAML.format(image=name))
    return path


def _jpeg(folder: Path) -> Path:
    from PIL import Image

    Image.new("L", (2, 2)).save(folder / "photo.jpg")
    path = folder / "photo.yaml"
    path.write_text(MAP_YAML.format(image="photo.jpg"))
    return path


# generated case -> (builder of the map YAML in a folder, fragment)
GENERATED_MAP_CASES = {
    "missing_yaml": (lambda d: d / "nowhere.yaml", "map nowhere.yaml: no such file"),
    "yaml_is_a_directory": (
        lambda d: (d / "folder.yaml").mkdir() or d / "folder.yaml",
        "map folder.yaml is a directory, not a map YAML file",
    ),
    "sixteen_bit_rgb_png": (
        lambda d: _map_with_image(d, "rgb16.png", png_16_bit_rgb()),
        "image rgb16.png: 16-bit colour images are not supported",
    ),
    "decompression_bomb_png": (
        lambda d: _map_with_image(d, "bomb.png", png_header_only(100_000, 100_000)),
        "image bomb.png is too large",
    ),
    "above_max_map_cells_png": (
        lambda d: _map_with_image(d, "big.png", png_header_only(8000, 6000)),
        "image big.png is too large: 8000 x 6000 = 48,000,000 cells, at most 40,000,000",
    ),
    "jpeg_image": (_jpeg, "image photo.jpg is not a PNG, PGM or BMP image"),
}


def write_map_instance(folder: Path, map_value: object, **extra: object) -> Path:
    path = folder / "instance.json"
    document = {"map": map_value, "start": [1, 1], "tasks": [[2, 2]], **extra}
    path.write_text(json.dumps(document))
    return path


def refused_by_validate_and_solve(
    capsys: pytest.CaptureFixture[str], instance: Path, tmp_path: Path, expected: str
) -> None:
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    run_cli(capsys, ["validate", str(instance)], out, expected)
    plan = out / "plan.json"
    run_cli(capsys, ["solve", str(instance), "-o", str(plan)], out, expected)
    assert not plan.exists()


def test_the_map_corpus_has_one_yaml_per_kind_and_every_file_is_used() -> None:
    files = {p.name for p in BAD_MAPS.iterdir() if p.is_file()}
    assert files == set(MAP_CASES) | BAD_MAP_IMAGES


@pytest.mark.parametrize("name", sorted(MAP_CASES))
def test_bad_map_is_refused(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    instance = write_map_instance(tmp_path, str(BAD_MAPS / name))
    refused_by_validate_and_solve(capsys, instance, tmp_path, MAP_CASES[name])


@pytest.mark.parametrize("name", sorted(GENERATED_MAP_CASES))
def test_generated_bad_map_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build, expected = GENERATED_MAP_CASES[name]
    maps = tmp_path / "maps"
    maps.mkdir()
    build(maps)
    map_path = next(iter(sorted(maps.glob("*.yaml"))), maps / "nowhere.yaml")
    instance = write_map_instance(tmp_path, f"maps/{map_path.name}")  # relative to the instance
    refused_by_validate_and_solve(capsys, instance, tmp_path, expected)


def test_map_above_the_cell_limit_is_refused_before_decoding(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from mdpp_opt.readers import rosmap

    monkeypatch.setattr(rosmap, "MAX_MAP_CELLS", 10)
    # The header says 4 x 4 but there is no pixel data: a decode would fail differently.
    path = _map_with_image(tmp_path, "four.png", png_header_only(4, 4))
    instance = write_map_instance(tmp_path, str(path))
    refused_by_validate_and_solve(capsys, instance, tmp_path, "4 x 4 = 16 cells, at most 10")


def test_yaml_language_tags_are_never_executed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pwned = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text(
        f'image: !!python/object/apply:os.system ["touch {pwned}"]\nresolution: 0.05\n'
        "origin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    instance = write_map_instance(tmp_path, "evil.yaml")
    refused_by_validate_and_solve(
        capsys, instance, tmp_path, "map evil.yaml: YAML tag '!!python/object/apply:os.system'"
    )
    assert not pwned.exists()


@pytest.mark.parametrize(
    ("fields", "expected"),
    [
        ({"map": 3}, "map must be the path of a map_server YAML file, got 3"),
        ({"map": ["a.yaml"]}, "map must be the path of a map_server YAML file"),
        ({"map": " "}, "map must not be empty"),
        ({"unknown": "maybe"}, "unknown must be 'free' or 'blocked', got 'maybe'"),
        ({"unknown": True}, "unknown must be 'free' or 'blocked', got True"),
        ({"map": None, "unknown": "free"}, "there is no map"),
    ],
)
def test_bad_map_fields_in_the_instance(
    fields: dict[str, object], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document = {"map": str(BAD_MAPS / "no_image.yaml"), **fields}  # the map is never read
    instance = write_map_instance(tmp_path, document.pop("map"), **document)
    refused_by_validate_and_solve(capsys, instance, tmp_path, expected)


def test_bad_map_named_by_a_geojson_instance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    instance = tmp_path / "site.geojson"
    start = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, 1]}}
    start["properties"] = {"role": "start"}
    collection = {"type": "FeatureCollection", "properties": {"map": "maps/none.yaml"}}
    instance.write_text(json.dumps({**collection, "features": [start]}))
    refused_by_validate_and_solve(capsys, instance, tmp_path, "map none.yaml: no such file")


def test_bad_map_in_a_real_process(tmp_path: Path) -> None:
    instance = write_map_instance(tmp_path, str(BAD_MAPS / "python_tag.yaml"))
    done = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "validate", str(instance)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("error: map python_tag.yaml: YAML tag"), lines
    assert done.stdout == ""


# --- ROS maps: the map is fine, a terminal is not ------------------------------------------
#
# tests/data/maps/rooms.yaml: 12 x 9 cells of 0.5 m, origin (-1, 2); two rooms joined by a door,
# a sealed pocket at the lower left, a band of unknown cells. The start (0.25, 5.25) is free.

ROOMS = Path(__file__).parent / "data" / "maps" / "rooms.yaml"

TERMINAL_MAP_CASES: dict[str, tuple[list[float], float, str]] = {
    "occupied": ([0.75, 6.25], 0.0, "task 0 at (0.75, 6.25) lies in an occupied cell of map "),
    "unknown": ([2.25, 3.25], 0.0, "task 0 at (2.25, 3.25) lies in an unknown cell of map "),
    "outside": ([10.0, 1.0], 0.0, "task 0 at (10, 1) lies outside map rooms.yaml"),
    "pocket": ([0.25, 2.75], 0.0, "task 0 at (0.25, 2.75) cannot be reached from the start"),
    "radius": ([-0.25, 5.75], 0.3, "task 0 at (-0.25, 5.75) is 0.25 from an occupied cell"),
}


@pytest.mark.parametrize("name", sorted(TERMINAL_MAP_CASES))
def test_bad_terminal_on_a_map_is_refused(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task, radius, expected = TERMINAL_MAP_CASES[name]
    path = tmp_path / "instance.json"
    document = {"map": str(ROOMS), "start": [0.25, 5.25], "tasks": [task], "robot_radius": radius}
    path.write_text(json.dumps(document))
    refused_by_validate_and_solve(capsys, path, tmp_path, expected)


def test_good_terminals_on_the_rooms_map_are_planned(tmp_path: Path) -> None:
    path = tmp_path / "instance.json"
    tasks = [[-0.25, 4.25], [1.75, 5.75]]  # corners of the start's room
    document = {"map": str(ROOMS), "start": [0.25, 5.25], "tasks": tasks, "robot_radius": 0.2}
    path.write_text(json.dumps(document))
    # Both tasks lie 0.25 from two walls, in cells that are not clear of them as a whole (cells
    # of 0.5 m, radius 0.2): each point is, and gets its exact neighbourhood of free space. (The
    # door, one cell wide, is closed to this robot: the grid's inflation is cautious by up to
    # a cell, as the reachability of whole cells needs.)
    plan_file = tmp_path / "plan.json"
    assert main(["solve", str(path), "-o", str(plan_file), "-q"]) == 0
    plan = json.loads(plan_file.read_text())
    from mdpp_opt.readers.rosmap import read_map
    from tests.grid_support import blocked_squares, clearance

    squares = blocked_squares(read_map(ROOMS))
    import shapely

    assert clearance(shapely.LineString(plan["path"]), squares) >= 0.2 - 1e-9
