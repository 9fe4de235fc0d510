"""``solve_many``: many instances at once on Dask, from Python."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from mdpp_opt.batch.cluster import Cluster, open_cluster
from mdpp_opt.batch.inputs import BatchInput, unique_stems
from mdpp_opt.batch.job import Job, Outcome
from mdpp_opt.batch.records import Options
from mdpp_opt.batch.scheduling import run_jobs
from mdpp_opt.errors import MdppError, SolverError

if TYPE_CHECKING:
    from distributed import Client

    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import Plan


def solve_many(
    instances: Iterable[str | os.PathLike[str] | Instance],
    solver: str = "auto",
    time_limit: float | None = None,
    seed: int = 0,
    *,
    client: Client | None = None,
    workers: int | None = None,
    wall_limit: float | None = None,
    errors: Literal["raise", "return"] = "raise",
) -> list[Plan | MdppError]:
    """Plan every instance, in parallel on Dask; the plans in input order.

    Each instance is planned in a worker by :func:`mdpp_opt.solve` with these arguments, so
    its plan is the one ``solve`` returns for it (the same order and length for the same
    seed, with an exact solver or a solution limit; a time-limited search may end elsewhere
    on a busier machine, as it may in one process).

    Parameters
    ----------
    instances
        Instance files (read here, with the map files they name, and sent to the workers as
        bytes: the workers need no access to them) or :class:`~mdpp_opt.instance.Instance`
        objects (sent to the workers).
    solver, time_limit, seed
        As for :func:`mdpp_opt.solve`, the same for every instance.
    client
        A connected :class:`distributed.Client` to run on (it stays open). ``None``: a local
        cluster of ``workers`` processes is started for the call and shut down after.
    workers
        Worker processes of that local cluster (default: the machine's cores).
    wall_limit
        Seconds an instance may run on its worker before it is given up (its worker is
        restarted, on a client's cluster through its nanny); ``None``: no limit.
    errors
        ``"raise"``: raise the error of the first bad instance (in input order) once all ran;
        ``"return"``: return it in that instance's place.

    Returns
    -------
    list
        One :class:`~mdpp_opt.plan.Plan` per instance, in input order (with
        ``errors="return"``, an :class:`~mdpp_opt.errors.MdppError` for each bad one: the
        error ``solve`` raises, or :class:`~mdpp_opt.batch.errors.WorkerDied` /
        :class:`~mdpp_opt.batch.errors.WallLimitExceeded`).

    Raises
    ------
    MdppError
        With ``errors="raise"``, the first bad instance's error; for a bad ``solver``,
        ``time_limit`` or ``seed``, before anything runs;
        :class:`~mdpp_opt.batch.errors.ClusterError` if the cluster cannot be used.
    """
    from mdpp_opt.instance import Instance
    from mdpp_opt.ordering.registry import SOLVER_NAMES
    from mdpp_opt.ordering.stop import check_time_limit
    from mdpp_opt.seed import check_seed

    if errors not in ("raise", "return"):
        raise ValueError(f"errors must be 'raise' or 'return', got {errors!r}")
    if solver not in SOLVER_NAMES:
        raise SolverError(f"unknown solver {solver!r} (choose from {', '.join(SOLVER_NAMES)})")
    options = Options(solver=solver, time_limit=check_time_limit(time_limit), seed=check_seed(seed))
    given = list(instances)
    files = [os.path.abspath(x) for x in given if not isinstance(x, Instance)]
    stems = iter(unique_stems([Path(f) for f in files]))
    jobs = []
    for k, x in enumerate(given):
        if isinstance(x, Instance):
            item = BatchInput(f"<instance {k}>", x.name, x.name)
            jobs.append(Job(item, options, instance=x, keep_plan=True))
        else:
            item = BatchInput(os.path.abspath(x), str(x), next(stems))
            jobs.append(Job(item, options, keep_plan=True))
    outcomes: list[Outcome | None] = [None] * len(jobs)

    def finished(i: int, outcome: Outcome) -> None:
        outcomes[i] = outcome

    with _cluster(client, workers) as cluster:
        run_jobs(cluster, jobs, finished, wall_limit=wall_limit)
    results: list[Plan | MdppError] = []
    for outcome in outcomes:
        assert outcome is not None  # run_jobs ends every job unless stopped
        result = outcome.plan if outcome.plan is not None else outcome.error
        results.append(result if result is not None else MdppError(str(outcome.row.error)))
    if errors == "raise":
        for result in results:
            if isinstance(result, MdppError):
                raise result
    return results


@contextmanager
def _cluster(client: Client | None, workers: int | None) -> Iterator[Cluster]:
    if client is None:
        with open_cluster(workers) as cluster:
            yield cluster
        return
    yield Cluster(client, False, str(client.scheduler.address if client.scheduler else ""))
