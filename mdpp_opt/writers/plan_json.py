"""Plan JSON (``solve -o plan.json``; README.md, "Formats") from a :class:`~mdpp_opt.plan.Plan`."""

from __future__ import annotations

import json
from typing import Any

from mdpp_opt.plan import Plan


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The plan as plain JSON-ready data."""
    return {
        "instance": plan.instance,
        "solver": plan.solver,
        "status": plan.status,
        "length": plan.length,
        "lower_bound": plan.lower_bound,
        "gap": plan.gap,
        "order": list(plan.order),
        "path": [list(p) for p in plan.path],
        "legs": [
            {
                "from": leg.origin,
                "to": leg.target,
                "length": leg.length,
                "path": [list(p) for p in leg.path],
            }
            for leg in plan.legs
        ],
        "timings": dict(plan.timings),
    }


def plan_to_json(plan: Plan) -> str:
    return json.dumps(plan_to_dict(plan), indent=2) + "\n"
