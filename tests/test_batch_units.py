"""The batch's parts that need no cluster: inputs and stems, the worker's job run in this
process, summary rows, ``--resume`` records, the compare study and its profile, the progress bar.

The cluster itself (Dask: a LocalCluster, and a real ``dask scheduler`` with ``dask worker``
processes) is in ``tests/test_batch_cluster.py``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt import load_instance, solve
from mdpp_opt.batch.inputs import expand_inputs, unique_stems
from mdpp_opt.batch.job import Job, Outcome, read_job, run_job
from mdpp_opt.batch.progress_bar import ProgressBar
from mdpp_opt.batch.records import COMPARE, Options, done_content, record_name
from mdpp_opt.batch.run import _written
from mdpp_opt.batch.study import (
    StudyRow,
    profile,
    profile_breaks,
    ratios,
    study_csv,
    study_markdown,
)
from mdpp_opt.batch.summary import COLUMNS, ERROR, Row, summary_csv
from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from mdpp_opt.generate import generate_instance
from mdpp_opt.writers.instance_json import instance_to_json

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "instances" / "paper.json"
TURTLEBOT = ROOT / "instances" / "turtlebot3-world.json"


def write_instance(path: Path, tasks: int = 8, seed: int = 1) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(instance_to_json(generate_instance(4, tasks, seed=seed)))
    return path


# --- inputs -------------------------------------------------------------------------------


def test_folders_expand_to_their_instance_files_in_name_order_once_each(tmp_path):
    folder = tmp_path / "site"
    folder.mkdir()
    for name in ("b.json", "a.tsp", "c.geojson", "notes.txt", ".hidden.json", "x.plan.json"):
        (folder / name).write_text("{}")
    (folder / "x.batch.json").write_text("{}")
    (folder / "sub").mkdir()
    (folder / "sub" / "deep.json").write_text("{}")  # not searched: folders are not recursive
    first = tmp_path / "first.json"
    first.write_text("{}")
    inputs = expand_inputs([str(first), str(folder), str(folder / "b.json")])
    assert [Path(i.path).name for i in inputs] == ["first.json", "a.tsp", "b.json", "c.geojson"]
    assert [i.stem for i in inputs] == ["first", "a", "b", "c"]  # b.json given twice: once
    assert all(os.path.isabs(i.path) for i in inputs)
    assert inputs[0].shown == str(first)


def test_clashing_stems_take_their_folders_then_their_extension(tmp_path):
    paths = [
        tmp_path / "north" / "shift-1.json",
        tmp_path / "south" / "shift-1.json",
        tmp_path / "north" / "a.json",
        tmp_path / "north" / "a.tsp",
        tmp_path / "solo.json",
    ]
    names = ["north-shift-1", "south-shift-1", "a-json", "a-tsp", "solo"]
    assert unique_stems(paths) == names
    assert unique_stems(paths[::-1]) == names[::-1]  # whatever order the inputs come in
    # A prefixed name that meets another input's own stem is told apart by a number.
    clash = [tmp_path / "a" / "x.json", tmp_path / "b" / "x.json", tmp_path / "a-x.json"]
    assert unique_stems(clash) == ["a-x", "b-x", "a-x-2"]


def test_an_empty_folder_is_a_bad_input_of_its_own_and_a_missing_file_stays_an_input(tmp_path):
    (tmp_path / "empty").mkdir()
    inputs = expand_inputs([str(tmp_path / "empty"), str(tmp_path / "missing.json")])
    assert inputs[0].problem is not None and "no instance files" in inputs[0].problem
    assert inputs[1].problem is None and inputs[1].stem == "missing"


# --- the worker's job, run in this process ------------------------------------------------


def job_for(path: Path, **options: object) -> Job:
    (item,) = expand_inputs([str(path)])
    return Job(item, Options(**options))  # type: ignore[arg-type]


def run_here(job: Job) -> Outcome:
    """What the batch does for one input, in this process: read it, then run the job on it."""
    prepared = read_job(job)
    return prepared if isinstance(prepared, Outcome) else run_job(*prepared)


def test_the_job_plans_as_solve_does_and_renders_the_plan_then_its_record():
    outcome = run_here(job_for(PAPER, solver="held-karp", seed=3))
    single = solve(load_instance(PAPER), solver="held-karp", seed=3)
    assert outcome.row.length == single.length
    assert outcome.row.status == single.status and outcome.row.solver == single.solver
    assert outcome.row.lower_bound == single.lower_bound and outcome.row.makespan is None
    assert [name for name, _ in outcome.files] == ["paper.plan.json", "paper.batch.json"]
    plan = json.loads(outcome.files[0][1])
    assert plan["order"] == list(single.order) and plan["length"] == single.length


def test_a_bad_input_is_a_row_with_the_message_mdpp_solve_prints(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"start": [0, 0], "tasks": [[1, "x"]]}')
    assert main(["solve", str(bad)]) == 2
    printed = capsys.readouterr().err.strip()
    outcome = run_here(job_for(bad))
    assert outcome.row.status == ERROR and outcome.files == ()
    assert f"error: {outcome.row.error}" == printed
    assert type(outcome.error).__name__ == "InstanceError"


def test_the_message_names_the_input_as_given_not_as_the_worker_read_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    outcome = run_here(job_for(Path("nowhere.json")))
    assert outcome.row.error == "nowhere.json: no such file"


def test_an_unexpected_exception_is_an_internal_error_row(monkeypatch):
    import importlib

    module = importlib.import_module("mdpp_opt.solve")  # the package's ``solve`` is the function

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(module, "solve", broken)
    outcome = run_here(job_for(PAPER))
    assert outcome.row.status == ERROR
    assert outcome.row.error == "internal error: RuntimeError: boom second line"


def test_plot_renders_the_figure_before_the_plan():
    outcome = run_here(job_for(PAPER, plot="svg"))
    assert [name for name, _ in outcome.files] == [
        "paper.svg",
        "paper.plan.json",
        "paper.batch.json",
    ]
    assert b"<svg" in bytes(outcome.files[0][1])  # type: ignore[arg-type]


# --- summary -------------------------------------------------------------------------------


def test_summary_has_the_contract_columns_full_precision_and_empty_unknowns():
    rows = [
        Row("a", "a.json", "optimal", "held-karp", 0.1 + 0.2, None, np.float64(0.3), 0.0, 1.5),
        Row("b", "b.json", ERROR, error="task 1 at (1, 2) lies inside obstacle 0"),
    ]
    parsed = list(csv.reader(io.StringIO(summary_csv(rows))))
    header = "instance,file,status,solver,length,makespan,lower_bound,gap,seconds,error"
    assert tuple(parsed[0]) == COLUMNS and parsed[0] == header.split(",")
    assert parsed[1] == [
        "a",
        "a.json",
        "optimal",
        "held-karp",
        "0.30000000000000004",
        "",
        "0.3",
        "0.0",
        "1.5",
        "",
    ]
    assert parsed[2][2:5] == [ERROR, "", ""] and parsed[2][-1].startswith("task 1")


def test_a_row_reads_back_and_a_damaged_row_is_refused():
    row = Row("a", "a.json", "optimal", "auto", 3.0, None, 2.5, 0.1, 0.2)
    assert Row.from_dict(row.to_dict()) == row
    with pytest.raises(ValueError):
        Row.from_dict({**row.to_dict(), "length": "3"})
    with pytest.raises(ValueError):
        Row.from_dict({"instance": "a"})


# --- resume records --------------------------------------------------------------------------


def finish(job: Job, outdir: Path) -> Row:
    """Run a job here and write its files as the batch does."""
    outdir.mkdir(exist_ok=True)
    row, _, _ = _written(outdir, job.item, run_here(job), job.options.mode)
    return row


def test_a_finished_input_is_done_for_the_same_content_and_options_only(tmp_path):
    instance = write_instance(tmp_path / "in" / "site.json")
    out = tmp_path / "out"
    options = Options(solver="held-karp", seed=2)
    row = finish(Job(expand_inputs([str(instance)])[0], options), out)
    assert done_content(out, "site", str(instance), options) == {"row": row.to_dict()}
    for other in (
        Options(solver="held-karp", seed=3),
        Options(solver="cp-sat", seed=2),
        Options(solver="held-karp", seed=2, plot="png"),
        Options(solver="held-karp", seed=2, time_limit=5.0),
    ):
        assert done_content(out, "site", str(instance), other) is None
    # The same content elsewhere (a moved folder) is the same input.
    moved = tmp_path / "moved" / "site.json"
    moved.parent.mkdir()
    moved.write_bytes(instance.read_bytes())
    assert done_content(out, "site", str(moved), options) is not None
    # Another content is not, nor is a plan that was edited or removed.
    write_instance(instance, seed=9)
    assert done_content(out, "site", str(instance), options) is None
    assert done_content(out, "site", str(moved), options) is not None
    plan = out / "site.plan.json"
    plan.write_text(plan.read_text().replace('"status"', '"status" ', 1))
    assert done_content(out, "site", str(moved), options) is None
    plan.unlink()
    assert done_content(out, "site", str(moved), options) is None


def test_a_map_instance_is_done_only_while_its_map_is_unchanged(tmp_path):
    maps = tmp_path / "maps" / "turtlebot3_world"
    shutil.copytree(ROOT / "instances" / "maps" / "turtlebot3_world", maps)
    instance = tmp_path / "round.json"
    instance.write_text(TURTLEBOT.read_text())
    out = tmp_path / "out"
    options = Options(solver="held-karp")
    finish(Job(expand_inputs([str(instance)])[0], options), out)
    record = json.loads((out / record_name("round", "solve")).read_text())
    assert sorted(record["files"]) == [
        os.path.join("maps", "turtlebot3_world", "map.pgm"),
        os.path.join("maps", "turtlebot3_world", "map.yaml"),
    ]
    assert done_content(out, "round", str(instance), options) is not None
    yaml = maps / "map.yaml"
    yaml.write_text(yaml.read_text() + "\n# edited\n")
    assert done_content(out, "round", str(instance), options) is None


def test_a_failed_input_leaves_no_record_and_a_foreign_record_is_not_done(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    out = tmp_path / "out"
    assert finish(job_for(bad), out).status == ERROR
    assert os.listdir(out) == []
    (out / "bad.batch.json").write_text(json.dumps({"format": "something else"}))
    assert done_content(out, "bad", str(bad), Options()) is None


# --- compare study and performance profile ---------------------------------------------------


def study(lengths: dict[str, dict[str, float | None]]) -> list[StudyRow]:
    return [
        StudyRow(p, s, length, "skipped" if length is None else "feasible", None, 1.0)
        for p, per_solver in lengths.items()
        for s, length in per_solver.items()
    ]


ROWS = study(
    {
        "p1": {"a": 10.0, "b": 11.0, "c": None},
        "p2": {"a": 20.0, "b": 20.0 * (1 + 1e-9), "c": 30.0},  # a and b tie by the objective rule
        "p3": {"a": 5.0, "b": 4.0, "c": 8.0},
    }
)


def test_ratios_to_the_best_length_per_instance():
    r = ratios(ROWS)
    assert r["p1"] == {"a": 1.0, "b": pytest.approx(1.1), "c": math.inf}
    assert r["p2"] == {"a": 1.0, "b": 1.0, "c": pytest.approx(1.5)}
    assert r["p3"] == {"a": pytest.approx(1.25), "b": 1.0, "c": pytest.approx(2.0)}


def test_profile_is_the_share_of_instances_within_tau_of_the_best():
    rho = profile(ROWS, [1.0, 1.1, 1.3, 1.6, 2.0, 100.0])
    assert rho["a"] == pytest.approx([2 / 3, 2 / 3, 1, 1, 1, 1])
    assert rho["b"] == pytest.approx([2 / 3, 1, 1, 1, 1, 1])
    assert rho["c"] == pytest.approx([0, 0, 0, 1 / 3, 2 / 3, 2 / 3])  # never on p1
    assert profile_breaks(ROWS) == pytest.approx([1.0, 1.1, 1.25, 1.5, 2.0])


def test_a_zero_best_length_counts_only_equal_lengths_as_best():
    rows = study({"p": {"a": 0.0, "b": 3.0}})
    assert ratios(rows) == {"p": {"a": 1.0, "b": math.inf}}


def test_study_files_name_the_best_and_the_bad_instances():
    broken = StudyRow("broken", "", None, ERROR, None, None, "task 2 | inside obstacle 0")
    rows = [*ROWS, broken]
    parsed = list(csv.reader(io.StringIO(study_csv(rows))))
    assert parsed[0] == ["instance", "solver", "length", "status", "bound", "seconds", "note"]
    assert parsed[-1] == ["broken", "", "", ERROR, "", "", "task 2 | inside obstacle 0"]
    md = study_markdown(rows)
    assert "| p3 | 5 | **4** | 8 |" in md
    assert "| a | 3 | 2 | 2 | " in md  # ran on 3, the best on p1 and p2, within 1% there
    assert "| c | 2 | 0 | 0 | " in md
    assert "broken: task 2 \\| inside obstacle 0" in md


def test_the_profile_figure_renders_reproducibly():
    from mdpp_opt.batch.profile_plot import render_profile

    assert render_profile(ROWS, "png").startswith(b"\x89PNG")
    assert render_profile(ROWS, "svg") == render_profile(ROWS, "svg")


def test_the_compare_job_runs_every_solver_as_mdpp_compare_does():
    outcome = run_here(job_for(PAPER, mode=COMPARE, time_limit=0.5))
    solvers = {row.solver: row for row in outcome.study}
    assert set(solvers) == {"enumerate", "held-karp", "cp-sat", "routing"}
    single = solve(load_instance(PAPER), solver="held-karp")
    assert solvers["held-karp"].length == pytest.approx(single.length)
    assert [name for name, _ in outcome.files] == ["paper.compare.json"]
    assert outcome.disagreements == ()


# --- progress bar --------------------------------------------------------------------------


def test_progress_bar_counts_and_estimates_the_time_left():
    stream = io.StringIO()
    bar = ProgressBar(10, stream)
    bar.tick(3)  # the first inputs are sent: the clock starts
    began = bar._began
    assert began is not None
    bar.skip()
    bar.finish(True)
    bar.finish(False)
    bar.tick(2)
    line = bar.line(now=began + 20.0)
    assert "3/10" in line and "done 2" in line and "failed 1" in line and "running 2" in line
    # Two inputs ran here in 20 s (the skipped one does not count): 7 left, about 70 s.
    assert bar.seconds_left(began + 20.0) == pytest.approx(70.0)
    assert "about 1 min left" in line
    assert stream.getvalue().startswith("\r")
    bar.close()
    assert stream.getvalue().endswith("\r")


def test_progress_bar_without_a_stream_draws_nothing():
    bar = ProgressBar(3, None)
    bar.finish(True)
    bar.tick(1)
    bar.close()
    assert bar.done == 1  # the counts are still kept


# --- the command line, before any cluster -----------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--compare", "--solver", "auto"], "--compare runs every solver"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers is for the local"),
        (["--plot", "pdf"], "invalid choice: 'pdf'"),
    ],
)
def test_a_bad_batch_command_line_is_one_error_line_and_exit_2(tmp_path, capsys, extra, message):
    assert main(["batch", str(PAPER), "-o", str(tmp_path / "out"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]


def test_an_output_folder_that_is_a_file_is_refused(tmp_path, capsys):
    taken = tmp_path / "out"
    taken.write_text("not a folder")
    assert main(["batch", str(PAPER), "-o", str(taken)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert taken.read_text() == "not a folder"


def test_an_unreachable_scheduler_is_one_error_line(tmp_path, capsys, monkeypatch):
    import socket

    from mdpp_opt.batch import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    assert main(["batch", str(PAPER), "-o", str(tmp_path / "out"), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"error: cannot reach the Dask scheduler at {address}")
    assert not (tmp_path / "out" / "summary.csv").exists()


PROBE = """
import json, sys
import mdpp_opt.cli
try:
    code = mdpp_opt.cli.main(json.loads(sys.argv[1]))
