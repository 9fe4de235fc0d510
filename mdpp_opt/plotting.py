"""Pictures of an instance and its plan (PNG or SVG), drawn with matplotlib's Agg canvas.

The only module that imports matplotlib. It draws on a bare :class:`~matplotlib.figure.Figure`
with an explicit Agg canvas rather than through ``pyplot``, so no GUI backend is ever chosen and
no global figure state is kept between calls (the CLI and tests draw many figures in one process).

What is drawn, back to front: the map image of an occupancy-grid instance (its grey levels,
placed by origin, resolution and yaw), the workspace boundary, the robot's configuration-space
outline (obstacles inflated, boundary shrunk) when it has a radius, the obstacles, the path, the
tasks, then start and end; a route-graph instance shows its edges (arrow heads where they
lead) and nodes instead of obstacles.

Styles scale with the number of tasks so that a 1,000-task map stays
readable: markers shrink, the line thins, tasks are coloured by visiting order and only every
n-th one is labelled.
"""

from __future__ import annotations

import io
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
import shapely
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch
from matplotlib.path import Path as MplPath
from matplotlib.transforms import Affine2D

from mdpp_opt.instance import Instance
from mdpp_opt.occupancy import OccupancyGrid
from mdpp_opt.plan import FleetPlan, Plan
from mdpp_opt.readers.route_graph import RouteGraph

logger = logging.getLogger(__name__)

PATH_GID = "mdpp-path"
"""SVG id of the drawn route, so tools (and tests) can find it in the file."""

MARGIN_GID = "mdpp-margin"
"""SVG id of the shaded robot-radius margin."""

MAP_GID = "mdpp-map"
"""SVG id of the occupancy-grid image drawn under a map instance."""

FIGURE_DPI = 150
"""Resolution of the figures drawn (and of the PNG files written); map images are sized for it."""

FIGURE_FORMATS = (".png", ".svg")

_OBSTACLE = "#6b7280"
_OBSTACLE_EDGE = "#374151"
_INFLATED = "#f3c98b"
_INFLATED_EDGE = "#c47f17"
_BOUNDARY = "#111827"
_PATH = "#1d4ed8"
_TASK = "#f59e0b"
_START = "#16a34a"
_END = "#dc2626"
_GRAPH = "#a3a3a3"
_MAP_ZORDER = 1.0
"""Above the axes' grid lines (0.5), below everything drawn (the boundary is 4.5)."""


@dataclass(frozen=True)
class _Style:
    """Sizes for one density of tasks (points, in typographic points)."""

    marker: float
    line: float
    font: float
    inside_labels: bool
    label_every: int
    arrows: bool


def _style(tasks: int, planned: bool) -> _Style:
    """Choose sizes by the number of tasks: labels inside the markers while they fit."""
    if tasks <= 30:
        return _Style(marker=13, line=2.0, font=7, inside_labels=True, label_every=1, arrows=True)
    if tasks <= 120:
        return _Style(marker=5, line=1.2, font=6, inside_labels=False, label_every=1, arrows=False)
    # Around 20 labels whatever the size, at round steps (10, 20, 50, 100, ...).
    step = _round_step(tasks / 20)
    return _Style(
        marker=2.2 if tasks > 400 else 3.5,
        line=0.5 if tasks > 400 else 0.8,
        font=6,
        inside_labels=False,
        label_every=step if planned else 0,
        arrows=False,
    )


def _round_step(raw: float) -> int:
    magnitude = 10 ** math.floor(math.log10(max(raw, 1)))
    for factor in (1, 2, 5, 10):
        if raw <= factor * magnitude:
            return int(factor * magnitude)
    return int(10 * magnitude)


