"""The ``mdpp`` entry point: the parser built from the command modules, and the one place
that turns exceptions into a message and an exit code."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mdpp_opt.cli import batch, compare, generate, matrix, plot, replan, serve, solve, validate
from mdpp_opt.cli import map as grid_map
from mdpp_opt.cli.common import EXIT_INTERRUPTED, EXIT_OK, EXIT_SOFTWARE, Parser, joined_points
from mdpp_opt.errors import MdppError, SearchInterrupted

COMMANDS = (solve, matrix, validate, compare, plot, generate, grid_map, batch, replan, serve)
"""The command modules in the order ``mdpp --help`` lists them; each has ``add_command``
(its sub-parser) and ``run`` (what it does)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mdpp`` command; returns the exit code."""
    verbosity = 0
    try:
        parser = build_parser()
        args = parser.parse_args(joined_points(sys.argv[1:] if argv is None else argv))
        verbosity = getattr(args, "verbose", 0)
        from mdpp_opt.progress import reporting

        # Progress lines (stderr on a terminal) or the --verbose log, for this command only.
        with reporting(verbosity, getattr(args, "quiet", False)):
            return int(args.run(args) or EXIT_OK)
    except SearchInterrupted as exc:
        print(f"interrupted: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MdppError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted: nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # every other exception is a bug: say so in one line
        return _internal_error(exc, verbosity)


def _internal_error(exc: Exception, verbosity: int) -> int:
    """Report an unexpected exception: one line, with ``-v`` after its traceback; exit code 70.

    Its own exit code keeps a crash apart from bad input (2) and from ``compare``'s
    "solvers contradict" (1), which is what an uncaught exception used to exit with.
    """
    detail = " ".join(str(exc).split())  # one line, whatever the message holds
    what = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
    if verbosity > 0:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
        print(f"error: internal error: {what}", file=sys.stderr)
    else:
        print(f"error: internal error: {what} (run with -v for details)", file=sys.stderr)
    return EXIT_SOFTWARE


def build_parser() -> argparse.ArgumentParser:
    """The ``mdpp`` argument parser; builds from static tuples and imports nothing heavy."""
    parser = Parser(
        prog="mdpp",
        description=(
            "Shortest collision-free robot route from a start through every task to an end."
        ),
        epilog="example: mdpp solve instances/paper.json -o plan.json",
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add_command(commands)
    return parser
