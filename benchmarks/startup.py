"""Start-up time of ``mdpp`` commands, each a new process, against ``import numpy, shapely``.

Every command is timed as a whole subprocess (median of ``--runs`` runs after one untimed
warm-up), and so is ``python -c "import numpy, shapely"`` with the same interpreter in the same
run: absolute seconds on shared machines are noise, the ratios are what to compare. Runs of
all commands and checkouts are interleaved (every other round in reverse order), so a slow
moment hits every column alike.

Several checkouts can be measured side by side, each given by the Python of its virtual
environment (its ``mdpp`` script is taken from beside it)::

    python benchmarks/startup.py                                    # this environment only
    python benchmarks/startup.py --python before=/work/wt-before/.venv/bin/python \\
        --python after=.venv/bin/python > benchmarks/results/startup.txt

The table also lists the heavy modules (OR-Tools, numba, matplotlib, pandas) each command
loads, from one more run of it in a probe that calls ``mdpp_opt.cli.main`` and then reads
``sys.modules``.

A second table is the first run after installation, with an empty numba cache (a fresh
``NUMBA_CACHE_DIR`` per run, ``--cold-runs`` runs): ``mdpp solve paper.json`` (3 tasks, which
should never compile the route polish), ``mdpp solve tasks-1000.json --time-limit 5`` (whose
ordering must still end within its limit while the polish compiles), a generated 1,500-task
solve with ``--time-limit 2`` (the case the compile was reported on), and the route polish's
compile alone (matrix and geodesic costs), wall and CPU seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

HEAVY = ("ortools", "numba", "matplotlib", "pandas")

BASELINE = "import numpy, shapely"

COMMANDS: dict[str, list[str]] = {
    "mdpp --help": ["--help"],
    "mdpp validate paper.json": ["validate", "{paper}"],
    "mdpp matrix paper.json -o F.csv": ["matrix", "{paper}", "-o", "F.csv"],
    "mdpp generate (10 obstacles, 20 tasks)": [
        "generate",
        "--obstacles",
        "10",
        "--tasks",
        "20",
        "-o",
        "g.json",
    ],
    "mdpp plot paper.json -o fig.png": ["plot", "{paper}", "-o", "fig.png"],
    "mdpp solve paper.json": ["solve", "{paper}"],
}

PROBE = """
import json, sys
import mdpp_opt.cli
try:
    mdpp_opt.cli.main(json.loads(sys.argv[1]))
except SystemExit:
    pass
