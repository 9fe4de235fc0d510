"""Command line: ``mdpp solve|compare|matrix|plot|validate|generate|map``.

The only module that prints, reads arguments or chooses an exit code. Library errors
(:class:`~mdpp_opt.errors.MdppError`) become one ``error: ...`` line on stderr and exit code 2;
Ctrl-C during a search writes the best plan found so far and exits with 130; any other
exception is a bug: one ``error: internal error: ...`` line (the traceback with ``-v``) and
exit code 70.

Every command is a new process, so start-up time matters: loading this module imports only
the standard library, :mod:`mdpp_opt.errors` and :mod:`mdpp_opt.seed`, the parser is built from
static tuples, and each command imports what it needs when it runs (``validate`` never loads
OR-Tools, numba or matplotlib; ``--help`` not even numpy).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from mdpp_opt.errors import MdppError, SearchInterrupted

# The instance model is plain dataclasses: cheap for the parser to import.
from mdpp_opt.instance import MAX_ROBOTS, OBJECTIVES
from mdpp_opt.ordering.registry import SOLVER_NAMES
from mdpp_opt.seed import SEED_LIMIT

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import StopRequest
    from mdpp_opt.plan import FleetPlan, Plan
    from mdpp_opt.writers.outputs import Output

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SOFTWARE = 70
"""An internal error, i.e. a bug (``EX_SOFTWARE`` in BSD's ``sysexits.h``)."""
EXIT_INTERRUPTED = 130

GENERATE_KINDS = ("convex", "nonconvex", "warehouse")
"""The ``generate --kind`` choices: :data:`mdpp_opt.generate.KINDS`, spelled out because
importing the generator imports numpy and shapely (tests/test_startup.py checks they agree)."""

PLAN_FORMATS = (".json", ".geojson", ".yaml", ".yml")
"""``solve -o``: plan JSON, plan GeoJSON, Nav2 waypoints (:mod:`mdpp_opt.writers.nav2`)."""
MATRIX_FORMATS = (".csv", ".npy")
FIGURE_FORMATS = (".png", ".svg")
MAP_FORMATS = (".geojson", ".json")


class UsageError(MdppError):
    """The command line itself is wrong (unknown option, bad value)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose complaints are one ``error:`` line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mdpp`` command; returns the exit code."""
    verbosity = 0
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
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
        epilog=(
            "examples:\n  mdpp solve instances/warehouse.json -o plan.json --plot plan.png\n"
            "  mdpp solve instances/warehouse.json -o plan.json -o route.yaml -o plan.geojson"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _instance_argument(solve)
    solve.add_argument(
        "-o",
        "--output",
        action="append",
        metavar="FILE",
        help=(
            "write the plan; give it again for more files (all written or none): .json plan "
            "JSON, .geojson plan GeoJSON, .yaml/.yml Nav2 waypoints (RViz Nav2 panel)"
        ),
    )
    solve.add_argument(
        "--solver",
        default="auto",
        choices=sorted(SOLVER_NAMES),
        help="ordering solver (default auto)",
    )
    _time_limit_argument(solve)
    _seed_argument(solve, "seed for randomised searches")
    _fleet_arguments(solve)
    solve.add_argument("--plot", metavar="FIG", help="also draw the plan (.png or .svg)")
    solve.add_argument(
        "--json", action="store_true", help="print the plan JSON instead of a summary"
    )
    solve.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    _verbose_argument(solve)
    solve.set_defaults(run=run_solve)

    matrix = commands.add_parser(
        "matrix",
        help="write the terminal distance matrix F (or the paper's E/F over all nodes)",
        description=MATRIX_DESCRIPTION,
        epilog=(
            "examples:\n  mdpp matrix instances/paper.json -o F.csv\n"
            "  mdpp matrix instances/paper.json --all-nodes --which E -o E.csv"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _instance_argument(matrix)
    matrix.add_argument("-o", "--output", required=True, metavar="FILE", help=".csv or .npy")
    matrix.add_argument(
        "--all-nodes",
        action="store_true",
        help="the paper's n x n matrix over every node (obstacle vertices, start, tasks, end)",
    )
    matrix.add_argument(
        "--which",
        choices=("E", "F"),
        default=None,
        help="with --all-nodes: E (direct visibility, inf where blocked) or F (default)",
    )
    _fleet_arguments(matrix)
    _verbosity_arguments(matrix)
    matrix.set_defaults(run=run_matrix)

    validate = commands.add_parser(
        "validate",
        help="check an instance",
        description="Check an instance without solving it (same messages as solve).",
        epilog="example: mdpp validate instances/paper.json",
    )
    _instance_argument(validate)
    _fleet_arguments(validate)
    _verbosity_arguments(validate)
    validate.set_defaults(run=run_validate)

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
    _instance_argument(compare)
    _time_limit_argument(compare)
    _seed_argument(compare, "seed for randomised searches")
    _fleet_arguments(compare)
    _verbosity_arguments(compare)
    compare.set_defaults(run=run_compare)
    _add_plot_command(commands)
    _add_generate_command(commands)
    _add_batch_command(commands)
    return parser


def _verbose_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="log what happens on stderr (-vv: more detail)",
    )


def _verbosity_arguments(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` (no progress, no message on success) and ``--verbose``."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no progress lines, nothing printed on success"
    )
    _verbose_argument(parser)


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


def _seed_argument(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--seed", type=_seed, default=0, metavar="N", help=f"{what} (default 0)")


def _seed(text: str) -> int:
    """A seed every solver accepts (see :mod:`mdpp_opt.seed`), else a usage error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None  # as type=int
    if not 0 <= value < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be between 0 and {SEED_LIMIT - 1}, got {text}")
    return value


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
        raise UsageError(f"{what} {path!r} must end in {_alternatives(formats)}")
    if not file.parent.is_dir() and str(file.parent) != "":
        raise UsageError(f"{what} {path!r}: directory {str(file.parent)!r} does not exist")
    if file.is_dir():
        raise UsageError(f"{what} {path!r} is a directory")


def _alternatives(words: Sequence[str]) -> str:
    """``.a or .b``; ``.a, .b, .c or .d``."""
    return " or ".join(words) if len(words) <= 2 else f"{', '.join(words[:-1])} or {words[-1]}"


def _same_file(a: str, b: str) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, ValueError, RuntimeError):
        return False


def _load(args: argparse.Namespace) -> Instance:
    """The instance file, made a fleet by ``--robots N`` / ``--objective`` when given."""
    from mdpp_opt.readers import load_instance

    instance = load_instance(args.instance)
    robots, objective = getattr(args, "robots", None), getattr(args, "objective", None)
    if robots is None and objective is None:
        return instance
    return instance.as_fleet(robots, objective)


def _fleet_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robots",
        type=_robot_count,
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


def run_solve(args: argparse.Namespace) -> int:
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import Stop, StopRequest
    from mdpp_opt.solve import solve

    _check_solve_outputs(args)
    instance = _load(args)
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
    _write_outputs(_plan_outputs(args, instance, plan))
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
        _check_output(path, PLAN_FORMATS, "plan file")
    _check_output(args.plot, FIGURE_FORMATS, "figure file")
    for path in plans:
        if _same_file(path, args.instance):
            raise UsageError(f"plan file {path!r} is the instance file itself")
    named = [*plans, *([args.plot] if args.plot else [])]
    for i, path in enumerate(named):
        for earlier in named[:i]:
            if _same_file(path, earlier):
                raise UsageError(f"output {path!r} is the same file as {earlier!r}")


def _refuse_map_files(plans: Sequence[str], instance: Instance) -> None:
    """A ``.yaml`` output must not overwrite the map YAML (or image) the instance reads.

    Only known once the instance is loaded, still before the search. The map's name is taken
    both as given and against the instance's folder (instance files name maps relative to
    themselves), so whichever the reader kept, the map is protected.
    """
    grid = instance.grid
    if grid is None:
        return
    folder = Path(instance.source).parent if instance.source else Path()
    inputs = [grid.source, str(folder / grid.source), grid.image]
    for path in plans:
        if any(_same_file(path, used) for used in inputs):
            raise UsageError(f"plan file {path!r} is the map file {grid.name!r} itself")


def _plan_outputs(args: argparse.Namespace, instance: Instance, plan: Plan) -> list[Output]:
    """The plan files and the figure that ``solve`` was asked for, rendered in memory."""
    outputs: list[Output] = []
    # By extension and folder: "-o a.json -o b.json" renders once (a GeoJSON plan of a map
    # instance names the map relative to its own folder).
    rendered: dict[tuple[str, Path], str] = {}
    for path in args.output or []:
        suffix, folder = Path(path).suffix.lower(), Path(path).parent
        if suffix in (".yaml", ".yml") and instance.fleet:
            outputs.extend(_fleet_waypoint_files(path, plan, instance))
            continue
        if (suffix, folder) not in rendered:
            rendered[suffix, folder] = _render_plan(plan, instance, suffix, folder)
        outputs.append((path, rendered[suffix, folder]))
    if args.plot:
        outputs.append((args.plot, _render_figure(instance, plan, args.plot)))
    return outputs


def _fleet_waypoint_files(path: str, plan: FleetPlan, instance: Instance) -> list[Output]:
    """``-o route.yaml`` for a fleet: one Nav2 file per robot, ``route.<robot id>.yaml``."""
    from mdpp_opt.writers.nav2 import fleet_plan_to_nav2, robot_file_names

    files = fleet_plan_to_nav2(plan, instance)
    names = robot_file_names(path, [robot for robot, _ in files])
    return [(name, text) for name, (_, text) in zip(names, files, strict=True)]


def _render_plan(plan: Plan, instance: Instance, suffix: str, folder: Path) -> str:
    """The plan file's text for an extension in :data:`PLAN_FORMATS`, to go in ``folder``."""
    if suffix == ".geojson":
        from mdpp_opt.writers.plan_geojson import plan_to_geojson

        return plan_to_geojson(plan, instance, base=folder)
    if suffix in (".yaml", ".yml"):
        from mdpp_opt.writers.nav2 import plan_to_nav2

        return plan_to_nav2(plan, instance)
    from mdpp_opt.writers.plan_json import plan_to_json

    return plan_to_json(plan)


def _render_figure(instance: Instance, plan: Plan | None, path: str) -> bytes:
    """The picture for ``path`` (its extension gives the format) as bytes."""
    from mdpp_opt.plotting import render_figure

    _stage(f"drawing {path}...")
    return render_figure(instance, plan, Path(path).suffix.lower()[1:])


def _write_outputs(outputs: Sequence[Output]) -> None:
    """Write every output atomically, all of them or none (:mod:`mdpp_opt.writers.outputs`)."""
    from mdpp_opt.writers.outputs import write_all

    write_all(outputs)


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
    where = _where_planned(instance)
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
        f"{'s' if robots != 1 else ''}, {_where_planned(instance)}{rules_note(instance)})",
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


def _where_planned(instance: Instance) -> str:
    """``7 obstacles``, ``map depot.yaml`` or ``map depot.yaml and 2 obstacles``."""
    where = f"{len(instance.obstacles)} obstacles"
    if instance.grid is None:
        return where
    return f"map {instance.grid.name}" + (f" and {where}" if instance.obstacles else "")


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


def run_matrix(args: argparse.Namespace) -> int:
    import io

    import numpy as np

    from mdpp_opt.geometry.distances import distance_matrix

    _check_output(args.output, MATRIX_FORMATS, "matrix file")
    if args.which is not None and not args.all_nodes:
        raise UsageError("mdpp matrix: --which needs --all-nodes (without it the matrix is F)")
    instance = _load(args)
    if args.all_nodes:
        from mdpp_opt.geometry.all_nodes import all_node_matrix

        which = args.which or "F"
        _stage(f"computing the paper's {which} over every node...")
        labels, values = all_node_matrix(instance, which)
    else:
        from mdpp_opt.solve import check_dense_size

        check_dense_size(instance, "mdpp matrix")
        _stage("building visibility graph and distances...")
        matrix = distance_matrix(instance)
        labels, values = matrix.labels, matrix.distances
    if args.output.lower().endswith(".npy"):
        buffer = io.BytesIO()
        np.save(buffer, np.asarray(values))
        _write_outputs([(args.output, buffer.getvalue())])
    else:
        _write_outputs([(args.output, matrix_to_csv(labels, values))])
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
    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.solve import check_size, uses_sparse_distances

    instance = _load(args)
    check_size(instance, "auto")
    _stage("building visibility graph and distances...")
    if uses_sparse_distances(instance):
        from mdpp_opt.geometry.sparse_distances import sparse_distances

        matrix = sparse_distances(instance)  # every task reachable, without a dense F
    else:
        matrix = distance_matrix(instance)
    robots = ""
    if instance.fleet:
        from mdpp_opt.ordering.metric import metric_cost
        from mdpp_opt.rules import ordering_problem

        # The limits too: a task (or a precedence pair) no robot reaches within its
        # max_length is refused here.
        ordering_problem(instance, metric_cost(matrix.distances, instance.metric))
        robots = f"{len(instance.robots)} robot{'s' if len(instance.robots) != 1 else ''}, "
    if not args.quiet:
        print(
            f"ok: {instance.name}: {len(instance.tasks)} tasks, {robots}"
            f"{_where_planned(instance)}, every task reachable ({matrix.edges} visibility edges)"
        )
    return EXIT_OK


EXIT_DISAGREE = 1


def run_compare(args: argparse.Namespace) -> int:
    from mdpp_opt.compare import compare, disagreements
    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.ordering.metric import metric_cost
    from mdpp_opt.rules import ordering_problem
    from mdpp_opt.solve import check_dense_size

    instance = _load(args)
    check_dense_size(instance, "mdpp compare (every solver)")
    _stage("building visibility graph and distances...")
    matrix = distance_matrix(instance)
    cost = metric_cost(matrix.distances, instance.metric)
    _stage("running every ordering solver...")
    problem = ordering_problem(instance, cost)  # with the rules (end "any", precedence)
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


def _stage(message: str) -> None:
    """Announce a long step (a progress line on a terminal, see :mod:`mdpp_opt.progress`)."""
    import logging

    from mdpp_opt.progress import stage

    stage(logging.getLogger("mdpp_opt.cli"), message)


MATRIX_DESCRIPTION = """\
Write the terminal distance matrix F: shortest collision-free distances between the start,
the tasks in file order and the end (rows and columns in that order; labels start, task 0,
..., end). CSV files have a header row and a label column; unreachable entries are inf.

With --all-nodes, write instead the paper's own n x n matrix over every node, numbered
(0-based, the order of the rows and columns):
  1. every obstacle vertex in file order: obstacle 0's vertices, then obstacle 1's, ...
     (labels "obstacle i vertex j"; a repeated closing vertex is not counted),
  2. start, 3. the tasks in file order (task 0, ...), 4. end (repeated for a closed tour).
--which E gives the visibility matrix E (Euclidean length where the segment stays in free
space, inf where an obstacle blocks it; paper eqs. 1-5), --which F (default) the shortest
distances by Dijkstra over E. Only for point robots (robot_radius 0) and up to 2000 nodes."""


def _add_plot_command(commands: argparse._SubParsersAction) -> None:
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
    _instance_argument(plot)
    plot.add_argument(
        "--plan", metavar="PLAN", help="a plan of this instance (.json or .geojson, mdpp solve -o)"
    )
    plot.add_argument("-o", "--output", required=True, metavar="FIG", help=".png or .svg")
    _fleet_arguments(plot)
    _verbosity_arguments(plot)
    plot.set_defaults(run=run_plot)


def run_plot(args: argparse.Namespace) -> int:

    _check_output(args.output, FIGURE_FORMATS, "figure file")
    instance = _load(args)
    plan = None
    if args.plan is not None:
        from mdpp_opt.readers.plan_json import load_plan

        plan = load_plan(args.plan, instance)
    _write_outputs([(args.output, _render_figure(instance, plan, args.output))])
    return EXIT_OK


INSTANCE_FORMATS = (".json", ".geojson")


def _add_generate_command(commands: argparse._SubParsersAction) -> None:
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
    _seed_argument(generate, "random seed")
    generate.add_argument(
        "--robot-radius", type=_radius, default=0.0, metavar="R", help="robot radius (default 0)"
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
    _verbosity_arguments(generate)
    generate.set_defaults(run=run_generate)

    grid_map = commands.add_parser(
        "map",
        help="extract the obstacles of a ROS map_server map",
        description=(
            "Turn an occupancy grid (map_server YAML and its PGM or PNG image) into obstacle "
            "polygons along the cell edges, simplified conservatively (the obstacles still "
            "contain every blocked cell), and print the extraction's statistics. Occupied and "
            "unknown cells and everything outside the image are blocked; with a robot radius "
            "the obstacles are those of the robot's configuration space."
        ),
        epilog="example: mdpp map instances/maps/turtlebot3_world/map.yaml -o map.geojson",
    )
    grid_map.add_argument("map", metavar="MAP.yaml", help="map_server YAML file")
    grid_map.add_argument(
        "-o", "--output", metavar="FILE", help="write the obstacles (.geojson or .json)"
    )
    grid_map.add_argument(
        "--robot-radius", type=_radius, default=0.0, metavar="R", help="robot radius (default 0)"
    )
    grid_map.add_argument("--unknown-free", action="store_true", help="count unknown cells as free")
    _verbosity_arguments(grid_map)
    grid_map.set_defaults(run=run_map)


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 0 <= value <= 100_000:
        raise argparse.ArgumentTypeError(f"must be between 0 and 100000, got {text}")
    return value


def _robot_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= MAX_ROBOTS:
        raise argparse.ArgumentTypeError(f"must be from 1 to {MAX_ROBOTS}, got {text}")
    return value


def _radius(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1000, got {text}")
    return value


def run_generate(args: argparse.Namespace) -> int:
    _check_output(args.output, INSTANCE_FORMATS, "instance file")
    if args.map is not None:
        instance = _generate_on_map(args)
    elif args.obstacles is None:
        raise UsageError("mdpp generate: give --obstacles N, or --map MAP.yaml")
    else:
        from mdpp_opt.generate import generate_instance

        _stage(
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
    _write_outputs([(args.output, text)])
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
    _stage(f"sampling {args.tasks} tasks on map {grid.name}...")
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


def run_map(args: argparse.Namespace) -> int:
    from mdpp_opt.geometry.grid import grid_free_space
    from mdpp_opt.readers.rosmap import read_map

    _check_output(args.output, MAP_FORMATS, "obstacle file")
    grid = read_map(Path(args.map), shown=args.map)
    if args.output and (_same_file(args.output, args.map) or _same_file(args.output, grid.image)):
        raise UsageError(f"obstacle file {args.output!r} is the map itself")
    _stage(f"extracting obstacles of map {grid.name} ({grid.cells:,} cells)...")
    free = grid_free_space(grid, args.robot_radius, args.unknown_free)
    if args.output:
        from mdpp_opt.writers.map_obstacles import map_to_geojson, map_to_json

        writer = map_to_geojson if args.output.lower().endswith(".geojson") else map_to_json
        _write_outputs([(args.output, writer(grid, free, args.robot_radius))])
    if not args.quiet:
        print(format_map_summary(grid, free, args.robot_radius))
    return EXIT_OK


def format_map_summary(grid: object, free: object, robot_radius: float) -> str:
    """What ``mdpp map`` prints: cells, outline and corners before and after simplification."""
    from mdpp_opt.geometry.grid import GridFreeSpace
    from mdpp_opt.occupancy import OccupancyGrid

    assert isinstance(grid, OccupancyGrid) and isinstance(free, GridFreeSpace)
    st = free.stats
    rows, cols = grid.shape
    parts = getattr(free.region, "geoms", [free.region])
    fewer = st.vertices_before / max(st.vertices_after, 1)
    return "\n".join(
        [
            f"map       {grid.name}  {cols} x {rows} cells of {grid.resolution:g} m "
            f"({st.free:,} free, {st.occupied:,} occupied, {st.unknown:,} unknown)",
            f"robot     radius {robot_radius:g} m: {st.blocked_for_robot:,} cells blocked for "
            f"it, {st.components:,} free components",
            f"outline   {len(parts):,} free polygons, {st.rings:,} rings",
            f"vertices  {st.vertices_before:,} along the cell edges ({st.reflex_before:,} "
            f"corners) -> {st.vertices_after:,} simplified ({st.reflex_after:,} corners), "
            f"{fewer:.1f}x fewer",
            f"time      {st.seconds:.3g} s",
        ]
    )


def _add_batch_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp batch``: its parser here, everything else in :mod:`mdpp_opt.batch.command`."""
    batch = commands.add_parser(
        "batch",
        help="plan many instances in parallel (local worker processes or a Dask cluster)",
        description=(
            "Plan every instance as 'mdpp solve' would, in parallel on Dask: a local cluster of "
            "worker processes, or an existing cluster. Writes OUTDIR/<stem>.plan.json per "
            "instance and OUTDIR/summary.csv (one row per input, in input order; a bad input is "
            "a row with its error, the rest still run). Exit code 0 when every input was "
            "planned, 2 when any was bad, 130 after Ctrl-C (finished plans and the summary "
            "kept). Folders contribute the .json, .geojson and .tsp files directly in them."
        ),
        epilog=(
            "examples:\n  mdpp batch instances -o out\n"
            "  mdpp batch sites/*.json -o out --solver held-karp --workers 4 --resume\n"
            "  mdpp batch instances -o study --compare --time-limit 10\n"
            "  mdpp batch instances -o out --scheduler tcp://10.0.0.5:8786"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    batch.add_argument("inputs", nargs="+", metavar="INPUT", help="instance files or folders")
    batch.add_argument(
        "-o", "--output", required=True, metavar="OUTDIR", help="output folder (created)"
    )
    batch.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: the cores)"
    )
    batch.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask cluster, e.g. tcp://host:8786"
    )
    batch.add_argument(
        "--solver", choices=sorted(SOLVER_NAMES), help="ordering solver (default auto)"
    )
    _time_limit_argument(batch)
    batch.add_argument(
        "--wall-limit",
        type=_positive_seconds,
        metavar="S",
        help="hard limit per instance, everything included (default 600 s + 2 x time limit)",
    )
    _seed_argument(batch, "seed for randomised searches, the same for every instance")
    batch.add_argument("--plot", choices=("png", "svg"), help="also draw each plan")
    batch.add_argument(
        "--resume", action="store_true", help="skip inputs already planned in OUTDIR"
    )
    batch.add_argument(
        "--compare",
        action="store_true",
        help="every applicable solver on every instance: compare.csv, compare.md, profile",
    )
    _verbosity_arguments(batch)
    batch.set_defaults(run=run_batch)


def run_batch(args: argparse.Namespace) -> int:
    from mdpp_opt.batch.command import run_batch_command

    return run_batch_command(args)


if __name__ == "__main__":
    sys.exit(main())
