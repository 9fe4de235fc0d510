"""The instance left to plan after the events, and the old order mapped onto it.

The new instance keeps everything about the map and the robots but where each robot stands
and which tasks are left: the end, the map, the obstacles, the boundary, the radius, the
metric and the objective stay; every task keeps its id, and a task without one gets its old
index as a string id, so a re-plan of a re-plan names the same tasks the same way. Tasks left
keep their file order; added tasks follow.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Robot, Task
from mdpp_opt.plan import FleetPlan, Plan
from mdpp_opt.replan.events import Events, RobotEvents, TaskRef


@dataclass(frozen=True)
class Replanned:
    """The events applied: the new instance and what carries over from the old plan.

    Attributes
    ----------
    instance
        The new instance (start at the position, the tasks left, the end unchanged).
    old_index
        Per task of the new instance, its index in the old instance (``None`` for an added
        task).
    orders
        Per route (one for a single robot), the old order's tasks left, as task indices of
        the new instance, in the old order.
    keeps
        Per route, how many of the first tasks of :attr:`orders` stay first, in that order.
    """

    instance: Instance
    old_index: tuple[int | None, ...]
    orders: tuple[tuple[int, ...], ...]
    keeps: tuple[int, ...]


def apply_events(instance: Instance, plan: Plan | FleetPlan, events: Events) -> Replanned:
    """The new instance after ``events``, with the old plan's orders mapped onto it.

    Parameters
    ----------
    instance
        The instance ``plan`` was made for.
    plan
        Its plan (single robot or fleet, as the instance).
    events
        What happened since (:func:`~mdpp_opt.replan.events.events_from_mapping`).

    Raises
    ------
    InstanceError
        Naming the element: a plan of another instance, an unknown task id or index, an
        unknown robot, a task both done and removed or listed twice, an added task whose id
        is taken, ``keep`` beyond the tasks left.
    """
    old_orders = _plan_orders(instance, plan)
    names = _robot_names(instance, events)
    refer = _Resolver(instance)
    done: dict[int, str] = {}
    for robot, robot_events in zip(names, _robot_events(instance, events), strict=True):
        where = "done" if robot is None else f"robot {robot!r} done"
        for ref in robot_events.done:
            index = refer(ref, where)
            if index in done:
                raise InstanceError(
                    f"events: {refer.name(index)} is listed as done twice", refer.name(index)
                )
            done[index] = where
    removed: set[int] = set()
    for ref in events.remove:
        index = refer(ref, "remove")
        if index in done:
            raise InstanceError(
                f"events: {refer.name(index)} is both done and removed", refer.name(index)
            )
        if index in removed:
            raise InstanceError(f"events: {refer.name(index)} is removed twice", refer.name(index))
        removed.add(index)
    gone = done.keys() | removed
    left = [i for i in range(len(instance.tasks)) if i not in gone]
    # replace: whatever else a task carries (a Nav2 waypoint's orientation) stays too.
    tasks = [replace(instance.tasks[i], id=_task_id(instance, i)) for i in left]
    taken = {task.id for task in tasks}
    for j, task in enumerate(events.add):
        label = task.id
        if label is None:
            label = _fresh_id(len(instance.tasks) + j, taken)
        elif label in taken:
            raise InstanceError(
                f"events: add {j} has id {label!r}, which a task left has already", f"add {j}"
            )
        taken.add(label)
        tasks.append(replace(task, id=label))
    new_index = {old: new for new, old in enumerate(left)}
    orders = tuple(tuple(new_index[i] for i in order if i in new_index) for order in old_orders)
    keeps = []
    for robot, robot_events, order in zip(
        names, _robot_events(instance, events), orders, strict=True
    ):
        if robot_events.keep > len(order):
            whose = "the order" if robot is None else f"robot {robot!r}'s order"
            raise InstanceError(
                f"events: keep {robot_events.keep} is more than the {len(order)} tasks left"
                f" in {whose}",
                "keep",
            )
        keeps.append(robot_events.keep)
    new = _moved(instance, names, _robot_events(instance, events), tuple(tasks))
    old_index: tuple[int | None, ...] = (*left, *([None] * len(events.add)))
    return Replanned(new, old_index, orders, tuple(keeps))


def task_label(task: Task, index: int) -> str:
    """How messages name a task: ``task 'shelf-3'`` (by id), else ``task 7``."""
    return f"task {task.id!r}" if task.id is not None else f"task {index}"


def _task_id(instance: Instance, index: int) -> str:
    label = instance.tasks[index].id
    return str(index) if label is None else label


def _fresh_id(first: int, taken: set[str | None]) -> str:
    """The smallest whole number from ``first`` on whose decimal is no task's id."""
    number = first
    while str(number) in taken:
        number += 1
    return str(number)


