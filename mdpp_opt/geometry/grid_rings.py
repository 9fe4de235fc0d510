"""The outline stage of the occupancy-grid extraction (:mod:`mdpp_opt.geometry.grid`): the free
cells' boundary traced as rings along the cell edges, the one-sided simplification that only
ever adds blocked area, and the repair that keeps the simplified rings' topology the exact
rings' (``models/grid.md``, steps 4 and 5). Rings are ``(n, 2)`` arrays in planar padded
lattice coordinates ``(x, y) = (j, -i)``."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

SIMPLIFY_DEPTH = 1.0
"""Cells of free space a simplifying chord may cut off, at most (the error bound)."""


def trace_rings(
    keep: np.ndarray, component: np.ndarray | None = None
) -> tuple[list[np.ndarray], list[int]]:
    """Outlines of the ``keep`` cells along cell edges, free space on the left.

    ``keep`` is padded (its frame is never kept) and free of corner contacts. Returns the rings
    as ``(n, 2)`` float arrays of corners in planar lattice coordinates ``(x, y) = (j, -i)``
    (padded indices), and for each ring the component label of the cells it bounds (0 without
    ``component``).
    """
    a, b = keep[:-1, :-1], keep[:-1, 1:]
    c, d = keep[1:, :-1], keep[1:, 1:]
    odd = (a ^ b ^ c ^ d).astype(bool)
    vi, vj = np.nonzero(odd)  # row-major: the next corner east is the next one here
    if not len(vi):
        return [], []
    av, bv, cv, dv = a[vi, vj], b[vi, vj], c[vi, vj], d[vi, vj]
    east = bv & ~dv
    west = cv & ~av
    south = dv & ~cv
    count = len(vi)
    index = np.arange(count)
    by_column = np.lexsort((vi, vj))
    column_rank = np.empty(count, dtype=np.int64)
    column_rank[by_column] = index
    successor = np.where(east, index + 1, index - 1)
    down = by_column[np.minimum(column_rank + 1, count - 1)]
    up = by_column[np.maximum(column_rank - 1, 0)]
    vertical = ~(east | west)
    successor = np.where(vertical, np.where(south, down, up), successor)
    # Vertex (vi, vj) of the cut arrays is lattice point (vi + 1, vj + 1) of the padded grid.
    xs = (vj + 1).astype(float)
    ys = -(vi + 1).astype(float)
    cell_i = np.where(east | (vertical & ~south), vi, vi + 1)
    cell_j = np.where(east | south, vj + 1, vj)
    labels = component[cell_i, cell_j] if component is not None else np.zeros(count, int)
    seen = bytearray(count)
    successor_list = successor.tolist()
    walk: list[int] = []
    heads: list[int] = []
    for first in range(count):
        if seen[first]:
            continue
        heads.append(len(walk))
        at = first
        while True:
            walk.append(at)
            seen[at] = 1
            at = successor_list[at]
            if at == first:
                break
    order = np.asarray(walk)
    corners = np.column_stack([xs[order], ys[order]])
    bounds = [*heads, len(walk)]
    rings = [corners[bounds[k] : bounds[k + 1]] for k in range(len(heads))]
    return rings, labels[order[heads]].astype(int).tolist()


def simplify_rings(
    rings: list[np.ndarray], depth: float, protected: np.ndarray | None = None
) -> list[np.ndarray]:
    """One-sided Douglas-Peucker: rings that only ever lose free space, and at most ``depth``.

    Each ring (free space on its left) is cut at its first vertex and the vertex farthest from
    it into two chains. A chain ``p_a .. p_b`` is replaced by its chord when every vertex lies
    on the chord's right (blocked) side or on it, none farther than ``depth``, and no point of
    ``protected`` lies within ``|p_b - p_a| / 2 + depth`` of the chord's midpoint (the cut-off
    area lies within that ball); otherwise it is split at the vertex farthest on the free side,
    or else at the deepest one, and both halves are tried again. All chains of all rings are
    handled together, one level of the recursion per round of numpy operations.
    """
    if not rings:
        return []
    tree = None
    if protected is not None and len(protected):
        from scipy.spatial import cKDTree

        tree = cKDTree(protected)
    # Every ring followed by a copy of its first vertex, all in one array.
    lengths = np.array([len(r) for r in rings], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths + 1)[:-1]])
    flat = np.concatenate(rings)
    ring_of = np.repeat(np.arange(len(rings)), lengths)
    points = np.empty((len(flat) + len(rings), 2))
    slot = np.arange(len(flat)) + ring_of  # each ring shifted by the copies before it
    points[slot] = flat
    points[offsets + lengths] = flat[offsets - np.arange(len(rings))]
    # The vertex farthest from the first one (the first of equals), per ring.
    far_d = np.sum((flat - points[offsets][ring_of]) ** 2, axis=1)
    starts = offsets - np.arange(len(rings))
    best = np.maximum.reduceat(far_d, starts)
    local = np.arange(len(flat)) - starts[ring_of]
    far = np.minimum.reduceat(np.where(far_d == best[ring_of], local, len(flat)), starts)
    keep = np.zeros(len(points), bool)
    a = np.concatenate([offsets, offsets + far])
    b = np.concatenate([offsets + far, offsets + lengths])
    keep[a] = keep[b] = True
    spans = list(zip(offsets.tolist(), lengths.tolist(), strict=True))
    while len(a):
        inner = b - a - 1
        open_ = inner > 0
        a, b, inner = a[open_], b[open_], inner[open_]
        if not len(a):
            break
        starts = np.concatenate([[0], np.cumsum(inner)[:-1]])
        chain = np.repeat(np.arange(len(a)), inner)
        at = np.arange(int(inner.sum())) - np.repeat(starts, inner) + np.repeat(a + 1, inner)
        chord = points[b] - points[a]
        length = np.hypot(chord[:, 0], chord[:, 1])
        rel = points[at] - points[a][chain]
        # Signed distance from the chord's line: positive on the left (free) side.
        side = (chord[chain, 0] * rel[:, 1] - chord[chain, 1] * rel[:, 0]) / length[chain]
        left = np.maximum.reduceat(side, starts)
        deep = np.maximum.reduceat(-side, starts)
        accept = (left <= 1e-9) & (deep <= depth)
        if tree is not None and accept.any():
            middle = (points[a] + points[b]) / 2
            which = np.flatnonzero(accept)
            near = tree.query_ball_point(
                middle[which], length[which] / 2 + depth, return_length=True
            )
            accept[which[np.asarray(near) > 0]] = False
        split = ~accept
        if not split.any():
            break
        score = np.where(left[chain] > 1e-9, side, -side)
        best = np.maximum.reduceat(score, starts)
        candidate = np.where(score == best[chain], at, np.iinfo(np.int64).max)
        pivot = np.minimum.reduceat(candidate, starts)[split]
        keep[pivot] = True
        a, b = np.concatenate([a[split], pivot]), np.concatenate([pivot, b[split]])
    return [points[o : o + n][keep[o : o + n]] for o, n in spans]


def untangle_rings(
    rings: list[np.ndarray], simplified: list[np.ndarray]
) -> tuple[list[np.ndarray], int]:
    """The simplified rings, with the exact outline back wherever simplification tangled them.

    Exact rings are simple and never touch one another (corner contacts are separated). A
    simplified ring goes back to its exact outline when it is not simple (its chords met
    across a narrow gap), when it meets another ring (chords of two rings across a one-cell
    corridor: the corridor would be cut), or when another ring lies in the area its chords cut
    off; only the stretches under the chords to blame go back when they can be found
    (:func:`_restore_chords`), the whole ring otherwise. The rest then form a valid polygon
    with the topology of the exact one: every component stays one piece, so no corridor is
    cut and no terminal cut off. Repeated until none is left (a stretch put back may meet
    another's chord); every round adds vertices, so it ends.

    Returns
    -------
    tuple
        The rings, and how many had stretches put back.
    """
    current = list(simplified)
    changed = np.array([len(c) < len(r) for r, c in zip(rings, simplified, strict=True)])
    if not changed.any():
        return current, 0
    exact_lines = _linear_rings(rings)
    lines = exact_lines.copy()
    usable = np.array([len(c) >= 3 for c in current])
    # A shell flattened to a line is dropped (a component of a few cells, no terminal).
    lines[~usable] = None
    moved = np.flatnonzero(changed & usable)
    if len(moved):
        lines[moved] = _linear_rings([current[k] for k in moved])
    firsts = shapely.points(np.asarray([r[0] for r in rings]))
    reverted: set[int] = set()
    for _ in range(sum(len(r) for r in rings)):
        moved = np.flatnonzero(changed & usable)
        if not len(moved):
            break
        mine = lines[moved]
        bad = set(moved[~shapely.is_simple(mine)].tolist())
        kept = np.flatnonzero(usable)
        tree = shapely.STRtree(lines[kept])
        left, right = tree.query(mine, predicate="intersects")
        other = kept[right]
        cross = moved[left] != other
        bad.update(moved[left[cross]].tolist())
        bad.update(k for k in other[cross].tolist() if changed[k])
        if not bad:
            # The rings are simple and apart now: their cut-off areas are polygons, and a
            # ring wholly inside one of them has its first vertex (kept by simplification)
            # there.
            bad = _swallowing(mine, exact_lines[moved], moved, firsts, kept)
        if not bad:
            break
        points_tree = shapely.STRtree(firsts[kept])
        for k in sorted(bad):
            ring = _restore_chords(rings[k], current[k], k, tree, kept, points_tree)
            if len(ring) == len(current[k]):
                # Only exact stretches to blame (a chord of the other ring's is): give up
                # simplifying this one, so every round adds vertices and the loop ends.
                ring = rings[k]
            current[k] = ring
            lines[k] = _linear_rings([ring])[0]
            changed[k] = len(ring) < len(rings[k])
            reverted.add(k)
    return current, len(reverted)


def _restore_chords(
    ring: np.ndarray,
    simple: np.ndarray,
    index: int,
    tree: shapely.STRtree,
    kept: np.ndarray,
    points_tree: shapely.STRtree,
) -> np.ndarray:
    """``simple`` (a simplification of ``ring``) with the exact vertices back under every chord
    that meets another ring or a non-adjacent chord of its own, or whose cut-off area holds
    another ring's first vertex; the exact ring when no chord is found to blame.

    ``tree`` holds the current rings ``kept`` (ring ``index`` among them), ``points_tree``
    their first vertices in the same order.
    """
    where = {(float(x), float(y)): k for k, (x, y) in enumerate(ring.tolist())}
    at = np.array([where[(float(x), float(y))] for x, y in simple.tolist()])
    n = len(simple)
    ends = np.append(at[1:], len(ring))
    chords = shapely.linestrings(np.stack([simple, np.roll(simple, -1, axis=0)], axis=1))
    blame = np.zeros(n, bool)
    # Chords meeting another ring.
    c, r = tree.query(chords, predicate="intersects")
    blame[c[kept[r] != index]] = True
    # Chords meeting a chord of their own ring other than their two neighbours.
    c1, c2 = shapely.STRtree(chords).query(chords, predicate="intersects")
    gap = np.abs(c1 - c2)
    blame[c1[(gap > 1) & (gap < n - 1)]] = True
    # Chords whose cut-off area (the exact stretch closed by the chord) holds another ring.
    cut = np.flatnonzero(ends - at > 1)
    if len(cut):
        closed = np.concatenate([ring, ring[:1]])
        bays = shapely.polygons(_linear_rings([closed[at[k] : ends[k] + 1] for k in cut.tolist()]))
        b, p = points_tree.query(bays, predicate="contains")
        blame[cut[b[kept[p] != index]]] = True
    if not blame.any():
        return ring
    keep = np.zeros(len(ring), bool)
    keep[at] = True
    for k in np.flatnonzero(blame).tolist():
        keep[at[k] : ends[k]] = True
    return ring[keep]


def _swallowing(
    mine: np.ndarray, exact: np.ndarray, moved: np.ndarray, firsts: np.ndarray, kept: np.ndarray
) -> set[int]:
    """The rings ``moved`` (simplified ``mine``, exact ``exact``) whose cut-off area holds the
    first vertex of another ring of ``kept``: inside one outline and not the other (rings that
    do not meet). Point-in-polygon on prepared polygons: GEOS's overlay of a long ring with
    its simplification (thousands of bays) takes seconds."""
    simplified, original = shapely.polygons(mine), shapely.polygons(exact)
    tree = shapely.STRtree(firsts[kept])
    bad: set[int] = set()
    for k, (a, b) in enumerate(zip(simplified, original, strict=True)):
        near = np.union1d(tree.query(a), tree.query(b))
        near = near[kept[near] != moved[k]]
        if not len(near):
            continue
        xy = shapely.get_coordinates(firsts[kept[near]])
        shapely.prepare(a)
        shapely.prepare(b)
        one = shapely.contains_xy(a, xy[:, 0], xy[:, 1])
        other = shapely.contains_xy(b, xy[:, 0], xy[:, 1])
        if (one != other).any():
            bad.add(int(moved[k]))
    return bad


def _linear_rings(rings: list[np.ndarray]) -> np.ndarray:
    """Closed rings as an array of LinearRings, built in one call."""
    coords = np.concatenate(rings)
    index = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return shapely.linearrings(coords, indices=index)


def _same_components(
    region: BaseGeometry, exact: BaseGeometry, terminals: np.ndarray
) -> tuple[BaseGeometry, bool]:
    """``region``, with a component of ``exact`` put back whole where the terminals in it do
    not all lie in one piece of ``region``: a guard, as :func:`untangle_rings` keeps the
    topology and the terminals' patches join both alike.

    Returns
    -------
    tuple
        The region, and whether any component was put back.
    """
    exact_parts = list(getattr(exact, "geoms", [exact]))
    region_parts = list(getattr(region, "geoms", [region]))
    points = shapely.points(np.asarray(terminals, dtype=float))

    def holders(parts: list[BaseGeometry]) -> np.ndarray:
        """``(parts, terminals)``: which part holds which terminal (prepared, vectorised:
        a part may have tens of thousands of holes and there may be as many terminals)."""
        held = np.zeros((len(parts), len(points)), bool)
        for k, part in enumerate(parts):
            shapely.prepare(part)
            held[k] = shapely.intersects(part, points)
        return held

    in_exact, in_region = holders(exact_parts), holders(region_parts)
    wrong = []
    for e, mine in enumerate(in_exact):
        if not mine.any():
            continue
        # One piece of the region must hold every terminal of this component.
        if not in_region[:, mine].all(axis=1).any():
            wrong.append(e)
    if not wrong:
        return region, False
    inside = shapely.STRtree(np.asarray(exact_parts, dtype=object)).query(
        shapely.point_on_surface(np.asarray(region_parts, dtype=object)), predicate="within"
    )
    drop = set(inside[0][np.isin(inside[1], wrong)].tolist())
    kept = [p for k, p in enumerate(region_parts) if k not in drop]
    return _polygonal(shapely.union_all([*kept, *(exact_parts[e] for e in wrong)])), True


def _neighbours(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All rings' vertices concatenated, and for each the index of its ring predecessor and
    successor (cyclically within its ring)."""
    lengths = np.array([len(r) for r in rings], dtype=np.int64)
    points = np.concatenate(rings) if rings else np.empty((0, 2))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]) if len(lengths) else lengths
    index = np.arange(len(points))
    nxt, prv = index + 1, index - 1
    occupied = lengths > 0
    ends = (starts + lengths - 1)[occupied]
    nxt[ends] = starts[occupied]
    prv[starts[occupied]] = ends
    return points, prv, nxt


