"""A simulated robot drives along its plan through ten rounds of events (issue 24's replay).

Each round the robot drives part of its plan (the tasks it reaches are done), stops mid-leg,
and the events of that round (done, a few tasks added, one removed, sometimes ``keep``) are
re-planned from where it stands. After every round: the new plan visits each task left once,
no task is done twice, every task ever given is done or removed or still planned exactly once,
``keep`` holds, and the driven path plus the new plan keep the robot radius from every
obstacle and the boundary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from mdpp_opt import replan, solve
from mdpp_opt.readers import load_instance
from mdpp_opt.replan import MemoryCache

ROOT = Path(__file__).resolve().parents[1]


def drive(plan, legs_to_finish: int, fraction: float) -> tuple[list, list[int], tuple]:
    """Drive ``legs_to_finish`` whole legs, then ``fraction`` of the next one.

    Returns the driven polyline, the task indices reached (in order) and the position.
    """
    driven: list = []
    reached: list[int] = []
    for leg in plan.legs[:legs_to_finish]:
        driven.extend(leg.path if not driven else leg.path[1:])
        reached.append(leg.target)
    leg = plan.legs[legs_to_finish]
    path = np.asarray(leg.path, dtype=float)
    if len(path) == 1:
        return driven or [tuple(path[0])], reached, tuple(path[0])
    steps = np.hypot(*np.diff(path, axis=0).T)
    goal = fraction * steps.sum()
    walked = np.concatenate([[0.0], np.cumsum(steps)])
    i = int(min(np.searchsorted(walked, goal, side="right") - 1, len(steps) - 1))
    t = (goal - walked[i]) / steps[i] if steps[i] > 0 else 0.0
    position = tuple(map(float, path[i] + t * (path[i + 1] - path[i])))
    partial = [tuple(p) for p in path[: i + 1]] + [position]
    driven.extend(partial if not driven else partial[1:])
    return driven, reached, position


def clearance(instance, line: shapely.LineString) -> float:
    """The least distance from ``line`` to an obstacle or the boundary."""
    walls = [shapely.Polygon(ring) for ring in instance.obstacles]
    gaps = [shapely.distance(line, shapely.union_all(walls))] if walls else []
    if instance.boundary is not None:
        box = shapely.Polygon(instance.boundary)
        assert box.buffer(1e-9).covers(line)
        gaps.append(box.exterior.distance(line))
    return min(gaps)


def test_ten_rounds_of_events_visit_every_task_once():
    instance = load_instance(ROOT / "instances" / "warehouse.json")
    radius = instance.robot_radius
    rng = np.random.default_rng(7)
    free = (
        shapely.Polygon(instance.boundary)
        .buffer(-radius * 1.5)
        .difference(
            shapely.union_all([shapely.Polygon(r) for r in instance.obstacles]).buffer(radius * 1.5)
        )
    )
    x0, y0, x1, y1 = free.bounds

    def free_point() -> list[float]:
        while True:
            p = rng.uniform([x0, y0], [x1, y1])
            if free.covers(shapely.Point(p)):
                return [round(float(p[0]), 3), round(float(p[1]), 3)]

    # Enough tasks that the warm-started polish runs, not only the exact solvers.
    plan = solve(instance, time_limit=1)
    cache = MemoryCache()
    ever = {task.id or str(i) for i, task in enumerate(instance.tasks)}  # every task given
    done_ids: list[str] = []
    removed_ids: set[str] = set()
    driven_all: list = []
    fresh = 0
    for round_ in range(10):
        ids = [task.id or str(i) for i, task in enumerate(instance.tasks)]
        legs = len(plan.legs)
        finish = int(rng.integers(0, min(3, legs - 1) + 1)) if legs > 1 else 0
        driven, reached, position = drive(plan, finish, float(rng.uniform(0.2, 0.8)))
        driven_all.extend(driven if not driven_all else driven[1:])
        done = [ids[t] for t in reached if t != "end"]
        add = [
            {"id": f"new-{fresh + j}", "xy": free_point()} for j in range(3 if round_ == 0 else 2)
        ]
        fresh += len(add)
        left = [ids[t] for t in plan.order if ids[t] not in done]
        remove = [left[-1]] if round_ % 3 == 1 and len(left) > 2 else []
        keep = 1 if round_ % 2 == 0 and len(left) - len(remove) > 1 else 0
        events = {
            "position": list(position),
            "done": done,
            "add": add,
            "remove": remove,
            "keep": keep,
        }
        new, new_plan = replan(instance, plan, events, cache=cache, time_limit=0.5, seed=round_)

        assert not set(done) & set(done_ids), "a task done twice"
        done_ids += done
        removed_ids |= set(remove)
        ever |= {task["id"] for task in add}
        new_ids = [task.id for task in new.tasks]
        assert sorted(new_plan.order) == list(range(len(new.tasks)))  # each task left once
        planned = [new_ids[i] for i in new_plan.order]
        # Every task ever given: done once, removed, or planned once; never two of these.
        assert sorted(done_ids + sorted(removed_ids) + planned) == sorted(ever)
        if keep:
            assert planned[:keep] == [t for t in left if t not in remove][:keep]
        assert new_plan.path[0] == pytest.approx(position)
        assert new_plan.length == pytest.approx(
            float(np.hypot(*np.diff(np.asarray(new_plan.path), axis=0).T).sum()), rel=1e-9
        )
        route = shapely.LineString(driven_all + list(new_plan.path[1:]))
        assert clearance(instance, route) >= radius * (1 - 1e-6)
        instance, plan = new, new_plan
    # Over the whole drive each task was done exactly once or is still planned once.
    assert len(done_ids) == len(set(done_ids)) > 0