loaded = {name.partition(".")[0] for name in sys.modules}
print(json.dumps(sorted(loaded & set(json.loads(sys.argv[2])))))
"""


@dataclass(frozen=True)
class Checkout:
    """One installation of mdpp-opt: its interpreter, its ``mdpp`` script, its instances."""

    label: str
    python: str
    mdpp: list[str]
    paper: str


def checkout(spec: str) -> Checkout:
    """``LABEL=PYTHON`` (or just ``PYTHON``) as a :class:`Checkout`."""
    label, _, python = spec.rpartition("=")
    # Absolute, not resolved: a virtual environment's python is a link to the base interpreter.
    python = os.path.abspath(python or sys.executable)
    # The package's own location tells which repository (and so which instances) it is.
    where = "import mdpp_opt, os; print(os.path.dirname(os.path.dirname(mdpp_opt.__file__)))"
    found = subprocess.run([python, "-c", where], capture_output=True, text=True, check=True)
    root = found.stdout.strip()
    script = Path(python).parent / "mdpp"
    mdpp = [str(script)] if script.exists() else [python, "-m", "mdpp_opt"]
    return Checkout(label or root, python, mdpp, str(Path(root) / "instances" / "paper.json"))


def argv_of(command: str, where: Checkout) -> list[str]:
    return [arg.format(paper=where.paper) for arg in COMMANDS[command]]


def timed(argv: list[str], cwd: str, env: dict[str, str] | None = None) -> float:
    """Wall seconds of one run of ``argv`` as a new process (which must succeed)."""
    started = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr.decode()}")
    return seconds


def heavy_modules(where: Checkout, command: str, cwd: str) -> list[str]:
    done = subprocess.run(
        [where.python, "-c", PROBE, json.dumps(argv_of(command, where)), json.dumps(HEAVY)],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure(checkouts: list[Checkout], runs: int) -> dict[tuple[str, str], list[float]]:
    """Seconds per (checkout, row), rows being the baseline and every command; interleaved."""
    jobs = []
    for where in checkouts:
        jobs.append((where.label, BASELINE, [where.python, "-c", BASELINE]))
        jobs.extend(
            (where.label, command, [*where.mdpp, *argv_of(command, where)]) for command in COMMANDS
        )
    times: dict[tuple[str, str], list[float]] = {(label, row): [] for label, row, _ in jobs}
    with tempfile.TemporaryDirectory() as cwd:
        for _, _, argv in jobs:  # warm-up: bytecode and numba caches, the file system cache
            timed(argv, cwd)
        for run in range(runs):
            # Every other round backwards: no job always follows the same one (a fixed order
            # made one checkout's solve 0.15 s slower than alternating orders showed).
            for label, row, argv in jobs if run % 2 == 0 else jobs[::-1]:
                times[label, row].append(timed(argv, cwd))
    return times


def report(checkouts: list[Checkout], runs: int) -> str:
    load_before = _load_average()
    times = measure(checkouts, runs)
    load_after = _load_average()
    with tempfile.TemporaryDirectory() as cwd:
        loads = {
            (where.label, command): heavy_modules(where, command, cwd)
            for where in checkouts
            for command in COMMANDS
        }
    width = max(len(row) for row in [*COMMANDS, BASELINE]) + 2
    column = 24
    lines = [
        f"mdpp start-up: median wall seconds of {runs} runs per command (each a new process),",
        f'and the ratio to `python -c "{BASELINE}"` with the same interpreter in this run.',
        f"{platform.python_implementation()} {platform.python_version()}, "
        f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs, "
        f"{time.strftime('%Y-%m-%d')}, load average {load_before} before, {load_after} after",
        "",
    ]
    for where in checkouts:
        lines.append(f"{where.label}: {' '.join(where.mdpp)}")
    lines += ["", "".ljust(width) + "".join(w.label.rjust(column) for w in checkouts)]
    for row in [BASELINE, *COMMANDS]:
        cells = []
        for where in checkouts:
            median = statistics.median(times[where.label, row])
            base = statistics.median(times[where.label, BASELINE])
            cells.append(f"{median:7.3f} s  {median / base:5.2f}x".rjust(column))
        lines.append(row.ljust(width) + "".join(cells))
    lines += ["", f"heavy modules loaded ({', '.join(HEAVY)}):", ""]
    lines.append("".ljust(width) + "".join(w.label.rjust(column) for w in checkouts))
    for command in COMMANDS:
        cells = [(", ".join(loads[w.label, command]) or "-").rjust(column) for w in checkouts]
        lines.append(command.ljust(width) + "".join(cells))
    return "\n".join(lines) + "\n"


COLD_LIMIT = 5.0
"""``--time-limit`` of the cold-cache solve of ``tasks-1000.json``."""

COMPILE_PROBE = """
import importlib, json, sys, time
for name in ("mdpp_opt.ordering.search.polish_kernel", "mdpp_opt.ordering.search.polish_kernel"):
    try:
        kernel = importlib.import_module(name)  # where the kernel is in this checkout
        break
    except ModuleNotFoundError:
        continue