def _reflex_total(rings: list[np.ndarray]) -> int:
    """Vertices where a ring turns right: free-space corners a shortest path can bend at
    (rings of fewer than three vertices have none)."""
    rings = [r for r in rings if len(r) >= 3]
    if not rings:
        return 0
    points, prv, nxt = _neighbours(rings)
    before, after = points - points[prv], points[nxt] - points
    turn = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    return int(np.count_nonzero(turn < 0))


def _signed_areas(rings: list[np.ndarray]) -> np.ndarray:
    """Signed area of every ring (positive: counter-clockwise)."""
    if not rings:
        return np.empty(0)
    points, _, nxt = _neighbours(rings)
    x, y = points[:, 0], points[:, 1]
    twice = x * y[nxt] - x[nxt] * y
    ring_of = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return 0.5 * np.bincount(ring_of, weights=twice, minlength=len(rings))


def _polygonal(geometry: BaseGeometry) -> BaseGeometry:
    """Only the polygons of ``geometry`` (an intersection may leave lines and points)."""
    parts = [g for g in getattr(geometry, "geoms", [geometry]) if isinstance(g, shapely.Polygon)]
    parts += [
        p
        for g in getattr(geometry, "geoms", [])
        if isinstance(g, shapely.MultiPolygon)
        for p in g.geoms
    ]
    if len(parts) == 1:
        return parts[0]
    return shapely.MultiPolygon(parts)
