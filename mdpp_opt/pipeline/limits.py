"""What the pipeline takes and refuses by size, decided before any work: the dense F up to
:data:`DENSE_MAX_TASKS` tasks, the sparse F above it (one robot, ``auto`` or ``routing``), and
a plan only if the machine's memory holds it (estimated from the terminals and the corners
of free space). (Moved from ``mdpp_opt/solve.py``, which re-exports every name.)"""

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
"""Most of the machine's memory a plan may be estimated to need before it is refused."""

# The peak memory of a plan (``benchmarks/memory.py``, ``benchmarks/results/memory.txt``:
# estimate against the measured peak resident memory at 2,000 to 20,000 tasks on a generated
# map and on freiburg-intel; a million tasks on an empty floor), for k terminals and n
# corners of free space (reflex corners and pinch points).
BASE_BYTES = 0.35 * 2**30
"""Python, numpy, scipy, shapely, numba, OR-Tools and the instance: a small dense plan's
peak."""
SPARSE_BASE_BYTES = 0.28 * 2**30
"""The same for a sparse plan (no OR-Tools model; 20,000 tasks among 37 corners peak at
0.36 GiB)."""
DENSE_PAIR_BYTES = 95.0
"""Per pair of terminals of a dense plan: F, its rounded copy, the integer matrix of the
routing model and OR-Tools' own, the polish's matrix, the graph's terminal pairs."""
DENSE_TERMINAL_CORNER_BYTES = 45.0
"""Per terminal and corner of a dense plan: Dijkstra's distances and predecessors from every
terminal over the graph, and the terminal-to-corner pairs of the visibility graph."""
SPARSE_TERMINAL_BYTES = 3_800.0
"""Per terminal of a sparse plan, corners aside: candidates, the bound's graph, the polish's
route and moves, the plan's path and legs and their files (a million tasks on an empty floor:
about 3.8 kB)."""
SPARSE_TERMINAL_CORNER_BYTES = 10.0
"""Per terminal and corner of a sparse plan: the terminal-to-corner table (8 bytes, held once:
the candidate search and the polish read it in place) and the visibility pairs."""
CORNER_PAIR_BYTES = 20.0
"""Per pair of corners: their distances and paths (12 bytes) and the corner visibility graph
while it is built."""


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
    # Before free space is built: the terminals' share alone (corners only add to it).
    _check_memory(t, sparse_memory(len(instance.terminals)), "")


def check_memory(instance: Instance, corners: int) -> None:
    """Refuse a plan whose estimated peak memory (:func:`memory_estimate`, from the terminals
    and the ``corners`` of its free space) is more than :data:`MEMORY_SHARE` of the machine's.

    Raises
    ------
    SolverError
        ``20,000 tasks among 2,648 corners would need about 1.2 GiB of memory, more than ...``.
    """
    need = memory_estimate(len(instance.terminals), corners, uses_sparse_distances(instance))
    _check_memory(len(instance.tasks), need, f" among {corners:,} corners")


def _check_memory(tasks: int, need: float, where: str) -> None:
    have = _physical_memory()
    if have is not None and need > MEMORY_SHARE * have:
        raise SolverError(
            f"{tasks:,} tasks{where} would need about {need / 2**30:.1f} GiB of memory, more"
            f" than {MEMORY_SHARE:.0%} of this machine's {have / 2**30:.1f} GiB"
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


def memory_estimate(k: int, corners: int, sparse: bool) -> float:
    """Bytes a plan of ``k`` terminals among ``corners`` corners is estimated to need at its
    peak (the whole process), within 1.5x of the measured peak on the benchmark maps.

    Dense (up to :data:`DENSE_MAX_TASKS` tasks): :data:`DENSE_PAIR_BYTES` per pair of
    terminals, :data:`DENSE_TERMINAL_CORNER_BYTES` per terminal and corner,
    :data:`CORNER_PAIR_BYTES` per pair of corners and :data:`BASE_BYTES`; sparse:
    :func:`sparse_memory`.
    """
    if sparse:
        return sparse_memory(k, corners)
    return (
        BASE_BYTES
        + DENSE_PAIR_BYTES * k * k
        + DENSE_TERMINAL_CORNER_BYTES * k * corners
        + CORNER_PAIR_BYTES * corners * corners
    )


def sparse_memory(k: int, corners: int = 0) -> float:
    """Bytes a sparse plan of ``k`` terminals among ``corners`` corners is estimated to need
    at its peak: :data:`SPARSE_TERMINAL_BYTES` per terminal, the terminal-to-corner table
    when it is kept (:data:`SPARSE_TERMINAL_CORNER_BYTES` per terminal and corner, up to its
    budget), the polish's cache, :data:`CORNER_PAIR_BYTES` per pair of corners, and
    :data:`SPARSE_BASE_BYTES`. Without ``corners`` it is the least any such plan needs."""
    from mdpp_opt.geometry.geodesic_kernel import cache_slots
    from mdpp_opt.geometry.sparse_distances import REACH_BUDGET

    table = SPARSE_TERMINAL_CORNER_BYTES * k * corners
    if 8 * k * corners > REACH_BUDGET:  # not kept: every pair through both terminals' corners
        table = 2.0 * 8 * k * 20  # the visible corners of each, about 20
    return (
        SPARSE_BASE_BYTES
        + SPARSE_TERMINAL_BYTES * k
        + table
        + 16.0 * cache_slots(k)
        + CORNER_PAIR_BYTES * corners * corners
    )


def _physical_memory() -> int | None:
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not on a POSIX system that reports it
        return None
