"""Polishing a route: iterated 2-opt / Or-opt / Lin-Kernighan local search on a symmetric matrix.

OR-Tools' local search pays ``O(k)`` per move on one long route; here a move costs ``O(1)`` to
evaluate (neighbour lists, position array) and ``O(min(L, k - L))`` to apply (the shorter side
of the cycle is reversed), so the rest of the time budget goes much further. See
``models/routing.md`` ("Polishing the route").

The route is handled as a cycle: an open path ``start ... end`` is closed by the arc
``end -> start``, which no move may remove (so the path's ends never change); a closed tour is
the cycle itself. Reversing a stretch of a cycle or the rest of it gives the same cycle, which
is why the shorter side will do; on a symmetric matrix neither changes the length.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from mdpp_opt.ordering.candidates import candidate_lists

SEGMENT_MAX = 3
"""Longest segment Or-opt moves."""

CHAIN_DEPTH = 5
"""Most 2-opt steps in one Lin-Kernighan chain (:meth:`_Search._try_chain`)."""

CHAIN_BREADTH = 3
"""First-step alternatives a Lin-Kernighan chain tries before it gives up on a node."""

KICK_SPAN = 30
"""Most positions in each of the two segments a double-bridge kick swaps above
:data:`GLOBAL_KICK_MAX_NODES` nodes (kept local, so the repair by local search stays local and
cheap)."""

GLOBAL_KICK_MAX_NODES = 1000
"""Up to this many nodes a kick's segments may be up to a third of the route each. Local kicks
cannot undo a bad order of far-apart clusters: TSPLIB pr144 polished from a nearest-neighbour
route for 5 s stayed 3.3% above the optimum with them, 0.03-0.4% with these (2 seeds of 3); on
the random 1,000-task path both measured alike within noise."""

LIST_MAX_NODES = 2500
"""Up to this many nodes the matrix is copied into Python lists (fastest to read)."""

_EPS = 1e-10


def is_symmetric(matrix: np.ndarray) -> bool:
    """``np.allclose(matrix, matrix.T)``, by blocks of rows (no full-size temporaries)."""
    n = len(matrix)
    return all(
        np.allclose(matrix[lo : lo + 512], matrix[:, lo : lo + 512].T) for lo in range(0, n, 512)
    )


def polish(
    matrix: np.ndarray,
    sequence: tuple[int, ...] | list[int],
    *,
    deadline: float = math.inf,
    seed: int = 0,
    max_iterations: int | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_improvement: Callable[[tuple[int, ...], float], None] | None = None,
    offer_interval: float = 0.25,
    symmetric: bool | None = None,
    candidates: list[list[int]] | None = None,
) -> tuple[int, ...]:
    """Shorten ``sequence`` by iterated local search until ``deadline`` or ``max_iterations``.

    Parameters
    ----------
    matrix
        Symmetric float costs (an asymmetric matrix returns ``sequence`` unchanged).
    sequence
        Every node once from start to end; for a closed tour the start appears first and last.
    deadline
        ``time.monotonic()`` at which to stop.
    seed
        Seeds the kicks; with ``max_iterations`` (and no deadline reached) the result repeats.
    max_iterations
        Kicks to try after the first local search (``None``: until the deadline).
    should_stop
        Polled every iteration; ``True`` ends the search with the best route so far.
    on_improvement
        Called with a better route and its length, at most every ``offer_interval`` seconds.
    symmetric
        Whether ``matrix`` is symmetric, when the caller has checked (``None``: check here).
    candidates
        Every node's candidate list, nearest first, when the caller has them (``None``:
        :func:`~mdpp_opt.ordering.candidates.candidate_lists`).

    Returns
    -------
    tuple of int
        A route with the same ends, never longer than ``sequence``.
    """
    original = tuple(int(v) for v in sequence)
    matrix = np.asarray(matrix, dtype=np.float64)
    closed = len(original) > 1 and original[0] == original[-1]
    cycle = list(original[:-1]) if closed else list(original)
    n = len(cycle)
    if n < 8 or not (is_symmetric(matrix) if symmetric is None else symmetric):
        return original
    start, end = original[0], original[-1]
    fixed = None if closed else (start, end)
    search = _Search(matrix, cycle, fixed, candidates)
    rng = np.random.default_rng(seed)
    original_length = _length(matrix, original)

    def stopping() -> bool:
        return time.monotonic() >= deadline or (should_stop is not None and should_stop())

    search.local_search(range(n), stopping)
    best = search.tour[:]
    best_length = search.length()
    last_offer = [time.monotonic()]
    offered = [original_length]

    def report(force: bool = False) -> None:
        if on_improvement is None or best_length >= offered[0] - _EPS:
            return
        now = time.monotonic()
        if force or now - last_offer[0] >= offer_interval:
            last_offer[0] = now
            offered[0] = best_length
            route = _route(best, start, end, closed)
            on_improvement(route, _length(matrix, route))

    report()
    iteration = 0
    span = max(1, (n - 2) // 3 if n <= GLOBAL_KICK_MAX_NODES else min(KICK_SPAN, (n - 2) // 3))
    while max_iterations is None or iteration < max_iterations:
        if stopping():
            break
        iteration += 1
        before = search.current
        touched = search.kick(rng, span)
        if touched is None:
            continue
        search.local_search(touched, stopping)
        if search.current <= before + _EPS:
            if search.current < best_length - _EPS:
                best = search.tour[:]
                best_length = search.current
                report()
            else:
                best = search.tour[:]  # equal length: move on from the new route
        else:
            search.restore(best, before)
    route = _route(best, start, end, closed)
    if _length(matrix, route) > original_length:
        return original
    return route


def _length(matrix: np.ndarray, route: tuple[int, ...]) -> float:
    seq = np.asarray(route, dtype=np.intp)
    return float(matrix[seq[:-1], seq[1:]].sum())


def _route(cycle: list[int], start: int, end: int, closed: bool) -> tuple[int, ...]:
    """The cycle as a sequence from ``start`` (open: away from ``end``, ending at it)."""
    n = len(cycle)
    i = cycle.index(start)
    ordered = cycle[i:] + cycle[:i]
    if closed:
        return (*ordered, start)
    if ordered[1] == end:  # the fixed arc end -> start is then the first arc: walk the other way
        ordered = [ordered[0], *ordered[:0:-1]]
    if ordered[-1] != end or len(ordered) != n:
        raise AssertionError("polish lost the fixed arc")
    return tuple(ordered)


class _Search:
    """A cycle with position array, neighbour lists and don't-look bits."""

    def __init__(
        self,
        matrix: np.ndarray,
        cycle: list[int],
        fixed: tuple[int, int] | None,
        candidates: list[list[int]] | None = None,
    ):
        # The cycle holds every node of the matrix once (the start of a closed tour once too).
        self.n = n = len(cycle)
        if sorted(cycle) != list(range(n)):
            raise ValueError("the route must visit every node of the matrix once")
        # Python lists read fastest one element at a time; beyond a few thousand nodes the
        # full list of lists would take too much memory, and numpy rows serve instead.
        self.d = matrix.tolist() if n <= LIST_MAX_NODES else list(matrix)
        self.near = candidate_lists(matrix) if candidates is None else candidates
        self.tour = list(cycle)
        self.pos = [0] * n
        for i, v in enumerate(cycle):
            self.pos[v] = i
        self.fixed = fixed
        self.current = self.length()
        self.journal: list[tuple[int, int]] | None = None
        """Reversals done since a tentative move began (``None``: not recording)."""

    # -- helpers -------------------------------------------------------------------------------
    def length(self) -> float:
        t, d, n = self.tour, self.d, self.n
        return float(sum(d[t[i]][t[(i + 1) % n]] for i in range(n)))

    def succ(self, v: int) -> int:
        return self.tour[(self.pos[v] + 1) % self.n]

    def pred(self, v: int) -> int:
        return self.tour[self.pos[v] - 1]

    def removable(self, a: int, b: int) -> bool:
        f = self.fixed
        return f is None or not ((a == f[0] and b == f[1]) or (a == f[1] and b == f[0]))

    def _reverse(self, i: int, j: int) -> None:
        """Reverse the stretch of positions ``i .. j`` (forward, wrapping), or the rest."""
        n = self.n
        length = (j - i) % n + 1
        if 2 * length > n:  # the other side is shorter: same cycle, mirrored
            i, j = (j + 1) % n, (i - 1) % n
            length = n - length
        if length < 2:
            return
        if self.journal is not None:
            self.journal.append((i, j))
        self._reverse_positions(i, j, length)

    def _reverse_positions(self, i: int, j: int, length: int) -> None:
        """Reverse positions ``i .. j`` (forward, wrapping; ``length`` of them) in place."""
        n = self.n
        tour, pos = self.tour, self.pos
        if i <= j:
            tour[i : j + 1] = tour[i : j + 1][::-1]
            for q in range(i, j + 1):
                pos[tour[q]] = q
        else:
            for t in range(length // 2):
                a, b = (i + t) % n, (j - t) % n
                tour[a], tour[b] = tour[b], tour[a]
                pos[tour[a]] = a
                pos[tour[b]] = b

    def two_opt(self, u1: int, v1: int, u2: int, v2: int) -> None:
        """Replace the arcs ``{u1, v1}``, ``{u2, v2}`` by ``{u1, u2}``, ``{v1, v2}``.

        The arcs must run the same way round the cycle (``u1 -> v1`` and ``u2 -> v2``, or both
        backwards).
        """
        if self.succ(u1) == v1:
            self._reverse(self.pos[v1], self.pos[u2])
        else:
            self._reverse(self.pos[u1], self.pos[v2])

    # -- local search ----------------------------------------------------------------------------
    def local_search(self, seeds, stopping: Callable[[], bool]) -> None:
        queue = deque(seeds)
        queued = [False] * self.n
        for v in queue:
            queued[v] = True
        count = 0
        while queue:
            count += 1
            if count % 256 == 0 and stopping():
                return
            a = queue.popleft()
            queued[a] = False
            touched = self._improve(a)
            if touched:
                for v in touched:
                    if not queued[v]:
                        queued[v] = True
                        queue.append(v)

    def _improve(self, a: int) -> tuple[int, ...] | None:
        return self._try_two_opt(a) or self._try_or_opt(a) or self._try_chain(a)

    def _try_chain(self, t1: int) -> tuple[int, ...] | None:
        """A Lin-Kernighan chain of up to :data:`CHAIN_DEPTH` 2-opt moves with ``t1`` fixed.

        Remove ``t1 - t2``; join ``t2`` to a near ``t3`` and remove the arc from ``t3`` to the
        neighbour ``t4`` on the side that keeps one cycle when ``t4`` closes to ``t1``. If
        closing ``t4 - t1`` shortens the route, keep it; else, while the running gain (removed
        minus added, without the closing arc) stays positive, go on from ``t2 := t4``. At the
        first step the :data:`CHAIN_BREADTH` best ``t3`` are tried in turn, later only the
        best. A chain that never closes with a gain is undone.
        """
        d = self.d
        for forward in (True, False):
            t2 = self.succ(t1) if forward else self.pred(t1)
            if not self.removable(t1, t2):
                continue
            firsts = self._chain_steps(t1, t2, d[t1][t2], set())
            firsts.sort(reverse=True)
            for _, t3, t4 in firsts[:CHAIN_BREADTH]:
                touched = self._chain_from(t1, t2, t3, t4)
                if touched:
                    return touched
        return None

    def _chain_steps(
        self, t1: int, t2: int, gain: float, added: set[int]
    ) -> list[tuple[float, int, int]]:
        """Next steps ``(gain after removing t3 - t4, t3, t4)`` of a chain at ``t1 .. t2``;
        ``added`` holds ``a * n + b`` for the arcs ``a - b`` (both ways) the chain added."""
        d, tour, pos, n = self.d, self.tour, self.pos, self.n
        fa, fb = self.fixed if self.fixed is not None else (-1, -1)
        forward = tour[(pos[t1] + 1) % n] == t2
        d2 = d[t2]
        steps = []
        for t3 in self.near[t2]:
            g1 = gain - d2[t3]
            if g1 <= _EPS:
                break
            if t3 == t1:
                continue
            t4 = tour[pos[t3] - 1] if forward else tour[(pos[t3] + 1) % n]
            if t4 in (t1, t2) or (t3 == fa and t4 == fb) or (t3 == fb and t4 == fa):
                continue  # the fixed arc stays
            if t3 * n + t4 in added:
                continue  # never remove an arc the chain added
            steps.append((g1 + d[t3][t4], t3, t4))
        return steps

    def _chain_from(self, t1: int, t2: int, t3: int, t4: int) -> tuple[int, ...]:
        """Follow a chain whose first step is ``t2 - t3``, ``t3 - t4`` removed.

        Returns the end nodes of the changed arcs if the route got shorter, else ``()`` (the
        chain undone). A step is only applied when the chain closes with a gain there or goes
        on from it.
        """
        d = self.d
        self.journal = journal = []
        gain = d[t1][t2]
        added: set[int] = set()
        n = self.n
        touched = [t1, t2]
        depth = 0
        while True:
            gain += d[t3][t4] - d[t2][t3]
            closed_gain = gain - d[t4][t1]
            depth += 1
            if closed_gain > _EPS or depth < CHAIN_DEPTH:
                if self.succ(t1) == t2:
                    self.two_opt(t1, t2, t4, t3)
                else:
                    self.two_opt(t2, t1, t3, t4)
                touched += (t3, t4)
            if closed_gain > _EPS:
                self.journal = None
                self.current -= closed_gain
                return tuple(touched)
            if depth >= CHAIN_DEPTH:
                break
            added.update((t2 * n + t3, t3 * n + t2))
            t2 = t4
            steps = self._chain_steps(t1, t2, gain, added)
            if not steps:
                break
            _, t3, t4 = max(steps)
        self.journal = None
        for i, j in reversed(journal):
            self._reverse_positions(i, j, (j - i) % n + 1)
        return ()

    def _try_two_opt(self, a: int) -> tuple[int, ...] | None:
        d, near = self.d, self.near
        da = d[a]
        for forward in (True, False):
            b = self.succ(a) if forward else self.pred(a)
            if not self.removable(a, b):
                continue
            dab = da[b]
            for c in near[a]:
                dac = da[c]
                if dac >= dab - _EPS:
                    break
                e = self.succ(c) if forward else self.pred(c)
                if c == b or e == a or not self.removable(c, e):
                    continue
                gain = dab + d[c][e] - dac - d[b][e]
                if gain > _EPS:
                    # forward: a->b, c->e become a-c, b-e; backward: b->a, e->c likewise.
                    if forward:
                        self.two_opt(a, b, c, e)
                    else:
                        self.two_opt(b, a, e, c)
                    self.current -= gain
                    return (a, b, c, e)
        return None

    def _try_or_opt(self, a: int) -> tuple[int, ...] | None:
        d, near, n = self.d, self.near, self.n
        tour, pos = self.tour, self.pos
        for length in range(1, SEGMENT_MAX + 1):
            if length + 3 > n:
                break
            for forward in (True, False):
                if length == 1 and not forward:
                    continue
                # The segment s1 .. s2 in cycle order, with ``a`` at one end.
                if forward:
                    s1 = a
                    s2 = tour[(pos[a] + length - 1) % n]
                else:
                    s2 = a
                    s1 = tour[(pos[a] - length + 1) % n]
                p = tour[pos[s1] - 1]
                nx = tour[(pos[s2] + 1) % n]
                if not (self.removable(p, s1) and self.removable(s2, nx)):
                    continue
                removal = d[p][s1] + d[s2][nx] - d[p][nx]
                if removal <= _EPS:
                    continue
                first = pos[s1]
                inside = set(tour[(first + q) % n] for q in range(length))
                for end_node, other in ((s1, s2), (s2, s1)):
                    de = d[end_node]
                    for c in near[end_node]:
                        if de[c] >= removal - _EPS:
                            break
                        if c in inside:
                            continue
                        # c next to end_node: insert between (c, succ c) or (pred c, c).
                        for x, y in ((c, self.succ(c)), (self.pred(c), c)):
                            if x in inside or y in inside or not self.removable(x, y):
                                continue
                            if x == c:  # x - end_node ... other - y
                                added = de[c] + d[other][y] - d[x][y]
                                near_x = end_node
                            else:  # x - other ... end_node - c
                                added = d[x][other] + de[c] - d[x][y]
                                near_x = other
                            gain = removal - added
                            if gain > _EPS:
                                self._move_segment(p, s1, s2, nx, x, y, near_x == s1)
                                self.current -= gain
                                return (p, nx, s1, s2, x, y)
        return None

    def _move_segment(self, p: int, s1: int, s2: int, nx: int, x: int, y: int, keep: bool) -> None:
        """Move ``s1 .. s2`` (between ``p`` and ``nx``) between ``x -> y``: ``x s1..s2 y`` when
        ``keep``, else ``x s2..s1 y``. Done as two or three 2-opt moves."""
        self.two_opt(p, s1, x, y)  # p - x, s1 - y
        self.two_opt(p, x, nx, s2)  # p - nx, x - s2: x s2 .. s1 y
        if keep and s1 != s2:
            self.two_opt(x, s2, s1, y)  # x - s1, s2 - y

    # -- kicks ---------------------------------------------------------------------------------
    def kick(self, rng: np.random.Generator, span: int) -> list[int] | None:
        """Segment-local double bridge: swap two short adjacent stretches ``B C`` -> ``C B``."""
        n = self.n
        i = int(rng.integers(n))
        lb = int(rng.integers(1, span + 1))
        lc = int(rng.integers(1, span + 1))
        if lb + lc + 2 > n:
            return None
        tour = self.tour
        cut = [(i + q) % n for q in (0, 1, lb, lb + 1, lb + lc, lb + lc + 1)]
        a, b1, b2, c1, c2, e = (tour[q] for q in cut)
        if not (self.removable(a, b1) and self.removable(b2, c1) and self.removable(c2, e)):
            return None
        d = self.d
        delta = d[a][c1] + d[c2][b1] + d[b2][e] - d[a][b1] - d[b2][c1] - d[c2][e]
        idx = [(i + 1 + q) % n for q in range(lb + lc)]
        values = [tour[q] for q in idx]
        values = values[lb:] + values[:lb]
        pos = self.pos
        for q, v in zip(idx, values, strict=True):
            tour[q] = v
            pos[v] = q
        self.current += delta
        return [a, b1, b2, c1, c2, e]

    def restore(self, tour: list[int], length: float) -> None:
        self.tour = tour[:]
        pos = self.pos
        for q, v in enumerate(self.tour):
            pos[v] = q
        self.current = length
