"""Issue 22, batches: the faults an independent review reproduced, each on real Dask processes
(``dask scheduler`` and ``dask worker`` started here on 127.0.0.1 at a free port, or the
batch's own local cluster) or on the real command; every test stops what it starts.

- a wall-limit hit on an existing cluster frees the worker for real, and the inputs behind it
  run (item 1);
- the batch ends, with its summary, when the scheduler or every worker goes away (item 2);
- ``--resume`` records the bytes that were planned, not the file as it is afterwards (item 3);
- ``--compare`` keeps inputs sharing an instance name apart (item 4);
- SIGTERM and SIGHUP stop a batch as Ctrl-C does (item 5);
- a bad ``--scheduler`` scheme is one line and exit 2 at once (item 6);
- an all-bad ``--compare`` writes a well-formed ``compare.md`` without a warning (item 7);
- workers need no access to the inputs or their maps, each map placed once per batch (item 8);
- a one-thread worker never holds two tasks after a restart; a failing rerun leaves no old
  plan; a worker of another version joining mid-batch is not used (the "Also" sentence).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

from mdpp_opt import load_instance, solve
from mdpp_opt.batch.cluster import open_cluster
from mdpp_opt.batch.inputs import expand_inputs
from mdpp_opt.batch.job import Job
from mdpp_opt.batch.profile_plot import render_profile
from mdpp_opt.batch.records import Options, installed_version
from mdpp_opt.batch.scheduling import run_jobs
from mdpp_opt.batch.study import error_row, study_markdown
from mdpp_opt.cli import main
from tests.big_maps import grid_instance
from tests.test_batch_cluster import ROOT, free_port, summary, write_instance

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and processes")

TURTLEBOT = ROOT / "instances" / "turtlebot3-world.json"
TURTLEBOT_MAP = ROOT / "instances" / "maps" / "turtlebot3_world"
DASK = [sys.executable, "-m", "dask"]


def environment(*front: Path) -> dict[str, str]:
    """This environment with ``front`` and the checkout first on the path, as the README's
    cluster has it (``allowed-failures`` 0)."""
    path = [*map(str, front), str(ROOT), os.environ.get("PYTHONPATH", "")]
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(path),
        "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0",
    }


class Processes:
    """Processes a test starts, each in its own process group, all killed at the end."""

    def __init__(self) -> None:
        self.started: list[subprocess.Popen[bytes]] = []

    def start(self, argv: list[str], **options: object) -> subprocess.Popen[bytes]:
        options.setdefault("stdout", subprocess.DEVNULL)
        options.setdefault("stderr", subprocess.DEVNULL)
        options.setdefault("env", environment())
        process = subprocess.Popen(argv, start_new_session=True, **options)  # type: ignore[call-overload]
        self.started.append(process)
        return process

    def kill(self, process: subprocess.Popen[bytes]) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()

    def stop_all(self) -> None:
        for process in reversed(self.started):
            if process.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGTERM)
        for process in reversed(self.started):
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                self.kill(process)
            with contextlib.suppress(ProcessLookupError):  # a worker its nanny left behind
                os.killpg(process.pid, signal.SIGKILL)


@pytest.fixture
def processes() -> Iterator[Processes]:
    started = Processes()
    try:
        yield started
    finally:
        started.stop_all()


def start_scheduler(processes: Processes) -> tuple[str, subprocess.Popen[bytes]]:
    port = free_port()
    process = processes.start(
        [*DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
    )
    return f"tcp://127.0.0.1:{port}", process


def worker_argv(address: str, threads: int = 1) -> list[str]:
    options = ["--nworkers", "1", "--nthreads", str(threads), "--host", "127.0.0.1"]
    return [*DASK, "worker", address, *options, "--no-dashboard"]


def wait_for_workers(address: str, count: int) -> None:
    from distributed import Client

    with Client(address, timeout=60) as client:
        client.wait_for_workers(count, timeout=90)


def cluster_of(processes: Processes, **worker: object) -> tuple[str, subprocess.Popen[bytes]]:
    """A scheduler and one single-threaded worker (its process returned)."""
    address, _ = start_scheduler(processes)
    process = processes.start(worker_argv(address), **worker)
    wait_for_workers(address, 1)
    return address, process


def wait_until(condition: object, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"waited {seconds} s for {what}"
        time.sleep(0.05)


def batch_process(
    processes: Processes, argv: list[str], cwd: Path, prelude: str = ""
) -> subprocess.Popen[str]:
    """``mdpp batch`` in a process of its own (``prelude``: Python run before it)."""
    code = f"{prelude}\nfrom mdpp_opt.cli import main\nraise SystemExit(main({argv!r}))"
    return processes.start(  # type: ignore[return-value]
        [sys.executable, "-c", code],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(process: subprocess.Popen[str], seconds: float) -> tuple[int, str]:
    try:
        _, stderr = process.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        _, stderr = process.communicate()
        pytest.fail(f"mdpp batch still running after {seconds} s; stderr: {stderr[-2000:]}")
    return process.returncode, stderr


def slow_instance(path: Path) -> Path:
    """An instance whose geometry alone takes far longer than the wall limits used here."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(grid_instance(5, 35)))
    return path


