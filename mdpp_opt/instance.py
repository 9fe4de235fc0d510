"""The problem as the user stated it: map, robot and terminals (immutable, checked on load)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mdpp_opt.occupancy import OccupancyGrid

Point = tuple[float, float]
Ring = tuple[Point, ...]

METRICS = ("euclidean", "EUC_2D", "CEIL_2D")


def format_point(point: Point) -> str:
    """``(3, 4.5)``: a point as error messages and summaries print it."""
    return "({:g}, {:g})".format(*point)


@dataclass(frozen=True)
class Task:
    """One destination point; ``id`` is the user's label, if the file gave one."""

    xy: Point
    id: str | None = None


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
    source: str | None = field(default=None, compare=False)

    @property
    def task_points(self) -> tuple[Point, ...]:
        return tuple(task.xy for task in self.tasks)

    @property
    def closed(self) -> bool:
        """Whether the route returns to its start (E = S)."""
        return self.start == self.end

    @property
    def terminals(self) -> tuple[Point, ...]:
        """Start, tasks in file order, end: the rows and columns of F."""
        return (self.start, *self.task_points, self.end)

    def terminal_label(self, index: int) -> str:
        """Human name of terminal ``index`` (0 = start, last = end, otherwise ``task i``)."""
        if index == 0:
            return "start"
        if index == len(self.tasks) + 1:
            return "end"
        return f"task {index - 1}"
