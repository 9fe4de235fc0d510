"""Re-planning (issue 24): ``mdpp replan`` against a cold ``mdpp solve`` of the same new instance.

Run by hand, never from the tests (about five minutes)::

    python benchmarks/replan.py [--work DIR] [--part map|long|all]

Parts:

``map``
    A 150-task instance on the Freiburg Intel map (888 x 848 = 753,024 cells, radius 0.2;
    ``mdpp generate --map ... --tasks 150 --seed 1``). The old plan: ``mdpp solve --time-limit
    10``. The events: the robot mid-way along the leg after its 20th task (those 20 done), 15
    tasks added (``mdpp generate --map ... --tasks 15 --seed 2``), 5 of the tasks left removed.
    Measured, as subprocesses, wall and CPU time: ``mdpp replan`` with a cold cache (a fresh
    ``XDG_CACHE_HOME``), and with the cache warm (the corner tables and the old instance's
    terminal rows cached, as the previous re-plan of a chain leaves them; this re-plan's new
    rows deleted, so they are computed); a cold ``mdpp solve`` of the new instance with its
    defaults, and with ``--time-limit 30`` (the route's reference length). And the library call
    ``mdpp_opt.replan`` with a warm in-process cache.
``long``
    ``instances/tasks-1000.json``: old plan ``mdpp solve --time-limit 10``; 50 tasks done (the
    robot at the 50th), 50 added (random free points, seed 3). ``mdpp replan`` with a warm
    cache, against a cold ``mdpp solve --time-limit 20`` of the new instance.

Lengths are the plans' own (both from the same free space construction up to the cached
map's unprotected simplification; see ``models/replan.md``). Absolute seconds on the shared
machine are noise; the ratios come from one run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MAP = ROOT / "instances" / "maps" / "freiburg_intel" / "intel.yaml"


CPU: list[float] = [0.0]
"""The processor seconds (user + system) of the last :func:`mdpp` run."""


def mdpp(*args: str, env: dict[str, str] | None = None) -> float:
    """Run ``mdpp`` as a new process; its wall time (its CPU time goes to :data:`CPU`)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "mdpp_opt", *args],
        check=True,
        env={**os.environ, **(env or {})},
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU[0] = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall


def drop_newest_terminal_table(cache: Path) -> None:
    """Remove the terminal table written last: the new instance's rows of F, which the
    measured re-plan must compute (the corner tables and the old instance's rows stay)."""
    tables = []
    for file in cache.rglob("*.bin"):
        data = file.read_bytes()[:4096]
        size = int.from_bytes(data[11:19], "little")
        header = json.loads(data[19 : 19 + size]) if 19 + size <= len(data) else {}
        if header.get("kind") == "terminal-table":
            tables.append((file.stat().st_mtime_ns, file))
    max(tables)[1].unlink()


def warm_runs(
    args: list[str], events_file: Path, out: list[str], env: dict[str, str], count: int
) -> tuple[float, float]:
    """``count`` re-plans with the cache warm but for the new rows; medians of wall and CPU."""
    walls, cpus = [], []
    cache = Path(env["XDG_CACHE_HOME"])
    for _ in range(count):
        drop_newest_terminal_table(cache)
        walls.append(mdpp("replan", *args, str(events_file), *out, "-q", env=env))
        cpus.append(CPU[0])
    return float(np.median(walls)), float(np.median(cpus))


def length(plan: Path) -> float:
    return float(json.loads(plan.read_text())["length"])


def mid_leg(plan: dict, after: int) -> list[float]:
    """A point half-way along the path of the leg that leaves the ``after``-th task."""
    path = np.asarray(plan["legs"][after]["path"], dtype=float)
    steps = np.hypot(*np.diff(path, axis=0).T)
    half, walked = steps.sum() / 2, np.concatenate([[0], np.cumsum(steps)])
    i = int(np.searchsorted(walked, half) - 1)
    i = max(0, min(i, len(steps) - 1))
    t = (half - walked[i]) / steps[i] if steps[i] > 0 else 0.0
    return (path[i] + t * (path[i + 1] - path[i])).tolist()


def events(plan: dict, done: int, added: list, removed: int, seed: int) -> dict:
    order = plan["order"]
    rng = np.random.default_rng(seed)
    rest = order[done + 1 :]  # not the next task: the robot is on its way there
    remove = [int(v) for v in rng.choice(rest, size=removed, replace=False)] if removed else []
    return {
        "position": mid_leg(plan, done),
        "done": order[:done],
        "add": added,
        "remove": remove,
    }


