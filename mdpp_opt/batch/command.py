"""``mdpp batch``: the command's side of the batch (checks, Ctrl-C, messages, exit code).

:mod:`mdpp_opt.cli` builds the parser and calls :func:`run_batch_command`; this module is the
rest of the command line for batches, so it is where the batch prints (the library modules of
the package never do). Exit codes as for every command: 0 when every input was planned, 2 when
any was bad (each named on stderr, all in the summary), 130 after Ctrl-C (finished plans and
the summary kept), and, with ``--compare``, 1 when solvers contradict each other.

Ctrl-C: the first press stops the batch (no new input is started, the running ones are
abandoned: they are ``interrupted`` in the summary and run again with ``--resume``), writes the
summary and shuts the workers down. While the summary is written further presses are ignored
(it takes milliseconds and must not be left half-done); after that, one more press abandons
the shutdown.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from mdpp_opt.errors import MdppError

if TYPE_CHECKING:
    from mdpp_opt.batch.inputs import BatchInput
    from mdpp_opt.batch.records import Options
    from mdpp_opt.batch.run import BatchReport
    from mdpp_opt.batch.scheduling import StopFlag

EXIT_OK = 0
EXIT_DISAGREE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""The signals that stop a batch as Ctrl-C does (those this system has)."""

SHOWN_ERRORS = 10
"""Bad inputs named on stderr; the rest are counted (the summary has them all)."""

DEFAULT_WALL = 600.0
"""The hard wall limit per input without ``--wall-limit``, in seconds, plus twice the time
limit: far beyond any healthy instance (the largest bundled one takes about 25 s) and still
short enough that a hung worker does not hold a night's batch."""


class BatchUsageError(MdppError):
    """The batch's command line is wrong (exit code 2, before anything runs)."""


def run_batch_command(args: argparse.Namespace) -> int:
    """Run ``mdpp batch`` with the parsed arguments; return the exit code."""
    from mdpp_opt.batch.inputs import expand_inputs
    from mdpp_opt.batch.records import COMPARE, SOLVE, Options

    outdir = _check_arguments(args)
    inputs = expand_inputs(args.inputs)
    options = Options(
        mode=COMPARE if args.compare else SOLVE,
        solver=args.solver or "auto",
        time_limit=args.time_limit,
        seed=args.seed,
        plot=args.plot,
    )
    wall = args.wall_limit or DEFAULT_WALL + 2 * (args.time_limit or 0.0)
    began = time.monotonic()
    report, aborted, signum = _run(args, inputs, outdir, options, wall)
    return _finish(args, report, time.monotonic() - began, aborted, signum)


def _check_arguments(args: argparse.Namespace) -> Path:
    """Refuse a bad command line before any work (nothing written); create OUTDIR."""
    if args.workers is not None and args.workers < 1:
        raise BatchUsageError(f"mdpp batch: --workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise BatchUsageError(
            "mdpp batch: --workers is for the local cluster; an existing cluster (--scheduler) "
            "has its own workers"
        )
    if args.compare and args.solver is not None:
        raise BatchUsageError("mdpp batch: --compare runs every solver; leave out --solver")
    if args.scheduler is not None:
        from mdpp_opt.batch.cluster import check_scheduler_address

        check_scheduler_address(args.scheduler)
    outdir = Path(args.output)
    if outdir.exists() and not outdir.is_dir():
        raise BatchUsageError(f"mdpp batch: output folder {args.output!r} is a file")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BatchUsageError(
            f"mdpp batch: cannot create output folder {args.output!r}: {exc.strerror or exc}"
        ) from None
    return outdir


