"""Ctrl-C: during a search the best plan so far is written and the exit code is 130; before the
search (loading, geometry) nothing is written; every solver honours a stop request promptly.

The subprocess tests run the real ``mdpp`` with ``--verbose`` so that they can wait for the
stage line that announces the phase they want to interrupt, instead of guessing with sleeps.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.ordering import SOLVER_NAMES, Incumbent, Problem, Stop, StopRequest, get_solver
from tests.big_maps import grid_instance

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

LOG_LINE = re.compile(r"^\d\d:\d\d:\d\d (DEBUG|INFO|WARNING) +mdpp_opt[\w.]*: ")


class Running:
    """``mdpp`` in a subprocess whose stderr is read line by line in the background."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "mdpp_opt", *args],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, fragment: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(fragment in line for line in self.lines):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.process.kill()
                pytest.fail(f"never saw {fragment!r}; stderr: {self.lines}")
            time.sleep(0.02)

    def interrupt(self, timeout: float) -> int:
        """Send SIGINT; return the exit code (fail if the process outlives ``timeout``, far
        below the search's own time limit: then the interrupt was not honoured). How fast it
        stops is measured in ``benchmarks/stop_latency.py``."""
        self.process.send_signal(signal.SIGINT)
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            pytest.fail(f"still running {timeout} s after Ctrl-C; stderr: {self.lines}")
        self._reader.join(5)
        return code

    def messages(self) -> list[str]:
        """stderr lines that are not --verbose log records."""
        return [line for line in self.lines if not LOG_LINE.match(line)]


@pytest.fixture
def workdir(tmp_path: Path) -> Iterator[Path]:
    yield tmp_path


# solver -> (tasks, the stderr line after which the search is well under way, seconds to let
# it run after that line). cp-sat first spends ~1.5 s on its routing hint and bound for 80
# tasks: 3 s puts the interrupt inside the CP-SAT search itself, where OR-Tools' own SIGINT
# handler once aborted the process. Held-Karp at 21 tasks is interrupted as its fill reaches
# the 12-task subsets (-vv logs each size): the larger half of the table is still to come, so
# the interrupt lands inside the fill however fast the machine.
SEARCHES = {
    "routing": (300, "ordering 300 tasks", 1.0),
    "cp-sat": (80, "ordering 80 tasks", 3.0),
    "held-karp": (21, "paths through 12 of 21 tasks", 0.0),
}


@pytest.mark.parametrize("solver", sorted(SEARCHES))
def test_ctrl_c_during_the_search_writes_the_best_plan(workdir: Path, solver: str) -> None:
    tasks, line, wait = SEARCHES[solver]
    instance = grid_instance(tasks, 5)
    (workdir / "big.json").write_text(json.dumps(instance))
    argv = ["solve", "big.json", "--solver", solver, "--time-limit", "60", "-o", "plan.json"]
    run = Running([*argv, "-vv", "--quiet"], workdir)
    run.wait_for(line, timeout=90)
    time.sleep(wait)  # let the search run for a while
    code = run.interrupt(timeout=15)  # the search's own limit is 60 s
    assert code == 130, run.lines
    assert [m for m in run.messages() if m] == ["interrupted: wrote the best plan found so far"]
    assert not any("Traceback" in line for line in run.lines)
    plan = json.loads((workdir / "plan.json").read_text())
    assert plan["status"] == "feasible"
    assert sorted(plan["order"]) == list(range(tasks))
    assert plan["path"][0] == instance["start"] and plan["path"][-1] == instance["end"]
    assert plan["length"] == pytest.approx(sum(leg["length"] for leg in plan["legs"]))
    assert sorted(os.listdir(workdir)) == ["big.json", "plan.json"]  # no temporary left


def test_ctrl_c_during_the_geometry_writes_nothing(workdir: Path) -> None:
    # 1,600 obstacles: building free space and the visibility graph takes seconds.
    (workdir / "maze.json").write_text(json.dumps(grid_instance(40, 40)))
    run = Running(["solve", "maze.json", "-o", "plan.json", "--verbose"], workdir)
    run.wait_for("building visibility graph", timeout=90)
    time.sleep(0.3)
    code = run.interrupt(timeout=15)
    # The geometry of 1,600 obstacles takes seconds: the interrupt lands inside it.
    assert not any("ordering" in line for line in run.lines), run.lines
    assert code == 130, run.lines
    assert run.messages() == ["interrupted: nothing written"], run.lines
    assert sorted(os.listdir(workdir)) == ["maze.json"]


