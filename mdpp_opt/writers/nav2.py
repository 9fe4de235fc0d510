"""Nav2 waypoints (``solve -o route.yaml``): the file the RViz Nav2 panel loads and saves.

The panel ("Load WPs" / "Save WPs" in ``nav2_rviz_plugins/src/nav2_panel.cpp``,
``handleGoalLoader`` / ``handleGoalSaver``) reads a map ``waypoints`` of named entries, in file
order, each with ``pose: [x, y, z]`` and ``orientation: [w, x, y, z]``, and stamps every pose
with frame ``map``::

    waypoints:
      waypoint0: {pose: [1.5, -0.5, 0.0], orientation: [1.0, 0.0, 0.0, 0.0]}
      waypoint1: {pose: [3.2, 0.75, 0.0], orientation: [0.7071068, 0.0, 0.0, 0.7071068]}

The panel itself writes the same keys in block style; flow style is the same YAML to any reader
and keeps one waypoint per line. The robot starts where it stands, so the start is not a
waypoint: one waypoint per task in visiting order, then the end.

Each orientation is the heading the route leaves the waypoint with, so the robot stops at a task
already facing its next stretch; the end gets the heading it arrives with. Headings come from
the plan's legs, never from looking the point up in the path: a route may pass a task's point
earlier (on the way to another task) than the visit itself.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

from mdpp_opt.instance import Instance, Point
from mdpp_opt.plan import FleetPlan, Leg, Plan, RoutePlan, Stop


@dataclass(frozen=True)
class Waypoint:
    """One Nav2 goal pose in the map frame.

    Attributes
    ----------
    x, y
        Position in metres.
    yaw
        Heading in radians, counter-clockwise from the x axis, in ``(-pi, pi]``.
    orientation
        The unit quaternion ``(w, x, y, z)`` the user gave this waypoint, kept as it is
        (``None``: face along ``yaw``).
    """

    x: float
    y: float
    yaw: float
    orientation: tuple[float, float, float, float] | None = None

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """``(w, x, y, z)``: the waypoint's own :attr:`orientation` when it has one (a task
        from the RViz panel's saved file), else the rotation by ``yaw`` about the z axis."""
        if self.orientation is not None:
            return self.orientation
        half = 0.5 * self.yaw
        # "+ 0.0" turns -0.0 into 0.0: the same rotation, without a sign that puzzles readers.
        return (math.cos(half) + 0.0, 0.0, 0.0, math.sin(half) + 0.0)


def plan_to_nav2(plan: Plan, instance: Instance) -> str:
    """The plan as a Nav2 waypoint YAML file for the RViz Nav2 panel.

    Parameters
    ----------
    plan
        A single-robot plan of ``instance`` with its legs (as :func:`mdpp_opt.solve` returns).
    instance
        The instance planned: the poses are its task points and end, exactly.

    Returns
    -------
    str
        YAML text that ``yaml.safe_load`` (and the panel's yaml-cpp) reads back.

    Raises
    ------
    ValueError
        If the plan's legs do not run start -> tasks in ``plan.order`` -> end.
    """
    return waypoints_to_yaml(plan_waypoints(plan, instance), instance.name)


def plan_waypoints(plan: Plan, instance: Instance) -> tuple[Waypoint, ...]:
    """The waypoints of a single-robot plan: its tasks in visiting order, then the end.

    A fleet plan would give one such sequence per route (its own order and legs), so the work
    is done by :func:`route_waypoints`, which knows nothing of a whole plan.

    Raises
    ------
    ValueError
        If the plan's order or legs do not fit ``instance``.
    """
    if sorted(plan.order) != list(range(len(instance.tasks))):
        raise ValueError(
            f"plan order {list(plan.order)} does not visit the instance's "
            f"{len(instance.tasks)} tasks once each"
        )
    points = [instance.tasks[i].xy for i in plan.order]
    if not plan.end_any:
        points.append(instance.end)
    waypoints = route_waypoints(plan.order, plan.legs, points, end_any=plan.end_any)
    return _own_orientations(waypoints, plan.order, instance)