wall, cpu = time.perf_counter(), time.process_time()
kernel._compile(sys.argv[1] == "sparse")
print(json.dumps([time.perf_counter() - wall, time.process_time() - cpu]))
"""
"""The route polish's compile alone, in a process of its own on an empty numba cache: wall and
CPU seconds (on a shared machine the CPU seconds are the figure that holds still)."""

ISSUE_TASKS = 1500
"""Tasks of the cold-cache solve the compile was reported on (``--time-limit 2``)."""


def cold_cache(checkouts: list[Checkout], runs: int) -> str:
    """The first solves after installation: wall seconds with an empty numba cache, and for
    the 1,000-task solve the ordering seconds its plan reports against its time limit."""
    rows: dict[str, dict[str, list[float]]] = {w.label: {} for w in checkouts}
    for _ in range(runs):
        for where in checkouts:
            instances = Path(where.paper).parent
            with (
                tempfile.TemporaryDirectory() as cache,
                tempfile.TemporaryDirectory() as other_cache,
                tempfile.TemporaryDirectory() as cwd,
            ):
                # Each command on its own empty cache: the first must not warm it for the second.
                small = [*where.mdpp, "solve", where.paper, "-q"]
                env = {**os.environ, "NUMBA_CACHE_DIR": cache}
                rows[where.label].setdefault("paper", []).append(timed(small, cwd, env))
                big = [*where.mdpp, "solve", str(instances / "tasks-1000.json")]
                big += ["--time-limit", f"{COLD_LIMIT:g}", "-o", "plan.json", "-q"]
                env = {**os.environ, "NUMBA_CACHE_DIR": other_cache}
                rows[where.label].setdefault("big", []).append(timed(big, cwd, env))
                plan = json.loads((Path(cwd) / "plan.json").read_text())
                rows[where.label].setdefault("ordering", []).append(plan["timings"]["ordering"])
                rows[where.label].setdefault("length", []).append(plan["length"])
                for kind in ("dense", "sparse"):
                    with tempfile.TemporaryDirectory() as empty:
                        env = {**os.environ, "NUMBA_CACHE_DIR": empty}
                        done = subprocess.run(
                            [where.python, "-c", COMPILE_PROBE, kind],
                            cwd=cwd, env=env, capture_output=True, text=True, check=True,
                        )  # fmt: skip
                    wall, cpu = json.loads(done.stdout.strip().splitlines()[-1])
                    rows[where.label].setdefault(f"{kind} wall", []).append(wall)
                    rows[where.label].setdefault(f"{kind} cpu", []).append(cpu)
                generated = str(Path(cwd) / "issue.json")
                make = [*where.mdpp, "generate", "--obstacles", "20", "--seed", "1", "-q"]
                timed([*make, "--tasks", str(ISSUE_TASKS), "-o", generated], cwd)
                with tempfile.TemporaryDirectory() as empty:
                    env = {**os.environ, "NUMBA_CACHE_DIR": empty}
                    issue = [*where.mdpp, "solve", generated, "--time-limit", "2", "-q"]
                    rows[where.label].setdefault("issue", []).append(timed(issue, cwd, env))
    width, column = 46, 24
    lines = [
        f"first runs after installation (empty numba cache), median of {runs}:",
        "",
        "".ljust(width) + "".join(w.label.rjust(column) for w in checkouts),
    ]
    for key, title, unit in (
        ("paper", "mdpp solve paper.json: wall", "s"),
        ("big", f"mdpp solve tasks-1000 --time-limit {COLD_LIMIT:g}: wall", "s"),
        ("ordering", "  its ordering (the time limit's clock)", "s"),
        ("length", "  its length", ""),
        ("issue", f"mdpp solve {ISSUE_TASKS:,} tasks --time-limit 2: wall", "s"),
        ("dense wall", "route polish compile (matrix costs): wall", "s"),
        ("dense cpu", "  its CPU seconds", "s"),
        ("sparse wall", "route polish compile (geodesic costs): wall", "s"),
        ("sparse cpu", "  its CPU seconds", "s"),
    ):
        cells = [
            f"{statistics.median(rows[w.label][key]):9.3f} {unit}".rjust(column) for w in checkouts
        ]
        lines.append(title.ljust(width) + "".join(cells))
    return "\n".join(lines) + "\n"


def _load_average() -> str:
    """The 1-minute load average (other work on the machine slows every column alike)."""
    try:
        return f"{os.getloadavg()[0]:.1f}"
    except (AttributeError, OSError):  # not on every platform
        return "n/a"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--python",
        action="append",
        metavar="[LABEL=]PYTHON",
        help="interpreter of a checkout's environment (repeatable; default: this one)",
    )
    parser.add_argument("--runs", type=int, default=15, help="timed runs per command")
    parser.add_argument(
        "--cold-runs", type=int, default=3, help="runs with an empty numba cache (0: none)"
    )
    args = parser.parse_args()
    checkouts = [checkout(spec) for spec in (args.python or [f"this={sys.executable}"])]
    sys.stdout.write(report(checkouts, args.runs))
    if args.cold_runs > 0:
        sys.stdout.write("\n" + cold_cache(checkouts, args.cold_runs))


if __name__ == "__main__":
    main()
