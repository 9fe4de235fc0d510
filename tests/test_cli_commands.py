"""Every command through the CLI entry point: its success path and its error path.

Error paths check the contract in README.md ("Exit codes"): exit code 2, exactly one
``error:`` line on stderr, no traceback, and no output file written.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.cli import main

ROOT = Path(__file__).resolve().parents[1]
INSTANCES = ROOT / "instances"
PAPER = str(INSTANCES / "paper.json")


def write_json(path: Path, data: object) -> str:
    path.write_text(json.dumps(data))
    return str(path)


@pytest.fixture
def bad_instance(tmp_path: Path) -> str:
    """Task 1 lies inside obstacle 0: every command that reads it must refuse it."""
    return write_json(
        tmp_path / "bad.json",
        {
            "obstacles": [[[10, 10], [20, 10], [20, 20], [10, 20]]],
            "start": [0, 0],
            "tasks": [[5, 5], [15, 15]],
            "end": [30, 30],
        },
    )


def assert_one_error_line(capsys: pytest.CaptureFixture[str], code: int) -> str:
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ")
    assert "Traceback" not in captured.err
    return lines[0]


# --- solve ---------------------------------------------------------------------------------


def test_solve_prints_summary_and_writes_plan(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["solve", PAPER, "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "length" in stdout and "start -> T3 -> T1 -> T2 -> end" in stdout
    plan = json.loads(out.read_text())
    assert plan["instance"] == "paper-like" and sorted(plan["order"]) == [0, 1, 2]


def test_solve_error_names_the_element_and_writes_nothing(tmp_path, capsys, bad_instance):
    out, fig = tmp_path / "plan.json", tmp_path / "fig.png"
    code = main(["solve", bad_instance, "-o", str(out), "--plot", str(fig)])
    line = assert_one_error_line(capsys, code)
    assert "task 1 at (15, 15) lies inside obstacle 0" in line
    assert not out.exists() and not fig.exists()


def test_solve_geojson_plan_and_svg_plot(tmp_path, capsys):
    out, fig, plan_json = tmp_path / "plan.geojson", tmp_path / "fig.svg", tmp_path / "plan.json"
    assert main(["solve", PAPER, "-o", str(out), "--plot", str(fig), "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert main(["solve", PAPER, "-o", str(plan_json), "-q"]) == 0
    path = json.loads(plan_json.read_text())["path"]
    features = json.loads(out.read_text())["features"]
    (line,) = [f for f in features if f["geometry"]["type"] == "LineString"]
    assert line["geometry"]["coordinates"] == path
    assert 'id="mdpp-path"' in fig.read_text()


def test_solve_refuses_bad_figure_extension_before_working(tmp_path, capsys):
    code = main(["solve", PAPER, "--plot", str(tmp_path / "fig.jpg")])
    assert "must end in .png or .svg" in assert_one_error_line(capsys, code)


# --- validate ------------------------------------------------------------------------------


def test_validate_ok(capsys):
    assert main(["validate", PAPER]) == 0
    assert capsys.readouterr().out.startswith("ok: paper-like: 3 tasks")


def test_validate_quiet_prints_nothing(capsys):
    assert main(["validate", PAPER, "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_validate_gives_the_same_message_as_solve(capsys, bad_instance):
    from_validate = assert_one_error_line(capsys, main(["validate", bad_instance]))
    from_solve = assert_one_error_line(capsys, main(["solve", bad_instance]))
    assert from_validate == from_solve


def test_validate_geojson_error_names_the_feature(tmp_path, capsys):
    bad = write_json(
        tmp_path / "bad.geojson",
        {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [0, 0]},
                    "properties": {"role": "start"},
                },
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [1, 0]},
                    "properties": {"role": "foo"},
                },
            ],
        },
    )
    line = assert_one_error_line(capsys, main(["validate", bad]))
    assert "feature 1: unknown role 'foo'" in line


# --- matrix --------------------------------------------------------------------------------


def read_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    rows = list(csv.reader(path.read_text().splitlines()))
    header, body = rows[0], rows[1:]
    labels = [row[0] for row in body]
    values = np.array([[float(v) for v in row[1:]] for row in body])
    return header, labels, values


def test_matrix_csv_has_header_and_label_column(tmp_path):
    out = tmp_path / "F.csv"
    assert main(["matrix", PAPER, "-o", str(out)]) == 0
    header, labels, values = read_csv(out)
    expected = ["start", "task 0", "task 1", "task 2", "end"]
    assert header == ["", *expected] and labels == expected
    assert values.shape == (5, 5) and np.allclose(values, values.T)
    assert np.all(np.diag(values) == 0)


def test_matrix_npy(tmp_path):
    out = tmp_path / "F.npy"
    assert main(["matrix", PAPER, "-o", str(out)]) == 0
    assert np.load(out).shape == (5, 5)


TINY = {
    "name": "tiny",
    "obstacles": [[[1, 1], [2, 1], [2, 2], [1, 2]]],
    "start": [0, 0],
    "tasks": [[3, 3]],
    "end": [3, 0],
}


def tiny_e() -> np.ndarray:
    """E worked out by hand: nodes v0 (1,1), v1 (2,1), v2 (2,2), v3 (1,2), start, task 0, end.

    Square sides are free, its diagonals blocked; start-v2, start-task and task-v0 run along
    the square's main diagonal, end-v3 along its other diagonal: all blocked.
    """
    r2, r5, inf = math.sqrt(2), math.sqrt(5), math.inf
    return np.array(
        [
            # v0   v1   v2   v3   S    T    E
            [0.0, 1.0, inf, 1.0, r2, inf, r5],  # v0
            [1.0, 0.0, 1.0, inf, r5, r5, r2],  # v1
            [inf, 1.0, 0.0, 1.0, inf, r2, r5],  # v2
            [1.0, inf, 1.0, 0.0, r5, r5, inf],  # v3
            [r2, r5, inf, r5, 0.0, inf, 3.0],  # start
            [inf, r5, r2, r5, inf, 0.0, 3.0],  # task 0
            [r5, r2, r5, inf, 3.0, 3.0, 0.0],  # end
        ]
    )


def test_matrix_all_nodes_e_matches_the_hand_computed_case(tmp_path):
    instance, out = write_json(tmp_path / "tiny.json", TINY), tmp_path / "E.csv"
    assert main(["matrix", instance, "--all-nodes", "--which", "E", "-o", str(out)]) == 0
    header, labels, values = read_csv(out)
    assert labels == [
        "obstacle 0 vertex 0",
        "obstacle 0 vertex 1",
        "obstacle 0 vertex 2",
        "obstacle 0 vertex 3",
        "start",
        "task 0",
        "end",
    ]
    assert header[1:] == labels
    np.testing.assert_allclose(values, tiny_e())


def test_matrix_all_nodes_f_is_dijkstra_over_e(tmp_path):
    instance, out = write_json(tmp_path / "tiny.json", TINY), tmp_path / "F.csv"
    assert main(["matrix", instance, "--all-nodes", "-o", str(out)]) == 0
    _, _, values = read_csv(out)
    # start -> task 0: around the square through v1 (or v3), sqrt5 + sqrt5.
    assert values[4, 5] == pytest.approx(2 * math.sqrt(5))
    assert values[0, 2] == pytest.approx(2.0)  # v0 -> v2 along two sides
    # The terminal block agrees with the planner's own F.
    terminal = tmp_path / "Ft.csv"
    assert main(["matrix", instance, "-o", str(terminal)]) == 0
    np.testing.assert_allclose(values[4:, 4:], read_csv(terminal)[2])


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--which", "E"], "--which needs --all-nodes"),
        (["--all-nodes"], "robot_radius 0.3"),
    ],
)
def test_matrix_errors(tmp_path, capsys, arguments, message):
    out = tmp_path / "E.csv"
    code = main(["matrix", str(INSTANCES / "warehouse.json"), *arguments, "-o", str(out)])
    assert message in assert_one_error_line(capsys, code)
    assert not out.exists()


def test_matrix_all_nodes_refuses_huge_maps(tmp_path, capsys, monkeypatch):
    import mdpp_opt.geometry.all_nodes

    monkeypatch.setattr(mdpp_opt.geometry.all_nodes, "MAX_NODES", 20)
    out = tmp_path / "E.csv"
    code = main(["matrix", PAPER, "--all-nodes", "-o", str(out)])
    assert "makes sense up to 20 nodes" in assert_one_error_line(capsys, code)
    assert not out.exists()


# --- plot ----------------------------------------------------------------------------------


def test_plot_with_plan_png(tmp_path):
    plan, fig = tmp_path / "plan.json", tmp_path / "fig.png"
    assert main(["solve", PAPER, "-o", str(plan), "-q"]) == 0
    assert main(["plot", PAPER, "--plan", str(plan), "-o", str(fig)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 10_000


def test_plot_reads_a_plan_geojson_too(tmp_path, capsys):
    plan, fig = tmp_path / "plan.geojson", tmp_path / "fig.svg"
    assert main(["solve", PAPER, "-o", str(plan), "-q"]) == 0
    assert main(["plot", PAPER, "--plan", str(plan), "-o", str(fig)]) == 0
    assert 'id="mdpp-path"' in fig.read_text()
    # An instance GeoJSON is no plan.
    code = main(["plot", PAPER, "--plan", str(INSTANCES / "paper.geojson"), "-o", str(fig)])
    assert "no feature with role 'path'" in assert_one_error_line(capsys, code)


def test_plot_without_plan_svg_has_no_path(tmp_path):
    fig = tmp_path / "fig.svg"
    assert main(["plot", str(INSTANCES / "paper.geojson"), "-o", str(fig)]) == 0
    text = fig.read_text()
    assert text.lstrip().startswith("<?xml") and "mdpp-path" not in text


def plan_variants(plan: dict) -> list[tuple[dict | str, str]]:
    other = dict(plan, instance="another-map")
    short = dict(plan, order=plan["order"][:-1])
    moved = dict(plan, path=[[1, 1], *plan["path"][1:]])
    missing = {k: v for k, v in plan.items() if k != "path"}
    return [
        (other, "plan is for instance 'another-map', not 'paper-like'"),
        (short, "'order' must visit each of the instance's 3 tasks once"),
        (moved, "path begins at (1, 1), but the instance's start is (5, 5)"),
        (missing, "no 'path' field"),
        ("{not json", "invalid JSON"),
    ]


@pytest.mark.parametrize("variant", range(5))
def test_plot_refuses_a_plan_that_does_not_fit(tmp_path, capsys, variant):
    good = tmp_path / "plan.json"
    assert main(["solve", PAPER, "-o", str(good), "-q"]) == 0
    data, message = plan_variants(json.loads(good.read_text()))[variant]
    bad = tmp_path / "bad-plan.json"
    bad.write_text(data if isinstance(data, str) else json.dumps(data))
    fig = tmp_path / "fig.png"
    code = main(["plot", PAPER, "--plan", str(bad), "-o", str(fig)])
    assert message in assert_one_error_line(capsys, code)
    assert not fig.exists()


def test_plot_needs_an_output(capsys):
    code = main(["plot", PAPER])
    assert "-o/--output" in assert_one_error_line(capsys, code)


# --- generate ------------------------------------------------------------------------------


def test_generate_writes_a_solvable_instance_deterministically(tmp_path, capsys):
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    arguments = ["generate", "--obstacles", "5", "--tasks", "6", "--seed", "4", "-o"]
    assert main([*arguments, str(first)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {first}")
    assert main([*arguments, str(second), "-q"]) == 0
    assert first.read_bytes() == second.read_bytes()
    assert main(["solve", str(first), "-q"]) == 0


def test_generate_geojson(tmp_path):
    out = tmp_path / "w.geojson"
    arguments = ["--obstacles", "4", "--tasks", "5", "--kind", "warehouse", "--robot-radius", "0.3"]
    assert main(["generate", *arguments, "-o", str(out), "-q"]) == 0
    assert json.loads(out.read_text())["type"] == "FeatureCollection"
    assert main(["validate", str(out), "-q"]) == 0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--tasks", "-3"], "must be between 0 and 100000"),
        (["--kind", "spiral"], "invalid choice: 'spiral'"),
        (["--robot-radius", "nan"], "must be between 0 and 1000"),
    ],
)
def test_generate_errors(tmp_path, capsys, arguments, message):
    out = tmp_path / "g.json"
    base = {"--obstacles": "3", "--tasks": "3"}
    for flag, value in zip(arguments[::2], arguments[1::2], strict=True):
        base[flag] = value
    flat = [item for pair in base.items() for item in pair]
    code = main(["generate", *flat, "-o", str(out)])
    assert message in assert_one_error_line(capsys, code)
    assert not out.exists()


def test_generate_refuses_an_unknown_output_format(tmp_path, capsys):
    out = tmp_path / "g.tsp"
    code = main(["generate", "--obstacles", "1", "--tasks", "1", "-o", str(out)])
    assert "must end in .json or .geojson" in assert_one_error_line(capsys, code)
    assert not out.exists()


# --- help, progress, python -m -------------------------------------------------------------


@pytest.mark.parametrize("command", ["solve", "compare", "matrix", "plot", "validate", "generate"])
def test_every_command_has_help_with_an_example(capsys, command):
    with pytest.raises(SystemExit) as stopped:
        main([command, "--help"])
    assert stopped.value.code == 0
    assert "example" in capsys.readouterr().out


def test_progress_only_on_a_terminal_and_not_when_quiet(capsys, monkeypatch):
    import mdpp_opt.progress

    assert main(["validate", PAPER]) == 0
    assert capsys.readouterr().err == ""  # captured stderr is no terminal: no progress
    monkeypatch.setattr(mdpp_opt.progress, "is_terminal", lambda stream: True)
    assert main(["solve", PAPER]) == 0
    err = capsys.readouterr().err
    assert "mdpp: building visibility graph" in err and "mdpp: ordering 3 tasks" in err
    assert main(["solve", PAPER, "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_verbose_logs_to_stderr(capsys):
    assert main(["solve", PAPER, "-v"]) == 0
    err = capsys.readouterr().err
    assert "INFO" in err and "mdpp_opt.solve" in err
    # The handler is removed afterwards: a later quiet run logs nothing.
    assert main(["validate", PAPER, "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_python_dash_m_works_like_mdpp(tmp_path):
    ok = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "validate", PAPER],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert ok.returncode == 0 and ok.stdout.startswith("ok: paper-like")
    bad = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "solve", str(tmp_path / "missing.json")],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("error: ") and len(bad.stderr.splitlines()) == 1


# --- bundled examples ----------------------------------------------------------------------

BUNDLED = sorted(p.name for p in INSTANCES.iterdir() if p.suffix in (".json", ".geojson"))


def test_the_bundled_examples_are_all_there():
    assert {"paper.json", "paper.geojson", "warehouse.json", "maze.json", "tasks-1000.json"} <= set(
        BUNDLED
    )


@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_example_validates(capsys, name):
    assert main(["validate", str(INSTANCES / name)]) == 0
    assert capsys.readouterr().out.startswith("ok: ")


@pytest.mark.slow
@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_example_solves_out_of_the_box(tmp_path, capsys, name):
    # How long it takes is a benchmark matter; here only that the defaults work end to end.
    out, fig = tmp_path / "plan.geojson", tmp_path / "fig.png"
    assert main(["solve", str(INSTANCES / name), "-o", str(out), "--plot", str(fig)]) == 0
    assert "length" in capsys.readouterr().out and out.exists() and fig.exists()