def _run(
    args: argparse.Namespace,
    inputs: Sequence[BatchInput],
    outdir: Path,
    options: Options,
    wall: float,
) -> tuple[BatchReport, bool, int | None]:
    """The batch under its signal handler: the report, whether the shutdown was cut short,
    and the signal that stopped it."""
    from mdpp_opt.batch.cluster import open_cluster
    from mdpp_opt.batch.progress_bar import ProgressBar
    from mdpp_opt.batch.run import run_batch
    from mdpp_opt.batch.scheduling import StopFlag
    from mdpp_opt.progress import is_terminal

    shown = is_terminal(sys.stderr) and not args.quiet and not args.verbose
    progress = ProgressBar(len(inputs), sys.stderr if shown else None)
    stop = StopFlag()
    kept: list[BatchReport] = []
    with _stop_signals(stop, kept):
        try:
            report = run_batch(
                inputs,
                outdir,
                options,
                lambda: open_cluster(args.workers, args.scheduler, verbose=args.verbose > 0),
                resume=args.resume,
                wall_limit=wall,
                progress=progress,
                stop=stop,
                on_summary=kept.append,
            )
        except KeyboardInterrupt:
            if not kept:  # before the summary: nothing to keep (main() says so)
                raise
            return kept[0], True, stop.signal
        finally:
            progress.close()
    return report, False, stop.signal


@contextmanager
def _stop_signals(stop: StopFlag, kept: list[BatchReport]) -> Iterator[None]:
    """The batch's handler of Ctrl-C, SIGTERM and SIGHUP (see the module docstring)."""
    presses = 0

    def handler(signum: int, frame: object) -> None:
        nonlocal presses
        presses += 1
        if presses == 1:
            stop.signal = signum
            stop.set()
        elif kept:  # the summary is written: the shutdown may be cut short
            raise KeyboardInterrupt

    previous: dict[int, object] = {}
    try:
        for name in STOP_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None:
                previous[number] = signal.signal(number, handler)
    except ValueError:  # not the main thread: leave signals alone
        for number, old in previous.items():
            signal.signal(number, old)  # type: ignore[arg-type]
        yield
        return
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)  # type: ignore[arg-type]


def _naming(file: str, message: str) -> str:
    """The message, led by the input's name unless it begins with it already (as the
    reader's messages about the file itself do: ``a.json: no such file``)."""
    return message if message.startswith((f"{file}:", f"{file} ")) else f"{file}: {message}"


def _finish(
    args: argparse.Namespace,
    report: BatchReport,
    seconds: float,
    aborted: bool,
    signum: int | None = None,
) -> int:
    """Print the outcome; the exit code."""
    for note in report.notes:
        print(f"warning: {note}", file=sys.stderr)
    planned = sum(1 for row in report.rows if row.planned)
    total = len(report.rows)
    bad = report.bad
    for row in bad[:SHOWN_ERRORS]:
        print(f"error: {_naming(row.file, str(row.error))}", file=sys.stderr)
    if len(bad) > SHOWN_ERRORS:
        print(
            f"error: ... and {len(bad) - SHOWN_ERRORS} more bad inputs (see the summary)",
            file=sys.stderr,
        )
    for instance, what in report.disagreements:
        print(f"error: {instance}: {what}", file=sys.stderr)
    verb = "compared" if args.compare else "planned"
    where = ""
    if report.workers is not None:
        where = f" on {report.workers} worker{'s' if report.workers != 1 else ''}"
    if args.scheduler is not None and report.workers is not None:
        where += f" at {args.scheduler}"
    notes = [f"{len(bad)} bad"] if bad else []
    if report.skipped:
        notes.append(f"{report.skipped} already done")
    line = f"{verb} {planned} of {total} inputs in {seconds:.1f} s{where}"
    line += f" ({', '.join(notes)})" if notes else ""
    if report.interrupted:
        unfinished = sum(1 for row in report.rows if row.status == "interrupted")
        print(
            f"interrupted: kept {planned} finished, {unfinished} not planned "
            f"(--resume runs them); wrote {', '.join(report.written)}",
            file=sys.stderr,
        )
        if aborted:
            print("interrupted: the workers' shutdown was cut short", file=sys.stderr)
        if signum is not None and signum != signal.SIGINT:
            return 128 + signum
        return EXIT_INTERRUPTED
    if not args.quiet:
        print(line)
        print(f"wrote {', '.join(report.written)}")
    if bad:
        return EXIT_BAD_INPUT
    if report.disagreements:
        return EXIT_DISAGREE
    return EXIT_OK