def _own_orientations(
    waypoints: tuple[Waypoint, ...], order: Sequence[int], instance: Instance
) -> tuple[Waypoint, ...]:
    """``waypoints`` (tasks in ``order``, then the end unless it is any) with each task's own
    orientation, where the task list gave one (the RViz panel's saved waypoints: the user set
    it, e.g. facing a shelf); the others keep the route's heading."""
    from dataclasses import replace

    kept = list(waypoints)
    for position, task in enumerate(order):
        own = instance.tasks[task].orientation
        if own is not None:
            kept[position] = replace(kept[position], orientation=own)
    return tuple(kept)


def fleet_plan_to_nav2(plan: FleetPlan, instance: Instance) -> list[tuple[str, str]]:
    """One Nav2 waypoint file per robot: ``(robot id, YAML text)`` in robot order.

    Each robot's file holds its tasks in its visiting order, then its end, exactly as a single
    robot's file does (:func:`route_waypoints`); a robot without tasks gets its end only.

    Raises
    ------
    ValueError
        If the plan's routes do not fit ``instance`` (robots, tasks once each, legs).
    """
    return [
        (robot.id, waypoints_to_yaml(waypoints, f"{instance.name}, {robot.name}"))
        for robot, (_, waypoints) in zip(
            instance.robots, route_waypoints_of(plan, instance), strict=True
        )
    ]


def route_waypoints_of(
    plan: FleetPlan, instance: Instance
) -> list[tuple[RoutePlan, tuple[Waypoint, ...]]]:
    """Every robot's route with its waypoints (its tasks in its order, then its end), in robot
    order, as :func:`fleet_plan_to_nav2` writes them.

    Raises
    ------
    ValueError
        If the plan's routes do not fit ``instance`` (robots, tasks once each, legs).
    """
    if [route.robot for route in plan.routes] != [robot.id for robot in instance.robots]:
        raise ValueError("the plan's robots are not the instance's robots")
    done = sorted(task for route in plan.routes for task in route.order)
    if done != list(range(len(instance.tasks))):
        raise ValueError(
            f"the plan's routes do not visit the {len(instance.tasks)} tasks once each"
        )
    routes = []
    for robot, route in zip(instance.robots, plan.routes, strict=True):
        points = [instance.tasks[i].xy for i in route.order]
        if not route.end_any:
            points.append(robot.end)
        waypoints = route_waypoints(route.order, route.legs, points, end_any=route.end_any)
        routes.append((route, _own_orientations(waypoints, route.order, instance)))
    return routes


def robot_file_names(path: str, robots: Sequence[str]) -> list[str]:
    """Where each robot's waypoint file goes for ``-o route.yaml``: ``route.<id>.yaml``.

    Characters other than letters, digits, ``-`` and ``_`` in an id become ``_`` (an id may
    hold ``/`` or spaces); an id that then equals an earlier one (letter case aside: some file
    systems ignore it) gets its robot's position appended (``route.a_b.yaml``,
    ``route.a_b-2.yaml``), and more while that is taken too or is another robot's own name
    (ids ``a b``, ``a/b`` and ``a_b-1``), so every robot gets a file of its own.
    """
    import re
    from pathlib import PurePath

    given = PurePath(path)
    bases = [re.sub(r"[^A-Za-z0-9_-]", "_", robot) or "robot" for robot in robots]
    reserved = {base.lower() for base in bases}  # the names robots get without a suffix
    names: list[str] = []
    taken: set[str] = set()
    for position, base in enumerate(bases):
        safe = base
        extra = 1
        while safe.lower() in taken or (safe != base and safe.lower() in reserved):
            safe = f"{base}-{position}" if extra == 1 else f"{base}-{position}-{extra}"
            extra += 1
        taken.add(safe.lower())
        names.append(str(given.with_name(f"{given.stem}.{safe}{given.suffix}")))
    return names


