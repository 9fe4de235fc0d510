"""What a worker does for one input: read it, plan it as ``mdpp solve`` does, render its files.

:func:`run_job` is the task every batch sends to Dask. The batch read the instance file and the
map files it names on its own machine (:func:`~mdpp_opt.readers.from_bytes.read_instance_files`)
and sends their bytes with the job (each map once per batch, shared by the jobs that name it),
so workers need no access to the inputs. The job calls the functions ``mdpp solve`` calls, with
the same arguments: :func:`~mdpp_opt.readers.from_bytes.instance_from_bytes` (what
:func:`~mdpp_opt.readers.load_instance` reads, from those bytes),
:func:`~mdpp_opt.solve.solve` (solver, time limit, seed), then
:func:`~mdpp_opt.writers.plan_json.plan_to_json` and
:func:`~mdpp_opt.plotting.render_figure`, so an input gets the plan, the length and the
messages that ``mdpp solve`` gives it for the same seed. With ``--compare`` it runs
:func:`mdpp_opt.compare.compare` on the instance's F, as ``mdpp compare`` does.

The worker writes nothing. It returns the files' contents with the summary row and the batch
(on the client) writes them with :func:`~mdpp_opt.writers.outputs.write_all`: so workers on
other machines need neither the inputs nor OUTDIR, and an interrupted batch or a worker that
dies mid-way can never leave half a plan or a temporary file in OUTDIR.

When it starts, the job says so to the batch (a Dask event, :data:`STARTED_TOPIC`): the wall
limit counts from then, not from when the scheduler lists the task on a worker (it may still
wait there behind another).

A bad input never raises: an :class:`~mdpp_opt.errors.MdppError` becomes the row's one-line
error (the text ``mdpp solve`` prints after ``error:``), any other exception the CLI's
``internal error: ...`` line. Only what kills the worker process itself (a crash, the hard wall
limit) is left to the batch, which makes that row (:mod:`mdpp_opt.batch.scheduling`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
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

STARTED_TOPIC = "mdpp-batch-started"
"""The Dask event topic on which a job announces its start (``{"key": <task key>}``)."""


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
    data
        The instance file's bytes, as the batch read them (``None`` until it has).
    files
        Named files the batch could not read, with the error reading them raised (those it
        read come beside the job, shared: see :func:`run_job`).
    identity
        The ``--resume`` record's identity of those bytes
        (:func:`~mdpp_opt.batch.records.input_identity`).
    """

    item: BatchInput
    options: Options
    instance: Instance | None = None
    keep_plan: bool = False
    data: bytes | None = None
    files: Mapping[str, Exception] = field(default_factory=dict)
    identity: Mapping[str, Any] | None = None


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


def run_job(job: Job, shared: Mapping[str, bytes] | None = None) -> Outcome:
    """Plan one input on this worker; never raises for a bad input (see the module docstring).

    Parameters
    ----------
    job
        The input.
    shared
        The bytes of the files it names that the batch read (its map's YAML and image), by
        path; Dask brings them from wherever the batch placed them.
    """
    warm_up(job.options)
    began = time.perf_counter()
    _announce_start()
    item = job.item
    try:
        instance = job.instance if job.instance is not None else _load(job, shared or {})
        if job.options.mode == COMPARE:
            return _compare(job, instance, began)
        return _solve(job, instance, began)
    except MdppError as exc:
        return failed_outcome(item, exc, time.perf_counter() - began)
    except Exception as exc:  # a bug: the CLI's one line for it, and the batch goes on
        detail = " ".join(str(exc).split())
        what = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
        message = f"internal error: {what}"
        return Outcome(
            failed_row(item.stem, item.shown, message, time.perf_counter() - began),
            error=MdppError(message),
        )


