"""An occupancy grid as read from a ROS map_server map: cells, placement, and where a point falls.

The grid is a plain value (numpy arrays and numbers, no geometry library objects), so an
:class:`~mdpp_opt.instance.Instance` that names a map still pickles, e.g. to batch workers.

Frames. Image row 0 is the top of the map. Lattice point ``(i, j)`` (``0 <= i <= rows``,
``0 <= j <= cols``) is the corner shared by cells ``(i - 1, j - 1)`` ... ``(i, j)``; in the map's
own frame it lies at ``(j * resolution, (rows - i) * resolution)``, and the map frame (where
terminals and extra obstacles are given, in metres, as in ROS) is that frame rotated by ``yaw``
about the origin and moved to ``(origin_x, origin_y)``: ``origin`` is the pose of the
lower-left cell's lower-left corner. The reader sets that yaw to 0 unless the instance asks for
``"map_yaw": "rotate"``: Nav2's costmap and AMCL ignore the YAML's yaw
(:func:`mdpp_opt.readers.rosmap.read_map`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

FREE = 0
"""Cell state: seen and free (occupancy below ``free_thresh``)."""
OCCUPIED = 1
"""Cell state: occupied (occupancy above ``occupied_thresh``)."""
UNKNOWN = 2
"""Cell state: neither (between the thresholds, or unseen)."""

MODES = ("trinary", "scale", "raw")
"""The map_server modes a YAML's ``mode`` may name."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A map_server occupancy grid, classified cell by cell.

    Attributes
    ----------
    source
        The YAML file as the user named it, joined to the folder of the instance file that
        names it (messages say ``map <basename>``).
    image
        The image file the YAML names, resolved against the YAML's folder.
    resolution
        Metres per cell (positive).
    origin
        ``(x, y, yaw)``: the map-frame pose of the lower-left cell's lower-left corner.
    state
        ``(rows, cols)`` uint8, read-only: :data:`FREE`, :data:`OCCUPIED` or :data:`UNKNOWN`
        per cell, row 0 at the top.
    grey
        ``(rows, cols)`` uint8, read-only: the image as grey levels (RGB averaged, as
        map_server does), for drawing the map under a route.
    mode, negate, occupied_thresh, free_thresh
        The YAML's values (after defaults), kept for reports.
    ignored_yaw
        The YAML's origin yaw when it is ignored, as Nav2 ignores it (``origin`` then has yaw
        0); 0 when the map is rotated by it (``"map_yaw": "rotate"``) or the file's yaw is 0.
    """

    source: str
    image: str
    resolution: float
    origin: tuple[float, float, float]
    state: np.ndarray
    grey: np.ndarray
    mode: str = "trinary"
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    ignored_yaw: float = 0.0

    @property
    def name(self) -> str:
        """The YAML's file name, as error messages cite it."""
        return self.source.replace("\\", "/").rsplit("/", 1)[-1]

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.state.shape[0]), int(self.state.shape[1]))

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1]

    def to_map(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame coordinates of lattice points ``(i, j)`` (fractional indices allowed)."""
        rows = self.shape[0]
        u = j * self.resolution
        v = (rows - i) * self.resolution
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        return x0 + c * u - s * v, y0 + s * u + c * v

    def to_lattice(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional lattice coordinates ``(i, j)`` of map-frame points: the inverse of
        :meth:`to_map`. The cell holding a point is ``(floor(i), floor(j))``."""
        rows = self.shape[0]
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = x - x0, y - y0
        u = (c * dx + s * dy) / self.resolution
        v = (-s * dx + c * dy) / self.resolution
        return rows - v, u

    def corners(self) -> np.ndarray:
        """``(4, 2)`` map-frame corners of the whole image: lower-left, lower-right,
        upper-right, upper-left (counter-clockwise)."""
        import numpy as np

        rows, cols = self.shape
        i = np.array([rows, rows, 0, 0], dtype=float)
        j = np.array([0, cols, cols, 0], dtype=float)
        x, y = self.to_map(i, j)
        return np.column_stack([x, y])