def generated_files(paths: Sequence[str], instance: Instance) -> list[str]:
    """Every file ``solve -o PATH ...`` writes for ``instance``, in order: a fleet's ``.yaml``
    becomes one file per robot (:func:`robot_file_names`), any other path is itself."""
    files: list[str] = []
    for path in paths:
        if instance.fleet and path.lower().endswith((".yaml", ".yml")):
            files.extend(robot_file_names(path, [robot.id for robot in instance.robots]))
        else:
            files.append(path)
    return files


def check_generated_files(paths: Sequence[str], instance: Instance) -> None:
    """Refuse, before the search, outputs that would overwrite an input or each other.

    Every generated name (:func:`generated_files`: a fleet's per-robot Nav2 files too) is
    compared with the instance file, the map YAML it names (as given and against the
    instance's folder) and the map's image, the route graph and task file it names, and with
    every other generated name.

    Raises
    ------
    OutputError
        Naming the output and what it would overwrite.
    """
    from pathlib import Path

    from mdpp_opt.errors import OutputError

    inputs: list[tuple[str, str]] = []
    if instance.source:
        inputs.append((instance.source, "the instance file"))
    grid = instance.grid
    if grid is not None:
        folder = Path(instance.source).parent if instance.source else Path()
        for used in (grid.source, str(folder / grid.source), grid.image):
            inputs.append((used, f"the map file {grid.name!r}"))
    for used in instance.input_files():  # a route graph, a task file (and the map again)
        inputs.append((used, f"the input file {Path(used).name!r}"))
    files = generated_files(paths, instance)
    for i, path in enumerate(files):
        for used, what in inputs:
            if _same_file(path, used):
                raise OutputError(f"output {path!r} would overwrite {what}", path)
        for earlier in files[:i]:
            if _same_file(path, earlier):
                raise OutputError(f"output {path!r} is the same file as {earlier!r}", path)


def _same_file(a: str, b: str) -> bool:
    """Whether two paths name one file: equal once links are resolved, or one existing file
    under two names (a hard link; a file system that ignores letter case)."""
    from pathlib import Path

    try:
        left, right = Path(a).resolve(), Path(b).resolve()
    except (OSError, ValueError, RuntimeError):
        return False
    if left == right:
        return True
    try:
        return left.exists() and right.exists() and left.samefile(right)
    except OSError:
        return False


def route_waypoints(
    order: Sequence[int], legs: Sequence[Leg], points: Sequence[Point], *, end_any: bool = False
) -> tuple[Waypoint, ...]:
    """Waypoints of one route: each stop after the start, with its leaving (end: arriving) yaw.

    Parameters
    ----------
    order
        Task indices in visiting order.
    legs
        ``len(order) + 1`` legs: start -> ``order[0]`` -> ... -> end; each leg's path starts at
        its from-stop, so stop ``k`` (0-based, after the start) is where leg ``k + 1`` begins.
    points
        The position of each stop after the start (the tasks in ``order``, then the end).
    end_any
        The route ends at its last task (``"end": "any"``): ``len(order)`` legs and no end
        stop; the last task keeps the heading it arrives with, as an end does.

    Notes
    -----
    The heading leaving stop ``k`` is that of the first segment of non-zero length in legs
    ``k + 1, k + 2, ...``: a leg of length zero (the next task at the same point) has no
    direction of its own, so the robot should already face where it goes after it. A stop with
    no movement after it (tasks at the end point) keeps the heading it arrived with, as the end
    does; a route that never moves faces yaw 0.
    """
    _check_legs(order, legs, end_any)
    if len(points) != len(legs):
        raise ValueError(f"{len(points)} stop positions for {len(legs)} legs")
    first = [_first_heading(leg.path) for leg in legs]
    last = [_last_heading(leg.path) for leg in legs]
    # leaving[k]: the first heading in legs k .. end (None when nothing after moves).
    leaving: list[float | None] = [None] * (len(legs) + 1)
    for k in range(len(legs) - 1, -1, -1):
        leaving[k] = first[k] if first[k] is not None else leaving[k + 1]
    waypoints = []
    arrived: float | None = None  # the last heading up to the current stop
    for k, (x, y) in enumerate(points):
        if last[k] is not None:
            arrived = last[k]
        yaw = leaving[k + 1] if leaving[k + 1] is not None else arrived
        waypoints.append(Waypoint(float(x), float(y), 0.0 if yaw is None else yaw))
    return tuple(waypoints)


