"""An instance from command-line flags: ``mdpp solve --map MAP.yaml --tasks FILE --start X,Y``.

What a robot user has at hand: the map map_saver wrote, the waypoints the RViz Nav2 panel saved
(or a CSV of points), and where the robot stands. The instance is the same as a JSON file
``{"map": ..., "tasks": {"nav2": ...}, "start": ..., "end": ..., "robot_radius": ...}`` would
give, paths taken from the current directory, checked the same way.
"""

from __future__ import annotations

from pathlib import Path

from mdpp_opt.instance import Instance, Point


def instance_from_flags(
    map_yaml: str,
    tasks: str,
    start: Point,
    end: Point | None = None,
    robot_radius: float | None = None,
    name: str | None = None,
) -> Instance:
    """Build and check the instance the flags describe.

    Parameters
    ----------
    map_yaml
        The map_server YAML file.
    tasks
        The RViz Nav2 panel's saved waypoints (``.yaml``/``.yml``) or a CSV of ``x,y[,id]``.
    start, end
        Where the robot starts and ends (``end`` defaults to ``start``: a closed round).
    robot_radius
        The robot's radius in metres (default 0).
    name
        The instance's name (default: the map file's stem).

    Raises
    ------
    InstanceError
        As for an instance file: naming the offending element.
    """
    from mdpp_opt.errors import InstanceError
    from mdpp_opt.geometry.freespace import free_space_of
    from mdpp_opt.readers.json_instance import instance_from_mapping

    suffix = Path(tasks).suffix.lower()
    if suffix not in (".yaml", ".yml", ".csv"):
        raise InstanceError(
            f"--tasks {tasks!r} must be Nav2 waypoints (.yaml) or a CSV of x,y[,id] (.csv)",
            "tasks",
        )
    kind = "csv" if suffix == ".csv" else "nav2"
    data = {
        "name": name if name is not None else Path(map_yaml).stem,
        "map": map_yaml,
        "tasks": {kind: tasks},
        "start": list(start),
        "end": list(end if end is not None else start),
        "robot_radius": 0.0 if robot_radius is None else robot_radius,
    }
    instance = instance_from_mapping(data, base=None)
    free_space_of(instance)  # the geometry check load_instance does for files
    return instance