# --- item 1: a wall-limit hit on an existing cluster ------------------------------------------


def test_a_wall_limit_hit_on_an_existing_cluster_frees_the_worker_for_the_inputs_behind(
    processes, tmp_path
):
    address, _ = cluster_of(processes)
    slow = slow_instance(tmp_path / "in" / "slow.json")
    quick = [write_instance(tmp_path / "in" / f"q{k}.json", tasks=5, seed=k) for k in range(2)]
    out = tmp_path / "out"
    argv = ["batch", str(slow), *map(str, quick), "-o", str(out), "--scheduler", address]
    assert main([*argv, "--solver", "held-karp", "--wall-limit", "4", "-q"]) == 2
    rows = summary(out)
    assert rows[0]["status"] == "error" and "wall limit of 4 s" in rows[0]["error"]
    assert "restarted" in rows[0]["error"]
    assert [row["status"] for row in rows[1:]] == ["optimal", "optimal"], rows


# --- item 2: the scheduler or every worker goes away ------------------------------------------


def test_the_batch_ends_with_its_summary_when_the_scheduler_goes_away(processes, tmp_path):
    address, scheduler = start_scheduler(processes)
    processes.start(worker_argv(address))
    wait_for_workers(address, 1)
    inputs = [slow_instance(tmp_path / "in" / f"s{k}.json") for k in range(3)]
    argv = ["batch", *map(str, inputs), "-o", "out", "--scheduler", address, "-q"]
    batch = batch_process(processes, [*argv, "--solver", "held-karp"], tmp_path)
    time.sleep(4)  # connected, the first input on the worker
    assert batch.poll() is None
    processes.kill(scheduler)
    ended = time.monotonic()
    code, stderr = finish(batch, 90)
    assert time.monotonic() - ended < 60
    assert code == 2, stderr
    rows = summary(tmp_path / "out")
    assert [row["status"] for row in rows] == ["error"] * 3
    assert all("scheduler" in row["error"] for row in rows), rows
    assert "went away" in rows[-1]["error"]
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr
    assert all(line.startswith("error: ") for line in stderr.splitlines()), stderr


def test_the_batch_ends_with_its_summary_when_every_worker_goes_away(processes, tmp_path):
    address, worker = cluster_of(processes)
    inputs = [slow_instance(tmp_path / "in" / f"s{k}.json") for k in range(3)]
    argv = ["batch", *map(str, inputs), "-o", "out", "--scheduler", address, "-q"]
    prelude = "import mdpp_opt.batch.cluster as c; c.WORKER_WAIT = 3.0"
    batch = batch_process(processes, [*argv, "--solver", "held-karp"], tmp_path, prelude)
    time.sleep(4)
    assert batch.poll() is None
    processes.kill(worker)
    code, stderr = finish(batch, 90)
    assert code == 2, stderr
    rows = summary(tmp_path / "out")
    assert [row["status"] for row in rows] == ["error"] * 3
    assert "no usable worker for 3 s" in rows[-1]["error"], rows
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr


# --- item 3: --resume records what was planned --------------------------------------------


