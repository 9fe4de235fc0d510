"""A plan's files by extension, rendered in memory: what ``solve -o`` and ``replan -o`` write.

``.json`` plan JSON, ``.geojson`` plan GeoJSON, ``.yaml``/``.yml`` Nav2 waypoints (a fleet: one
file per robot, ``route.<robot>.yaml``), ``.mcap`` a ROS 2 bag. Every payload is rendered
before any file is written (:func:`mdpp_opt.writers.outputs.write_all` writes them all or
none), and a payload two paths share (same kind, same folder) is rendered once.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import FleetPlan, Plan
    from mdpp_opt.writers.outputs import Output

PLAN_FORMATS = (".json", ".geojson", ".yaml", ".yml", ".mcap")
"""Plan JSON, plan GeoJSON, Nav2 waypoints (:mod:`mdpp_opt.writers.nav2`), a ROS 2 bag
(:mod:`mdpp_opt.writers.ros2_bag`)."""


def plan_files(paths: Sequence[str], plan: Plan | FleetPlan, instance: Instance) -> list[Output]:
    """Every file ``paths`` ask for, rendered: ``(path, content)`` in the order given (a
    fleet's Nav2 file expands to one per robot, named by
    :func:`~mdpp_opt.writers.nav2.robot_file_names`)."""
    from mdpp_opt.plan import FleetPlan

    outputs: list[Output] = []
    # By extension and folder: "-o a.json -o b.json" renders once (a GeoJSON plan of a map
    # instance names the map relative to its own folder).
    rendered: dict[tuple[str, Path], str | bytes] = {}
    for path in paths:
        suffix, folder = Path(path).suffix.lower(), Path(path).parent
        if suffix in (".yaml", ".yml") and isinstance(plan, FleetPlan):
            outputs.extend(fleet_waypoint_files(path, plan, instance))
            continue
        if (suffix, folder) not in rendered:
            rendered[suffix, folder] = render_plan(plan, instance, suffix, folder)
        outputs.append((path, rendered[suffix, folder]))
    return outputs


def fleet_waypoint_files(path: str, plan: FleetPlan, instance: Instance) -> list[Output]:
    """``-o route.yaml`` for a fleet: one Nav2 file per robot, ``route.<robot id>.yaml``."""
    from mdpp_opt.writers.nav2 import fleet_plan_to_nav2, robot_file_names

    files = fleet_plan_to_nav2(plan, instance)
    names = robot_file_names(path, [robot for robot, _ in files])
    return [(name, text) for name, (_, text) in zip(names, files, strict=True)]


def render_plan(
    plan: Plan | FleetPlan, instance: Instance, suffix: str, folder: Path
) -> str | bytes:
    """One plan file's content for an extension in :data:`PLAN_FORMATS`, to go in ``folder``
    (a single robot's Nav2 waypoints for ``.yaml``: fleets go through :func:`plan_files`)."""
    if suffix == ".mcap":
        from mdpp_opt.writers.ros2_bag import plan_to_mcap

        return plan_to_mcap(plan, instance)
    if suffix == ".geojson":
        from mdpp_opt.writers.plan_geojson import plan_to_geojson

        return plan_to_geojson(plan, instance, base=folder)
    if suffix in (".yaml", ".yml"):
        from mdpp_opt.writers.nav2 import plan_to_nav2

        return plan_to_nav2(plan, instance)  # type: ignore[arg-type]
    from mdpp_opt.writers.plan_json import plan_to_json

    return plan_to_json(plan)