def part_map(work: Path, rows: list[str]) -> None:
    inst, extra = work / "map150.json", work / "map15.json"
    for file, tasks, seed in ((inst, "150", "1"), (extra, "15", "2")):
        mdpp("generate", "--map", str(MAP), "--tasks", tasks, "--seed", seed,
             "--robot-radius", "0.2", "-o", str(file))  # fmt: skip
    old = work / "map150.plan.json"
    mdpp("solve", str(inst), "-o", str(old), "--time-limit", "10", "-q")
    plan = json.loads(old.read_text())
    added = json.loads(extra.read_text())["tasks"]
    events_file = work / "map.events.json"
    events_file.write_text(json.dumps(events(plan, 20, added, 5, seed=4)))
    cache = work / "cache-map"
    shutil.rmtree(cache, ignore_errors=True)
    env = {"XDG_CACHE_HOME": str(cache)}
    new_plan, new_inst = work / "map.new.plan.json", work / "map.new.json"
    args, out = [str(inst), str(old)], ["-o", str(new_plan), "--instance-out", str(new_inst)]
    cold_cache = mdpp("replan", *args, str(events_file), *out, "-q", env=env)
    cold_cache_cpu = CPU[0]
    warm_s, warm_cpu = warm_runs(args, events_file, out, env, 5)
    replan_len = length(new_plan)
    cold_plan, ref_plan = work / "map.cold.plan.json", work / "map.ref.plan.json"
    cold = mdpp("solve", str(new_inst), "-o", str(cold_plan), "-q")
    cold_cpu = CPU[0]
    mdpp("solve", str(new_inst), "-o", str(ref_plan), "--time-limit", "30", "-q")
    library = library_call(inst, old, events_file)
    rows += [
        f"map 150 tasks ({MAP.name}, 753,024 cells): 20 done, 15 added, 5 removed, robot mid-leg",
        f"  mdpp replan, cold cache        {cold_cache:7.2f} s wall {cold_cache_cpu:6.2f} s CPU",
        f"  mdpp replan, warm cache        {warm_s:7.2f} s wall {warm_cpu:6.2f} s CPU"
        "  (median of 5; target <= 1.5 s)",
        f"  cold mdpp solve, defaults      {cold:7.2f} s wall {cold_cpu:6.2f} s CPU",
        f"  replan / cold solve            {warm_s / cold:7.3f} wall"
        f"  {warm_cpu / cold_cpu:6.3f} CPU  (target <= 0.35)",
        f"  route: replan {replan_len:.3f}, cold solve {length(cold_plan):.3f}, cold 30 s"
        f" {length(ref_plan):.3f}: replan / 30 s = {replan_len / length(ref_plan):.4f}"
        " (target <= 1.01)",
        f"  library call, warm cache       {library:7.3f} s wall  (median of 5; target <= 0.3 s)",
    ]


def library_call(inst: Path, old: Path, events_file: Path) -> float:
    sys.path.insert(0, str(ROOT))
    from mdpp_opt import load_instance, replan
    from mdpp_opt.readers.plan_json import load_plan
    from mdpp_opt.replan import MemoryCache
    from mdpp_opt.replan.events import load_events

    instance = load_instance(inst, check=False)
    plan = load_plan(old, instance)
    cache = MemoryCache()
    ev = load_events(events_file)
    replan(instance, plan, ev, cache=cache)  # warms the cache and the compiled polish
    times = []
    for seed in range(5):
        newest = list(cache._values)[-1]  # the new rows: computed again
        del cache._values[newest]
        # A fresh instance object each time: nothing of F is remembered but the cache's.
        instance = load_instance(inst, check=False)
        plan = load_plan(old, instance)
        started = time.perf_counter()
        replan(instance, plan, ev, cache=cache, seed=seed)
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def free_points(instance_file: Path, count: int, seed: int) -> list[list[float]]:
    sys.path.insert(0, str(ROOT))
    import shapely

    from mdpp_opt import load_instance
    from mdpp_opt.geometry.freespace import free_space_of

    instance = load_instance(instance_file)
    free = free_space_of(instance)
    inner = free.region.buffer(-0.05)
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = free.region.bounds
    points: list[list[float]] = []
    while len(points) < count:
        p = rng.uniform([x0, y0], [x1, y1], size=(count * 4, 2))
        ok = shapely.covers(inner, shapely.points(p))
        points += [[round(float(x), 3), round(float(y), 3)] for x, y in p[ok]]
    return points[:count]


def part_long(work: Path, rows: list[str]) -> None:
    inst = ROOT / "instances" / "tasks-1000.json"
    old = work / "t1000.plan.json"
    mdpp("solve", str(inst), "-o", str(old), "--time-limit", "10", "-q")
    plan = json.loads(old.read_text())
    events_file = work / "t1000.events.json"
    events_file.write_text(json.dumps(events(plan, 50, free_points(inst, 50, 3), 0, seed=6)))
    cache = work / "cache-long"
    shutil.rmtree(cache, ignore_errors=True)
    env = {"XDG_CACHE_HOME": str(cache)}
    new_plan, new_inst = work / "t1000.new.plan.json", work / "t1000.new.json"
    args, out = [str(inst), str(old)], ["-o", str(new_plan), "--instance-out", str(new_inst)]
    cold_cache = mdpp("replan", *args, str(events_file), *out, "-q", env=env)
    cold_cache_cpu = CPU[0]
    warm_s, warm_cpu = warm_runs(args, events_file, out, env, 3)
    ref_plan = work / "t1000.ref.plan.json"
    cold = mdpp("solve", str(new_inst), "-o", str(ref_plan), "--time-limit", "20", "-q")
    cold_cpu = CPU[0]
    rows += [
        "tasks-1000: 50 done, 50 added, robot mid-leg after the 50th",
        f"  mdpp replan, cold cache        {cold_cache:7.2f} s wall {cold_cache_cpu:6.2f} s CPU",
        f"  mdpp replan, warm cache        {warm_s:7.2f} s wall {warm_cpu:6.2f} s CPU"
        "  (median of 3; target <= 3 s)",
        f"  cold mdpp solve --time-limit 20 {cold:6.2f} s wall {cold_cpu:6.2f} s CPU",
        f"  route: replan {length(new_plan):.3f}, cold 20 s {length(ref_plan):.3f}:"
        f" replan / 20 s = {length(new_plan) / length(ref_plan):.4f} (target <= 1.02)",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=ROOT / "benchmarks" / ".cache" / "replan")
    parser.add_argument("--part", choices=("map", "long", "all"), default="all")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    rows: list[str] = []
    # numba's compiled polish is loaded from its cache in every timed run, never compiled.
    mdpp("solve", str(ROOT / "instances" / "warehouse.json"), "-q", "--time-limit", "1")
    if args.part in ("map", "all"):
        part_map(args.work, rows)
    if args.part in ("long", "all"):
        part_long(args.work, rows)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
