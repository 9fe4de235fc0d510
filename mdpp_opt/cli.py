"""Command line: ``mdpp solve|compare|matrix|plot|validate|generate``.

The only module that prints, reads arguments or chooses an exit code. Library errors
(:class:`~mdpp_opt.errors.MdppError`) become one ``error: ...`` line on stderr and exit code 2;
Ctrl-C during a search writes the best plan found so far and exits with 130.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from mdpp_opt.errors import MdppError, SearchInterrupted
from mdpp_opt.instance import Instance

if TYPE_CHECKING:
    from mdpp_opt.ordering.base import Incumbent

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

PLAN_FORMATS = (".json", ".geojson")
MATRIX_FORMATS = (".csv", ".npy")
FIGURE_FORMATS = (".png", ".svg")


class UsageError(MdppError):
    """The command line itself is wrong (unknown option, bad value)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose complaints are one ``error:`` line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mdpp`` command; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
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


def build_parser() -> argparse.ArgumentParser:
    from mdpp_opt.ordering import SOLVERS

    parser = _Parser(
        prog="mdpp",
        description=(
            "Shortest collision-free robot route from a start through every task to an end."
        ),
        epilog="example: mdpp solve instances/paper.json -o plan.json",
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve = commands.add_parser(
        "solve",
        help="plan a route",
        description="Plan the shortest route through every task; print a summary.",
        epilog="example: mdpp solve instances/warehouse.json -o plan.json --plot plan.png",
    )
    _instance_argument(solve)
    solve.add_argument("-o", "--output", metavar="PLAN", help="write the plan (.json or .geojson)")
    solve.add_argument(
        "--solver", default="auto", choices=sorted(SOLVERS), help="ordering solver (default auto)"
    )
    _time_limit_argument(solve)
    solve.add_argument("--seed", type=int, default=0, help="seed for randomised searches")
    solve.add_argument("--plot", metavar="FIG", help="also draw the plan (.png or .svg)")
    solve.add_argument(
        "--json", action="store_true", help="print the plan JSON instead of a summary"
    )
    solve.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    solve.set_defaults(run=run_solve)

    matrix = commands.add_parser(
        "matrix",
        help="write the terminal distance matrix F",
        description="Write F: rows and columns start, tasks in file order, end.",
        epilog="example: mdpp matrix instances/paper.json -o F.csv",
    )
    _instance_argument(matrix)
    matrix.add_argument("-o", "--output", required=True, metavar="FILE", help=".csv or .npy")
    matrix.set_defaults(run=run_matrix)

    validate = commands.add_parser(
        "validate",
        help="check an instance",
        description="Check an instance without solving it (same messages as solve).",
        epilog="example: mdpp validate instances/paper.json",
    )
    _instance_argument(validate)
    validate.set_defaults(run=run_validate)
    return parser


def _instance_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "instance", metavar="INSTANCE", help="instance file (.json, .geojson, .tsp)"
    )


def _time_limit_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--time-limit",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="seconds for the ordering search (default: the solver's own)",
    )


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def _check_output(path: str | None, formats: tuple[str, ...], what: str) -> None:
    """Refuse a bad output path before any work is done."""
    if path is None:
        return
    file = Path(path)
    if file.suffix.lower() not in formats:
        raise UsageError(f"{what} {path!r} must end in {' or '.join(formats)}")
    if not file.parent.is_dir() and str(file.parent) != "":
        raise UsageError(f"{what} {path!r}: directory {str(file.parent)!r} does not exist")
    if file.is_dir():
        raise UsageError(f"{what} {path!r} is a directory")