def waypoints_to_yaml(waypoints: Sequence[Waypoint], name: str | None = None) -> str:
    """The waypoint file: ``waypoints:`` then ``waypointN: {pose: [...], orientation: [...]}``.

    Numbers are written with Python's shortest round-trip form, so reading the file back gives
    the very same floats.
    """
    lines = []
    if name is not None:
        # json.dumps keeps a name with newlines or quotes on one comment line.
        lines.append(
            f"# mdpp-opt route for {json.dumps(name)}: tasks in visiting order, then the end "
            "(frame map, orientation [w, x, y, z])"
        )
    # No stop at all: a robot of "end": "any" without tasks stays where it is.
    lines.append("waypoints:" if waypoints else "waypoints: {}")
    for i, waypoint in enumerate(waypoints):
        pose = _numbers((waypoint.x, waypoint.y, 0.0))
        orientation = _numbers(waypoint.quaternion)
        lines.append(f"  waypoint{i}: {{pose: {pose}, orientation: {orientation}}}")
    return "\n".join(lines) + "\n"


def _check_legs(order: Sequence[int], legs: Sequence[Leg], end_any: bool = False) -> None:
    """Refuse legs that are not the chain start -> order... -> end (e.g. a plan read without);
    with ``end_any`` the chain stops at the last task."""
    stops: list[Stop] = ["start", *order] if end_any else ["start", *order, "end"]
    chain = [(leg.origin, leg.target) for leg in legs]
    expected = list(itertools.pairwise(stops))
    if chain != expected:
        raise ValueError(
            "the plan's legs do not run start -> tasks in visiting order -> end "
            f"({len(legs)} legs for {len(order)} tasks); Nav2 waypoints need the plan's legs"
        )


def _first_heading(path: Sequence[Point]) -> float | None:
    """Yaw of the first segment of non-zero length, or ``None`` if the path never moves."""
    for (x0, y0), (x1, y1) in itertools.pairwise(path):
        if x1 != x0 or y1 != y0:
            return math.atan2(y1 - y0, x1 - x0)
    return None


def _last_heading(path: Sequence[Point]) -> float | None:
    """Yaw of the last segment of non-zero length (walked backwards), or ``None``."""
    for (x1, y1), (x0, y0) in itertools.pairwise(reversed(path)):
        if x1 != x0 or y1 != y0:
            return math.atan2(y1 - y0, x1 - x0)
    return None


def _numbers(values: Sequence[float]) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


def _number(value: float) -> str:
    """``repr`` of the float, made a YAML 1.1 float too.

    PyYAML (YAML 1.1) reads ``1e-05`` as a string: its float pattern needs a dot. ``1.0e-05``
    is the same number to every reader (yaml-cpp, YAML 1.2, Python's ``float``).
    """
    value = float(value) + 0.0
    if not math.isfinite(value):
        raise ValueError(f"cannot write {value!r} as a waypoint coordinate")
    text = repr(value)
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


__all__ = [
    "Waypoint",
    "check_generated_files",
    "fleet_plan_to_nav2",
    "generated_files",
    "plan_to_nav2",
    "plan_waypoints",
    "robot_file_names",
    "route_waypoints",
    "route_waypoints_of",
    "waypoints_to_yaml",
]
