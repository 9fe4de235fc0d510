"""``mdpp generate``: a random valid instance (obstacles, or tasks on a map)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mdpp_opt.cli.common import (
    EXIT_OK,
    UsageError,
    announce,
    check_output,
    radius_value,
    seed_argument,
    verbosity_arguments,
    write_outputs,
)

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance

GENERATE_KINDS = ("convex", "nonconvex", "warehouse")
"""The ``generate --kind`` choices: :data:`mdpp_opt.generate.KINDS`, spelled out because
importing the generator imports numpy and shapely (tests/test_startup.py checks they agree)."""


INSTANCE_FORMATS = (".json", ".geojson")


def add_command(commands: argparse._SubParsersAction) -> None:
    generate = commands.add_parser(
        "generate",
        help="write a random valid instance",
        description=(
            "Write a random instance whose start, end and tasks all lie in free space and are "
            "reachable. The same arguments and seed always give the same file. Kinds: convex "
            "and nonconvex polygons on a jittered grid; warehouse: shelves in touching pairs "
            "with pick points in the aisles and a closed tour from the dock."
        ),
        epilog="example: mdpp generate --obstacles 30 --tasks 200 --seed 1 -o random.json",
    )
    generate.add_argument("--obstacles", type=_count, metavar="N", help="obstacles (shelves)")
    generate.add_argument(
        "--map",
        metavar="MAP.yaml",
        help="sample the tasks in the reachable free space of this ROS map_server map instead",
    )
    generate.add_argument(
        "--unknown-free",
        action="store_true",
        help="with --map: count the map's unknown cells as free",
    )
    generate.add_argument("--tasks", type=_count, required=True, metavar="T", help="task points")
    seed_argument(generate, "random seed")
    generate.add_argument(
        "--robot-radius",
        type=radius_value,
        default=0.0,
        metavar="R",
        help="robot radius (default 0)",
    )
    generate.add_argument(
        "--kind",
        choices=GENERATE_KINDS,
        default="convex",
        help="layout of the obstacles (default convex)",
    )
    generate.add_argument("--name", help="instance name (default: spelled from the arguments)")
    generate.add_argument(
        "-o", "--output", required=True, metavar="FILE", help="instance file (.json or .geojson)"
    )
    verbosity_arguments(generate)
    generate.set_defaults(run=run_generate)


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 0 <= value <= 100_000:
        raise argparse.ArgumentTypeError(f"must be between 0 and 100000, got {text}")
    return value


def run_generate(args: argparse.Namespace) -> int:
    check_output(args.output, INSTANCE_FORMATS, "instance file")
    if args.map is not None:
        instance = _generate_on_map(args)
    elif args.obstacles is None:
        raise UsageError("mdpp generate: give --obstacles N, or --map MAP.yaml")
    else:
        from mdpp_opt.generate import generate_instance

        announce(
            f"generating {args.kind} instance ({args.obstacles} obstacles, {args.tasks} tasks)..."
        )
        instance = generate_instance(
            args.obstacles,
            args.tasks,
            seed=args.seed,
            robot_radius=args.robot_radius,
            kind=args.kind,
            name=args.name,
        )
    if args.output.lower().endswith(".geojson"):
        from mdpp_opt.writers.plan_geojson import instance_to_geojson

        text = instance_to_geojson(instance, base=Path(args.output).parent)
    else:
        from mdpp_opt.writers.instance_json import instance_to_json

        text = instance_to_json(instance, base=Path(args.output).parent)
    write_outputs([(args.output, text)])
    if not args.quiet:
        where = (
            f"map {instance.grid.name}"
            if instance.grid is not None
            else f"{len(instance.obstacles)} obstacles"
        )
        print(f"wrote {args.output}: {instance.name}, {where}, {len(instance.tasks)} tasks")
    return EXIT_OK


def _generate_on_map(args: argparse.Namespace) -> Instance:
    """``generate --map``: tasks in the map's reachable free space (the other layout options
    do not apply)."""
    from mdpp_opt.generate import generate_map_instance
    from mdpp_opt.readers.rosmap import read_map

    if args.obstacles is not None:
        raise UsageError("mdpp generate: --map and --obstacles exclude each other")
    grid = read_map(Path(args.map), shown=args.map)
    announce(f"sampling {args.tasks} tasks on map {grid.name}...")
    try:
        return generate_map_instance(
            grid,
            args.tasks,
            seed=args.seed,
            robot_radius=args.robot_radius,
            unknown_free=args.unknown_free,
            name=args.name,
        )
    except ValueError as exc:
        from mdpp_opt.errors import InstanceError

        raise InstanceError(str(exc), "map") from None