def test_the_record_holds_the_bytes_that_were_planned_not_the_file_afterwards(processes, tmp_path):
    from distributed import Client

    address, _ = cluster_of(processes)
    site = write_instance(tmp_path / "in" / "site.json", tasks=30, seed=1)
    planned = site.read_bytes()
    argv = ["batch", str(site), "-o", "out", "--scheduler", address, "-q"]
    argv += ["--solver", "routing", "--time-limit", "4"]
    batch = batch_process(processes, argv, tmp_path)
    with Client(address, timeout=30) as client:
        wait_until(lambda: any(client.processing().values()), 60, "the input on the worker")
    time.sleep(1.5)  # read and being planned (for 4 s)
    write_instance(site, tasks=30, seed=2)  # edited while it is planned
    code, stderr = finish(batch, 90)
    assert code == 0, stderr
    record = json.loads((tmp_path / "out" / "site.batch.json").read_text())
    assert record["instance"] == hashlib.sha256(planned).hexdigest()
    stamp = (tmp_path / "out" / "site.batch.json").stat().st_mtime_ns
    resumed = ["batch", str(site), "-o", str(tmp_path / "out"), "--scheduler", address, "-q"]
    assert main([*resumed, "--solver", "routing", "--time-limit", "4", "--resume"]) == 0
    assert (tmp_path / "out" / "site.batch.json").stat().st_mtime_ns != stamp


# --- items 4 and 7: --compare ----------------------------------------------------------------


