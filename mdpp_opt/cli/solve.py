"""``mdpp solve``: plan a route (or a fleet's routes) and write the plan files."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING

from mdpp_opt.cli.common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    FIGURE_FORMATS,
    UsageError,
    check_output,
    figure_bytes,
    flag_instance_arguments,
    fleet_arguments,
    load,
    same_file,
    seed_argument,
    time_limit_argument,
    verbose_argument,
    where_planned,
    write_outputs,
)
from mdpp_opt.ordering.registry import SOLVER_NAMES

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import StopRequest
    from mdpp_opt.plan import FleetPlan, Plan
    from mdpp_opt.writers.outputs import Output

from mdpp_opt.writers.plan_files import PLAN_FORMATS


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp solve``'s sub-parser."""
    solve = commands.add_parser(
        "solve",
        help="plan a route",
        description="Plan the shortest route through every task; print a summary.",
        epilog=(
            "examples:\n  mdpp solve instances/warehouse.json -o plan.json --plot plan.png\n"
            "  mdpp solve instances/warehouse.json -o plan.json -o route.yaml -o plan.geojson\n"
            "  mdpp solve --map map.yaml --tasks saved.yaml --start 0.5,-1.2 -o route.yaml"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    solve.add_argument(
        "instance",
        metavar="INSTANCE",
        nargs="?",
        help="instance file (.json, .geojson, .tsp); or build one with --map, --tasks, --start",
    )
    flag_instance_arguments(solve)
    solve.add_argument(
        "-o",
        "--output",
        action="append",
        metavar="FILE",
        help=(
            "write the plan; give it again for more files (all written or none): .json plan "
            "JSON, .geojson plan GeoJSON, .yaml/.yml Nav2 waypoints (RViz Nav2 panel), "
            ".mcap ROS 2 bag (/plan, /waypoints, /map)"
        ),
    )
    solve.add_argument(
        "--solver",
        default="auto",
        choices=sorted(SOLVER_NAMES),
        help="ordering solver (default auto)",
    )
    time_limit_argument(solve)
    seed_argument(solve, "seed for randomised searches")
    fleet_arguments(solve)
    solve.add_argument("--plot", metavar="FIG", help="also draw the plan (.png or .svg)")
    solve.add_argument(
        "--json", action="store_true", help="print the plan JSON instead of a summary"
    )
    solve.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    verbose_argument(solve)
    solve.set_defaults(run=run_solve)


def run_solve(args: argparse.Namespace) -> int:
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import Stop, StopRequest
    from mdpp_opt.solve import solve

    _check_solve_outputs(args)
    instance = load(args)
    _refuse_map_files(args.output or [], instance)
    incumbent, request = Incumbent(), StopRequest()
    with _stop_on_interrupt(incumbent, request):
        plan = solve(
            instance,
            solver=args.solver,
            time_limit=args.time_limit,
            seed=args.seed,
            incumbent=incumbent,
            stop=Stop(requests=(request,)),
        )
    # Every output is rendered before any is written: a figure that fails, or Ctrl-C while it
    # is drawn, must not leave the plan file behind.
    write_outputs(_plan_outputs(args, instance, plan))
    if args.json:
        from mdpp_opt.writers.plan_json import plan_to_json

        sys.stdout.write(plan_to_json(plan))
    elif not args.quiet:
        print(format_summary(instance, plan))
    if request.is_set:
        print("interrupted: wrote the best plan found so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _check_solve_outputs(args: argparse.Namespace) -> None:
    """Refuse bad ``-o`` and ``--plot`` paths before any work, so a long search is never lost.

    Each path must have a known extension and an existing folder, must not be the instance
    file (a .geojson instance and a .geojson plan: writing would destroy the input), and no
    file may be named twice (the second write would silently replace the first).
    """
    plans: list[str] = args.output or []
    for path in plans:
        check_output(path, PLAN_FORMATS, "plan file")
    check_output(args.plot, FIGURE_FORMATS, "figure file")
    for path in plans:
        if args.instance is not None and same_file(path, args.instance):
            raise UsageError(f"plan file {path!r} is the instance file itself")
    named = [*plans, *([args.plot] if args.plot else [])]
    for i, path in enumerate(named):
        for earlier in named[:i]:
            if same_file(path, earlier):
                raise UsageError(f"output {path!r} is the same file as {earlier!r}")


def _refuse_map_files(plans: Sequence[str], instance: Instance) -> None:
    """Every generated output (a fleet's per-robot Nav2 files too) against the inputs and
    each other, once the instance is loaded and still before the search."""
    from mdpp_opt.writers.nav2 import check_generated_files

    check_generated_files(plans, instance)


def _plan_outputs(args: argparse.Namespace, instance: Instance, plan: Plan) -> list[Output]:
    """The plan files and the figure that ``solve`` was asked for, rendered in memory."""
    from mdpp_opt.writers.plan_files import plan_files

    outputs = plan_files(args.output or [], plan, instance)
    if args.plot:
        outputs.append((args.plot, figure_bytes(instance, plan, args.plot)))
    return outputs


@contextmanager
def _stop_on_interrupt(incumbent: Incumbent, request: StopRequest) -> Iterator[None]:
    """First Ctrl-C asks the search to stop and keep its best; a second one aborts.

    Before the search has begun (free space, visibility graph, F) there is no best to keep, so
    Ctrl-C aborts at once: ``main`` reports it and nothing is written.
    """
    presses = 0

    def handler(signum: int, frame: object) -> None:
        nonlocal presses
        presses += 1
        if presses > 1 or not incumbent.searching:
            raise KeyboardInterrupt
        request.set()

    try:
        previous = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def format_summary(instance: Instance, plan: object) -> str:
    """The human summary of a plan: length, bound and gap, order, status, timings."""
    from mdpp_opt.plan import FleetPlan, Plan
    from mdpp_opt.rules import rules_note

    if isinstance(plan, FleetPlan):
        return format_fleet_summary(instance, plan)
    assert isinstance(plan, Plan)
    where = where_planned(instance)
    lines = [
        f"instance  {plan.instance}  ({len(instance.tasks)} tasks, "
        f"{where}{', closed tour' if instance.closed else ''}{rules_note(instance)})",
        f"solver    {plan.solver}  status {plan.status}",
    ]
    length = f"length    {plan.length:.6g}"
    if plan.lower_bound is not None and plan.gap is not None:
        length += f"  (lower bound {plan.lower_bound:.6g}, gap {100 * plan.gap:.2f}%)"
    lines.append(length)
    lines.append(f"order     {_format_order(instance, plan.order, end_any=plan.end_any)}")
    lines.append(_format_timings(plan.timings))
    return "\n".join(lines)


def format_fleet_summary(instance: Instance, plan: FleetPlan) -> str:
    """A fleet plan's summary: the objective's value with its bound, then one line per robot."""
    from mdpp_opt.rules import rules_note

    robots = len(instance.robots)
    lines = [
        f"instance  {plan.instance}  ({len(instance.tasks)} tasks, {robots} robot"
        f"{'s' if robots != 1 else ''}, {where_planned(instance)}{rules_note(instance)})",
        f"solver    {plan.solver}  status {plan.status}  objective {plan.objective}",
    ]
    figures = f"makespan  {plan.makespan:.6g}  total {plan.length:.6g}"
    if plan.lower_bound is not None and plan.gap is not None:
        figures += (
            f"  (lower bound on the {plan.objective} {plan.lower_bound:.6g},"
            f" gap {100 * plan.gap:.2f}%)"
        )
    lines.append(figures)
    width = max(len(robot.id) for robot in instance.robots)
    for robot, route in zip(instance.robots, plan.routes, strict=True):
        limit = "" if robot.max_length is None else f" of {robot.max_length:.6g}"
        lines.append(
            f"  {robot.id:<{width}}  {route.length:10.6g}{limit}  {len(route.order)} tasks: "
            f"{_format_order(instance, route.order, shown=12, end_any=route.end_any)}"
        )
    lines.append(_format_timings(plan.timings))
    return "\n".join(lines)


def _format_timings(timings: Mapping[str, float]) -> str:
    """``timings   graph 0.04 s, distances ...``: the stages a plan records, in pipeline order."""
    stages = ("graph", "distances", "ordering", "total")
    return "timings   " + ", ".join(f"{k} {timings[k]:.3g} s" for k in stages if k in timings)


def _format_order(
    instance: Instance, order: Sequence[int], shown: int = 24, end_any: bool = False
) -> str:
    def name(i: int) -> str:
        label = instance.tasks[i].id
        return label if label is not None else str(i)

    names = [name(i) for i in order]
    if len(names) > shown:
        names = [*names[: shown - 4], f"... ({len(order) - shown + 1} more) ...", *names[-3:]]
    return " -> ".join(["start", *names] + ([] if end_any else ["end"]))
