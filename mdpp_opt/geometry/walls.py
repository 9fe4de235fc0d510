"""The exact blocking test of the visibility graph: the ring edges of the tolerance-grown free
region, binned in a uniform grid (step 3 of :mod:`mdpp_opt.geometry.visibility`); a segment
between two points of free space is blocked iff it meets one of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdpp_opt.geometry.freespace import FreeSpace

WALL_CELLS_PER_EDGE = 2.0
"""Grid cells per free-space edge in the exact segment test (few edges per cell)."""


@dataclass(frozen=True, eq=False)
class Walls:
    """The edges of the tolerance-grown free region, binned in a uniform grid.

    A segment between two points of free space leaves the grown region iff it meets one of its
    ring edges: both ends lie at least the tolerance inside it. Testing only the edges in the
    grid cells a segment passes through makes that an exact test whose cost grows with the
    segment's length, not with the size of the map.

    Attributes
    ----------
    ax, ay, bx, by
        Edge end coordinates.
    x0, y0, cell
        Grid origin and cell side.
    nx, ny
        Grid size in cells.
    start, members
        Compressed lists: the edges of cell ``c`` are ``members[start[c]:start[c + 1]]``,
        with cell ``c = iy * nx + ix``.
    busy
        Whether any of cells ``c``, ``c + 1``, ``c + nx``, ``c + nx + 1`` holds an edge.
    """

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    x0: float
    y0: float
    cell: float
    nx: int
    ny: int
    start: np.ndarray
    members: np.ndarray
    busy: np.ndarray

    @classmethod
    def build(cls, free: FreeSpace) -> Walls:
        """Bin the ring edges of ``free.tester``, cut into pieces no longer than a cell, into
        the cells their bounding boxes overlap."""
        rings = [
            np.asarray(ring.coords, dtype=float)
            for polygon in getattr(free.tester, "geoms", [free.tester])
            for ring in (polygon.exterior, *polygon.interiors)
        ]
        a = np.concatenate([r[:-1] for r in rings])
        b = np.concatenate([r[1:] for r in rings])
        lo = np.minimum(a, b).min(axis=0)
        hi = np.maximum(a, b).max(axis=0)
        width = float(max(hi[0] - lo[0], hi[1] - lo[1], free.tolerance))
        # Few edges per cell, and segments cut into few pieces.
        cell = max(width / max(1.0, np.sqrt(WALL_CELLS_PER_EDGE * len(a))), free.tolerance)
        nx = int((hi[0] - lo[0]) // cell) + 1
        ny = int((hi[1] - lo[1]) // cell) + 1
        x0, y0 = float(lo[0]), float(lo[1])
        # Long edges (boundary walls, long diagonals) are cut into cell-long pieces: binned
        # whole, a diagonal would sit in every cell of its bounding box.
        parts = np.maximum(1, np.ceil(np.hypot(*(b - a).T) / cell)).astype(np.intp)
        if parts.max() > 1:
            edge = np.repeat(np.arange(len(a)), parts)
            k = np.arange(len(edge)) - np.repeat(np.cumsum(parts) - parts, parts)
            span = b[edge] - a[edge]
            head = a[edge] + (k / parts[edge])[:, None] * span
            tail = np.where(
                (k + 1 == parts[edge])[:, None],
                b[edge],
                a[edge] + ((k + 1) / parts[edge])[:, None] * span,
            )
            a, b = head, tail
        emin = np.minimum(a, b)
        emax = np.maximum(a, b)
        ix0 = np.clip(((emin[:, 0] - x0) // cell).astype(np.intp), 0, nx - 1)
        ix1 = np.clip(((emax[:, 0] - x0) // cell).astype(np.intp), 0, nx - 1)
        iy0 = np.clip(((emin[:, 1] - y0) // cell).astype(np.intp), 0, ny - 1)
        iy1 = np.clip(((emax[:, 1] - y0) // cell).astype(np.intp), 0, ny - 1)
        wide, tall = ix1 - ix0 + 1, iy1 - iy0 + 1
        count = wide * tall
        edge = np.repeat(np.arange(len(a)), count)
        k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        cx = ix0[edge] + k % wide[edge]
        cy = iy0[edge] + k // wide[edge]
        cells = cy * nx + cx
        order = np.argsort(cells, kind="stable")
        start = np.searchsorted(cells[order], np.arange(nx * ny + 1))
        held = np.pad((np.diff(start) > 0).reshape(ny, nx), ((0, 1), (0, 1)))
        busy = held[:-1, :-1] | held[1:, :-1] | held[:-1, 1:] | held[1:, 1:]
        return cls(
            a[:, 0].copy(),
            a[:, 1].copy(),
            b[:, 0].copy(),
            b[:, 1].copy(),
            x0,
            y0,
            float(cell),
            nx,
            ny,
            start,
            edge[order],
            busy.ravel(),
        )

    def crossed(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each segment ``a[e]`` to ``b[e]`` meets a wall (closed segments).

        Segments are cut into pieces no longer than a cell, tested in rounds from both ends
        inwards (the first piece at each end, then the next one, then two, four, ...): a
        blocked segment usually meets a wall near one of its ends, and leaves the test then.
        """
        hit = np.zeros(len(a), dtype=bool)
        length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        parts = np.maximum(1, np.ceil(length / self.cell)).astype(np.intp)
        # Piece k of a segment is the front half's k-th for k < half, else the back half's
        # (parts - 1 - k)-th; round [low, high) tests the pieces of those ranks in both halves.
        half = (parts + 1) // 2
        alive = np.arange(len(a))
        low, high = 0, 1
        while len(alive):
            total, front_half = parts[alive], half[alive]
            front = np.maximum(np.minimum(high, front_half) - low, 0)
            back = np.maximum(np.minimum(high, total - front_half) - low, 0)
            count = front + back
            seg = np.repeat(alive, count)
            rank = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
            in_front = rank < np.repeat(front, count)
            k = np.where(in_front, low + rank, np.repeat(total - 1 - low + front, count) - rank)
            self._test_pieces(a, b, parts, seg, k, hit)
            alive = alive[(high < front_half) & ~hit[alive]]
            low, high = high, 2 * high
        return hit

    def _test_pieces(
        self,
        a: np.ndarray,
        b: np.ndarray,
        parts: np.ndarray,
        seg: np.ndarray,
        k: np.ndarray,
        hit: np.ndarray,
    ) -> None:
        """Mark in ``hit`` the segments ``seg`` whose piece ``k`` (of ``parts``) meets a wall."""
        f0 = k / parts[seg]
        f1 = (k + 1) / parts[seg]
        ex, ey = b[seg, 0] - a[seg, 0], b[seg, 1] - a[seg, 1]
        px, py = a[seg, 0] + f0 * ex, a[seg, 1] + f0 * ey
        qx, qy = a[seg, 0] + f1 * ex, a[seg, 1] + f1 * ey
        # Pieces no longer than a cell: each lies in at most 2 x 2 cells.
        ix0 = np.clip(((np.minimum(px, qx) - self.x0) // self.cell).astype(np.intp), 0, self.nx - 1)
        ix1 = np.clip(((np.maximum(px, qx) - self.x0) // self.cell).astype(np.intp), 0, self.nx - 1)
        iy0 = np.clip(((np.minimum(py, qy) - self.y0) // self.cell).astype(np.intp), 0, self.ny - 1)
        iy1 = np.clip(((np.maximum(py, qy) - self.y0) // self.cell).astype(np.intp), 0, self.ny - 1)
        # Most cells of a map are open floor: drop the pieces whose 2 x 2 cells hold no wall.
        busy = np.flatnonzero(self.busy[iy0 * self.nx + ix0])
        seg, px, py, qx, qy, ix0, ix1, iy0, iy1 = (
            v[busy] for v in (seg, px, py, qx, qy, ix0, ix1, iy0, iy1)
        )
        for cx, cy in ((ix0, iy0), (ix1, iy0), (ix0, iy1), (ix1, iy1)):
            # The same cell twice (a piece inside one column or row) is tested once.
            fresh = ~hit[seg]
            if cx is ix1:
                fresh &= ix1 != ix0
            if cy is iy1:
                fresh &= iy1 != iy0
            piece = np.flatnonzero(fresh)
            cells = cy[piece] * self.nx + cx[piece]
            first, count = self.start[cells], self.start[cells + 1] - self.start[cells]
            piece_of = np.repeat(piece, count)
            edge = self.members[
                np.repeat(first - (np.cumsum(count) - count), count) + np.arange(count.sum())
            ]
            meets = _segments_meet(
                px[piece_of],
                py[piece_of],
                qx[piece_of],
                qy[piece_of],
                self.ax[edge],
                self.ay[edge],
                self.bx[edge],
                self.by[edge],
            )
            hit[seg[piece_of[meets]]] = True


def _segments_meet(
    px: np.ndarray,
    py: np.ndarray,
    qx: np.ndarray,
    qy: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
) -> np.ndarray:
    """Whether closed segments ``p q`` and ``a b`` share a point (orientation test)."""
    ux, uy = qx - px, qy - py
    o1 = ux * (ay - py) - uy * (ax - px)
    o2 = ux * (by - py) - uy * (bx - px)
    # Most pairs fail the first half of the test: finish it only on the others.
    meets = o1 * o2 <= 0
    k = np.flatnonzero(meets)
    px, py, qx, qy, ax, ay, bx, by = (v[k] for v in (px, py, qx, qy, ax, ay, bx, by))
    vx, vy = bx - ax, by - ay
    o3 = vx * (py - ay) - vy * (px - ax)
    o4 = vx * (qy - ay) - vy * (qx - ax)
    ok = o3 * o4 <= 0
    # All four orientations zero: collinear, and they meet iff their bounding boxes overlap.
    flat = ok & (o1[k] == 0) & (o2[k] == 0)
    if flat.any():
        f = np.flatnonzero(flat)
        ok[f] = (
            (np.minimum(px[f], qx[f]) <= np.maximum(ax[f], bx[f]))
            & (np.minimum(ax[f], bx[f]) <= np.maximum(px[f], qx[f]))
            & (np.minimum(py[f], qy[f]) <= np.maximum(ay[f], by[f]))
            & (np.minimum(ay[f], by[f]) <= np.maximum(py[f], qy[f]))
        )
    meets[k] = ok
    return meets