class _Resolver:
    """Task references (id or index in the instance) to indices, with the messages."""

    def __init__(self, instance: Instance) -> None:
        self.instance = instance
        self.by_id: dict[str, int] = {}
        for i, task in enumerate(instance.tasks):
            if task.id is not None:
                self.by_id.setdefault(task.id, i)
        # A task without an id answers to its index as a string (the id a re-plan gives it).
        for i, task in enumerate(instance.tasks):
            if task.id is None:
                self.by_id.setdefault(str(i), i)

    def __call__(self, ref: TaskRef, where: str) -> int:
        t = len(self.instance.tasks)
        if isinstance(ref, int):
            if not 0 <= ref < t:
                raise InstanceError(
                    f"events: {where} names task {ref}, but the instance has {t} tasks"
                    f" (indices 0 to {t - 1})",
                    where,
                )
            return ref
        index = self.by_id.get(ref)
        if index is None:
            raise InstanceError(f"events: {where} names task id {ref!r}, which no task has", where)
        return index

    def name(self, index: int) -> str:
        return task_label(self.instance.tasks[index], index)


def _plan_orders(instance: Instance, plan: Plan | FleetPlan) -> tuple[tuple[int, ...], ...]:
    """Every route's order, after checking the plan is one of ``instance``."""
    if plan.instance != instance.name:
        raise InstanceError(
            f"plan is for instance {plan.instance!r}, not {instance.name!r}", "plan"
        )
    t = len(instance.tasks)
    if instance.fleet:
        if not isinstance(plan, FleetPlan):
            raise InstanceError("plan has one route, but the instance is a fleet", "plan")
        ids = [route.robot for route in plan.routes]
        if ids != [robot.id for robot in instance.robots]:
            raise InstanceError(
                f"plan's robots {ids} are not the instance's"
                f" {[robot.id for robot in instance.robots]}",
                "plan",
            )
        orders = tuple(tuple(route.order) for route in plan.routes)
    else:
        if isinstance(plan, FleetPlan):
            raise InstanceError("plan is a fleet plan, but the instance has no robots", "plan")
        orders = (tuple(plan.order),)
    seen = sorted(i for order in orders for i in order)
    if seen != list(range(t)):
        raise InstanceError(
            f"plan's order does not visit each of the instance's {t} tasks once", "plan"
        )
    return orders


def _robot_names(instance: Instance, events: Events) -> tuple[str | None, ...]:
    """The routes' robot ids (``None`` for a single robot), after checking the events name
    only robots the instance has."""
    if not instance.fleet:
        if events.fleet:
            raise InstanceError(
                "events give 'robots', but the instance has one robot: give position, done"
                " and keep at the top level",
                "robots",
            )
        return (None,)
    if not events.fleet and events.single != RobotEvents():
        raise InstanceError(
            "the instance is a fleet: give position, done and keep per robot under 'robots'",
            "robots",
        )
    ids = [robot.id for robot in instance.robots]
    for name in events.robots:
        if events.fleet and name not in ids:
            raise InstanceError(
                f"events name robot {name!r}, which the instance does not have"
                f" (robots: {', '.join(ids)})",
                "robots",
            )
    return tuple(ids)


def _robot_events(instance: Instance, events: Events) -> Sequence[RobotEvents]:
    if not instance.fleet:
        return (events.single,)
    empty = RobotEvents()
    if not events.fleet:
        return tuple(empty for _ in instance.robots)
    return tuple(events.robots.get(robot.id, empty) for robot in instance.robots)


def _moved(
    instance: Instance,
    names: Sequence[str | None],
    robot_events: Sequence[RobotEvents],
    tasks: tuple[Task, ...],
) -> Instance:
    """``instance`` with the tasks left and each robot's start at its position (ends stay)."""
    if not instance.fleet:
        position = robot_events[0].position
        start = instance.start if position is None else position
        return replace(instance, start=start, tasks=tasks)
    robots = []
    for robot, happened in zip(instance.robots, robot_events, strict=True):
        start = robot.start if happened.position is None else happened.position
        robots.append(Robot(robot.id, start, robot.end, robot.max_length))
    first = robots[0]
    return replace(instance, start=first.start, end=first.end, robots=tuple(robots), tasks=tasks)