def read_job(
    job: Job, cache: dict[str, Any] | None = None
) -> tuple[Job, dict[str, bytes]] | Outcome:
    """Read a job's input here (the batch's machine): the job with the instance's bytes, and
    the bytes of the files it names, by path; or the outcome of an input that cannot be read.

    ``cache`` holds the files read so far (see
    :func:`~mdpp_opt.readers.from_bytes.read_instance_files`).
    """
    if job.instance is not None:
        return job, {}
    from mdpp_opt.batch.records import input_identity
    from mdpp_opt.readers.from_bytes import read_instance_files

    began = time.perf_counter()
    try:
        files = read_instance_files(job.item.path, cache)
    except MdppError as exc:
        return failed_outcome(job.item, exc, time.perf_counter() - began)
    failed = {path: c for path, c in files.files.items() if isinstance(c, Exception)}
    shared = {path: c for path, c in files.files.items() if not isinstance(c, Exception)}
    ready = replace(job, data=files.data, files=failed, identity=input_identity(files))
    return ready, shared


def failed_outcome(item: BatchInput, exc: MdppError, seconds: float | None = None) -> Outcome:
    """The outcome of a bad input: its row with the message ``mdpp solve`` prints for it."""
    message = _as_shown(str(exc), item)
    row = failed_row(item.stem, item.shown, message, seconds)
    return Outcome(row, error=_portable(exc, message))


WARM_UP = (
    "mdpp_opt.readers.from_bytes",
    "mdpp_opt.geometry.freespace",
    "mdpp_opt.solve",
    "mdpp_opt.writers.plan_json",
)
"""What every job imports: the worker's start-up, not the input's time (numpy, SciPy,
shapely take seconds on a busy machine)."""


def warm_up(options: Options | None = None) -> None:
    """Import the modules a job needs (once per worker process; the preload does it at
    start): neither an input's ``seconds`` nor its wall limit counts them."""
    import importlib

    names = list(WARM_UP)
    if options is not None and options.mode == COMPARE:
        names.append("mdpp_opt.compare")
    if options is not None and options.plot is not None:
        names.append("mdpp_opt.plotting")
    for name in names:
        importlib.import_module(name)


def _announce_start() -> None:
    """Tell the batch this job runs now (nothing outside a Dask worker)."""
    try:
        from distributed import get_worker

        worker = get_worker()
        key = worker.get_current_task()
    except Exception:  # called directly, not as a Dask task
        return
    if key is not None:
        worker.log_event(STARTED_TOPIC, {"key": str(key)})


def _load(job: Job, shared: Mapping[str, bytes]) -> Instance:
    """The instance from the bytes the batch sent (with the job, or placed beside it when
    large); the disk only for a job without them."""
    data = job.data if job.data is not None else shared.get(job.item.path)
    if data is None:
        from mdpp_opt.readers import load_instance

        return load_instance(job.item.path)
    from mdpp_opt.readers.from_bytes import instance_from_bytes

    named = {path: content for path, content in shared.items() if path != job.item.path}
    return instance_from_bytes(job.item.path, data, {**job.files, **named})


def _solve(job: Job, instance: Instance, began: float) -> Outcome:
    from mdpp_opt.solve import solve

    options = job.options
    plan = solve(instance, solver=options.solver, time_limit=options.time_limit, seed=options.seed)
    files = [] if job.instance is not None else render_files(job.item.stem, instance, plan, options)
    row = plan_row(job.item, plan, time.perf_counter() - began)
    if files and job.identity is not None:
        record = make_record(job.identity, options, files, {"row": row.to_dict()})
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
    from mdpp_opt.pipeline import check_dense_size, ordering_problem, terminal_distances

    options = job.options
    check_dense_size(instance, "compare (every solver)")
    # The pipeline's stages, as mdpp compare runs them (the rules included).
    problem = ordering_problem(instance, terminal_distances(instance, sparse=False)).problem
    rows = compare(problem, options.time_limit, seed=options.seed, fleet=instance.fleet)
    # Keyed on the input's stem, as its files are: two inputs may hold instances of one name.
    study = tuple(study_rows(job.item.stem, rows))
    problems = tuple(disagreements(rows))
    row = Row(instance.name, job.item.shown, "compared", seconds=time.perf_counter() - began)
    files: list[tuple[str, bytes | str]] = []
    if job.instance is None and job.identity is not None:
        content: dict[str, Any] = {
            "row": row.to_dict(),
            "rows": [r.to_dict() for r in study],
            "disagreements": list(problems),
        }
        record = make_record(job.identity, options, [], content)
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
