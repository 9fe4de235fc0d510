"""Batches on real Dask clusters: the batch's own LocalCluster, and a ``dask scheduler`` with
``dask worker`` processes started here on the loopback interface (a free port), torn down after.

What is checked: every plan equals the single ``solve`` of its instance (exact solver, same
seed), in input order; a bad input, a worker that dies and an instance past the wall limit are
each one error row while the rest run; ``--resume`` skips exactly what is done for the same
input; ``--compare`` writes its study; Ctrl-C exits 130 with the finished plans and the summary
and no partial file. The instances are small and the solver exact (Held-Karp), so the whole
file runs in well under a minute and its results never depend on the machine's speed.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mdpp_opt import load_instance, solve, solve_many
from mdpp_opt.batch.cluster import Cluster, open_cluster
from mdpp_opt.batch.errors import WorkerDied
from mdpp_opt.batch.summary import COLUMNS
from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from mdpp_opt.generate import generate_instance
from mdpp_opt.writers.instance_json import instance_to_json
from tests.big_maps import grid_instance

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "instances" / "paper.json"

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and processes")


def write_instance(path: Path, tasks: int = 9, seed: int = 1) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(instance_to_json(generate_instance(4, tasks, seed=seed)))
    return path


def summary(outdir: Path) -> list[dict[str, str]]:
    with open(outdir / "summary.csv", newline="") as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames or ()) == COLUMNS
        return list(reader)


def without_timings(plan_file: Path) -> dict[str, object]:
    plan = json.loads(plan_file.read_text())
    plan.pop("timings")
    return plan


def crash_on(name: str | None) -> None:
    """Make this worker process die (as a segfault would) when it reads a file called ``name``
    (``None``: no longer).

    Run on the workers with ``client.run``; a restarted worker comes back without it.
    """
    import importlib

    job = importlib.import_module("mdpp_opt.batch.job")
    load = job.__dict__.setdefault("_load_before_the_test", job._load)

    def dying(job: object, shared: object) -> object:
        if Path(job.item.path).name == name:  # type: ignore[attr-defined]
            os._exit(13)
        return load(job, shared)

    job._load = load if name is None else dying


# --- the batch's own local cluster, through the Python API --------------------------------


@pytest.fixture(scope="module")
def local() -> Iterator[Cluster]:
    with open_cluster(2) as cluster:
        yield cluster


def test_solve_many_returns_the_single_solves_in_input_order(local, tmp_path):
    files = [write_instance(tmp_path / f"i{k}.json", tasks=6 + k, seed=k) for k in range(4)]
    given = [*map(str, files), PAPER, load_instance(PAPER)]
    plans = solve_many(given, solver="held-karp", seed=4, client=local.client)
    for source, plan in zip(given, plans, strict=True):
        instance = source if not isinstance(source, str | Path) else load_instance(source)
        single = solve(instance, solver="held-karp", seed=4)
        assert (plan.instance, plan.order, plan.length) == (
            single.instance,
            single.order,
            single.length,
        )
        assert plan.path == single.path and plan.status == single.status == "optimal"


def test_bad_inputs_are_isolated_and_raised_or_returned_in_their_place(local, tmp_path):
    good = write_instance(tmp_path / "good.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"tasks": []}')
    given = [str(good), str(bad), str(tmp_path / "missing.json"), str(PAPER)]
    results = solve_many(given, solver="held-karp", client=local.client, errors="return")
    assert results[0].length == solve(load_instance(good), solver="held-karp").length
    assert isinstance(results[1], InstanceError) and "start" in str(results[1])
    assert isinstance(results[2], InstanceError)
    assert str(results[2]) == f"{tmp_path / 'missing.json'}: no such file"
    assert results[3].instance == "paper-like"
    with pytest.raises(InstanceError, match="start"):
        solve_many(given, solver="held-karp", client=local.client)


def test_a_worker_that_dies_is_one_error_and_the_batch_goes_on(local, tmp_path):
    files = [write_instance(tmp_path / f"{name}.json", seed=k) for k, name in enumerate("abc")]
    crash = write_instance(tmp_path / "crash.json")
    local.client.run(crash_on, "crash.json")
    given = [str(files[0]), str(crash), str(files[1]), str(files[2])]
    results = solve_many(given, solver="held-karp", client=local.client, errors="return")
    assert isinstance(results[1], WorkerDied)
    for k, file in zip((0, 2, 3), files, strict=True):
        assert results[k].length == solve(load_instance(file), solver="held-karp").length
    # The dead worker was replaced and the cluster works on.
    local.client.wait_for_workers(2, timeout=60)
    local.client.run(crash_on, None)
    (again,) = solve_many([str(crash)], solver="held-karp", client=local.client)
    assert again.status == "optimal"


def test_an_instance_past_the_wall_limit_is_an_error_and_its_worker_is_restarted(tmp_path):
    slow = tmp_path / "slow.json"
    # Its geometry alone takes half a minute; the limit leaves the fresh worker that replaces
    # the stuck one ample time for the small instance after it.
    slow.write_text(json.dumps(grid_instance(5, 35)))
    out = tmp_path / "out"
    argv = ["batch", str(slow), str(PAPER), "-o", str(out), "--workers", "1", "--quiet"]
    assert main([*argv, "--wall-limit", "4", "--solver", "held-karp"]) == 2
    rows = summary(out)
    assert [row["status"] for row in rows] == ["error", "optimal"]
    assert "wall limit of 4 s" in rows[0]["error"] and "restarted" in rows[0]["error"]
    assert sorted(os.listdir(out)) == ["paper.batch.json", "paper.plan.json", "summary.csv"]


# --- a real scheduler and workers, as a user starts them -----------------------------------


WORKER_OPTIONS = ("--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """``dask scheduler`` and ``dask worker`` (2 single-threaded processes) on 127.0.0.1, from
    this interpreter's environment (the ``dask`` command that ``distributed`` installs), set up
    as the README says (``allowed-failures`` 0), torn down after the module."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0",
    }
    dask = [sys.executable, "-m", "dask"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    processes = [
        subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            **quiet,
        )
    ]
    try:
        processes.append(
            subprocess.Popen(
                [*dask, "worker", address, *WORKER_OPTIONS],
                **quiet,
            )
        )
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        yield address
    finally:
        # The scheduler's shutdown closes its workers too, much faster than their signals do.
        with contextlib.suppress(Exception), Client(address, timeout=10) as client:
            client.shutdown()
        for process in reversed(processes):
            process.send_signal(signal.SIGTERM)
        for process in reversed(processes):
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_a_batch_on_a_real_cluster_writes_what_mdpp_solve_writes(scheduler, tmp_path, capsys):
    folder = tmp_path / "site"
    files = [write_instance(folder / f"shift-{k}.json", tasks=7 + k, seed=k) for k in range(3)]
    bad = folder / "shift-9.json"
    square = [[4, 4], [6, 4], [6, 6], [4, 6]]
    bad.write_text(json.dumps({"start": [0, 0], "tasks": [[5, 5]], "obstacles": [square]}))
    out = tmp_path / "out"
    argv = ["batch", str(PAPER), str(folder), "-o", str(out), "--solver", "held-karp"]
    assert main([*argv, "--seed", "7", "--scheduler", scheduler]) == 2
    rows = summary(out)
    assert [row["file"] for row in rows] == [str(PAPER), *map(str, files), str(bad)]
    assert [row["status"] for row in rows] == ["optimal"] * 4 + ["error"]
    for row, file in zip(rows, [PAPER, *files], strict=False):
        single = tmp_path / "single.json"
        assert (
            main(
                [
                    "solve",
                    str(file),
                    "--solver",
                    "held-karp",
                    "--seed",
                    "7",
                    "-o",
                    str(single),
                    "-q",
                ]
            )
            == 0
        )
        stem = file.stem
        assert without_timings(out / f"{stem}.plan.json") == without_timings(single)
        assert float(row["length"]) == json.loads(single.read_text())["length"]
        assert row["makespan"] == "" and row["error"] == ""
    capsys.readouterr()
    assert main(["solve", str(bad)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {rows[-1]['error']}"
    assert not (out / "shift-9.plan.json").exists()


def test_resume_skips_what_is_done_for_the_same_input_only(scheduler, tmp_path):
    files = [write_instance(tmp_path / "in" / f"r{k}.json", seed=k) for k in range(4)]
    out = tmp_path / "out"
    argv = ["batch", str(tmp_path / "in"), "-o", str(out), "--solver", "held-karp", "-q"]
    argv += ["--scheduler", scheduler]
    assert main(argv) == 0
    first = {row["file"]: row for row in summary(out)}
    stamps = {f.name: f.stat().st_mtime_ns for f in out.iterdir()}
    write_instance(files[1], seed=11)  # changed content: planned again
    (out / "r2.plan.json").unlink()  # its plan gone: planned again
    time.sleep(0.01)
    assert main([*argv, "--resume"]) == 0
    again = {row["file"]: row for row in summary(out)}
    for k in (0, 3):  # untouched: skipped, their files and rows exactly as before
        name = files[k].stem
        assert (out / f"{name}.plan.json").stat().st_mtime_ns == stamps[f"{name}.plan.json"]
        assert again[str(files[k])] == first[str(files[k])]
    for k in (1, 2):
        assert (out / f"{files[k].stem}.batch.json").stat().st_mtime_ns != stamps[
            f"{files[k].stem}.batch.json"
        ]
    single = solve(load_instance(files[1]), solver="held-karp")
    assert float(again[str(files[1])]["length"]) == single.length
    assert (out / "r2.plan.json").exists()


def test_compare_on_a_real_cluster_writes_the_study(scheduler, tmp_path):
    files = [write_instance(tmp_path / f"c{k}.json", tasks=6, seed=k) for k in range(2)]
    bad = tmp_path / "c9.json"
    bad.write_text("{}")
    out = tmp_path / "study"
    argv = ["batch", *map(str, files), str(bad), "-o", str(out), "--compare", "--quiet"]
    assert main([*argv, "--time-limit", "1", "--scheduler", scheduler, "--plot", "svg"]) == 2
    with open(out / "compare.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == ["instance", "solver", "length", "status", "bound", "seconds", "note"]
    solvers = ("enumerate", "cp-sat", "held-karp", "routing")
    for file in files:
        name = file.stem  # the study goes by the input's stem, as its files do
        mine = {row["solver"]: row for row in rows if row["instance"] == name}
        assert set(mine) == set(solvers)
        best = solve(load_instance(file), solver="held-karp").length
        for solver in ("enumerate", "held-karp", "cp-sat"):
            assert float(mine[solver]["length"]) == pytest.approx(best)
            assert mine[solver]["status"] == "optimal"
    assert rows[-1]["instance"] == "c9" and rows[-1]["status"] == "error"
    assert "| c9 | error |" in (out / "compare.md").read_text()
    assert (out / "profile.svg").read_text().lstrip().startswith("<?xml")


def test_a_worker_that_dies_on_a_real_cluster_is_one_error_row(scheduler, tmp_path):
    from distributed import Client

    good = write_instance(tmp_path / "good.json")
    crash = write_instance(tmp_path / "crash.json", seed=5)
    with Client(scheduler, timeout=30) as client:
        client.run(crash_on, "crash.json")
        out = tmp_path / "out"
        argv = ["batch", str(crash), str(good), "-o", str(out), "--scheduler", scheduler]
        assert main([*argv, "--solver", "held-karp", "-q"]) == 2
        client.wait_for_workers(2, timeout=60)  # the nanny restarted it
        client.run(crash_on, None)
    rows = summary(out)
    assert rows[0]["status"] == "error" and "worker planning it died" in rows[0]["error"]
    assert rows[1]["status"] == "optimal"


# --- Ctrl-C, on the command line ----------------------------------------------------------


def test_ctrl_c_keeps_the_finished_plans_and_the_summary_and_exits_130(tmp_path):
    folder = tmp_path / "in"
    files = [write_instance(folder / f"g{k}.json", tasks=16, seed=k) for k in range(6)]
    out = tmp_path / "out"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    argv = ["batch", "in", "-o", "out", "--solver", "held-karp", "--workers", "1"]
    process = subprocess.Popen(
        [sys.executable, "-m", "mdpp_opt", *argv],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 90
    while not (out / "g0.batch.json").exists():  # the first input's files are all written
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    try:
        _, stderr = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("mdpp batch still running 30 s after Ctrl-C")
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and stderr.startswith("interrupted: kept ")
    rows = summary(out)
    assert [row["file"] for row in rows] == [os.path.join("in", f.name) for f in files]
    assert rows[0]["status"] == "optimal" and rows[-1]["status"] == "interrupted"
    planned = [row for row in rows if row["status"] == "optimal"]
    assert all(row["status"] in ("optimal", "interrupted") for row in rows)
    for row in planned:  # every finished plan is whole, and it is the plan of its row
        stem = Path(row["file"]).stem
        plan = json.loads((out / f"{stem}.plan.json").read_text())
        assert plan["length"] == float(row["length"])
        assert sorted(plan["order"]) == list(range(16))
    names = sorted(os.listdir(out))
    assert not [n for n in names if n.startswith(".") or n.endswith(".tmp")]  # no partial file
    assert names == sorted(
        ["summary.csv"]
        + [f"{Path(r['file']).stem}.{kind}.json" for r in planned for kind in ("plan", "batch")]
    )
