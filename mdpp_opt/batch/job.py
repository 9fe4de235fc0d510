"""What a worker does for one input: read it, plan it as ``mdpp solve`` does, render its files.

:func:`run_job` is the task every batch sends to Dask. It calls the functions ``mdpp solve``
calls, with the same arguments: :func:`~mdpp_opt.readers.load_instance`,
:func:`~mdpp_opt.solve.solve` (solver, time limit, seed), then
:func:`~mdpp_opt.writers.plan_json.plan_to_json` and
:func:`~mdpp_opt.plotting.render_figure`, so an input gets the plan, the length and the
messages that ``mdpp solve`` gives it for the same seed. With ``--compare`` it runs
:func:`mdpp_opt.compare.compare` on the instance's F, as ``mdpp compare`` does.

The worker writes nothing. It returns the files' contents with the summary row and the batch
(on the client) writes them with :func:`~mdpp_opt.writers.outputs.write_all`: so workers on
other machines need to read the inputs but not to reach OUTDIR, and an interrupted batch or a
worker that dies mid-way can never leave half a plan or a temporary file in OUTDIR.

A bad input never raises: an :class:`~mdpp_opt.errors.MdppError` becomes the row's one-line
error (the text ``mdpp solve`` prints after ``error:``), any other exception the CLI's
``internal error: ...`` line. Only what kills the worker process itself (a crash, the hard wall
limit) is left to the batch, which makes that row (:mod:`mdpp_opt.batch.scheduling`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mdpp_opt.batch.inputs import BatchInput
from mdpp_opt.batch.records import COMPARE, Options, make_record, record_name
from mdpp_opt.batch.summary import Row, failed_row
from mdpp_opt.errors import MdppError

if TYPE_CHECKING:
    from mdpp_opt.batch.study import StudyRow
    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import Plan

PLAN_SUFFIX = ".plan.json"


@dataclass(frozen=True)
class Job:
    """One input and how to plan it (sent to a worker, so it is small and pickles).

    Attributes
    ----------
    item
        The input (the worker reads ``item.path``).
    options
        The batch's options.
    instance
        An instance given as an object (:func:`~mdpp_opt.batch.api.solve_many`) instead of
        a file: then ``item.path`` is only its label and no file is rendered.
    keep_plan
        Return the :class:`~mdpp_opt.plan.Plan` itself (the Python API), not only its files.
    """

    item: BatchInput
    options: Options
    instance: Instance | None = None
    keep_plan: bool = False


@dataclass(frozen=True)
class Outcome:
    """What a worker returns for one input.

    Attributes
    ----------
    row
        The summary row (``--compare``: the instance's row, whose status says whether it ran).
    files
        ``(name in OUTDIR, payload)`` in the order to write them; the ``--resume`` record last.
        Empty for a bad input.
    plan
        The plan, when the job asked to keep it.
    error
        The error of a bad input (the Python API raises or returns it).
    study
        ``--compare``: one row per solver.
    disagreements
        ``--compare``: what the solvers contradict each other in (empty when all is well).
    """

    row: Row
    files: tuple[tuple[str, bytes | str], ...] = ()
    plan: Plan | None = None
    error: MdppError | None = None
    study: tuple[StudyRow, ...] = ()
    disagreements: tuple[str, ...] = ()


def run_job(job: Job) -> Outcome:
    """Plan one input on this worker; never raises for a bad input (see the module docstring)."""
    began = time.perf_counter()
    item = job.item
    try:
        instance = job.instance if job.instance is not None else _load(item)
        if job.options.mode == COMPARE:
            return _compare(job, instance, began)
        return _solve(job, instance, began)
    except MdppError as exc:
        message = _as_shown(str(exc), item)
        return Outcome(
            failed_row(item.stem, item.shown, message, time.perf_counter() - began),
            error=_portable(exc, message),
        )
    except Exception as exc:  # a bug: the CLI's one line for it, and the batch goes on
        detail = " ".join(str(exc).split())
        what = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
        message = f"internal error: {what}"
        return Outcome(
            failed_row(item.stem, item.shown, message, time.perf_counter() - began),
            error=MdppError(message),
        )


def _load(item: BatchInput) -> Instance:
    from mdpp_opt.readers import load_instance

    return load_instance(item.path)


def _solve(job: Job, instance: Instance, began: float) -> Outcome:
    from mdpp_opt.solve import solve

    options = job.options
    plan = solve(instance, solver=options.solver, time_limit=options.time_limit, seed=options.seed)
    files = [] if job.instance is not None else render_files(job.item.stem, instance, plan, options)
    row = plan_row(job.item, plan, time.perf_counter() - began)
    if files:
        record = make_record(job.item.path, instance, options, files, {"row": row.to_dict()})
        files.append((record_name(job.item.stem, options.mode), record))
    return Outcome(row, tuple(files), plan if job.keep_plan else None)


def render_files(
    stem: str, instance: Instance, plan: Plan, options: Options
) -> list[tuple[str, bytes | str]]:
    """The input's files in OUTDIR: the figure (``--plot``) first, then the plan JSON.

    The plan goes after the figure so that a plan file never exists without the figure asked
    for, were the writing cut short between the two renames.
    """
    from mdpp_opt.writers.plan_json import plan_to_json

    files: list[tuple[str, bytes | str]] = []
    if options.plot is not None:
        from mdpp_opt.plotting import render_figure

        files.append((f"{stem}.{options.plot}", render_figure(instance, plan, options.plot)))
    files.append((f"{stem}{PLAN_SUFFIX}", plan_to_json(plan)))
    return files


def plan_row(item: BatchInput, plan: Plan, seconds: float) -> Row:
    """The summary row of a planned input.

    ``makespan`` (and the gap) are read with ``getattr``: single-robot plans have no
    makespan (empty field), and a fleet plan's fills it once fleets are planned by
    :func:`mdpp_opt.solve`, whatever class that plan turns out to be.
    """
    makespan = getattr(plan, "makespan", None)
    gap = getattr(plan, "gap", None)
    return Row(
        instance=plan.instance,
        file=item.shown,
        status=plan.status,
        solver=plan.solver,
        length=float(plan.length),
        makespan=None if makespan is None else float(makespan),
        lower_bound=None if plan.lower_bound is None else float(plan.lower_bound),
        gap=None if gap is None else float(gap),
        seconds=seconds,
    )


def _compare(job: Job, instance: Instance, began: float) -> Outcome:
    """Every applicable solver on the instance's F: ``mdpp compare``'s steps."""
    from mdpp_opt.batch.study import study_rows
    from mdpp_opt.compare import compare, disagreements
    from mdpp_opt.geometry.distances import distance_matrix
    from mdpp_opt.ordering.metric import metric_cost
    from mdpp_opt.rules import ordering_problem
    from mdpp_opt.solve import check_dense_size

    options = job.options
    check_dense_size(instance, "compare (every solver)")
    matrix = distance_matrix(instance)
    cost = metric_cost(matrix.distances, instance.metric)
    problem = ordering_problem(instance, cost)  # with the rules (end "any", precedence)
    rows = compare(problem, options.time_limit, seed=options.seed, fleet=instance.fleet)
    study = tuple(study_rows(instance.name, rows))
    problems = tuple(disagreements(rows))
    row = Row(instance.name, job.item.shown, "compared", seconds=time.perf_counter() - began)
    files: list[tuple[str, bytes | str]] = []
    if job.instance is None:
        content: dict[str, Any] = {
            "row": row.to_dict(),
            "rows": [r.to_dict() for r in study],
            "disagreements": list(problems),
        }
        record = make_record(job.item.path, instance, options, [], content)
        files.append((record_name(job.item.stem, options.mode), record))
    return Outcome(row, tuple(files), study=study, disagreements=problems)


def _as_shown(message: str, item: BatchInput) -> str:
    """The message with the input named as the user gave it, as ``mdpp solve`` names it (the
    worker read it by its absolute path)."""
    return message.replace(item.path, item.shown) if item.path != item.shown else message


def _portable(exc: MdppError, message: str) -> MdppError:
    """The error to send back: its own class when that rebuilds from the message alone (the
    library's errors do), so ``solve_many`` raises what ``solve`` would."""
    try:
        copy = type(exc)(message)
    except Exception:
        return MdppError(message)
    return copy
