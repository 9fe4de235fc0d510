"""The problem as the user stated it: map, robot and terminals (immutable, checked on load)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid
    from mdpp_opt.readers.route_graph import RouteGraph

Point = tuple[float, float]
Ring = tuple[Point, ...]

METRICS = ("euclidean", "EUC_2D", "CEIL_2D")


def format_point(point: Point) -> str:
    """``(3, 4.5)``: a point as error messages and summaries print it."""
    return "({:g}, {:g})".format(*point)


Quaternion = tuple[float, float, float, float]
"""``(w, x, y, z)``, as Nav2's waypoint files write orientations."""


@dataclass(frozen=True)
class Task:
    """One destination point; ``id`` is the user's label, if the file gave one.

    ``orientation`` is the unit quaternion the user set for the robot at this task (a waypoint
    saved by the RViz Nav2 panel: facing a shelf, say), kept for the Nav2 and bag outputs;
    ``None`` when the task is a bare point.
    """

    xy: Point
    id: str | None = None
    orientation: Quaternion | None = None


@dataclass(frozen=True)
class Robot:
    """One robot of a fleet: where it starts and ends, its label and its range.

    Attributes
    ----------
    id
        The user's label (default ``robot i``, 0-based as tasks are).
    start, end
        Its route's ends; equal for a closed tour (the default when the file gives no end).
        With ``end_any`` the end is a placeholder (its start) that no route drives to.
    max_length
        The longest route it may drive (battery range), or ``None``.
    end_any
        ``"end": "any"``: the route ends at its last task (``models/ordering_rules.md``).
    """

    id: str
    start: Point
    end: Point
    max_length: float | None = None
    end_any: bool = False

    @property
    def closed(self) -> bool:
        return not self.end_any and self.start == self.end

    @property
    def name(self) -> str:
        """How messages name it: ``robot r1`` (the default ids already read ``robot 0``)."""
        return self.id if self.id.startswith("robot") else f"robot {self.id}"


MAX_ROBOTS = 1000
"""More robots are refused when the file is read: every robot adds a route to every solver's
model (OR-Tools' vehicles, CP-SAT's circuits), and a thousand covers any site's fleet."""

OBJECTIVES = ("makespan", "total")
"""What a fleet's routes minimise: the longest route (then the total), or their sum."""