def test_compare_keeps_inputs_of_one_instance_name_apart(processes, tmp_path):
    address, _ = cluster_of(processes)
    files = []
    for k, side in enumerate(("north", "south")):
        document = json.loads(write_instance(tmp_path / side / "shift.json", 6, k).read_text())
        files.append(tmp_path / side / "shift.json")
        files[-1].write_text(json.dumps({**document, "name": "shift"}))
    assert load_instance(files[0]).name == load_instance(files[1]).name == "shift"
    out = tmp_path / "study"
    argv = ["batch", *map(str, files), "-o", str(out), "--compare", "--time-limit", "1"]
    assert main([*argv, "--scheduler", address, "-q"]) == 0
    with open(out / "compare.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    for stem, file in zip(("north-shift", "south-shift"), files, strict=True):
        mine = {row["solver"]: row for row in rows if row["instance"] == stem}
        assert set(mine) == {"enumerate", "cp-sat", "held-karp", "routing"}, rows
        best = solve(load_instance(file), solver="held-karp").length
        assert float(mine["held-karp"]["length"]) == pytest.approx(best)
    assert {row["instance"] for row in rows} == {"north-shift", "south-shift"}
    table = (out / "compare.md").read_text()
    assert "| north-shift |" in table and "| south-shift |" in table


def table_lines_are_regular(markdown: str) -> bool:
    """Every Markdown table has a header, a separator and rows, all of as many cells."""
    tables: list[list[int]] = [[]]
    for line in markdown.splitlines():
        if line.startswith("|"):
            tables[-1].append(line.replace("\\|", "").count("|"))
        elif tables[-1]:
            tables.append([])
    return all(len(t) >= 2 and len(set(t)) == 1 and t[0] >= 3 for t in tables if t)


def test_an_all_bad_compare_writes_a_well_formed_table_and_no_warning(tmp_path):
    rows = [error_row("a", "a.json: no such file"), error_row("b", "b | c: bad")]
    text = study_markdown(rows)
    assert table_lines_are_regular(text), text
    assert "| a | error | a.json: no such file |" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert render_profile(rows, "svg").lstrip().startswith(b"<?xml")
    out = tmp_path / "study"
    argv = ["batch", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "-o", str(out)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([*argv, "--compare", "--workers", "1", "-q"]) == 2
    assert not [w for w in caught if "artists" in str(w.message)]
    assert table_lines_are_regular((out / "compare.md").read_text())


# --- item 5: SIGTERM and SIGHUP -----------------------------------------------------------


@pytest.mark.parametrize(
    "stop",
    [
        pytest.param(signal.SIGTERM, id="SIGTERM"),
        # The same handler: kept out of the default run for time.
        pytest.param(signal.SIGHUP, id="SIGHUP", marks=pytest.mark.slow),
    ],
)
def test_sigterm_and_sighup_stop_the_batch_as_ctrl_c_does(processes, tmp_path, stop):
    files = [write_instance(tmp_path / "in" / f"g{k}.json", tasks=16, seed=k) for k in range(6)]
    argv = ["batch", "in", "-o", "out", "--solver", "held-karp", "--workers", "1"]
    batch = batch_process(processes, argv, tmp_path)
    wait_until(lambda: (tmp_path / "out" / "g0.batch.json").exists(), 90, "the first plan")
    batch.send_signal(stop)
    code, stderr = finish(batch, 60)
    assert code == 128 + stop, stderr
    assert stderr.startswith("interrupted: kept ") and "Traceback" not in stderr
    rows = summary(tmp_path / "out")
    assert [row["file"] for row in rows] == [os.path.join("in", f.name) for f in files]
    assert rows[0]["status"] == "optimal" and rows[-1]["status"] == "interrupted"


# --- item 6: a bad scheme ------------------------------------------------------------------


def test_a_bad_scheduler_scheme_is_one_line_and_exit_2_at_once(tmp_path):
    began = time.monotonic()
    paper = str(ROOT / "instances" / "paper.json")
    argv = ["batch", paper, "-o", str(tmp_path / "out"), "--scheduler", "bogus://x:1"]
    result = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", *argv],
        env=environment(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert time.monotonic() - began < 15
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'bogus'" in lines[0], lines
    assert not (tmp_path / "out").exists()


# --- item 8: workers without the inputs -------------------------------------------------------


def hidden(folder: Path, cwd: Path, argv: list[str]) -> list[str]:
    """``argv`` run in ``cwd`` where ``folder`` is an empty file system (a mount namespace of
    its own, as an unprivileged user may have one)."""
    script = 'mount -t tmpfs tmpfs "$0" && cd "$1" && shift && exec "$@"'
    namespace = ["unshare", "--user", "--map-root-user", "--mount"]
    return [*namespace, "sh", "-c", script, str(folder), str(cwd), *argv]


def can_hide() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", "mount -t tmpfs t /mnt"],
        capture_output=True,
    )
    return probe.returncode == 0


@pytest.mark.skipif(not can_hide(), reason="needs unshare and user namespaces")
def test_workers_need_no_access_to_the_inputs_or_their_maps(processes, tmp_path):
    site = tmp_path / "site"
    shutil.copytree(TURTLEBOT_MAP, site / "maps" / "turtlebot3_world")
    document = json.loads(TURTLEBOT.read_text())
    mapped = []
    for k in range(3):  # three instances on one map
        document["tasks"] = document["tasks"][: 4 + k]
        mapped.append(site / f"round-{k}.json")
        mapped[-1].write_text(json.dumps(document))
    plain = write_instance(site / "plain.json", tasks=7)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    address, _ = start_scheduler(processes)
    processes.start(hidden(site, elsewhere, worker_argv(address)))
    wait_for_workers(address, 1)
    from distributed import Client

    with Client(address, timeout=30) as client:  # the worker really cannot see them
        assert client.run(os.path.exists, str(plain)) == {
            w: False for w in client.scheduler_info()["workers"]
        }
    out = tmp_path / "out"
    argv = ["batch", str(site), "-o", str(out), "--scheduler", address, "-q"]
    assert main([*argv, "--solver", "held-karp"]) == 0
    rows = summary(out)
    assert [row["status"] for row in rows] == ["optimal"] * 4
    for file in [plain, *mapped]:
        single = solve(load_instance(file), solver="held-karp")
        plan = json.loads((out / f"{file.stem}.plan.json").read_text())
        assert plan["length"] == single.length and plan["order"] == list(single.order)


@pytest.mark.parametrize("inline", [1 << 20, 0], ids=["small-instances", "large-instances"])
def test_each_map_is_placed_on_the_cluster_once_per_batch(tmp_path, monkeypatch, inline):
    from mdpp_opt.batch import scheduling

    monkeypatch.setattr(scheduling, "INLINE_LIMIT", inline)  # 0: every instance is "large"
    site = tmp_path / "site"
    maps = site / "maps" / "turtlebot3_world"
    shutil.copytree(TURTLEBOT_MAP, maps)
    document = json.loads(TURTLEBOT.read_text())
    for k in range(4):
        document["tasks"] = document["tasks"][: 3 + k]
        (site / f"round-{k}.json").write_text(json.dumps(document))
    jobs = [Job(item, Options(solver="held-karp")) for item in expand_inputs([str(site)])]
    outcomes = {}
    with open_cluster(1) as cluster:
        placed: list[int] = []
        scatter = cluster.client.scatter

        def counted(data: object, **options: object) -> object:
            placed.append(len(data))  # type: ignore[arg-type]
            return scatter(data, **options)

        monkeypatch.setattr(cluster.client, "scatter", counted)
        run_jobs(cluster, jobs, outcomes.__setitem__)
    for k in range(4):
        single = solve(load_instance(site / f"round-{k}.json"), solver="held-karp")
        assert outcomes[k].row.length == single.length
    expected = [(maps / "map.yaml").stat().st_size, (maps / "map.pgm").stat().st_size]
    if not inline:  # and each instance file beside its task
        expected += [(site / f"round-{k}.json").stat().st_size for k in range(4)]
    assert sorted(placed) == sorted(expected)


# --- the "Also" sentence ------------------------------------------------------------------


@pytest.mark.slow  # about 12 s: a local cluster, a wall-limit restart, 13 inputs
def test_a_one_thread_worker_never_holds_two_tasks_after_a_wall_limit_restart(tmp_path):
    slow = slow_instance(tmp_path / "slow.json")
    # Each quick input takes about a second; the slow one is given up after 10 s, when inputs
    # are still waiting: they go to the worker left while the other one restarts.
    quick = [write_instance(tmp_path / f"q{k}.json", tasks=17, seed=k) for k in range(12)]
    options = Options(solver="held-karp")
    jobs = [Job(item, options) for item in expand_inputs([str(slow), *map(str, quick)])]
    outcomes = {}
    most: dict[str, int] = {}
    with open_cluster(2) as cluster:
        done = threading.Event()

        def sample() -> None:
            while not done.is_set():
                with contextlib.suppress(Exception):
                    for worker, keys in cluster.client.processing().items():
                        most[worker] = max(most.get(worker, 0), len(keys))
                time.sleep(0.05)

        sampler = threading.Thread(target=sample)
        sampler.start()
        try:
            run_jobs(cluster, jobs, outcomes.__setitem__, wall_limit=10.0)
        finally:
            done.set()
            sampler.join()
    assert "wall limit" in str(outcomes[0].row.error)
    assert all(outcomes[k].row.planned for k in range(1, 13)), [
        o.row.error for o in outcomes.values()
    ]
    assert max(most.values()) == 1, most


def test_an_input_failing_on_a_rerun_leaves_no_plan_of_the_earlier_run(processes, tmp_path):
    address, _ = cluster_of(processes)
    site = write_instance(tmp_path / "in" / "site.json")
    other = write_instance(tmp_path / "in" / "other.json", seed=2)
    out = tmp_path / "out"
    argv = ["batch", str(tmp_path / "in"), "-o", str(out), "--scheduler", address, "-q"]
    assert main([*argv, "--solver", "held-karp", "--plot", "svg"]) == 0
    assert (out / "site.plan.json").exists() and (out / "site.svg").exists()
    site.write_text('{"start": [0, 0], "tasks": [[1, "x"]]}')
    assert main([*argv, "--solver", "held-karp", "--plot", "svg", "--resume"]) == 2
    rows = {Path(row["file"]).stem: row for row in summary(out)}
    assert rows["site"]["status"] == "error" and rows["other"]["status"] == "optimal"
    assert sorted(os.listdir(out)) == sorted(
        ["other.batch.json", "other.plan.json", "other.svg", "summary.csv"]
    )
    assert other.exists()


def fake_version(folder: Path, version: str) -> Path:
    """A folder that makes ``mdpp-opt`` report ``version`` to whoever has it first on the path."""
    info = folder / f"mdpp_opt-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: mdpp-opt\nVersion: {version}\n")
    return folder


@pytest.mark.slow  # about 13 s: a scheduler, two workers, six routing inputs
def test_a_worker_of_another_version_joining_mid_batch_is_not_used(processes, tmp_path):
    from distributed import Client

    address, _ = cluster_of(processes)
    files = [write_instance(tmp_path / "in" / f"v{k}.json", tasks=30, seed=k) for k in range(6)]
    argv = ["batch", "in", "-o", "out", "--scheduler", address]
    batch = batch_process(processes, [*argv, "--solver", "routing", "--time-limit", "2"], tmp_path)
    with Client(address, timeout=30) as client:
        wait_until(lambda: any(client.processing().values()), 60, "the first input running")
        other = environment(fake_version(tmp_path / "fake", "9.9.0"))
        # Started outside the checkout: an editable install leaves mdpp_opt.egg-info there,
        # which a worker started in it would find first (its path begins with the directory).
        processes.start(worker_argv(address), env=other, cwd=tmp_path / "fake")
        client.wait_for_workers(2, timeout=60)
        versions = client.run(installed_version)
        assert sorted(map(str, versions.values())) == sorted([str(installed_version()), "9.9.0"])
    code, stderr = finish(batch, 120)
    assert code == 0, stderr
    assert "runs mdpp-opt 9.9.0" in stderr and "not used" in stderr, stderr
    for file in files:
        record = json.loads((tmp_path / "out" / f"{file.stem}.batch.json").read_text())
        assert record["mdpp_opt"] == installed_version()
