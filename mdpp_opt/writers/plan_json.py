"""Plan JSON (``solve -o plan.json``; README.md, "Formats") from a plan of one robot or a fleet."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from mdpp_opt.plan import FleetPlan, Leg, Plan


def plan_to_dict(plan: Plan | FleetPlan) -> dict[str, Any]:
    """The plan as plain JSON-ready data (a fleet plan: :func:`fleet_plan_to_dict`)."""
    if isinstance(plan, FleetPlan):
        return fleet_plan_to_dict(plan)
    return {
        "instance": plan.instance,
        "solver": plan.solver,
        "status": plan.status,
        "length": plan.length,
        "lower_bound": plan.lower_bound,
        "gap": plan.gap,
        "order": list(plan.order),
        "path": [list(p) for p in plan.path],
        "legs": legs_to_list(plan.legs),
        "timings": dict(plan.timings),
        **({"end": "any"} if plan.end_any else {}),
    }


def fleet_plan_to_dict(plan: FleetPlan) -> dict[str, Any]:
    """A fleet plan: the objective, ``makespan``, ``length`` (the total), the bound on the
    objective, and one entry per robot in ``routes``."""
    return {
        "instance": plan.instance,
        "solver": plan.solver,
        "status": plan.status,
        "objective": plan.objective,
        "makespan": plan.makespan,
        "length": plan.length,
        "lower_bound": plan.lower_bound,
        "gap": plan.gap,
        "routes": [
            {
                "robot": route.robot,
                "order": list(route.order),
                "length": route.length,
                "path": [list(p) for p in route.path],
                "legs": legs_to_list(route.legs),
                **({"end": "any"} if route.end_any else {}),
            }
            for route in plan.routes
        ],
        "timings": dict(plan.timings),
    }


def legs_to_list(legs: Sequence[Leg]) -> list[dict[str, Any]]:
    """The legs as JSON objects; on a route graph each also lists its ``nodes`` and ``edges``
    (the graph's ids along it)."""
    rows = []
    for leg in legs:
        row: dict[str, Any] = {
            "from": leg.origin,
            "to": leg.target,
            "length": leg.length,
            "path": [list(p) for p in leg.path],
        }
        if leg.nodes is not None:
            row["nodes"] = list(leg.nodes)
        if leg.edges is not None:
            row["edges"] = list(leg.edges)
        rows.append(row)
    return rows


def plan_to_json(plan: Plan | FleetPlan) -> str:
    return json.dumps(plan_to_dict(plan), indent=2) + "\n"
