"""Re-planning events: the new instance, the ids, the old order mapped, and bad events."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Robot, Task
from mdpp_opt.plan import FleetPlan, Plan, RoutePlan
from mdpp_opt.replan.events import events_from_mapping
from mdpp_opt.replan.new_instance import apply_events

ROOT = Path(__file__).resolve().parents[1]


def square(tasks: int = 6, ids: dict[int, str] | None = None) -> Instance:
    ids = ids or {}
    return Instance(
        name="square",
        start=(0.5, 0.5),
        end=(9.5, 9.5),
        tasks=tuple(Task((1.0 + i, 2.0 + (i % 3)), ids.get(i)) for i in range(tasks)),
        boundary=((0, 0), (10, 0), (10, 10), (0, 10)),
    )


def plan_of(instance: Instance, order: tuple[int, ...]) -> Plan:
    return Plan(instance.name, "test", "feasible", 1.0, None, order, (instance.start,), ())


def test_tasks_left_keep_their_ids_and_get_their_old_index_otherwise():
    instance = square(ids={1: "shelf-1", 4: "shelf-4"})
    plan = plan_of(instance, (3, 1, 0, 2, 5, 4))
    events = events_from_mapping(
        {
            "position": [5, 5],
            "done": ["shelf-1", 3],
            "remove": [5],
            "add": [[7, 7], {"id": "n1", "xy": [8, 8]}],
        }
    )
    done = apply_events(instance, plan, events)
    new = done.instance
    assert new.start == (5.0, 5.0) and new.end == instance.end
    assert new.boundary == instance.boundary and new.robot_radius == instance.robot_radius
    assert [t.id for t in new.tasks] == ["0", "2", "shelf-4", "6", "n1"]
    assert [t.xy for t in new.tasks[:3]] == [instance.tasks[i].xy for i in (0, 2, 4)]
    assert done.old_index == (0, 2, 4, None, None)
    # The old order's tasks left (0, 2, 4 in the order 0, 2, 4), on the new indices.
    assert done.orders == ((0, 1, 2),)


def test_a_replan_of_a_replan_names_the_same_tasks_the_same_way():
    instance = square()
    first = apply_events(
        instance, plan_of(instance, (0, 1, 2, 3, 4, 5)), events_from_mapping({"done": [0, 1]})
    )
    again = first.instance
    second = apply_events(
        again, plan_of(again, (0, 1, 2, 3)), events_from_mapping({"done": ["2"], "remove": ["5"]})
    )
    assert [t.id for t in second.instance.tasks] == ["3", "4"]


def test_added_tasks_without_id_never_take_an_id_in_use():
    instance = square(tasks=3, ids={0: "3"})
    done = apply_events(
        instance, plan_of(instance, (0, 1, 2)), events_from_mapping({"add": [[5, 5]]})
    )
    assert [t.id for t in done.instance.tasks] == ["3", "1", "2", "4"]


@pytest.mark.parametrize(
    ("events", "message"),
    [
        ({"done": ["nope"]}, "done names task id 'nope', which no task has"),
        ({"done": [9]}, "done names task 9, but the instance has 6 tasks"),
        ({"done": [1], "remove": [1]}, "task 1 is both done and removed"),
        ({"done": [1, 1]}, "task 1 is listed as done twice"),
        ({"remove": [2, 2]}, "task 2 is removed twice"),
        ({"done": [0, 1, 2, 3], "keep": 3}, "keep 3 is more than the 2 tasks left in the order"),
        ({"add": [{"id": "0", "xy": [1, 1]}]}, "add 0 has id '0', which a task left has already"),
        ({"robots": {"r1": {"done": [0]}}}, "events give 'robots', but the instance has one robot"),
        ({"keep": -1}, "keep must be a whole number >= 0"),
        ({"position": [1]}, "position must be a point"),
        ({"done": [True]}, "done 0 must be a task id"),
        ({"teleport": 1}, "unknown field 'teleport' in events"),
        ({"add": [{"xy": [1, 1], "colour": 2}]}, "unknown field 'colour' in add 0"),
    ],
)
def test_bad_events_name_the_element(events, message):
    instance = square()
    with pytest.raises(InstanceError, match=message.replace("(", r"\(").replace(")", r"\)")):
        apply_events(instance, plan_of(instance, (0, 1, 2, 3, 4, 5)), events_from_mapping(events))


def test_a_plan_of_another_instance_is_refused():
    instance = square()
    other = replace(plan_of(instance, (0, 1, 2, 3, 4, 5)), instance="elsewhere")
    with pytest.raises(InstanceError, match="plan is for instance 'elsewhere', not 'square'"):
        apply_events(instance, other, events_from_mapping({}))
    short = plan_of(instance, (0, 1, 2))
    with pytest.raises(InstanceError, match="does not visit each of the instance's 6 tasks once"):
        apply_events(instance, short, events_from_mapping({}))


def fleet() -> tuple[Instance, FleetPlan]:
    base = square()
    robots = (Robot("r1", (0.5, 0.5), (0.5, 0.5)), Robot("r2", (9.5, 0.5), (9.5, 9.5), 100.0))
    instance = replace(base, robots=robots, start=robots[0].start, end=robots[0].end)
    routes = (
        RoutePlan("r1", (0, 1, 2), 1.0, (robots[0].start,), ()),
        RoutePlan("r2", (5, 4, 3), 1.0, (robots[1].start,), ()),
    )
    plan = FleetPlan(instance.name, "test", "feasible", "makespan", 2.0, 1.0, None, routes, {})
    return instance, plan


def test_fleet_events_move_each_named_robot_and_keep_the_others():
    instance, plan = fleet()
    events = events_from_mapping(
        {
            "robots": {"r1": {"position": [2, 2], "done": [0], "keep": 1}},
            "remove": [4],
            "add": [[6, 6]],
        }
    )
    done = apply_events(instance, plan, events)
    r1, r2 = done.instance.robots
    # r1 moved; its closed tour now ends where it started (the end stays).
    assert (r1.start, r1.end) == ((2.0, 2.0), (0.5, 0.5))
    assert r2 == instance.robots[1]
    assert [t.id for t in done.instance.tasks] == ["1", "2", "3", "5", "6"]
    assert done.orders == ((0, 1), (3, 2))
    assert done.keeps == (1, 0)


@pytest.mark.parametrize(
    ("events", "message"),
    [
        ({"robots": {"r9": {"done": [0]}}}, "robot 'r9', which the instance does not have"),
        ({"done": [0]}, "the instance is a fleet: give position, done and keep per robot"),
        ({"robots": {"r2": {"keep": 4}}}, "keep 4 is more than the 3 tasks left in robot 'r2'"),
        ({"robots": {"r1": {"done": [0]}, "r2": {"done": [0]}}}, "task 0 is listed as done twice"),
        (
            {"robots": {"r1": {"position": [1, 1]}}, "position": [1, 1]},
            "both 'robots' and a top-level",
        ),
    ],
)
def test_bad_fleet_events_name_the_element(events, message):
    instance, plan = fleet()
    with pytest.raises(InstanceError, match=message):
        apply_events(instance, plan, events_from_mapping(events))
