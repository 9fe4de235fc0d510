"""What every command shares: exit codes, the usage error, the parser class, the arguments
several commands take, loading the instance, writing outputs and the progress line.

Imports only the standard library and the light modules the parser needs (:mod:`mdpp_opt.errors`,
:mod:`mdpp_opt.instance`, :mod:`mdpp_opt.seed`); everything else is imported when a command runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from mdpp_opt.errors import MdppError
from mdpp_opt.instance import MAX_ROBOTS, OBJECTIVES
from mdpp_opt.seed import SEED_LIMIT

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import Plan
    from mdpp_opt.writers.outputs import Output

EXIT_OK = 0


EXIT_BAD_INPUT = 2


EXIT_SOFTWARE = 70
"""An internal error, i.e. a bug (``EX_SOFTWARE`` in BSD's ``sysexits.h``)."""


EXIT_INTERRUPTED = 130


FIGURE_FORMATS = (".png", ".svg")


class UsageError(MdppError):
    """The command line itself is wrong (unknown option, bad value)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose complaints are one ``error:`` line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def verbose_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="log what happens on stderr (-vv: more detail)",
    )


def verbosity_arguments(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` (no progress, no message on success) and ``--verbose``."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no progress lines, nothing printed on success"
    )
    verbose_argument(parser)


def instance_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "instance", metavar="INSTANCE", help="instance file (.json, .geojson, .tsp)"
    )


def time_limit_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--time-limit",
        type=positive_seconds,
        default=None,
        metavar="S",
        help="seconds for the ordering search (default: the solver's own)",
    )


def seed_argument(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--seed", type=seed_value, default=0, metavar="N", help=f"{what} (default 0)"
    )


def seed_value(text: str) -> int:
    """A seed every solver accepts (see :mod:`mdpp_opt.seed`), else a usage error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None  # as type=int
    if not 0 <= value < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be between 0 and {SEED_LIMIT - 1}, got {text}")
    return value


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def check_output(path: str | None, formats: tuple[str, ...], what: str) -> None:
    """Refuse a bad output path before any work is done."""
    if path is None:
        return
    file = Path(path)
    if file.suffix.lower() not in formats:
        raise UsageError(f"{what} {path!r} must end in {alternatives(formats)}")
    if not file.parent.is_dir() and str(file.parent) != "":
        raise UsageError(f"{what} {path!r}: directory {str(file.parent)!r} does not exist")
    if file.is_dir():
        raise UsageError(f"{what} {path!r} is a directory")


def alternatives(words: Sequence[str]) -> str:
    """``.a or .b``; ``.a, .b, .c or .d``."""
    return " or ".join(words) if len(words) <= 2 else f"{', '.join(words[:-1])} or {words[-1]}"


def same_file(a: str, b: str) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, ValueError, RuntimeError):
        return False


def load(args: argparse.Namespace) -> Instance:
    """The instance file (or, for ``solve``, the instance ``--map``, ``--tasks``, ``--start``
    ... describe), made a fleet by ``--robots N`` / ``--objective`` when given."""
    from mdpp_opt.pipeline import read_instance

    robots, objective = getattr(args, "robots", None), getattr(args, "objective", None)
    if getattr(args, "tasks", None) is not None or getattr(args, "map", None) is not None:
        return read_instance(flag_instance(args), robots=robots, objective=objective)
    if args.instance is None:
        raise UsageError(
            "mdpp solve: give an INSTANCE file, or --map MAP.yaml --tasks FILE --start X,Y"
        )
    return read_instance(args.instance, robots=robots, objective=objective)


def flag_instance(args: argparse.Namespace) -> Instance:
    """The instance ``--map``, ``--tasks``, ``--start`` ... describe (``INSTANCE`` absent)."""
    from mdpp_opt.readers.flag_instance import instance_from_flags

    if args.instance is not None:
        raise UsageError("mdpp solve: give an INSTANCE file or --map/--tasks/--start, not both")
    for flag in ("map", "tasks", "start"):
        if getattr(args, flag) is None:
            raise UsageError(f"mdpp solve: an instance from flags needs --{flag}")
    return instance_from_flags(
        map_yaml=args.map,
        tasks=args.tasks,
        start=args.start,
        end=args.end,
        robot_radius=args.robot_radius,
        name=args.name,
    )


