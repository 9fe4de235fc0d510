"""``mdpp compare``: every applicable ordering solver side by side."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from mdpp_opt.cli.common import (
    EXIT_OK,
    announce,
    fleet_arguments,
    instance_argument,
    load,
    seed_argument,
    time_limit_argument,
    verbosity_arguments,
)

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance

EXIT_DISAGREE = 1


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp compare``'s sub-parser."""
    compare = commands.add_parser(
        "compare",
        help="run every applicable ordering solver side by side",
        description=(
            "Every applicable ordering solver on the instance: length, status, lower bound, gap "
            "and time. Exit code 1 if the results contradict each other (two proven optima "
            "differ, or a route is shorter than a proven bound)."
        ),
        epilog="example: mdpp compare instances/paper.json --time-limit 5",
    )
    instance_argument(compare)
    time_limit_argument(compare)
    seed_argument(compare, "seed for randomised searches")
    fleet_arguments(compare)
    verbosity_arguments(compare)
    compare.set_defaults(run=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    from mdpp_opt.compare import compare, disagreements
    from mdpp_opt.pipeline import check_dense_size, ordering_problem, terminal_distances

    instance = load(args)
    check_dense_size(instance, "mdpp compare (every solver)")
    announce("building visibility graph and distances...")
    distances = terminal_distances(instance, sparse=False)
    announce("running every ordering solver...")
    problem = ordering_problem(instance, distances).problem
    rows = compare(problem, args.time_limit, seed=args.seed, fleet=instance.fleet)
    problems = disagreements(rows)
    if not args.quiet or problems:
        print(_compare_table(instance, rows))
    for fault in problems:
        print(f"error: {fault}", file=sys.stderr)
    return EXIT_DISAGREE if problems else EXIT_OK


def _compare_table(instance: Instance, rows: Sequence[object]) -> str:
    """``compare``'s table: one row per solver (a fleet's with its makespan and total)."""
    from mdpp_opt.compare import SKIPPED

    fleet = instance.fleet
    head = f"{instance.name}: {len(instance.tasks)} tasks"
    if fleet:
        head += f", {len(instance.robots)} robots, objective {instance.objective}"
    figures = f"{'makespan':>14} {'total':>14}" if fleet else f"{'length':>14}"
    lines = [head, f"{'solver':10} {'status':9} {figures} {'lower bound':>14} {'gap':>8} {'s':>7}"]
    for row in rows:
        if row.status == SKIPPED:
            lines.append(f"{row.solver:10} {row.status:9} {row.note}")
            continue
        bound = "" if row.lower_bound is None else f"{row.lower_bound:14.6g}"
        gap = "" if row.gap is None else f"{100 * row.gap:7.3f}%"
        values = f"{row.makespan:14.6g} {row.length:14.6g}" if fleet else f"{row.length:14.6g}"
        lines.append(
            f"{row.solver:10} {row.status:9} {values} {bound:>14} {gap:>8} {row.seconds:7.2f}"
        )
    return "\n".join(lines)