def plot_instance(instance: Instance, plan: Plan | FleetPlan | None = None) -> Figure:
    """Draw ``instance`` and, if given, ``plan``.

    Parameters
    ----------
    instance
        The map and its terminals.
    plan
        A plan of ``instance``; without one, tasks are labelled by file index (or their id).

    Returns
    -------
    Figure
        A figure with an Agg canvas attached, ready for ``savefig``.
    """
    from mdpp_opt.geometry.freespace import free_space_of

    xmin, ymin, xmax, ymax = _extent(instance, plan)
    width, height = xmax - xmin, ymax - ymin
    aspect = height / width if width > 0 else 1.0
    # The legend sits right of the map and takes about 2.8 in; size the figure so the map's own
    # aspect ratio fills the rest without blank bands above and below.
    map_width = 7.0
    map_height = min(max(map_width * aspect, 3.0), 11.0)
    fig = Figure(figsize=(map_width + 2.8, map_height + 0.9), dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    # A map that is a single point (closed tour, no tasks) still gets a visible window.
    pad = 0.03 * max(width, height) or 1.0
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.tick_params(labelsize=7)
    ax.grid(color="#e5e7eb", linewidth=0.5, zorder=0)
    ax.set_axisbelow(True)

    t = len(instance.tasks)
    style = _style(t, plan is not None)
    handles: list[object] = []

    if instance.grid is not None:
        handles.append(
            Patch(facecolor="#9ca3af", edgecolor="#111827", label=f"map {instance.grid.name}")
        )

    if instance.boundary is not None:
        ring = np.asarray([*instance.boundary, instance.boundary[0]], dtype=float)
        ax.plot(ring[:, 0], ring[:, 1], color=_BOUNDARY, linewidth=1.6, zorder=4.5)
        handles.append(Line2D([], [], color=_BOUNDARY, linewidth=1.6, label="boundary"))

    if instance.robot_radius > 0 and instance.metric == "euclidean":
        free = free_space_of(instance)
        _draw_outline(ax, instance, free.region)
        handles.append(
            Patch(
                facecolor=_INFLATED,
                edgecolor=_INFLATED_EDGE,
                linestyle="--",
                label=f"robot radius {instance.robot_radius:g} margin",
            )
        )

    if instance.graph is not None:
        handles.append(_draw_graph(ax, instance.graph))

    for ring in instance.obstacles:
        ax.fill(
            *np.asarray(ring, dtype=float).T,
            facecolor=_OBSTACLE,
            edgecolor=_OBSTACLE_EDGE,
            linewidth=0.6,
            zorder=4,
        )
    if instance.obstacles:
        handles.append(Patch(facecolor=_OBSTACLE, edgecolor=_OBSTACLE_EDGE, label="obstacle"))

    if instance.fleet:
        from mdpp_opt.plotting_fleet import draw_fleet

        handles.extend(
            draw_fleet(
                ax,
                instance,
                plan,  # type: ignore[arg-type]
                marker=style.marker,
                line=style.line,
                font=style.font,
                inside_labels=style.inside_labels,
                label_every=style.label_every,
                path_gid=PATH_GID,
            )
        )
    else:
        if plan is not None:
            _draw_path(ax, plan, style)
            handles.append(Line2D([], [], color=_PATH, linewidth=style.line, label="path"))
        handles.extend(_draw_tasks(ax, instance, plan, style))
        handles.extend(_draw_terminals(ax, instance, style))

    # "outside" legends are laid out by the constrained layout, so long labels are never cut.
    fig.legend(handles=handles, loc="outside right upper", fontsize=7, frameon=False)
    ax.set_title(_title(instance, plan), fontsize=10)
    if instance.grid is not None:
        # Last: the image's resolution is chosen from the laid-out axes (see _draw_map). It
        # lies below everything by its zorder, not by the order of drawing.
        _draw_map(ax, instance.grid)
    return fig


def render_figure(instance: Instance, plan: Plan | FleetPlan | None, file_format: str) -> bytes:
    """Draw the figure and return the file's bytes, without writing anything.

    Parameters
    ----------
    instance, plan
        As for :func:`plot_instance`.
    file_format
        ``"png"`` or ``"svg"``.

    Raises
    ------
    ValueError
        For any other format.
    """
    if f".{file_format}" not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {FIGURE_FORMATS}, got {file_format!r}")
    fig = plot_instance(instance, plan)
    buffer = io.BytesIO()
    # No timestamps in the files: the same plan gives the same bytes.
    metadata = {"Date": None} if file_format == "svg" else {"Software": "mdpp-opt"}
    # A fixed salt makes the SVG's generated ids, hence the whole file, reproducible.
    with matplotlib.rc_context({"svg.hashsalt": "mdpp-opt"}):
        fig.savefig(buffer, format=file_format, dpi=FIGURE_DPI, metadata=metadata)
    return buffer.getvalue()


def save_figure(
    instance: Instance, plan: Plan | FleetPlan | None, path: str | os.PathLike[str]
) -> None:
    """Draw and write the figure; the format (PNG or SVG) follows the file's extension.

    The file is written atomically, like every other output.
    """
    from mdpp_opt.writers.atomic import write_atomic

    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {FIGURE_FORMATS}, got {suffix!r}")
    logger.info("drawing %s", target)
    write_atomic(target, render_figure(instance, plan, suffix[1:]))


def _extent(instance: Instance, plan: Plan | FleetPlan | None) -> tuple[float, float, float, float]:
    points = [*instance.terminals]
    if instance.grid is not None:
        # A reduced image reaches less than one drawn pixel (about a screen pixel) past these
        # corners (see map_image); the 3 % padding of the limits holds that.
        points.extend(map(tuple, instance.grid.corners()))
    if instance.boundary is not None:
        points.extend(instance.boundary)
    for ring in instance.obstacles:
        points.extend(ring)
    if instance.graph is not None:
        points.extend(map(tuple, instance.graph.xy))
    if isinstance(plan, FleetPlan):
        points.extend(p for route in plan.routes for p in route.path)
    elif plan is not None:
        points.extend(plan.path)
    coords = np.asarray(points, dtype=float)
    (x0, y0), (x1, y1) = coords.min(axis=0), coords.max(axis=0)
    r = instance.robot_radius
    return float(x0 - r), float(y0 - r), float(x1 + r), float(y1 + r)


def map_image(grid: OccupancyGrid, block: int = 1) -> np.ndarray:
    """The grey image to draw for ``grid``, bottom row first, reduced by ``block x block`` cells.

    Each block takes its darkest cell (the block minimum of the grey level, i.e. the maximum of
    the darkness), so a wall one cell thin still shows as a dark pixel instead of averaging
    away or falling between samples. Blocks are counted from the map's lower-left corner (its
    origin), so every whole block lies exactly on its cells; the last block of a row or column
    may hold fewer cells and is drawn whole, so the image reaches less than one block past the
    map's top and right edges.

    Returns
    -------
    numpy.ndarray
        ``(ceil(rows / block), ceil(cols / block))`` uint8 grey levels, row 0 at the bottom.
    """
    grey = np.asarray(grid.grey)[::-1]  # row 0 at the bottom, where the origin is
    if block <= 1:
        return grey
    rows, cols = grey.shape
    reduced = np.minimum.reduceat(grey, np.arange(0, rows, block), axis=0)
    return np.minimum.reduceat(reduced, np.arange(0, cols, block), axis=1)


def map_block(ax: object, grid: OccupancyGrid) -> int:
    """Cells per drawn image pixel along each side, so that one covers at least a screen pixel.

    Matplotlib resamples an ``interpolation="nearest"`` image to the pixels of the output (the
    PNG, and the image embedded in an SVG alike) by picking, for each output pixel, the cell at
    its centre. An image with more cells than the axes have pixels thus loses whole rows and
    columns: thin walls vanish. Reducing it first to about the pixels the axes really show
    (``ax`` laid out at the figure's dpi) keeps them: with ``block`` at least the cells per
    screen pixel, every drawn pixel covers a screen pixel's centre, and :func:`map_image` keeps
    each block's darkest cell. It also spares resampling millions of cells for every file.
    """
    figure = ax.figure  # type: ignore[attr-defined]
    figure.draw_without_rendering()  # the constrained layout: the axes' final size in pixels
    box = ax.get_window_extent()  # type: ignore[attr-defined]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()  # type: ignore[attr-defined]
    if box.width <= 0 or box.height <= 0:
        return 1
    # Equal aspect: both ratios agree up to rounding; the smaller is the safe one.
    pixels_per_metre = min(box.width / abs(x1 - x0), box.height / abs(y1 - y0))
    cells_per_pixel = 1.0 / (grid.resolution * pixels_per_metre)
    return math.ceil(cells_per_pixel) if cells_per_pixel > 1 else 1


def _draw_map(ax: object, grid: OccupancyGrid) -> None:
    """The map's grey image under everything, placed by the grid's origin, resolution and yaw."""
    block = map_block(ax, grid)
    image = map_image(grid, block)
    x0, y0, yaw = grid.origin
    size = grid.resolution * block
    limits = ax.get_xlim(), ax.get_ylim()  # type: ignore[attr-defined]
    drawn = ax.imshow(  # type: ignore[attr-defined]
        image,
        cmap="gray",
        vmin=0,
        vmax=255,
        origin="lower",
        extent=(x0, x0 + image.shape[1] * size, y0, y0 + image.shape[0] * size),
        interpolation="nearest",
        zorder=_MAP_ZORDER,
    )
    if yaw:
        # The extent is the map's own (unrotated) frame; turn it about the origin into the map
        # frame, as map_server places the image.
        rotation = Affine2D().rotate_around(x0, y0, yaw)
        drawn.set_transform(rotation + ax.transData)  # type: ignore[attr-defined]
    drawn.set_gid(MAP_GID)
    # imshow widens the limits to its unrotated extent; the limits set hold everything drawn.
    ax.set_xlim(*limits[0])  # type: ignore[attr-defined]
    ax.set_ylim(*limits[1])  # type: ignore[attr-defined]


def _draw_outline(ax: object, instance: Instance, region: object) -> None:
    """Shade what the robot's centre cannot reach: inflated obstacles and the wall margin.

    With a boundary the shaded area is the workspace minus free space, so margins of obstacles
    that touch the wall are shaded too; without one it is the free region's holes (its exterior
    is then a far-away box, which is not drawn).
    """
    alpha = 1.0
    if instance.grid is not None:
        # A map: shade the image minus free space, see-through so the map shows under it.
        workspace = shapely.Polygon(instance.grid.corners())
        if instance.boundary is not None:
            workspace = workspace.intersection(shapely.Polygon(instance.boundary))
        blocked = workspace.difference(region)
        alpha = 0.45
    elif instance.boundary is not None:
        blocked = shapely.Polygon(instance.boundary).difference(region)
    else:
        pieces = [g for g in getattr(region, "geoms", [region]) if isinstance(g, shapely.Polygon)]
        blocked = shapely.MultiPolygon(
            [shapely.Polygon(hole) for piece in pieces for hole in piece.interiors]
        )
    shapes = [g for g in getattr(blocked, "geoms", [blocked]) if isinstance(g, shapely.Polygon)]
    for shape in shapes:
        if shape.is_empty:
            continue
        patch = PathPatch(
            _compound_path(shape),
            facecolor=_INFLATED,
            edgecolor=_INFLATED_EDGE,
            linestyle="--",
            linewidth=0.6,
            alpha=alpha,
            zorder=3,
        )
        patch.set_gid(MARGIN_GID)
        ax.add_patch(patch)  # type: ignore[attr-defined]


def _draw_graph(ax: object, graph: RouteGraph) -> object:
    """The route graph's edges, faint, each with a small arrow head at its end (one-way
    corridors show one head, two-way ones a head at each end); its nodes as dots."""
    from matplotlib.collections import LineCollection

    segments = np.stack([graph.xy[graph.tails], graph.xy[graph.heads]], axis=1)
    ax.add_collection(  # type: ignore[attr-defined]
        LineCollection(segments, colors=_GRAPH, linewidths=0.9, zorder=2)
    )
    heads = segments[:, 1] - 0.12 * (segments[:, 1] - segments[:, 0])
    ax.quiver(  # type: ignore[attr-defined]
        heads[:, 0],
        heads[:, 1],
        segments[:, 1, 0] - heads[:, 0],
        segments[:, 1, 1] - heads[:, 1],
        angles="xy",
        scale_units="xy",
        scale=1,
        color=_GRAPH,
        width=0.002,
        headwidth=5,
        headlength=6,
        zorder=2,
    )
    ax.scatter(*graph.xy.T, s=6, color=_GRAPH, zorder=2.1)  # type: ignore[attr-defined]
    return Line2D([], [], color=_GRAPH, linewidth=0.9, label=f"route graph {graph.name}")


def _compound_path(polygon: shapely.Polygon) -> MplPath:
    """A matplotlib path of a polygon with holes (holes wound the other way, so left unfilled)."""
    oriented = shapely.geometry.polygon.orient(polygon, sign=1.0)
    rings = [oriented.exterior, *oriented.interiors]
    return MplPath.make_compound_path(
        *(MplPath(np.asarray(ring.coords, dtype=float), closed=True) for ring in rings)
    )


def _draw_path(ax: object, plan: Plan, style: _Style) -> None:
    xy = np.asarray(plan.path, dtype=float)
    (line,) = ax.plot(  # type: ignore[attr-defined]
        xy[:, 0],
        xy[:, 1],
        color=_PATH,
        linewidth=style.line,
        solid_joinstyle="round",
        solid_capstyle="round",
        alpha=0.9,
        zorder=5,
    )
    line.set_gid(PATH_GID)
    if style.arrows:
        for leg in plan.legs:
            _arrow_on_longest_segment(ax, np.asarray(leg.path, dtype=float), style)


def _arrow_on_longest_segment(ax: object, xy: np.ndarray, style: _Style) -> None:
    """One arrowhead per leg, mid-way along its longest straight piece: shows the direction."""
    if len(xy) < 2:
        return
    steps = np.diff(xy, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    k = int(np.argmax(lengths))
    if lengths[k] == 0:
        return
    middle = xy[k] + 0.5 * steps[k]
    tip = middle + 0.01 * steps[k]
    ax.annotate(  # type: ignore[attr-defined]
        "",
        xy=tip,
        xytext=middle,
        arrowprops={
            "arrowstyle": "-|>",
            "color": _PATH,
            "lw": 0,
            "mutation_scale": 9 + 3 * style.line,
        },
        zorder=5,
    )


def _draw_tasks(
    ax: object, instance: Instance, plan: Plan | FleetPlan | None, style: _Style
) -> list[object]:
    t = len(instance.tasks)
    if t == 0:
        return []
    xy = np.asarray(instance.task_points, dtype=float)
    handles: list[object] = []
    if plan is not None:
        rank = np.empty(t, dtype=int)
        rank[list(plan.order)] = np.arange(1, t + 1)
    else:
        rank = np.arange(t)
    coloured = plan is not None and not style.inside_labels
    if coloured:
        # Colour shows the order where numbers no longer fit: early tasks dark, late ones light.
        drawn = ax.scatter(  # type: ignore[attr-defined]
            xy[:, 0],
            xy[:, 1],
            c=rank,
            cmap="plasma",
            s=style.marker**2,
            edgecolors="none",
            zorder=6,
        )
        colorbar = ax.figure.colorbar(  # type: ignore[attr-defined]
            drawn, ax=ax, shrink=0.5, pad=0.01, location="bottom", aspect=40
        )
        colorbar.set_label("visiting order", fontsize=7)
        colorbar.ax.tick_params(labelsize=6)
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                linestyle="",
                color="#a21caf",
                markersize=5,
                label="task (colour: visiting order)",
            )
        )
    else:
        ax.scatter(  # type: ignore[attr-defined]
            xy[:, 0],
            xy[:, 1],
            s=style.marker**2,
            color=_TASK,
            edgecolors="#7c2d12" if style.inside_labels else "none",
            linewidths=0.6,
            zorder=6,
        )
        if plan is not None:
            what = "number: visiting order"
        elif any(task.id is not None for task in instance.tasks):
            what = "label: id, else file index"
        else:
            what = "number: file index"
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                linestyle="",
                color=_TASK,
                markersize=6,
                label=f"task ({what})" if style.label_every else "task",
            )
        )
    if style.label_every:
        _label_tasks(ax, instance, xy, rank, plan is not None, style)
    return handles


