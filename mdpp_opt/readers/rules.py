"""The ordering rules of an instance file: ``"end": "any"`` and ``"precedence"``.

Both the JSON and the GeoJSON reader take them from here (``models/ordering_rules.md``): a
precedence pair names its tasks by 0-based index (a JSON integer) or by ``id`` (a string);
every mistake is one :class:`~mdpp_opt.errors.InstanceError` naming the pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Task
from mdpp_opt.ordering.rules import find_cycle

END_ANY = "any"
"""The value of ``end`` that lets a route finish at its last task."""

MAX_PAIRS = 1_000_000
"""More precedence pairs are refused when the file is read (every solver checks every pair)."""


def is_end_any(value: Any) -> bool:
    """Whether ``value`` (an ``end`` field) is ``"any"``; another string is a mistake, which
    the point parser reports."""
    return isinstance(value, str) and value == END_ANY


def task_name(index: int, tasks: Sequence[Task]) -> str:
    """``task 3`` or ``task 3 ("shelf-3")``: how rule messages name a task."""
    label = tasks[index].id
    return f"task {index}" if label is None else f'task {index} ("{label}")'


def parse_precedence(value: Any, tasks: Sequence[Task]) -> tuple[tuple[int, int], ...]:
    """The ``precedence`` field as ``(a, b)`` pairs of task indices, checked.

    Parameters
    ----------
    value
        ``[[a, b], ...]``: each ``a`` and ``b`` a task index (integer) or a task ``id``
        (string); ``None`` means no pairs.
    tasks
        The instance's tasks, in file order.

    Returns
    -------
    tuple of (int, int)
        The pairs in file order, repeats dropped.

    Raises
    ------
    InstanceError
        For a pair that is not two tasks, names an unknown (or ambiguous) task, or names one
        task twice, and for a cycle (the message lists it).
    """
    if value is None:
        return ()
    if not isinstance(value, list):
        raise InstanceError("precedence must be a list of [before, after] pairs", "precedence")
    if len(value) > MAX_PAIRS:
        raise InstanceError(
            f"{len(value):,} precedence pairs is more than the {MAX_PAIRS:,} mdpp-opt takes",
            "precedence",
        )
    ids: dict[str, int] = {}
    repeated: set[str] = set()
    for i, task in enumerate(tasks):
        if task.id is not None:
            if task.id in ids:
                repeated.add(task.id)
            ids[task.id] = i
    pairs: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for n, item in enumerate(value):
        where = f"precedence pair {n}"
        if not isinstance(item, list) or len(item) != 2:
            raise InstanceError(f"{where} must be a list of two tasks [before, after]", where)
        a, b = (_task_index(ref, tasks, ids, repeated, where) for ref in item)
        if a == b:
            raise InstanceError(
                f"{where} names {task_name(a, tasks)} twice: a task cannot come before itself",
                where,
            )
        if (a, b) not in seen:
            seen.add((a, b))
            pairs.append((a, b))
    cycle = find_cycle(len(tasks), pairs)
    if cycle is not None:
        loop = " -> ".join(task_name(i, tasks) for i in (*cycle, cycle[0]))
        raise InstanceError(f"precedence has a cycle: {loop}", "precedence")
    return tuple(pairs)


def _task_index(
    ref: Any, tasks: Sequence[Task], ids: dict[str, int], repeated: set[str], where: str
) -> int:
    if isinstance(ref, bool) or not isinstance(ref, int | str):
        raise InstanceError(f"{where}: a task is an index or an id, got {ref!r:.40}", where)
    if isinstance(ref, int):
        if not 0 <= ref < len(tasks):
            raise InstanceError(
                f"{where} names task {ref}, but there are {len(tasks)} tasks (0 to"
                f" {len(tasks) - 1})",
                where,
            )
        return ref
    if ref in repeated:
        raise InstanceError(f"{where} names task id {ref!r:.40}, which several tasks have", where)
    if ref not in ids:
        raise InstanceError(f"{where} names unknown task id {ref!r:.40}", where)
    return ids[ref]