except SystemExit as stop:
    code = stop.code
import mdpp_opt.batch
loaded = sorted({name.partition(".")[0] for name in sys.modules} & {"dask", "distributed"})
print(json.dumps([code, loaded]))
"""


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["batch", "--help"], ["solve", str(PAPER), "-q"], ["validate", str(PAPER)]],
)
def test_no_command_but_a_batch_run_imports_dask(tmp_path, argv):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv)],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
        env={
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        },
    )
    code, loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert code == 0 and loaded == [], done.stderr


# --- instances read here and built from their bytes elsewhere ------------------------------


def nav2_tasks_instance(folder: Path) -> Path:
    """An instance on the TurtleBot3 map whose tasks are the RViz panel's saved waypoints."""
    instances = ROOT / "instances"
    document = {
        "map": str(instances / "maps" / "turtlebot3_world" / "map.yaml"),
        "start": [-0.166, -1.361],
        "tasks": {"nav2": str(instances / "nav2" / "turtlebot3_saved_waypoints.yaml")},
    }
    path = folder / "waypoints.json"
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize(
    ("name", "named"),
    [
        ("paper.json", 0),
        ("paper.geojson", 0),
        ("turtlebot3-world.json", 2),  # the map's YAML and image
        ("aws-small-warehouse.json", 2),
        ("turtlebot3-graph.json", 1),  # the route graph
        ("waypoints.json", 3),  # the task file, the map's YAML and image
    ],
)
def test_an_instance_from_its_bytes_is_the_instance_load_instance_reads(tmp_path, name, named):
    from mdpp_opt.readers.from_bytes import instance_from_bytes, read_instance_files

    path = ROOT / "instances" / name
    if name == "waypoints.json":
        path = nav2_tasks_instance(tmp_path)
    files = read_instance_files(path)
    assert len(files.files) == named
    built = instance_from_bytes(files.path, files.data, files.files)
    read = load_instance(path)
    assert (built.name, built.tasks, built.obstacles, built.start) == (
        read.name,
        read.tasks,
        read.obstacles,
        read.start,
    )
    if read.grid is not None:
        assert (built.grid.state == read.grid.state).all()
        assert (built.grid.source, built.grid.image) == (read.grid.source, read.grid.image)


def test_a_map_that_cannot_be_read_here_fails_there_with_the_message_of_mdpp_solve(tmp_path):
    from mdpp_opt.readers.from_bytes import instance_from_bytes, read_instance_files

    maps = tmp_path / "maps" / "turtlebot3_world"
    shutil.copytree(ROOT / "instances" / "maps" / "turtlebot3_world", maps)
    instance = tmp_path / "round.json"
    instance.write_text(TURTLEBOT.read_text())
    for broken in (maps / "map.pgm", maps / "map.yaml"):
        content = broken.read_bytes()
        broken.unlink()
        with pytest.raises(InstanceError) as local:
            load_instance(instance)
        files = read_instance_files(instance)
        broken.write_bytes(content)  # back where it was: the bytes alone must fail alike
        with pytest.raises(InstanceError) as sent:
            instance_from_bytes(files.path, files.data, files.files)
        assert str(sent.value) == str(local.value)