def run_solve(args: argparse.Namespace) -> int:
    from mdpp_opt.ordering.base import Incumbent
    from mdpp_opt.readers import load_instance
    from mdpp_opt.solve import solve

    _check_output(args.output, PLAN_FORMATS, "plan file")
    _check_output(args.plot, FIGURE_FORMATS, "figure file")
    instance = load_instance(args.instance)
    incumbent = Incumbent()
    with _stop_on_interrupt(incumbent):
        plan = solve(
            instance,
            solver=args.solver,
            time_limit=args.time_limit,
            seed=args.seed,
            incumbent=incumbent,
        )
    _write_plan_outputs(args, instance, plan)
    if args.json:
        from mdpp_opt.writers.plan_json import plan_to_json

        sys.stdout.write(plan_to_json(plan))
    elif not args.quiet:
        print(format_summary(instance, plan))
    if incumbent.stop_requested:
        print("interrupted: wrote the best plan found so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _write_plan_outputs(args: argparse.Namespace, instance: Instance, plan: object) -> None:
    from mdpp_opt.writers.atomic import write_atomic

    if args.output:
        if args.output.lower().endswith(".geojson"):
            from mdpp_opt.writers.plan_geojson import plan_to_geojson

            write_atomic(args.output, plan_to_geojson(plan, instance))
        else:
            from mdpp_opt.writers.plan_json import plan_to_json

            write_atomic(args.output, plan_to_json(plan))
    if getattr(args, "plot", None):
        from mdpp_opt.plotting import save_figure

        save_figure(instance, plan, args.plot)


@contextmanager
def _stop_on_interrupt(incumbent: Incumbent) -> Iterator[None]:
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
        incumbent.request_stop()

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
    from mdpp_opt.plan import Plan

    assert isinstance(plan, Plan)
    lines = [
        f"instance  {plan.instance}  ({len(instance.tasks)} tasks, "
        f"{len(instance.obstacles)} obstacles{', closed tour' if instance.closed else ''})",
        f"solver    {plan.solver}  status {plan.status}",
    ]
    length = f"length    {plan.length:.6g}"
    if plan.lower_bound is not None and plan.gap is not None:
        length += f"  (lower bound {plan.lower_bound:.6g}, gap {100 * plan.gap:.2f}%)"
    lines.append(length)
    lines.append(f"order     {_format_order(instance, plan.order)}")
    t = plan.timings
    lines.append(
        "timings   "
        + ", ".join(
            f"{key} {t[key]:.3g} s"
            for key in ("graph", "distances", "ordering", "total")
            if key in t
        )
    )
    return "\n".join(lines)


def _format_order(instance: Instance, order: Sequence[int], shown: int = 24) -> str:
    def name(i: int) -> str:
        label = instance.tasks[i].id
        return label if label is not None else str(i)

    names = [name(i) for i in order]
    if len(names) > shown:
        names = [*names[: shown - 4], f"... ({len(order) - shown + 1} more) ...", *names[-3:]]
    return " -> ".join(["start", *names, "end"])


def run_matrix(args: argparse.Namespace) -> int:
    import io

    import numpy as np

    from mdpp_opt.distances import distance_matrix
    from mdpp_opt.readers import load_instance
    from mdpp_opt.writers.atomic import write_atomic

    _check_output(args.output, MATRIX_FORMATS, "matrix file")
    instance = load_instance(args.instance)
    matrix = distance_matrix(instance)
    if args.output.lower().endswith(".npy"):
        buffer = io.BytesIO()
        np.save(buffer, np.asarray(matrix.distances))
        write_atomic(args.output, buffer.getvalue())
    else:
        write_atomic(args.output, matrix_to_csv(matrix.labels, matrix.distances))
    return EXIT_OK


def matrix_to_csv(labels: Sequence[str], values: object) -> str:
    """CSV with a header row and a label column; unreachable entries are ``inf``."""
    import csv
    import io

    import numpy as np

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["", *labels])
    for label, row in zip(labels, np.asarray(values), strict=True):
        writer.writerow([label, *(repr(float(v)) for v in row)])
    return out.getvalue()


def run_validate(args: argparse.Namespace) -> int:
    from mdpp_opt.distances import distance_matrix
    from mdpp_opt.readers import load_instance

    instance = load_instance(args.instance)
    matrix = distance_matrix(instance)
    print(
        f"ok: {instance.name}: {len(instance.tasks)} tasks, {len(instance.obstacles)} obstacles, "
        f"every task reachable ({matrix.edges} visibility edges)"
    )
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
