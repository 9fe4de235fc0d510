"""Task lists of 1,000 to 100,000 points (issue 15): end to end, quality and scale, as ratios.

Run by hand, never from the tests, one part at a time (the whole takes well over an hour and
peaks near 10 GB while the baseline or the dense F runs)::

    python benchmarks/huge.py --part instances      # the instances, into the cache folder
    python benchmarks/huge.py --part end-to-end [--baseline]
    python benchmarks/huge.py --part quality [--lkh-time 60]
    python benchmarks/huge.py --part scale [--sizes 1000 5000 20000 100000] [--repeats 3]
    python benchmarks/huge.py --part million     # 1,000,000 uniform tasks, empty map (~10 min)

Instances: ``mdpp generate --obstacles 8 --tasks N --seed 1 --kind nonconvex`` for N = 1,000,
5,000, 10,000, 20,000 and 100,000, written once into ``--work`` (default
``benchmarks/.cache/huge``, never committed) and reused by every part.

Parts (``--part``):

``end-to-end``
    ``mdpp solve tN.json -o plan.json`` (default N = 10,000, ``--tasks``) as a subprocess of
    ``/usr/bin/time -v``: wall time, peak memory (its "Maximum resident set size") and the
    plan's length, lower bound and timings. With ``--baseline`` also the code of the baseline
    commit (``--baseline-commit``, default acd2198: main before issue 15, about 170 s and
    10 GB at 10,000 tasks), extracted with ``git archive`` into the work folder and run with
    ``PYTHONPATH`` pointing at it: that is "today" in the issue's targets.
``quality``
    On one instance (default t10000): mdpp at its default limit; mdpp at ten times the
    ordering seconds that run reports; LKH-3 (elkai) on the same dense F (``mdpp matrix`` of
    the current code, else of the baseline code, cached as ``.npy``), as a closed tour with a
    dummy node joined at cost 0 to start and end and at a prohibitive cost to every other node,
    one run (``RUNS = 1``), LKH's default candidates (subgradient ascent, 5 alpha-nearest) and
    ``TIME_LIMIT = --lkh-time`` seconds for its trials (reading the problem and the ascent come
    on top: at 10,000 tasks and the default 60 s the call took 298 s); the Euclidean
    minimum spanning tree of the terminals (Delaunay edges), which no route can beat because a
    geodesic is never shorter than the straight line; and the plan's own lower bound. Every
    length is recomputed from the float F.
``scale``
    t20000 with ``--time-limit 120`` (peak memory, length / Euclidean MST), t100000 at the
    default (wall time, peak memory), and t1000 and t5000 at the default against the baseline
    commit: ``--repeats`` rounds, the two codes in alternating order, medians.

``million``
    A million tasks drawn uniformly (seed 1) in a 1000 x 1000 square without obstacles, start
    and end at its centre (issue 21: such a list must keep planning), solved at the default
    time limit with ``-v``: wall time, peak memory, length, lower bound and gap, the stage
    lines with their times (the ordering line says how long the search will take), and the
    length against the Euclidean minimum spanning tree.

Before the first timed run each code tree solves a small instance once, so that numba's
caches are filled (steady state, as on every run after the first after installation). A
failing run prints its error and the part goes on. Seconds on the shared 2-core machines are
noise: compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tarfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_WORK = ROOT / "benchmarks" / ".cache" / "huge"
SIZES = (1_000, 5_000, 10_000, 20_000, 100_000)
BASELINE_COMMIT = "acd2198"
GNU_TIME = Path("/usr/bin/time")
PEAK_LINE = "Maximum resident set size (kbytes):"
# A fresh small process forks every measured command when GNU time is missing: on Linux a
# child's ru_maxrss starts from the high-water mark of the process that forked it, and this
# benchmark's own process holds a dense F of 0.8 GB in the quality part.
RSS_WRAPPER = f"""
import os, subprocess, sys
child = subprocess.Popen(sys.argv[1:])
_, status, usage = os.wait4(child.pid, 0)
print("{PEAK_LINE}", usage.ru_maxrss, file=sys.stderr)
sys.exit(os.waitstatus_to_exitcode(status))
"""
# LKH-3 multiplies every weight by its PRECISION (100) and adds node penalties, in 32 bits: the
# longest arc becomes 1e6 and the dummy's prohibitive arc 4e6, 4e8 after PRECISION, which
# leaves room for the penalties. Lengths are recomputed from the float F.
LKH_LONGEST_ARC = 1_000_000


def say(text: str = "") -> None:
    print(text, flush=True)


# --------------------------------------------------------------------------- code trees


@dataclass(frozen=True)
class Code:
    """A checkout of mdpp-opt that commands run from (``PYTHONPATH`` points at ``root``)."""

    name: str
    root: Path

    def command(self, *args: str) -> list[str]:
        return [sys.executable, "-m", "mdpp_opt", *args]

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        # Replace, not prepend: the other tree must not shadow this one.
        env["PYTHONPATH"] = str(self.root)
        return env


CURRENT = Code("current", ROOT)


def baseline_code(work: Path, commit: str) -> Code:
    """The baseline commit's files, extracted once with ``git archive`` (no worktree is
    registered, so nothing in the repository changes)."""
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", f"{commit}^{{commit}}"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    folder = work / f"baseline-{sha[:12]}"
    done = folder / ".extracted"
    if not done.exists():
        folder.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", sha, "mdpp_opt", "pyproject.toml"],
            check=True,
            capture_output=True,
        ).stdout
        tar_path = folder / "code.tar"
        tar_path.write_bytes(archive)
        with tarfile.open(tar_path) as tar:
            tar.extractall(folder, filter="data")
        tar_path.unlink()
        done.write_text(sha + "\n")
    return Code(f"baseline {sha[:7]}", folder)


# --------------------------------------------------------------------------- measured runs


@dataclass
class Run:
    """One measured subprocess: exit code, wall seconds, peak memory and, for a solve, its plan.

    ``exit_code`` is ``None`` when the command could not start or ran past its timeout.
    """

    label: str
    exit_code: int | None
    wall: float
    peak_mb: float | None
    error: str = ""
    plan: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.exit_code == 0

    @property
    def ok_wall(self) -> float | None:
        """Wall seconds of a successful run (a failure's seconds measure nothing)."""
        return self.wall if self.ok else None

    @property
    def peak_gb(self) -> float | None:
        """Peak memory of a successful run, in GiB (a refusal's peak is only its imports)."""
        return self.peak_mb / 1024 if self.ok and self.peak_mb is not None else None

    def value(self, key: str) -> float | None:
        got = self.plan.get(key)
        return float(got) if isinstance(got, int | float) else None

    def timing(self, stage: str) -> float | None:
        got = self.plan.get("timings", {}).get(stage)
        return float(got) if isinstance(got, int | float) else None


def measure(label: str, command: list[str], code: Code, logs: Path, timeout: float) -> Run:
    """Run ``command`` from ``code``'s tree; its wall time and the peak resident memory.

    The peak is the child's own ``ru_maxrss`` as reported by ``/usr/bin/time -v`` (or, without
    GNU time, by a small wrapper process): the whole process, imports included. stdout and
    stderr go to ``logs/<label>.out`` and ``.err``; a failure keeps the last lines of stderr as
    :attr:`Run.error` instead of raising, so that a part carries on.
    """
    logs.mkdir(parents=True, exist_ok=True)
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
    out_path, err_path = logs / f"{stem}.out", logs / f"{stem}.err"
    wrapper = [str(GNU_TIME), "-v"] if GNU_TIME.exists() else [sys.executable, "-c", RSS_WRAPPER]
    began = time.perf_counter()
    exit_code: int | None
    try:
        with out_path.open("wb") as out, err_path.open("wb") as err:
            # A session of its own, so a timeout ends the wrapper and mdpp together.
            child = subprocess.Popen(
                [*wrapper, *command],
                stdout=out,
                stderr=err,
                env=code.env(),
                cwd=logs,
                start_new_session=True,
            )
            try:
                exit_code = child.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(child.pid, signal.SIGKILL)
                child.wait()
                exit_code = None
    except OSError as exc:
        return Run(label, None, time.perf_counter() - began, None, f"could not start: {exc}")
    wall = time.perf_counter() - began
    err_text = err_path.read_text(errors="replace")
    peak_mb = None
    for line in err_text.splitlines():
        if line.strip().startswith(PEAK_LINE):
            peak_mb = int(line.split(":")[1]) / 1024
    error = ""
    if exit_code is None:
        error = f"killed after the timeout of {timeout:g} s"
    elif exit_code != 0:
        # GNU time appends its report (indented lines) after the command's own stderr.
        lines = [
            ln
            for ln in err_text.splitlines()
            if ln.strip() and not ln.startswith("\t") and PEAK_LINE not in ln
        ]
        error = f"exit {exit_code}: " + " | ".join(lines[-3:])
    return Run(label, exit_code, wall, peak_mb, error)


def solve_run(
    label: str, code: Code, instance: Path, work: Path, timeout: float, *options: str
) -> Run:
    """``mdpp solve instance -o plan.json [options]`` measured, with its plan read back."""
    plan_path = work / "plans" / f"{label}.json"
    plan_path.parent.mkdir(parents=True, exist_ok=True)
    plan_path.unlink(missing_ok=True)
    command = code.command("solve", str(instance), "-o", str(plan_path), "--quiet", *options)
    run = measure(label, command, code, work / "logs", timeout)
    if run.ok:
        try:
            run.plan = json.loads(plan_path.read_text())
        except (OSError, ValueError) as exc:
            run.exit_code, run.error = None, f"no readable plan: {exc}"
    if not run.ok:
        say(f"  {label}: FAILED after {run.wall:.1f} s, {run.error}")
    return run


_WARM: set[Path] = set()


def warm(code: Code, work: Path) -> None:
    """One small solve per code tree, so the timed runs find numba's caches filled."""
    if code.root in _WARM:
        return
    _WARM.add(code.root)
    instance = work / "warm-t200.json"
    if not instance.exists():
        generate(200, instance, work)
    run = solve_run(f"warm-{code.name}", code, instance, work, 600.0, "--time-limit", "1")
    if run.ok:
        say(f"  (warmed {code.name}: {run.wall:.1f} s)")


# --------------------------------------------------------------------------- instances


def generate(tasks: int, path: Path, work: Path) -> Run:
    fixed = ["--obstacles", "8", "--seed", "1", "--kind", "nonconvex"]
    command = CURRENT.command("generate", *fixed, "--tasks", str(tasks), "-o", str(path))
    return measure(f"generate-{path.stem}", command, CURRENT, work / "logs", 3600.0)


def instance_path(tasks: int, work: Path) -> Path:
    """``work/tN.json``, generated by the current code when missing."""
    path = work / f"t{tasks}.json"
    if not path.exists():
        run = generate(tasks, path, work)
        if not run.ok:
            raise RuntimeError(f"mdpp generate --tasks {tasks} failed: {run.error}")
    return path


def instances_part(args: argparse.Namespace) -> None:
    work = args.work
    say(f"## instances in {work}")
    for tasks in args.sizes or SIZES:
        path = work / f"t{tasks}.json"
        if path.exists():
            say(f"t{tasks}: present ({path.stat().st_size / 1e6:.1f} MB)")
            continue
        run = generate(tasks, path, work)
        state = f"{run.wall:.1f} s" if run.ok else f"FAILED, {run.error}"
        say(f"t{tasks}: generated, {state}")
    say()


# --------------------------------------------------------------------------- lengths


def terminals_of(instance: Path) -> np.ndarray:
    from mdpp_opt.readers import load_instance

    return np.asarray(load_instance(instance, check=False).terminals, dtype=float)


def euclidean_mst(points: np.ndarray) -> float:
    """Length of the Euclidean minimum spanning tree (it lies in the Delaunay triangulation).

    Coincident points drop out of the triangulation; at distance 0 they add nothing.
    """
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import Delaunay

    triangles = Delaunay(points).simplices
    pairs = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [0, 2]]])
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    lengths = np.hypot(*(points[pairs[:, 0]] - points[pairs[:, 1]]).T)
    graph = coo_array((lengths, (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    return float(minimum_spanning_tree(graph.tocsr()).sum())


def path_length(cost: np.ndarray, sequence: Sequence[int]) -> float:
    seq = np.asarray(sequence)
    return float(cost[seq[:-1], seq[1:]].sum())


def plan_sequence(plan: dict, k: int) -> list[int]:
    """The plan's terminals in visiting order: start, its tasks (``order``), end."""
    return [0, *(int(t) + 1 for t in plan["order"]), k - 1]


def check_path(sequence: Sequence[int], k: int, who: str) -> None:
    if sequence[0] != 0 or sequence[-1] != k - 1 or sorted(sequence) != list(range(k)):
        raise RuntimeError(f"{who}: not a path from start to end through every terminal once")


def dense_f(
    instance: Path, work: Path, codes: Sequence[Callable[[], Code]], timeout: float
) -> np.ndarray:
    """F of ``instance`` from ``mdpp matrix``, cached as ``work/F-<stem>.npy``; the first of
    ``codes`` (made only when needed) whose ``matrix`` command succeeds computes it."""
    cached = work / f"F-{instance.stem}.npy"
    if not cached.exists():
        for make in codes:
            code = make()
            command = code.command("matrix", str(instance), "-o", str(cached))
            run = measure(
                f"matrix-{instance.stem}-{code.name}", command, code, work / "logs", timeout
            )
            if run.ok:
                say(f"  F by {code.name}: {run.wall:.1f} s, peak {fmt(run.peak_gb, '.2f')} GB")
                break
            say(f"  F by {code.name}: FAILED, {run.error}")
        else:
            raise RuntimeError("no code tree could compute the dense F")
    return np.load(cached)


def lkh_path(cost: np.ndarray, seconds: float) -> list[int]:
    """LKH-3 (elkai) on the open path from node 0 to node k-1, as a closed tour with a dummy.

    The dummy node ``k`` is joined at cost 0 to the start and the end and prohibitively to every
    other node, so a good tour through it is the wanted path plus its two free arcs. elkai's
    ``DistanceMatrix.solve_tsp`` takes only ``runs`` and builds the problem from lists of Python
    numbers (gigabytes at this size), so the problem text (FULL_MATRIX, the one explicit format
    elkai reads) is written here and handed to the function ``solve_tsp`` itself calls, with
    LKH's ``TIME_LIMIT`` besides.
    """
    from elkai import _elkai

    k = cost.shape[0]
    scale = LKH_LONGEST_ARC / float(cost[np.isfinite(cost)].max())
    ints = np.rint(cost * scale).astype(np.int64)
    big = 4 * LKH_LONGEST_ARC
    lines = [
        "TYPE : TSP",
        f"DIMENSION : {k + 1}",
        "EDGE_WEIGHT_TYPE : EXPLICIT",
        "EDGE_WEIGHT_FORMAT : FULL_MATRIX",
        "EDGE_WEIGHT_SECTION",
    ]
    for i in range(k):
        to_dummy = 0 if i in (0, k - 1) else big
        lines.append(" ".join(map(str, ints[i].tolist())) + f" {to_dummy}")
    dummy_row = np.full(k + 1, big, dtype=np.int64)
    dummy_row[[0, k - 1, k]] = 0
    lines.append(" ".join(map(str, dummy_row.tolist())))
    lines.append("EOF\n")
    del ints
    params = f"RUNS = 1\nTIME_LIMIT = {seconds:g}\nPROBLEM_FILE = :stdin:\n"
    tour = [node - 1 for node in _elkai.solve_problem(params, "\n".join(lines))]
    at = tour.index(k)
    path = tour[at + 1 :] + tour[:at]
    if path[0] != 0:
        path.reverse()
    check_path(path, k, "LKH-3")
    return path


# --------------------------------------------------------------------------- printing


def fmt(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None or not np.isfinite(value) else format(value, spec)


def ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Columns as wide as their widest cell; the first left-aligned, the others right."""
    widths = [max(len(row[c]) for row in [headers, *rows]) for c in range(len(headers))]
    for row in [headers, *rows]:
        cells = [
            cell.ljust(w) if c == 0 else cell.rjust(w)
            for c, (cell, w) in enumerate(zip(row, widths, strict=True))
        ]
        say("  ".join(cells).rstrip())


RUN_HEADERS = (
    "run",
    "wall s",
    "peak GB",
    "length",
    "bound",
    "gap %",
    "graph s",
    "dist s",
    "order s",
    "total s",
    "",
)


def run_table(runs: Sequence[Run]) -> None:
    """One row per run: wall time, peak memory, the plan's figures and its timings."""
    rows = []
    for run in runs:
        gap = ratio(run.value("length"), run.value("lower_bound"))
        stages = (run.timing(s) for s in ("graph", "distances", "ordering", "total"))
        rows.append(
            [
                run.label,
                fmt(run.wall),
                fmt(run.peak_gb, ".2f"),
                fmt(run.value("length"), ".2f"),
                fmt(run.value("lower_bound"), ".2f"),
                fmt(None if gap is None else 100 * (gap - 1), ".2f"),
                *(fmt(s) for s in stages),
                "" if run.ok else "FAILED",
            ]
        )
    table(RUN_HEADERS, rows)


@dataclass(frozen=True)
class Figure:
    """A measured figure beside its target from the issue (``limit`` ``None``: no target)."""

    name: str
    value: float | None
    spec: str = ".4f"
    limit: float | None = None
    at_least: bool = False
    note: str = ""

    def cells(self) -> list[str]:
        if self.limit is None:
            return [self.name, fmt(self.value, self.spec), "", self.note]
        target = f"{'>=' if self.at_least else '<='} {self.limit:{self.spec}}"
        if self.note:
            return [self.name, fmt(self.value, self.spec), target, self.note]
        if self.value is None:
            return [self.name, "-", target, "n/a"]
        met = self.value >= self.limit if self.at_least else self.value <= self.limit
        return [self.name, fmt(self.value, self.spec), target, "met" if met else "NOT met"]


def figure_table(figures: Sequence[Figure], title: str = "figure") -> None:
    table((title, "value", "target", ""), [f.cells() for f in figures])


# --------------------------------------------------------------------------- parts


def end_to_end_part(args: argparse.Namespace) -> None:
    tasks = args.tasks or 10_000
    instance = instance_path(tasks, args.work)
    codes = [CURRENT] + ([baseline_code(args.work, args.baseline_commit)] if args.baseline else [])
    say(f"## end to end: mdpp solve t{tasks}.json, default time limit")
    runs = []
    for code in codes:
        warm(code, args.work)
        runs.append(solve_run(f"t{tasks}-{code.name}", code, instance, args.work, args.timeout))
    run_table(runs)
    ours, today = runs[0], runs[1] if len(runs) > 1 else None
    # The targets are the 10,000-task instance's; elsewhere the figures are for reference.
    elsewhere = "" if tasks == 10_000 else "(target at 10,000)"
    say()
    figure_table(
        [
            Figure(
                "baseline wall / current wall",
                ratio(today.ok_wall, ours.ok_wall) if today else None,
                spec=".2f",
                limit=3.0,
                at_least=True,
                note=elsewhere,
            ),
            Figure("current peak GB", ours.peak_gb, spec=".2f", limit=2.0, note=elsewhere),
            Figure(
                "current length / baseline length",
                ratio(ours.value("length"), today.value("length")) if today else None,
            ),
            Figure(
                "current length / its bound", ratio(ours.value("length"), ours.value("lower_bound"))
            ),
            Figure(
                "baseline peak / current peak",
                ratio(today.peak_gb, ours.peak_gb) if today else None,
                spec=".2f",
            ),
        ]
    )
    if today is None:
        say("(the baseline runs only with --baseline: about 170 s and 10 GB at 10,000 tasks)")
    say()


def quality_part(args: argparse.Namespace) -> None:
    tasks = args.tasks or 10_000
    instance = instance_path(tasks, args.work)
    say(f"## quality: t{tasks}.json, every length recomputed from the dense F")
    warm(CURRENT, args.work)
    default = solve_run(f"t{tasks}-default", CURRENT, instance, args.work, args.timeout)
    runs = {"mdpp, default limit": default}
    if default.ok and default.timing("ordering"):
        # Ten times the whole ordering stage of the default run: its search and its bound.
        limit = round(10 * (default.timing("ordering") or 0.0), 1)
        runs[f"mdpp, --time-limit {limit:g}"] = solve_run(
            f"t{tasks}-10x",
            CURRENT,
            instance,
            args.work,
            args.timeout + limit,
            "--time-limit",
            f"{limit:g}",
        )
    else:
        say("  no default run, so no run at ten times its time either")
    cost = None
    try:
        codes = [lambda: CURRENT, lambda: baseline_code(args.work, args.baseline_commit)]
        cost = dense_f(instance, args.work, codes, args.timeout)
    except (RuntimeError, OSError, subprocess.CalledProcessError) as exc:
        say(f"  dense F: FAILED, {exc}")
    terminals = terminals_of(instance)
    k = len(terminals)
    rows, lengths = [], []
    for name, run in runs.items():
        on_f = None
        if run.ok and cost is not None:
            sequence = plan_sequence(run.plan, k)
            try:
                check_path(sequence, k, name)
                on_f = path_length(cost, sequence)
            except RuntimeError as exc:
                say(f"  {exc}")
        lengths.append(on_f if on_f is not None else run.value("length"))
        seconds = run.timing("ordering")
        rows.append(
            [
                name,
                fmt(run.value("length"), ".3f"),
                fmt(on_f, ".3f"),
                fmt(seconds),
                fmt(run.wall),
                "" if run.ok else "FAILED",
            ]
        )
    lkh = None
    if cost is not None:
        name = f"LKH-3 (elkai), RUNS 1, TIME_LIMIT {args.lkh_time:g}"
        began = time.perf_counter()
        try:
            lkh = path_length(cost, lkh_path(cost, args.lkh_time))
            took = time.perf_counter() - began
            rows.append([name, "", fmt(lkh, ".3f"), fmt(took), fmt(took), ""])
        except Exception as exc:  # a peer's failure must not end the part
            say(f"  LKH-3: FAILED, {type(exc).__name__}: {exc}")
            rows.append([name, "", "-", "-", "-", "FAILED"])
        del cost
    mst = euclidean_mst(terminals)
    bound = default.value("lower_bound")
    rows.append(["Euclidean MST of the terminals", "", fmt(mst, ".3f"), "", "", ""])
    rows.append(["the default plan's lower bound", "", fmt(bound, ".3f"), "", "", ""])
    table(("", "plan length", "length on F", "search s", "wall s", ""), rows)
    say("(search s: the plan's ordering seconds; for LKH-3 the whole call, ascent included)")
    say()
    ours, longer = lengths[0], lengths[1] if len(lengths) > 1 else None
    figure_table(
        [
            Figure("mdpp / LKH-3", ratio(ours, lkh), limit=1.02),
            Figure("mdpp / mdpp at 10x its time", ratio(ours, longer), limit=1.02),
            Figure("mdpp / its lower bound", ratio(ours, bound), limit=1.02),
            Figure("mdpp / Euclidean MST", ratio(ours, mst)),
            Figure("mdpp at 10x / LKH-3", ratio(longer, lkh)),
            Figure("LKH-3 / Euclidean MST", ratio(lkh, mst)),
        ],
        "ratio",
    )
    say()


def scale_part(args: argparse.Namespace) -> None:
    sizes = args.sizes or (1_000, 5_000, 20_000, 100_000)
    if 20_000 in sizes:
        instance = instance_path(20_000, args.work)
        say("## scale: t20000.json, --time-limit 120")
        warm(CURRENT, args.work)
        run = solve_run(
            "t20000-120s", CURRENT, instance, args.work, args.timeout, "--time-limit", "120"
        )
        run_table([run])
        mst = euclidean_mst(terminals_of(instance))
        figure_table(
            [
                Figure("peak GB", run.peak_gb, spec=".2f", limit=3.0),
                Figure("length / Euclidean MST", ratio(run.value("length"), mst), limit=1.14),
            ]
        )
        say()
    if 100_000 in sizes:
        instance = instance_path(100_000, args.work)
        say("## scale: t100000.json, default time limit")
        warm(CURRENT, args.work)
        run = solve_run("t100000", CURRENT, instance, args.work, args.timeout)
        run_table([run])
        figure_table(
            [
                Figure("wall s", run.ok_wall, spec=".0f", limit=600.0),
                Figure("peak GB", run.peak_gb, spec=".2f", limit=8.0),
            ]
        )
        say()
    small = [n for n in sizes if n <= 5_000]
    if small:
        against_baseline(args, small)


def against_baseline(args: argparse.Namespace, sizes: Sequence[int]) -> None:
    """The current code and the baseline at the default limit, rounds in alternating order.

    "Unchanged or better" is judged against the baseline's own spread: a median ratio at most
    one plus the baseline's (largest / smallest - 1) over its rounds.
    """
    baseline = baseline_code(args.work, args.baseline_commit)
    for code in (CURRENT, baseline):
        warm(code, args.work)
    for tasks in sizes:
        instance = instance_path(tasks, args.work)
        say(
            f"## scale: t{tasks}.json, default time limit, current against {baseline.name}, "
            f"{args.repeats} rounds in alternating order"
        )
        runs: dict[Code, list[Run]] = {CURRENT: [], baseline: []}
        for round_ in range(args.repeats):
            for code in (CURRENT, baseline) if round_ % 2 == 0 else (baseline, CURRENT):
                runs[code].append(
                    solve_run(
                        f"t{tasks}-{code.name}-r{round_}", code, instance, args.work, args.timeout
                    )
                )
        run_table([run for code in runs for run in runs[code]])
        ours, theirs = median_of(runs[CURRENT]), median_of(runs[baseline])
        figures = []
        for name, key in (
            ("length", "length"),
            ("wall time", "wall"),
            ("peak memory", "peak"),
            ("ordering s", "ordering"),
        ):
            value = ratio(ours[key], theirs[key])
            if key in ("length", "wall"):
                spread = spread_of(runs[baseline], key)
                note = "" if spread is not None else "(one baseline round: no spread)"
                limit = 1.0 + (spread or 0.0)
                figures.append(Figure(name, value, limit=limit, note=note))
            else:
                figures.append(Figure(name, value))
        figure_table(figures, "median, current / baseline")
        say()


def run_figure(run: Run, key: str) -> float | None:
    """``wall``, ``peak`` (GiB), ``length`` or ``ordering`` of a successful run, else ``None``."""
    if not run.ok:
        return None
    if key == "wall":
        return run.wall
    if key == "peak":
        return run.peak_gb
    return run.value(key) if key == "length" else run.timing(key)


def median_of(runs: Sequence[Run]) -> dict[str, float | None]:
    """Medians over the successful runs of wall time, peak memory, length and ordering time."""
    medians: dict[str, float | None] = {}
    for key in ("wall", "peak", "length", "ordering"):
        values = [v for v in (run_figure(r, key) for r in runs) if v is not None]
        medians[key] = statistics.median(values) if values else None
    return medians


def spread_of(runs: Sequence[Run], key: str) -> float | None:
    """Largest over smallest, minus one, of a figure over the successful runs (two or more)."""
    values = [v for v in (run_figure(r, key) for r in runs) if v is not None]
    return max(values) / min(values) - 1 if len(values) > 1 and min(values) > 0 else None


MILLION = 1_000_000


def million_instance(work: Path, tasks: int = MILLION) -> Path:
    """``work/u<tasks>.json``: uniform random tasks (seed 1) in a 1000 x 1000 square, no
    obstacles, start and end at the centre; written once."""
    path = work / f"u{tasks}.json"
    if not path.exists():
        rng = np.random.default_rng(1)
        tasks_xy = np.round(rng.uniform(0.0, 1000.0, size=(tasks, 2)), 6)
        instance = {
            "name": f"uniform-{tasks}",
            "obstacles": [],
            "start": [500.0, 500.0],
            "end": [500.0, 500.0],
            "tasks": tasks_xy.tolist(),
        }
        path.write_text(json.dumps(instance))
    return path


def million_part(args: argparse.Namespace) -> None:
    tasks = args.tasks or MILLION
    instance = million_instance(args.work, tasks)
    say(f"## million: {tasks:,} uniform random tasks on an empty map, default time limit")
    warm(CURRENT, args.work)
    run = solve_run(f"u{tasks}", CURRENT, instance, args.work, args.timeout, "-v")
    run_table([run])
    err = (args.work / "logs" / f"u{tasks}.err").read_text(errors="replace")
    for line in err.splitlines():
        if "INFO" in line and ("..." in line or "ordering" in line):
            say(f"  {line.strip()}")
    mst = euclidean_mst(terminals_of(instance))
    figure_table(
        [
            Figure("wall s", run.ok_wall, spec=".0f"),
            Figure("peak GB", run.peak_gb, spec=".2f"),
            Figure("length / its bound", ratio(run.value("length"), run.value("lower_bound"))),
            Figure("length / Euclidean MST", ratio(run.value("length"), mst)),
        ]
    )
    say()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parts = {
        "instances": instances_part,
        "end-to-end": end_to_end_part,
        "quality": quality_part,
        "scale": scale_part,
        "million": million_part,
    }
    parser.add_argument("--part", choices=[*parts, "all"], required=True)
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK, help="instances, plans, logs")
    parser.add_argument("--tasks", type=int, help="end-to-end and quality: the instance (10000)")
    parser.add_argument("--sizes", type=int, nargs="+", help="instances and scale: the sizes")
    parser.add_argument("--baseline", action="store_true", help="end-to-end: the baseline too")
    parser.add_argument("--baseline-commit", default=BASELINE_COMMIT, help="today's code")
    parser.add_argument("--repeats", type=int, default=3, help="scale: rounds at 1,000 and 5,000")
    parser.add_argument("--lkh-time", type=float, default=60.0, help="quality: LKH-3 TIME_LIMIT")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per run")
    args = parser.parse_args(argv)
    args.work = args.work.resolve()
    args.work.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    meter = "/usr/bin/time -v" if GNU_TIME.exists() else "wait4 in a wrapper"
    say(
        f"# mdpp-opt huge task lists ({time.strftime('%Y-%m-%d %H:%M')}, code {commit}, "
        f"python {sys.version.split()[0]}, peak memory by {meter})"
    )
    say()
    for name, part in parts.items():
        if args.part not in (name, "all"):
            continue
        try:
            part(args)
        except Exception as exc:  # one broken part must not hide the others' figures
            say(f"part {name} FAILED: {type(exc).__name__}: {exc}")
            say()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
