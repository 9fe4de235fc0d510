"""What the pipeline takes and refuses by size, decided before any work: the dense F up to
:data:`DENSE_MAX_TASKS` tasks, the sparse F above it (one robot, ``auto`` or ``routing``), and
a sparse plan only if the machine's memory holds it. (Moved verbatim from ``mdpp_opt/solve.py``,
which re-exports every name.)"""

from __future__ import annotations

from mdpp_opt.errors import SolverError
from mdpp_opt.instance import Instance

DENSE_MAX_TASKS = 5_000
"""Up to this many tasks F is a dense matrix (``8 k^2`` bytes: 0.2 GB here) and every solver
applies; above it one robot's F is sparse (:mod:`mdpp_opt.geometry.sparse_distances`, lengths
computed on demand) and only ``routing`` and ``auto`` order it
(:mod:`mdpp_opt.ordering.sparse.sparse_routing`). A fleet's solvers need the matrix, so fleets stop
here."""

MAX_TASKS = DENSE_MAX_TASKS
"""The most tasks any solver takes with a dense F (kept under its old name)."""

SPARSE_SOLVERS = ("auto", "routing")
"""The solvers that order a sparse F."""

MEMORY_SHARE = 0.8
"""Most of the machine's memory a sparse plan may be estimated to need before it is refused."""


def uses_sparse_distances(instance: Instance) -> bool:
    """Whether ``instance`` is planned over a sparse F: one robot, more than
    :data:`DENSE_MAX_TASKS` tasks."""
    return not instance.fleet and len(instance.tasks) > DENSE_MAX_TASKS


def check_size(instance: Instance, solver: str) -> None:
    """Refuse, before any work, what does not fit: a fleet or an exact solver above
    :data:`DENSE_MAX_TASKS` tasks (the dense F's memory in the message), or a sparse plan the
    machine's memory cannot hold.

    Raises
    ------
    SolverError
        Naming the size and the memory it would need.
    """
    t = len(instance.tasks)
    if t <= DENSE_MAX_TASKS:
        return
    if instance.fleet:
        raise SolverError(
            f"{t:,} tasks is more than the {DENSE_MAX_TASKS:,} a fleet plan takes: the fleet"
            f" solvers need the dense distance matrix, {_dense_gib(instance):.1f} GiB here"
        )
    if solver not in SPARSE_SOLVERS:
        check_dense_size(instance, f"solver {solver!r}", "; use auto or routing")
    need = sparse_memory(len(instance.terminals))
    have = _physical_memory()
    if have is not None and need > MEMORY_SHARE * have:
        raise SolverError(
            f"{t:,} tasks would need about {need / 2**30:.1f} GiB of memory, more than"
            f" {MEMORY_SHARE:.0%} of this machine's {have / 2**30:.1f} GiB"
        )


def check_dense_size(instance: Instance, what: str, advice: str = "") -> None:
    """Refuse ``what`` (a solver, a command) that needs the dense F above
    :data:`DENSE_MAX_TASKS` tasks, with the matrix's memory in the message.

    Raises
    ------
    SolverError
        ``what needs the dense distance matrix, 0.7 GiB for 10,000 tasks (...)``.
    """
    t = len(instance.tasks)
    if t > DENSE_MAX_TASKS:
        raise SolverError(
            f"{what} needs the dense distance matrix, {_dense_gib(instance):.1f} GiB for"
            f" {t:,} tasks (it takes at most {DENSE_MAX_TASKS:,}){advice}"
        )


def _dense_gib(instance: Instance) -> float:
    return 8 * len(instance.terminals) ** 2 / 2**30


def sparse_memory(k: int) -> float:
    """Bytes a sparse plan of ``k`` terminals is estimated to need at its peak: about 3 kB per
    terminal (distances, candidates, the polish's cache, the plan and its files), measured at
    100,000 tasks on 8 obstacles (``benchmarks/results/huge.txt``), on top of 0.4 GB."""
    return 0.4 * 2**30 + 3_000.0 * k


def _physical_memory() -> int | None:
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not on a POSIX system that reports it
        return None
