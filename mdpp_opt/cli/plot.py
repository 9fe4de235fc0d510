"""``mdpp plot``: draw an instance and, optionally, a plan."""

from __future__ import annotations

import argparse

from mdpp_opt.cli.common import (
    EXIT_OK,
    FIGURE_FORMATS,
    check_output,
    figure_bytes,
    fleet_arguments,
    instance_argument,
    load,
    verbosity_arguments,
    write_outputs,
)


def add_command(commands: argparse._SubParsersAction) -> None:
    plot = commands.add_parser(
        "plot",
        help="draw an instance and, optionally, a plan",
        description=(
            "Draw the map (boundary, obstacles, the robot-radius margin), start, end and tasks;\n"
            "with --plan also the route, tasks numbered by visiting order (1 = first). Without a\n"
            "plan tasks are labelled by id or file index. Above 30 tasks they are coloured by\n"
            "visiting order and above 120 only every n-th is numbered."
        ),
        epilog=(
            "examples:\n  mdpp plot instances/maze.json -o maze.png\n"
            "  mdpp solve instances/maze.json -o plan.json\n"
            "  mdpp plot instances/maze.json --plan plan.json -o maze.svg"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    instance_argument(plot)
    plot.add_argument(
        "--plan", metavar="PLAN", help="a plan of this instance (.json or .geojson, mdpp solve -o)"
    )
    plot.add_argument("-o", "--output", required=True, metavar="FIG", help=".png or .svg")
    fleet_arguments(plot)
    verbosity_arguments(plot)
    plot.set_defaults(run=run_plot)


def run_plot(args: argparse.Namespace) -> int:

    check_output(args.output, FIGURE_FORMATS, "figure file")
    instance = load(args)
    plan = None
    if args.plan is not None:
        from mdpp_opt.readers.plan_json import load_plan

        plan = load_plan(args.plan, instance)
    write_outputs([(args.output, figure_bytes(instance, plan, args.output))])
    return EXIT_OK
