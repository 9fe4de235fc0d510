"""``mdpp replan INSTANCE PLAN EVENTS -o new-plan.json --instance-out new-instance.json``.

:func:`add_parser` adds the sub-command to ``mdpp``'s parser and :func:`run` runs it. Bad
input (events, plan, instance, a position in an obstacle) is one ``error:`` line and exit 2
with nothing written; every output is rendered first and then written all together.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mdpp_opt.errors import InstanceError, MdppError
from mdpp_opt.ordering.registry import SOLVER_NAMES

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import FleetPlan, Plan

from mdpp_opt.cli.common import positive_seconds, same_file, seed_value
from mdpp_opt.writers.plan_files import PLAN_FORMATS

INSTANCE_FORMATS = (".json",)


class ReplanUsageError(MdppError):
    """The command line of ``replan`` is wrong (exit 2, before any work)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``replan`` to ``mdpp``'s sub-commands; returns its parser."""
    parser = subparsers.add_parser(
        "replan",
        help="plan again from where the robot stands, after events",
        description=(
            "Plan again from the robot's position after tasks were done, added or removed"
            " (EVENTS, JSON: position, done, add, remove, keep; fleets per robot under"
            " 'robots'). The new instance keeps the map, the end, the radius and every task's"
            " id; the search starts from the old order. The map's free space and corner"
            " distances are cached under the user cache directory."
        ),
        epilog=(
            "example:\n  mdpp replan inst.json plan.json events.json -o new-plan.json"
            " --instance-out new-inst.json"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("instance", metavar="INSTANCE", help="the instance the plan is for")
    parser.add_argument("plan", metavar="PLAN", help="its plan (plan JSON or plan GeoJSON)")
    parser.add_argument("events", metavar="EVENTS", help="what happened (JSON)")
    parser.add_argument(
        "-o",
        "--output",
        action="append",
        metavar="FILE",
        help=(
            "write the new plan: .json, .geojson, .yaml/.yml (Nav2; a fleet: one per robot),"
            " .mcap (ROS 2 bag); may be repeated"
        ),
    )
    parser.add_argument(
        "--instance-out", metavar="FILE", help="write the new instance (.json), to replan again"
    )
    parser.add_argument(
        "--solver",
        default="auto",
        choices=sorted(SOLVER_NAMES),
        help="ordering solver (default auto: exact up to 17 tasks, else the polish from the"
        " old order)",
    )
    parser.add_argument(
        "--time-limit",
        type=positive_seconds,
        metavar="S",
        help="seconds for the search (default 0.05 + tasks / 2000)",
    )
    parser.add_argument("--seed", type=seed_value, default=0, help="seed for randomised searches")
    cache = parser.add_mutually_exclusive_group()
    cache.add_argument(
        "--cache-dir",
        metavar="DIR",
        help="geometry cache folder (default $XDG_CACHE_HOME/mdpp-opt or ~/.cache/mdpp-opt)",
    )
    cache.add_argument(
        "--no-cache", action="store_true", help="build the geometry afresh, store nothing"
    )
    parser.add_argument("--json", action="store_true", help="print the new plan JSON")
    parser.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="log on stderr (-vv: more)"
    )
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run ``mdpp replan``; returns the exit code (errors are raised as
    :class:`~mdpp_opt.errors.MdppError`, which ``mdpp`` prints as one line, exit 2)."""
    _check_outputs(args)
    if args.solver in ("auto", "routing"):
        # The compiled polish loads from numba's cache in the background from the start, so
        # the load overlaps reading the files and the imports (the re-plan waits for it
        # later only if it is not done); without a polish to run it is a harmless load.
        from mdpp_opt.ordering.search import polish_kernel

        polish_kernel.warm_up()
    from mdpp_opt.readers import load_instance
    from mdpp_opt.readers.plan_json import load_plan
    from mdpp_opt.replan.api import replan
    from mdpp_opt.replan.events import load_events

    # The terminals are checked against the (cached) free space by the re-plan itself.
    instance = load_instance(args.instance, check=False)
    if args.instance_out and instance.metric != "euclidean":
        raise InstanceError(
            f"--instance-out: a TSPLIB instance ({instance.metric}) cannot be written as"
            " instance JSON",
            "instance-out",
        )
    plan = load_plan(args.plan, instance)
    events = load_events(args.events)
    cache: Any
    if args.no_cache:
        from mdpp_opt.replan.disk_cache import MemoryCache

        cache = MemoryCache()
    else:
        from mdpp_opt.replan.api import default_cache
        from mdpp_opt.replan.disk_cache import DiskCache

        cache = default_cache()
        if args.cache_dir:
            cache = DiskCache(args.cache_dir, kinds=tuple(cache.kinds.values()))
    from mdpp_opt.ordering.stop import Stop, StopRequest
    from mdpp_opt.writers.nav2 import check_generated_files

    # Before the search: no output may overwrite the map, graph or task file the instance
    # reads (the new instance reads the same ones), nor another output (fleet files too).
    check_generated_files(args.output or [], instance)
    request = StopRequest()
    with _stop_on_interrupt(request):
        new, new_plan = replan(
            instance,
            plan,
            events,
            solver=args.solver,
            time_limit=args.time_limit,
            seed=args.seed,
            cache=cache,
            stop=Stop(requests=(request,)),
        )
    from mdpp_opt.writers.outputs import write_all
    from mdpp_opt.writers.plan_files import plan_files

    outputs: list[tuple[str, str | bytes]] = plan_files(args.output or [], new_plan, new)
    if args.instance_out:
        outputs.append((args.instance_out, instance_json(new, Path(args.instance_out).parent)))
    write_all(outputs)
    if args.json:
        from mdpp_opt.writers.plan_json import plan_to_json

        sys.stdout.write(plan_to_json(new_plan))
    elif not args.quiet:
        print(summary(new, new_plan))
    if request.is_set:
        print("interrupted: wrote the best plan found so far", file=sys.stderr)
        return 130
    return 0


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse bad output paths before any work: extension, folder, an input, a duplicate."""
    named: list[tuple[str, tuple[str, ...], str]] = [
        (path, PLAN_FORMATS, "plan file") for path in args.output or []
    ]
    if args.instance_out:
        named.append((args.instance_out, INSTANCE_FORMATS, "instance file"))
    if not named:
        raise ReplanUsageError("mdpp replan: give -o FILE and/or --instance-out FILE")
    inputs = [args.instance, args.plan, args.events]
    for i, (path, formats, what) in enumerate(named):
        suffix = Path(path).suffix.lower()
        if suffix not in formats:
            raise ReplanUsageError(f"{what} {path!r} must end in {' or '.join(formats)}")
        folder = Path(path).parent
        if not folder.is_dir():
            raise ReplanUsageError(f"{what} {path!r}: folder {str(folder)!r} does not exist")
        for used in inputs:
            if same_file(path, used):
                raise ReplanUsageError(f"{what} {path!r} is an input file of the re-plan")
        for earlier, _, _ in named[:i]:
            if same_file(path, earlier):
                raise ReplanUsageError(f"output {path!r} is the same file as {earlier!r}")


def instance_json(instance: Instance, folder: Path) -> str:
    """The new instance as instance JSON (fleets: with their robots and objective)."""
    from mdpp_opt.writers.instance_json import instance_to_dict, instance_to_json

    if not instance.fleet:
        return instance_to_json(instance, folder)
    data = instance_to_dict(instance, folder)
    del data["start"], data["end"]
    robots = []
    for robot in instance.robots:
        entry: dict[str, Any] = {"id": robot.id, "start": list(robot.start), "end": list(robot.end)}
        if robot.max_length is not None:
            entry["max_length"] = robot.max_length
        robots.append(entry)
    data["robots"] = robots
    data["objective"] = instance.objective
    return json.dumps(data, indent=1) + "\n"


def summary(instance: Instance, plan: Plan | FleetPlan) -> str:
    """Two lines: length, tasks and status; the timings and how many rows of F were new."""
    timings = plan.timings
    new_rows = int(timings.get("new_terminals", 0))
    head = (
        f"re-planned {len(instance.tasks)} tasks: length {plan.length:.3f}, status {plan.status}"
        f", solver {plan.solver}"
    )
    parts = ", ".join(f"{k} {v:.3f} s" for k, v in timings.items() if k != "new_terminals")
    return f"{head}\ntimings: {parts}; {new_rows} new rows of F"


def _stop_on_interrupt(request: Any) -> Any:
    """First Ctrl-C asks the search to stop with its best; before the search, it aborts."""
    import signal
    from contextlib import contextmanager

    @contextmanager
    def handling() -> Any:
        def handler(signum: int, frame: object) -> None:
            if request.is_set:
                raise KeyboardInterrupt
            request.set()

        try:
            previous = signal.signal(signal.SIGINT, handler)
        except ValueError:  # not the main thread
            yield
            return
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    return handling()
