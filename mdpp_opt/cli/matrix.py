"""``mdpp matrix``: the terminal distance matrix F (or the paper's E and F over every node)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from mdpp_opt.cli.common import (
    EXIT_OK,
    UsageError,
    announce,
    check_output,
    fleet_arguments,
    instance_argument,
    load,
    verbosity_arguments,
    write_outputs,
)

MATRIX_FORMATS = (".csv", ".npy")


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


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp matrix``'s sub-parser."""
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
    instance_argument(matrix)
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
    fleet_arguments(matrix)
    verbosity_arguments(matrix)
    matrix.set_defaults(run=run_matrix)


def run_matrix(args: argparse.Namespace) -> int:
    import io

    import numpy as np

    from mdpp_opt.geometry.distances import distance_matrix

    check_output(args.output, MATRIX_FORMATS, "matrix file")
    if args.which is not None and not args.all_nodes:
        raise UsageError("mdpp matrix: --which needs --all-nodes (without it the matrix is F)")
    instance = load(args)
    if args.all_nodes:
        from mdpp_opt.geometry.all_nodes import all_node_matrix

        which = args.which or "F"
        announce(f"computing the paper's {which} over every node...")
        labels, values = all_node_matrix(instance, which)
    else:
        from mdpp_opt.solve import check_dense_size

        check_dense_size(instance, "mdpp matrix")
        announce("building visibility graph and distances...")
        matrix = distance_matrix(instance)
        labels, values = matrix.labels, matrix.distances
    if args.output.lower().endswith(".npy"):
        buffer = io.BytesIO()
        np.save(buffer, np.asarray(values))
        write_outputs([(args.output, buffer.getvalue())])
    else:
        write_outputs([(args.output, matrix_to_csv(labels, values))])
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
