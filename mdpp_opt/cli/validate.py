"""``mdpp validate``: check an instance without solving it (the messages of ``solve``)."""

from __future__ import annotations

import argparse

from mdpp_opt.cli.common import (
    EXIT_OK,
    announce,
    fleet_arguments,
    instance_argument,
    load,
    verbosity_arguments,
    where_planned,
)


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp validate``'s sub-parser."""
    validate = commands.add_parser(
        "validate",
        help="check an instance",
        description="Check an instance without solving it (same messages as solve).",
        epilog="example: mdpp validate instances/paper.json",
    )
    instance_argument(validate)
    fleet_arguments(validate)
    verbosity_arguments(validate)
    validate.set_defaults(run=run_validate)


def run_validate(args: argparse.Namespace) -> int:
    from mdpp_opt.pipeline import check, check_size

    instance = load(args)
    check_size(instance, "auto")  # before the progress line, as check() would refuse it
    announce("building visibility graph and distances...")
    # Every task reachable (without a dense F above its size) and a fleet's limits.
    matrix = check(instance).distances.matrix
    robots = ""
    if instance.fleet:
        robots = f"{len(instance.robots)} robot{'s' if len(instance.robots) != 1 else ''}, "
    if not args.quiet:
        print(
            f"ok: {instance.name}: {len(instance.tasks)} tasks, {robots}"
            f"{where_planned(instance)}, every task reachable ({matrix.edges}"
            f" {'graph' if instance.graph is not None else 'visibility'} edges)"
        )
    return EXIT_OK
