"""A fleet plan in the figure: each robot's route in its own colour, named in the legend.

:func:`mdpp_opt.plotting.plot_instance` draws the map and calls :func:`draw_fleet` for a fleet
instance. Tasks take the colour of the robot that does them and are numbered by their rank in
that robot's route (1 = its first task); each robot's start is a square (a star when its route
is closed) and its end a diamond, in its colour with a black edge.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.lines import Line2D

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.plan import FleetPlan

UNPLANNED = "#f59e0b"
"""Tasks of a fleet drawn without a plan keep the single-robot task colour."""


def robot_colours(count: int) -> list[tuple[float, float, float, float]]:
    """``count`` distinct colours: matplotlib's ``tab10`` up to 10 robots, ``tab20`` up to 20,
    evenly spaced hues beyond (where no palette tells them all apart anyway)."""
    from matplotlib import colormaps

    if count <= 10:
        return [colormaps["tab10"](i) for i in range(count)]
    if count <= 20:
        return [colormaps["tab20"](i) for i in range(count)]
    return [colormaps["hsv"](i / count) for i in range(count)]


def draw_fleet(
    ax: object,
    instance: Instance,
    plan: FleetPlan | None,
    *,
    marker: float,
    line: float,
    font: float,
    inside_labels: bool,
    label_every: int,
    path_gid: str,
) -> list[object]:
    """Draw the routes, the tasks and every robot's start and end; return legend handles.

    Parameters
    ----------
    marker, line, font, inside_labels, label_every
        The figure's sizes for its number of tasks (as for one robot).
    path_gid
        The SVG id stem of the route lines (``<stem>-<robot position>``), so tests and
        scripts can find them.
    """
    colours = robot_colours(len(instance.robots))
    handles: list[object] = []
    doer = np.full(len(instance.tasks), -1)
    rank = np.zeros(len(instance.tasks), dtype=int)
    if plan is not None:
        for r, route in enumerate(plan.routes):
            xy = np.asarray(route.path, dtype=float)
            (drawn,) = ax.plot(  # type: ignore[attr-defined]
                xy[:, 0],
                xy[:, 1],
                color=colours[r],
                linewidth=line,
                solid_joinstyle="round",
                solid_capstyle="round",
                alpha=0.9,
                zorder=5,
            )
            drawn.set_gid(f"{path_gid}-{r}")
            doer[list(route.order)] = r
            rank[list(route.order)] = np.arange(1, len(route.order) + 1)
            count = len(route.order)
            handles.append(
                Line2D(
                    [],
                    [],
                    color=colours[r],
                    linewidth=max(line, 1.5),
                    label=f"{route.robot}: {route.length:.6g} ({count} task{'s' * (count != 1)})",
                )
            )
    _draw_tasks(ax, instance, doer, rank, colours, marker, font, inside_labels, label_every)
    handles.extend(_draw_robots(ax, instance, colours, marker, plan is None))
    return handles


def _draw_tasks(
    ax: object,
    instance: Instance,
    doer: np.ndarray,
    rank: np.ndarray,
    colours: list[tuple[float, float, float, float]],
    marker: float,
    font: float,
    inside_labels: bool,
    label_every: int,
) -> None:
    if not instance.tasks:
        return
    xy = np.asarray(instance.task_points, dtype=float)
    fill = [colours[r] if r >= 0 else UNPLANNED for r in doer]
    ax.scatter(  # type: ignore[attr-defined]
        xy[:, 0],
        xy[:, 1],
        s=marker**2,
        c=fill,
        edgecolors="#111827" if inside_labels else "none",
        linewidths=0.6,
        zorder=6,
    )
    if not label_every:
        return
    for i, (x, y) in enumerate(xy):
        planned = doer[i] >= 0
        if planned and label_every > 1 and rank[i] % label_every:
            continue
        task_id = instance.tasks[i].id
        text = str(rank[i]) if planned else (task_id if task_id is not None else str(i))
        if inside_labels and len(text) <= 3:
            ax.annotate(  # type: ignore[attr-defined]
                text,
                (x, y),
                ha="center",
                va="center",
                fontsize=font,
                color="black",
                fontweight="bold",
                zorder=7,
            )
        else:
            ax.annotate(  # type: ignore[attr-defined]
                text,
                (x, y),
                xytext=(3, 3),
                textcoords="offset points",
                fontsize=font,
                color="#111827",
                zorder=7,
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
            )


def _draw_robots(
    ax: object,
    instance: Instance,
    colours: list[tuple[float, float, float, float]],
    marker: float,
    name_them: bool,
) -> list[object]:
    """Every robot's start and end; the legend explains the shapes (and, without a plan, which
    colour is which robot)."""
    size = max(marker * 1.1, 8.0)
    shapes = set()
    handles: list[object] = []
    for r, robot in enumerate(instance.robots):
        if robot.end_any:  # no end to draw: the route stops at its last task
            ends = [("s", robot.start, 1.0)]
        elif robot.closed:
            ends = [("*", robot.start, 1.3)]
        else:
            ends = [("s", robot.start, 1.0), ("D", robot.end, 1.0)]
        for shape, (x, y), scale in ends:
            shapes.add(shape)
            ax.plot(  # type: ignore[attr-defined]
                [x],
                [y],
                marker=shape,
                markersize=size * scale,
                color=colours[r],
                markeredgecolor="black",
                markeredgewidth=0.6,
                linestyle="",
                zorder=8,
            )
        if name_them:
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="s",
                    color=colours[r],
                    markeredgecolor="black",
                    linestyle="",
                    markersize=7,
                    label=robot.id,
                )
            )
    meaning = {"s": "robot start", "D": "robot end", "*": "robot start = end (closed tour)"}
    for shape in ("s", "D", "*"):
        if shape in shapes:
            handles.append(
                Line2D(
                    [],
                    [],
                    marker=shape,
                    color="white",
                    markeredgecolor="black",
                    linestyle="",
                    markersize=9 if shape == "*" else 7,
                    label=meaning[shape],
                )
            )
    return handles