@dataclass(frozen=True)
class Instance:
    """A multi-destination planning problem.

    Parameters
    ----------
    name
        Label carried into the plan.
    start, end
        Where the robot starts and must finish; equal for a closed tour.
    tasks
        The points to visit, in file order (plans refer to them by 0-based position).
    obstacles
        Simple polygons (vertex rings without the closing vertex), as given in the file.
    boundary
        The workspace polygon; ``None`` means the plane is free.
    robot_radius
        Obstacles are inflated (and the boundary shrunk) by this much.
    metric
        ``"euclidean"`` for maps; ``"EUC_2D"`` / ``"CEIL_2D"`` for TSPLIB files, whose lengths are
        rounded per edge the way the file's metric says.
    grid
        The occupancy grid the file's ``map`` names (its blocked cells are obstacles too), or
        ``None``.
    unknown_free
        Whether the grid's unknown cells count as free (``"unknown": "free"``); by default they
        are blocked, as is everything outside the image.
    robots
        A fleet's robots (empty for one robot): then ``start`` and ``end`` are the first
        robot's, and the terminals are every robot's start, the tasks, and the ends of the
        robots whose route is not closed (:attr:`terminals`).
    objective
        What a fleet minimises (:data:`OBJECTIVES`); one robot has no choice.
    graph
        A nav2_route graph the robot moves along instead of free space (then there are no
        obstacles, boundary, map or radius), or ``None``.
    graph_nodes
        For a graph instance: ``(point, node index)`` for every terminal position, the node
        each terminal stands at (:meth:`graph_node`).
    task_file
        The file the tasks were read from when it is not the instance file (the RViz panel's
        saved waypoints, a CSV), so that no output overwrites it.
    end_any
        ``"end": "any"``: the route ends at its last task; ``end`` is then a placeholder (the
        start) that no route drives to (``models/ordering_rules.md``).
    precedence
        ``(a, b)`` pairs of 0-based task indices: task ``a`` is visited before task ``b`` (in
        a fleet by the same robot), checked on load: no cycle, no pair of one task.
    """

    name: str
    start: Point
    end: Point
    tasks: tuple[Task, ...]
    obstacles: tuple[Ring, ...] = ()
    boundary: Ring | None = None
    robot_radius: float = 0.0
    metric: str = "euclidean"
    grid: OccupancyGrid | None = None
    unknown_free: bool = False
    robots: tuple[Robot, ...] = ()
    objective: str = "makespan"
    graph: RouteGraph | None = field(default=None, compare=False)
    graph_nodes: tuple[tuple[Point, int], ...] = ()
    task_file: str | None = field(default=None, compare=False)
    end_any: bool = False
    precedence: tuple[tuple[int, int], ...] = ()
    source: str | None = field(default=None, compare=False)

    def graph_node(self, point: Point) -> int:
        """The graph node index the terminal at ``point`` stands at (graph instances)."""
        for where, node in self.graph_nodes:
            if where == point:
                return node
        raise KeyError(f"no graph node recorded for the terminal at {format_point(point)}")

    def input_files(self) -> tuple[str, ...]:
        """Every file this instance was read from besides the instance file itself (map YAML
        and image, route graph, task file), for refusing outputs that would overwrite one."""
        files: list[str] = []
        folder = _folder(self.source)
        if self.grid is not None:
            files += [self.grid.source, _joined(folder, self.grid.source), self.grid.image]
        if self.graph is not None:
            files += [self.graph.source, _joined(folder, self.graph.source)]
        if self.task_file is not None:
            files += [self.task_file, _joined(folder, self.task_file)]
        return tuple(files)

    def as_fleet(self, robots: int | None = None, objective: str | None = None) -> Instance:
        """This instance with ``robots`` robots made of its start and end (``robot 0``, ...:
        ``--robots N``) and/or another objective (``--objective``).

        Raises
        ------
        InstanceError
            If ``robots`` is given for a file that states robots already, is not a whole
            number from 1 to :data:`MAX_ROBOTS`, or an objective is given without robots.
        """
        from dataclasses import replace

        from mdpp_opt.errors import InstanceError

        fleet = self
        if robots is not None:
            if self.robots:
                raise InstanceError(
                    f"--robots {robots}: the instance states its robots already", "robots"
                )
            if (
                isinstance(robots, bool)
                or not isinstance(robots, int)
                or not 1 <= robots <= MAX_ROBOTS
            ):
                raise InstanceError(
                    f"--robots must be a whole number from 1 to {MAX_ROBOTS}, got {robots!r}",
                    "robots",
                )
            fleet = replace(
                self,
                robots=tuple(
                    Robot(f"robot {i}", self.start, self.end, end_any=self.end_any)
                    for i in range(robots)
                ),
            )
        if objective is not None:
            if objective not in OBJECTIVES:
                raise InstanceError(
                    f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}",
                    "objective",
                )
            if not fleet.robots:
                raise InstanceError(
                    "--objective chooses between a fleet's routes, but there are no robots"
                    " (give --robots N, or robots in the file)",
                    "objective",
                )
            fleet = replace(fleet, objective=objective)
        return fleet

    @property
    def fleet(self) -> bool:
        """Whether the file states robots (even one): the plan then has one route per robot."""
        return bool(self.robots)

    @property
    def task_points(self) -> tuple[Point, ...]:
        return tuple(task.xy for task in self.tasks)

    @property
    def closed(self) -> bool:
        """Whether the route returns to its start (E = S; never with ``end_any``)."""
        return not self.end_any and self.start == self.end

    @property
    def terminals(self) -> tuple[Point, ...]:
        """The rows and columns of F: start, tasks in file order, end; for a fleet, every
        robot's start, the tasks, then the ends of the open routes (:meth:`route_nodes`)."""
        if not self.robots:
            return (self.start, *self.task_points, self.end)
        ends = tuple(robot.end for robot in self.robots if not robot.closed)
        return (*(robot.start for robot in self.robots), *self.task_points, *ends)

    def route_nodes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The start and end terminal of every route (a closed route's are equal)."""
        if not self.robots:
            return (0,), (len(self.tasks) + 1,)
        m, t = len(self.robots), len(self.tasks)
        starts = tuple(range(m))
        ends, next_end = [], m + t
        for r, robot in enumerate(self.robots):
            if robot.closed:
                ends.append(r)
            else:
                ends.append(next_end)
                next_end += 1
        return starts, tuple(ends)

    @property
    def has_rules(self) -> bool:
        """Whether an ordering rule applies: ``end_any`` anywhere, or precedence pairs."""
        return bool(self.precedence) or self.end_any or any(r.end_any for r in self.robots)

    def open_ends(self) -> tuple[int, ...]:
        """The end terminals of the routes that end at their last task (``end_any``)."""
        if not self.robots:
            return (len(self.tasks) + 1,) if self.end_any else ()
        _, ends = self.route_nodes()
        return tuple(e for e, robot in zip(ends, self.robots, strict=True) if robot.end_any)

    def first_task(self) -> int:
        """The terminal index of task 0 (tasks are consecutive terminals from here)."""
        return len(self.robots) if self.robots else 1

    def terminal_label(self, index: int) -> str:
        """Human name of terminal ``index``: ``start``, ``task i``, ``end``; for a fleet
        ``robot r1 start`` and ``robot r1 end``."""
        first, t = self.first_task(), len(self.tasks)
        if first <= index < first + t:
            return f"task {index - first}"
        if not self.robots:
            return "start" if index == 0 else "end"
        if index < first:
            return f"{self.robots[index].name} start"
        open_robots = [robot for robot in self.robots if not robot.closed]
        return f"{open_robots[index - first - t].name} end"


def _folder(source: str | None) -> str:
    import os

    return os.path.dirname(source) if source else ""


def _joined(folder: str, path: str) -> str:
    import os

    return os.path.join(folder, path)
