"""A batch into an output folder: skip what ``--resume`` finds done, run the rest, write each
input's files as it ends, and the summary (or the ``--compare`` study) once at the end.

The files of an input are written by the client the moment its outcome arrives, all of them or
none (:func:`~mdpp_opt.writers.outputs.write_all`: temporary files, then renames; the
``--resume`` record last), so a finished plan is on disk even if the batch is stopped right
after. ``summary.csv`` is written once, atomically, when the batch ends, however it ends (all
done, Ctrl-C or another stop signal, a cluster that went away); a stopped batch lists its
unfinished inputs as ``interrupted``.

An input that fails leaves nothing of an earlier run in OUTDIR: its old record goes first
(so it can never pass for done), then the plan and figure of that run, so no plan lies beside
an error row.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from pathlib import Path

from mdpp_opt.batch.cluster import Cluster
from mdpp_opt.batch.inputs import BatchInput
from mdpp_opt.batch.job import Job, Outcome
from mdpp_opt.batch.progress_bar import ProgressBar
from mdpp_opt.batch.records import COMPARE, Options, done_content, record_name, recorded_outputs
from mdpp_opt.batch.scheduling import StopFlag, run_jobs
from mdpp_opt.batch.study import (
    CSV_FILE,
    MARKDOWN_FILE,
    PROFILE_STEM,
    StudyRow,
    error_row,
    study_csv,
    study_markdown,
)
from mdpp_opt.batch.summary import INTERRUPTED, Row, failed_row, write_summary
from mdpp_opt.errors import MdppError


@dataclass
class BatchReport:
    """How a batch ended.

    Attributes
    ----------
    rows
        One summary row per input, in input order.
    written
        The files the batch wrote at the end (summary, or the study's files).
    skipped
        Inputs ``--resume`` found done.
    interrupted
        Whether the stop flag ended the batch early.
    study
        ``--compare``: every instance's rows per solver, in input order.
    disagreements
        ``--compare``: ``(instance, what)`` for solvers contradicting each other.
    workers
        The worker threads of the cluster it ran on (``None``: nothing needed to run).
    notes
        What the batch has to say about the cluster (workers it did not use, and why).
    """

    rows: list[Row]
    written: list[str] = field(default_factory=list)
    skipped: int = 0
    interrupted: bool = False
    study: list[StudyRow] = field(default_factory=list)
    disagreements: list[tuple[str, str]] = field(default_factory=list)
    workers: int | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def bad(self) -> list[Row]:
        """Rows of inputs that could not be planned (not counting interrupted ones)."""
        return [row for row in self.rows if not row.planned and row.status != INTERRUPTED]


def run_batch(
    inputs: Sequence[BatchInput],
    outdir: str | os.PathLike[str],
    options: Options,
    connect: Callable[[], AbstractContextManager[Cluster]],
    *,
    resume: bool = False,
    wall_limit: float | None = None,
    progress: ProgressBar | None = None,
    stop: StopFlag | None = None,
    on_summary: Callable[[BatchReport], None] | None = None,
) -> BatchReport:
    """Plan every input into ``outdir`` (which exists) on ``cluster``.

    Parameters
    ----------
    inputs
        From :func:`~mdpp_opt.batch.inputs.expand_inputs`.
    outdir
        The output folder.
    options
        How to plan (``options.mode`` ``"compare"``: the study instead of plans).
    connect
        Opens the cluster to run on (e.g. ``lambda: open_cluster(2)``); called only when
        some input needs to run (a resumed batch with nothing left starts no workers).
    resume
        Skip the inputs whose record in ``outdir`` says they are done for the same input
        (:mod:`mdpp_opt.batch.records`).
    wall_limit
        Hard limit per input, in seconds (:func:`~mdpp_opt.batch.scheduling.run_jobs`).
    progress
        Kept up to date (and drawn, if it has a stream).
    stop
        Set by Ctrl-C: the batch stops, keeps what is finished and writes the summary.
    on_summary
        Called with the report once the summary is on disk, before the workers shut down (the
        Ctrl-C handler may then cut the shutdown short and still report).
    """
    progress = progress or ProgressBar(len(inputs), None)
    rows: list[Row | None] = [None] * len(inputs)
    studies: list[list[StudyRow]] = [[] for _ in inputs]
    problems: list[list[str]] = [[] for _ in inputs]
    to_run: list[int] = []
    skipped = 0
    for i, item in enumerate(inputs):
        if item.problem is not None:
            rows[i] = failed_row(item.stem, item.shown, item.problem)
            studies[i] = [error_row(item.stem, item.problem)]
            progress.finish(False)
            continue
        recorded = _recorded(outdir, item, options) if resume else None
        if recorded is None:
            to_run.append(i)
            continue
        rows[i], studies[i], problems[i] = recorded
        skipped += 1
        progress.skip()
    jobs = [Job(inputs[i], options) for i in to_run]

    def finished(k: int, outcome: Outcome) -> None:
        i = to_run[k]
        rows[i], studies[i], problems[i] = _written(outdir, inputs[i], outcome, options.mode)
        progress.finish(rows[i].planned)

    def conclude(
        unfinished: Sequence[int], workers: int | None = None, notes: Sequence[str] = ()
    ) -> BatchReport:
        """Mark what did not run, write the summary (or the study): the batch's last word."""
        for k in unfinished:
            item = inputs[to_run[k]]
            rows[to_run[k]] = Row(item.stem, item.shown, INTERRUPTED)
            studies[to_run[k]] = [StudyRow(item.stem, "", None, INTERRUPTED, None, None)]
        progress.close()
        complete = [row for row in rows if row is not None]
        report = BatchReport(
            complete,
            skipped=skipped,
            interrupted=bool(unfinished),
            workers=workers,
            notes=list(notes),
        )
        if options.mode == COMPARE:
            report.study = [row for rows_of in studies for row in rows_of]
            report.disagreements = [
                (inputs[i].stem, what) for i in range(len(inputs)) for what in problems[i]
            ]
            report.written = _write_study(outdir, report.study, options.plot or "png")
        else:
            report.written = [write_summary(outdir, complete)]
        if on_summary is not None:
            on_summary(report)
        return report

    if not jobs or (stop is not None and stop.is_set):
        return conclude(range(len(jobs)))
    # The summary is written before the workers shut down: a batch killed while its cluster
    # closes still leaves it.
    with connect() as cluster:
        unfinished = run_jobs(
            cluster, jobs, finished, wall_limit=wall_limit, on_tick=progress.tick, stop=stop
        )
        return conclude(unfinished, cluster.capacity(), cluster.notes)


def _recorded(
    outdir: str | os.PathLike[str], item: BatchInput, options: Options
) -> tuple[Row, list[StudyRow], list[str]] | None:
    """The rows a finished input's record holds, or ``None`` (run it again)."""
    content = done_content(outdir, item.stem, item.path, options)
    if content is None:
        return None
    try:
        row = replace(Row.from_dict(content["row"]), file=item.shown)
        study = [StudyRow.from_dict(r) for r in content.get("rows", [])]
        problems = [str(p) for p in content.get("disagreements", [])]
    except (KeyError, TypeError, ValueError):
        return None
    return row, study, problems


def _written(
    outdir: str | os.PathLike[str], item: BatchInput, outcome: Outcome, mode: str
) -> tuple[Row, list[StudyRow], list[str]]:
    """Write an outcome's files; its rows (an error row if the files cannot be written)."""
    from mdpp_opt.writers.outputs import write_all

    if not outcome.row.planned:
        _remove_earlier(outdir, item.stem, mode)
    try:
        write_all([(Path(outdir) / name, data) for name, data in outcome.files])
    except MdppError as exc:
        message = str(exc)
        _remove_earlier(outdir, item.stem, mode)
        return (
            failed_row(outcome.row.instance, item.shown, message),
            [error_row(item.stem, message)],
            [],
        )
    if outcome.error is not None:
        return outcome.row, [error_row(item.stem, str(outcome.row.error))], []
    return outcome.row, list(outcome.study), list(outcome.disagreements)


def _remove_earlier(outdir: str | os.PathLike[str], stem: str, mode: str) -> None:
    """Remove an earlier run's files of the input ``stem``: its record first, then what the
    record lists and the names its plan and figures take."""
    from mdpp_opt.batch.job import PLAN_SUFFIX

    folder = Path(outdir)
    record = record_name(stem, mode)
    names = recorded_outputs(outdir, stem, mode)
    if mode != COMPARE:
        names += [f"{stem}{PLAN_SUFFIX}", f"{stem}.png", f"{stem}.svg"]
    for name in [record, *dict.fromkeys(names)]:
        with contextlib.suppress(OSError):
            (folder / name).unlink()


def _write_study(
    outdir: str | os.PathLike[str], study: Sequence[StudyRow], figure_format: str
) -> list[str]:
    """``compare.csv``, ``compare.md`` and the profile figure, all or none."""
    from mdpp_opt.batch.profile_plot import render_profile
    from mdpp_opt.writers.outputs import write_all

    folder = Path(outdir)
    outputs = [
        (str(folder / CSV_FILE), study_csv(study)),
        (str(folder / MARKDOWN_FILE), study_markdown(study)),
        (str(folder / f"{PROFILE_STEM}.{figure_format}"), render_profile(study, figure_format)),
    ]
    write_all(outputs)
    return [path for path, _ in outputs]
