"""Figures of map instances: the occupancy grid's image is drawn under the route, in place.

The grids are built directly (no map reader needed): grey 230 for free cells, 0 for the
marked ones, so a drawn cell is told apart from the white figure around it. Robot radius 0 and
terminals in free cells keep the figures independent of how free space treats the grid.
"""

from __future__ import annotations

import base64
import io
import math
import re

import numpy as np
import pytest
from PIL import Image

from mdpp_opt.instance import Instance, Task
from mdpp_opt.occupancy import FREE, OCCUPIED, OccupancyGrid
from mdpp_opt.plan import Plan
from mdpp_opt.plotting import MAP_GID, map_block, map_image, plot_instance, render_figure

FREE_GREY = 230


def make_grid(
    rows: int,
    cols: int,
    origin: tuple[float, float, float],
    resolution: float,
    dark: list[tuple[int, int]] = (),  # type: ignore[assignment]
    dark_columns: list[int] = (),  # type: ignore[assignment]
) -> OccupancyGrid:
    grey = np.full((rows, cols), FREE_GREY, dtype=np.uint8)
    state = np.full((rows, cols), FREE, dtype=np.uint8)
    for i, j in dark:
        grey[i, j], state[i, j] = 0, OCCUPIED
    for j in dark_columns:
        grey[:, j], state[:, j] = 0, OCCUPIED
    grey.setflags(write=False)
    state.setflags(write=False)
    return OccupancyGrid("maps/test.yaml", "maps/test.pgm", resolution, origin, state, grey)


def cell_centre(grid: OccupancyGrid, i: float, j: float) -> tuple[float, float]:
    """Map-frame centre of cell ``(i, j)`` (row 0 at the top)."""
    x, y = grid.to_map(np.array([i + 0.5]), np.array([j + 0.5]))
    return float(x[0]), float(y[0])


def map_instance(grid: OccupancyGrid) -> Instance:
    """Start, a task and end on free cells near three corners of the image."""
    rows, cols = grid.shape
    start = cell_centre(grid, rows - 1, 0)
    task = cell_centre(grid, rows - 1, cols - 1)
    end = cell_centre(grid, 0, cols - 1)
    return Instance("map-test", start, end, (Task(task),), grid=grid)


class Rendered:
    """A PNG of the figure with the map-frame -> pixel mapping that drew it."""

    def __init__(self, instance: Instance, plan: Plan | None = None) -> None:
        self.fig = plot_instance(instance, plan)
        (self.ax,) = [a for a in self.fig.axes if a.get_title()]
        buffer = io.BytesIO()
        # The figure's own dpi, so that its transforms (laid out by this very save) apply.
        self.fig.savefig(buffer, format="png", dpi=self.fig.dpi)
        self.pixels = np.asarray(Image.open(buffer).convert("L"))

    def at(self, x: float, y: float) -> int:
        px, py = self.ax.transData.transform((x, y))
        return int(self.pixels[self.pixels.shape[0] - 1 - int(py), int(px)])


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 0.3])
def test_the_dark_cell_is_drawn_where_the_grid_puts_it(yaw: float) -> None:
    grid = make_grid(10, 20, (2.0, -1.0, yaw), 0.5, dark=[(2, 5)])
    rendered = Rendered(map_instance(grid))
    assert rendered.at(*cell_centre(grid, 2, 5)) < 40
    # Its neighbours, its mirror images (rows or columns flipped) and a far cell are free.
    for i, j in [(2, 6), (3, 5), (1, 5), (7, 5), (2, 14), (5, 10)]:
        assert abs(rendered.at(*cell_centre(grid, i, j)) - FREE_GREY) <= 3, (i, j)
    # Just outside the image there is only the white figure.
    assert rendered.at(*cell_centre(grid, 4, -0.9)) == 255
    assert rendered.at(*cell_centre(grid, 9.9, 8)) == 255


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 0.3, -2.5])
def test_the_axes_hold_the_whole_image_and_every_terminal(yaw: float) -> None:
    grid = make_grid(10, 20, (2.0, -1.0, yaw), 0.5)
    instance = map_instance(grid)
    (ax,) = [a for a in plot_instance(instance).axes if a.get_title()]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for x, y in [*grid.corners(), *instance.terminals]:
        assert x0 < x < x1 and y0 < y < y1