def _label_tasks(
    ax: object,
    instance: Instance,
    xy: np.ndarray,
    rank: np.ndarray,
    planned: bool,
    style: _Style,
) -> None:
    for i, (x, y) in enumerate(xy):
        r = int(rank[i])
        if planned and r % style.label_every and style.label_every > 1:
            continue
        if planned:
            text = str(r)
        else:
            task_id = instance.tasks[i].id
            text = task_id if task_id is not None else str(i)
        if style.inside_labels and len(text) <= 3:
            ax.annotate(  # type: ignore[attr-defined]
                text,
                (x, y),
                ha="center",
                va="center",
                fontsize=style.font,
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
                fontsize=style.font,
                color="#111827",
                zorder=7,
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
            )


def _draw_terminals(ax: object, instance: Instance, style: _Style) -> list[object]:
    size = max(style.marker * 1.1, 8.0)
    sx, sy = instance.start
    if instance.closed:
        ax.plot(  # type: ignore[attr-defined]
            [sx],
            [sy],
            marker="*",
            markersize=size * 1.3,
            color=_START,
            markeredgecolor="black",
            markeredgewidth=0.6,
            linestyle="",
            zorder=8,
        )
        return [
            Line2D(
                [],
                [],
                marker="*",
                color=_START,
                markeredgecolor="black",
                linestyle="",
                markersize=9,
                label="start = end (closed tour)",
            )
        ]
    ex, ey = instance.end
    ax.plot(  # type: ignore[attr-defined]
        [sx],
        [sy],
        marker="s",
        markersize=size,
        color=_START,
        markeredgecolor="black",
        markeredgewidth=0.6,
        linestyle="",
        zorder=8,
    )
    if instance.end_any:  # no end to draw: the route stops at its last task
        return [
            Line2D(
                [],
                [],
                marker="s",
                color=_START,
                markeredgecolor="black",
                linestyle="",
                markersize=7,
                label="start (end: any, the route stops at its last task)",
            )
        ]
    ax.plot(  # type: ignore[attr-defined]
        [ex],
        [ey],
        marker="D",
        markersize=size,
        color=_END,
        markeredgecolor="black",
        markeredgewidth=0.6,
        linestyle="",
        zorder=8,
    )
    return [
        Line2D(
            [],
            [],
            marker="s",
            color=_START,
            markeredgecolor="black",
            linestyle="",
            markersize=7,
            label="start",
        ),
        Line2D(
            [],
            [],
            marker="D",
            color=_END,
            markeredgecolor="black",
            linestyle="",
            markersize=7,
            label="end",
        ),
    ]


def _title(instance: Instance, plan: Plan | FleetPlan | None) -> str:
    t = len(instance.tasks)
    head = f"{instance.name}: {t} task{'s' if t != 1 else ''}"
    if plan is None:
        return head
    if isinstance(plan, FleetPlan):
        m = len(plan.routes)
        return (
            f"{head}, {m} robot{'s' if m != 1 else ''}, makespan {plan.makespan:.6g},"
            f" total {plan.length:.6g} ({plan.solver}, {plan.status})"
        )
    return f"{head}, length {plan.length:.6g} ({plan.solver}, {plan.status})"


__all__ = [
    "FIGURE_DPI",
    "FIGURE_FORMATS",
    "MAP_GID",
    "MARGIN_GID",
    "PATH_GID",
    "map_block",
    "map_image",
    "plot_instance",
    "save_figure",
]
