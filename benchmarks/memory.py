"""The memory estimate against the measured peak (issue 21, fault 6).

``mdpp solve`` refuses a plan whose estimated peak memory
(:func:`mdpp_opt.solve.memory_estimate`, from the terminals and the corners of free space) is
more than 80% of the machine's. This measures the estimate against the peak resident memory
of the whole ``mdpp solve`` process (``/usr/bin/time -v``, its "Maximum resident set size";
imports included), at the default time limit, on two maps:

- ``generated``: ``mdpp generate --obstacles 8 --kind nonconvex --seed 1`` (37 corners);
- ``freiburg-intel``: ``mdpp generate --map ../shared/maps/freiburg_intel/intel.yaml
  --robot-radius 0.2 --seed 1`` (a real SLAM map, 2,648 corners at that radius);

at 2,000 and 5,000 tasks (the dense F) and 20,000 (the sparse path). Run by hand::

    python benchmarks/memory.py [--sizes 2000 5000 20000] [--maps generated freiburg-intel]

Instances, plans and logs go to ``--work`` (default ``benchmarks/.cache/memory``, never
committed). Every row must lie within 1.5x (estimate / measured between 1/1.5 and 1.5).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from huge import CURRENT, fmt, measure, say, solve_run, table, warm

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_WORK = ROOT / "benchmarks" / ".cache" / "memory"
# ../shared/maps beside the checkout (or beside the folder of worktrees holding it).
INTEL = next(
    (
        folder / "shared" / "maps" / "freiburg_intel" / "intel.yaml"
        for folder in (ROOT.parent, ROOT.parent.parent)
        if (folder / "shared" / "maps" / "freiburg_intel" / "intel.yaml").exists()
    ),
    ROOT.parent / "shared" / "maps" / "freiburg_intel" / "intel.yaml",
)
MAPS = {
    "generated": ["--obstacles", "8", "--kind", "nonconvex"],
    "freiburg-intel": ["--map", str(INTEL), "--robot-radius", "0.2"],
}
SIZES = (2_000, 5_000, 20_000)
WITHIN = 1.5


def instance_for(name: str, tasks: int, work: Path) -> Path:
    path = work / f"{name}-t{tasks}.json"
    if not path.exists():
        command = CURRENT.command(
            "generate", *MAPS[name], "--tasks", str(tasks), "--seed", "1", "-o", str(path), "-q"
        )
        run = measure(f"generate-{path.stem}", command, CURRENT, work / "logs", 3600.0)
        if not run.ok:
            raise RuntimeError(f"mdpp generate {name} --tasks {tasks}: {run.error}")
    return path


def estimate_of(path: Path) -> tuple[int, int, bool, float]:
    """Terminals, corners, sparse or not, and the estimate in bytes, as ``mdpp solve`` has
    them when it checks."""
    from mdpp_opt.geometry.freespace import free_space_of
    from mdpp_opt.readers import load_instance
    from mdpp_opt.solve import memory_estimate, uses_sparse_distances

    instance = load_instance(path)
    free = free_space_of(instance)
    corners = len(free.corners) + len(free.pinches)
    k = len(instance.terminals)
    sparse = uses_sparse_distances(instance)
    return k, corners, sparse, memory_estimate(k, corners, sparse)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK)
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--maps", nargs="+", choices=list(MAPS), default=list(MAPS))
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per run")
    args = parser.parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    say(
        f"# mdpp-opt memory estimate against the measured peak ({time.strftime('%Y-%m-%d %H:%M')},"
        f" code {commit}, python {sys.version.split()[0]}, peak by /usr/bin/time -v)"
    )
    say()
    warm(CURRENT, work)
    rows, worst = [], 1.0
    for name in args.maps:
        for tasks in args.sizes:
            path = instance_for(name, tasks, work)
            _, corners, sparse, estimate = estimate_of(path)
            run = solve_run(f"{name}-t{tasks}", CURRENT, path, work, args.timeout)
            measured = run.peak_mb * 2**20 if run.ok and run.peak_mb else None
            ratio = estimate / measured if measured else None
            if ratio is not None:
                worst = max(worst, ratio, 1 / ratio)
            rows.append(
                [
                    name,
                    f"{tasks:,}",
                    f"{corners:,}",
                    "sparse" if sparse else "dense",
                    fmt(estimate / 2**30, ".2f"),
                    fmt(None if measured is None else measured / 2**30, ".2f"),
                    fmt(ratio, ".2f"),
                    fmt(run.wall, ".0f"),
                    "" if run.ok else "FAILED",
                ]
            )
    headers = ("map", "tasks", "corners", "F", "estimate GiB", "peak GiB", "est/peak", "wall s", "")
    table(headers, rows)
    say()
    verdict = "met" if worst <= WITHIN else "NOT met"
    say(f"worst factor between estimate and peak: {worst:.2f} (target <= {WITHIN}: {verdict})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