def test_the_image_lies_under_everything_and_keeps_its_grey_levels() -> None:
    grid = make_grid(10, 20, (0.0, 0.0, 0.0), 1.0, dark=[(0, 0)])
    instance = map_instance(grid)
    path = (instance.start, instance.tasks[0].xy, instance.end)
    plan = Plan(instance.name, "hand", "feasible", 28.0, None, (0,), path, ())
    (ax,) = [a for a in plot_instance(instance, plan).axes if a.get_title()]
    (image,) = ax.images
    assert image.get_gid() == MAP_GID
    assert image.get_clim() == (0, 255) and image.get_cmap().name == "gray"
    assert image.get_interpolation() == "nearest"
    others = [*ax.lines, *ax.collections, *ax.patches, *ax.texts]
    assert others and all(image.get_zorder() < artist.get_zorder() for artist in others)
    np.testing.assert_array_equal(image.get_array(), grid.grey[::-1])


def test_svg_embeds_the_map_image() -> None:
    grid = make_grid(10, 20, (2.0, -1.0, math.pi / 2), 0.5, dark=[(2, 5)])
    svg = render_figure(map_instance(grid), None, "svg").decode()
    assert "<image" in svg and f'id="{MAP_GID}"' in svg


def test_an_instance_without_a_map_draws_no_image() -> None:
    instance = Instance("plain", (0.0, 0.0), (1.0, 1.0), (Task((0.5, 0.5)),))
    (ax,) = [a for a in plot_instance(instance).axes if a.get_title()]
    assert not ax.images


def test_block_reduction_keeps_the_darkest_cell() -> None:
    grid = make_grid(5, 7, (0.0, 0.0, 0.0), 1.0, dark=[(0, 6), (4, 0)])
    reduced = map_image(grid, 3)
    # Bottom row first; blocks from the lower-left corner: rows 4..2, 1..0; columns 0..2, 3..5, 6.
    assert reduced.shape == (2, 3)
    np.testing.assert_array_equal(reduced, [[0, FREE_GREY, FREE_GREY], [FREE_GREY, FREE_GREY, 0]])
    np.testing.assert_array_equal(map_image(grid, 1), grid.grey[::-1])


def test_a_large_map_is_reduced_fast_and_thin_walls_stay_visible() -> None:
    # 12 million cells of 5 cm, far more than the figure's pixels; walls one cell wide at
    # columns of every phase modulo the block size.
    walls = [1201, 1602, 2003, 2404, 2805]
    grid = make_grid(3000, 4000, (-10.0, 5.0, 0.0), 0.05, dark_columns=walls)
    instance = map_instance(grid)
    rendered = Rendered(instance)
    block = map_block(rendered.ax, grid)
    assert block >= 3
    for j in walls:
        for i in (300, 1500, 2700):
            x, y = cell_centre(grid, i, j)
            px, py = rendered.ax.transData.transform((x, y))
            row = rendered.pixels[rendered.pixels.shape[0] - 1 - int(py)]
            assert row[int(px) - 2 : int(px) + 3].min() < 40, (i, j)
    # The SVG embeds the image at the figure's resolution: small, and every wall in it.
    svg = render_figure(instance, None, "svg")
    assert len(svg) < 500_000
    (data,) = re.findall(rb'xlink:href="data:image/png;base64,([^"]+)"', svg)
    embedded = np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("L"))
    height, width = embedded.shape
    assert width <= 1.1 * math.ceil(4000 / block)
    for j in walls:
        x = int((j + 0.5) / 4000 * width)
        assert embedded[height // 2, x - 2 : x + 3].min() < 40, j
