"""``mdpp batch``: its parser here, everything else in :mod:`mdpp_opt.batch.command`."""

from __future__ import annotations

import argparse

from mdpp_opt.cli.common import (
    positive_seconds,
    seed_argument,
    time_limit_argument,
    verbosity_arguments,
)
from mdpp_opt.ordering.registry import SOLVER_NAMES


def add_command(commands: argparse._SubParsersAction) -> None:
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
    time_limit_argument(batch)
    batch.add_argument(
        "--wall-limit",
        type=positive_seconds,
        metavar="S",
        help="hard limit per instance, everything included (default 600 s + 2 x time limit)",
    )
    seed_argument(batch, "seed for randomised searches, the same for every instance")
    batch.add_argument("--plot", choices=("png", "svg"), help="also draw each plan")
    batch.add_argument(
        "--resume", action="store_true", help="skip inputs already planned in OUTDIR"
    )
    batch.add_argument(
        "--compare",
        action="store_true",
        help="every applicable solver on every instance: compare.csv, compare.md, profile",
    )
    verbosity_arguments(batch)
    batch.set_defaults(run=run_batch)


def run_batch(args: argparse.Namespace) -> int:
    from mdpp_opt.batch.command import run_batch_command

    return run_batch_command(args)