def flag_instance_arguments(parser: argparse.ArgumentParser) -> None:
    """``--map``, ``--tasks``, ``--start`` ...: an instance made of flags instead of a file."""
    group = parser.add_argument_group("an instance from flags (instead of INSTANCE)")
    group.add_argument("--map", metavar="MAP.yaml", help="map_server YAML of the map")
    group.add_argument(
        "--tasks",
        metavar="FILE",
        help="the tasks: the RViz Nav2 panel's saved waypoints (.yaml) or a CSV of x,y[,id]",
    )
    group.add_argument("--start", type=xy_value, metavar="X,Y", help="where the robot starts")
    group.add_argument("--end", type=xy_value, metavar="X,Y", help="where it ends (default: start)")
    group.add_argument(
        "--robot-radius", type=radius_value, default=None, metavar="R", help="robot radius (m)"
    )
    group.add_argument("--name", metavar="NAME", help="the instance's name (default: the map's)")


def xy_value(text: str) -> tuple[float, float]:
    """``X,Y`` as a point, else a usage error."""
    parts = text.split(",")
    try:
        x, y = (float(part) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    return (x, y)


POINT_FLAGS = ("--start", "--end")


def joined_points(argv: Sequence[str]) -> list[str]:
    """``--start -0.5,-1.2`` as ``--start=-0.5,-1.2``: argparse would take a value that
    starts with ``-`` for an option, and map coordinates are often negative."""
    import re

    joined: list[str] = []
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if (
            token in POINT_FLAGS
            and i + 1 < len(tokens)
            and re.fullmatch(r"-[\d.][^,\s]*,[^,\s]+", tokens[i + 1])
        ):
            joined.append(f"{token}={tokens[i + 1]}")
            i += 2
            continue
        joined.append(token)
        i += 1
    return joined


def fleet_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robots",
        type=robot_count,
        metavar="N",
        help="plan for N robots that all start and end where the file's robot does "
        "(TSPLIB: node 1); a file may instead list its robots",
    )
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        help="for several robots: makespan (the longest route as short as possible, then "
        "the total; the default) or total (the sum of the routes)",
    )


def robot_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= MAX_ROBOTS:
        raise argparse.ArgumentTypeError(f"must be from 1 to {MAX_ROBOTS}, got {text}")
    return value


def radius_value(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1000, got {text}")
    return value


def announce(message: str) -> None:
    """Announce a long step (a progress line on a terminal, see :mod:`mdpp_opt.progress`)."""
    import logging

    from mdpp_opt.progress import stage

    stage(logging.getLogger("mdpp_opt.cli"), message)


def write_outputs(outputs: Sequence[Output]) -> None:
    """Write every output atomically, all of them or none (:mod:`mdpp_opt.writers.outputs`)."""
    from mdpp_opt.writers.outputs import write_all

    write_all(outputs)


def figure_bytes(instance: Instance, plan: Plan | None, path: str) -> bytes:
    """The picture for ``path`` (its extension gives the format) as bytes."""
    from mdpp_opt.plotting import render_figure

    announce(f"drawing {path}...")
    return render_figure(instance, plan, Path(path).suffix.lower()[1:])


def where_planned(instance: Instance) -> str:
    """``7 obstacles``, ``map depot.yaml``, ``map depot.yaml and 2 obstacles`` or
    ``route graph site.geojson``."""
    if instance.graph is not None:
        return f"route graph {instance.graph.name}"
    where = f"{len(instance.obstacles)} obstacles"
    if instance.grid is None:
        return where
    return f"map {instance.grid.name}" + (f" and {where}" if instance.obstacles else "")