def test_second_ctrl_c_aborts_without_a_plan(
    workdir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first Ctrl-C asks the search for its best; a second one, while the search is still
    stopping, abandons the plan. Both presses are sent from inside the running search, so
    the second always lands before anything could be written."""
    from mdpp_opt import cli

    real = get_solver("routing")

    def pressed_twice(problem: Problem, stop: Stop, **options: object) -> object:
        os.kill(os.getpid(), signal.SIGINT)  # the CLI's handler sets the stop request
        while not stop.requested:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)  # the second press raises KeyboardInterrupt here
        time.sleep(5)
        return real(problem, stop, **options)

    # Where solve() prepares its solver (the pipeline's stages).
    stages = importlib.import_module("mdpp_opt.pipeline.stages")
    monkeypatch.setattr(stages, "prepared_solver", lambda name, size: pressed_twice)
    (workdir / "big.json").write_text(json.dumps(grid_instance(60, 3)))
    code = cli.main(["solve", str(workdir / "big.json"), "-o", str(workdir / "plan.json")])
    assert code == 130
    assert capsys.readouterr().err.strip().splitlines() == ["interrupted: nothing written"]
    assert sorted(os.listdir(workdir)) == ["big.json"]


def euclidean(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


# solver -> number of nodes that keeps it busy well past the stop request
BUSY_SIZES = {"routing": 400, "held-karp": 23, "cp-sat": 120, "auto": 400}


@pytest.mark.parametrize("name", sorted(set(SOLVER_NAMES) & set(BUSY_SIZES)))
def test_every_solver_stops_on_request_and_returns_a_route(name: str) -> None:
    """The stop request, not the 60 s limit, ends the search (how fast: benchmarks/
    stop_latency.py)."""
    k = BUSY_SIZES[name]
    cost = euclidean(np.random.default_rng(k).uniform(0, 100, (k, 2)))
    incumbent, request = Incumbent(), StopRequest()
    incumbent.start_search()
    threading.Timer(0.5, request.set).start()
    stop = Stop.within(60) | Stop(requests=(request,))
    result = get_solver(name)(Problem.single(cost, 0, k - 1), stop, incumbent=incumbent)
    assert stop.requested and not Stop(deadline=stop.deadline).expired()
    assert result.status == "feasible"
    assert result.sequence[0] == 0 and result.sequence[-1] == k - 1
    assert sorted(result.sequence[1:-1]) == list(range(1, k - 1))


def test_stop_before_the_search_raises_instead_of_planning() -> None:
    from mdpp_opt.errors import SearchInterrupted
    from mdpp_opt.readers import load_instance
    from mdpp_opt.solve import solve

    instance = load_instance(Path(__file__).parents[1] / "instances" / "paper.json")
    request = StopRequest()
    request.set()
    with pytest.raises(SearchInterrupted, match="nothing written"):
        solve(instance, incumbent=Incumbent(), stop=Stop(requests=(request,)))


@pytest.mark.parametrize("k", [300, 1200])
def test_routing_stopped_before_its_first_route_still_answers(
    k: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stop that lands while the model is built skips OR-Tools: a greedy route, at once."""
    import mdpp_opt.ordering.search.routing as routing_module

    def no_search(*args: object) -> None:
        raise AssertionError("OR-Tools searched after the stop request")

    monkeypatch.setattr(routing_module, "run_cancellable", no_search)
    cost = euclidean(np.random.default_rng(k).uniform(0, 100, (k, 2)))
    incumbent, request = Incumbent(), StopRequest()
    incumbent.start_search()
    request.set()
    stop = Stop.within(60) | Stop(requests=(request,))
    result = get_solver("routing")(Problem.single(cost, 0, k - 1), stop, incumbent=incumbent)
    assert result.status == "feasible"
    assert sorted(result.sequence[1:-1]) == list(range(1, k - 1))
    assert incumbent.best == result


@pytest.mark.parametrize("name", ["routing", "cp-sat"])
def test_ctrl_c_without_an_incumbent_raises_keyboard_interrupt(name: str) -> None:
    """Library calls without an incumbent (``mdpp compare``): Ctrl-C must not be lost inside
    OR-Tools (it was: the search ran on and the interrupt vanished) nor abort the process."""
    k = 300 if name == "routing" else 60
    cost = euclidean(np.random.default_rng(1).uniform(0, 100, (k, 2)))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            get_solver(name)(Problem.single(cost, 0, k - 1), Stop.within(30))
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
