"""The compiled inner loops of the route polish: 2-opt, Or-opt, Lin-Kernighan chains, kicks.

:mod:`mdpp_opt.ordering.search.polish` drives these; the moves, their order and the acceptance rule
are written down in ``models/routing.md`` ("Polishing the route"). Everything here works on
numpy arrays so that numba can compile it (``cache=True``: once per installation, then loaded
from the cache, see :mod:`mdpp_opt.numba_cache`); the entry points release the GIL, so runs in
separate threads use separate cores. Nothing is compiled at import: :func:`warm_up` compiles
(or loads) everything in a background thread, started by the routing solver as soon as it
knows it will polish, so the compile overlaps OR-Tools' first phase; :func:`ready` waits for it
no longer than the caller's deadline allows:

``tour``, ``pos``
    The cycle (``tour[q]`` is the node at position ``q``) and its inverse (``pos[v]``).
``d``
    The symmetric costs: an ``(n, n)`` float matrix, or the packed geodesics of a task list
    too long for one (:func:`mdpp_opt.geometry.geodesic_kernel.pack`, each arc computed on
    demand, exactly); :func:`_arc` reads either, and numba compiles the kernel once for each.
``near``
    ``(n, m)`` candidate lists, nearest first, padded with ``-1``.
``fa``, ``fb``
    The fixed arc (``end``, ``start``) no move may remove; ``-1, -1`` for a closed tour.
``work``
    A :func:`workspace`: the queue of nodes to look at (don't-look bits), the journal of the
    reversals a tentative chain made, the arcs it added, and scratch lists.

A move returns the number of nodes it wrote to ``work.touched`` (``0``: no move) and its gain.
"""

from __future__ import annotations

import threading
import time
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload

from mdpp_opt import numba_cache  # noqa: F401 - before any kernel: sets numba's cache location
from mdpp_opt.geometry import geodesic_kernel

EPS = 1e-10
"""Gains at or below this are no gains (float noise)."""

SEGMENT_MAX = 3
"""Longest segment Or-opt moves."""

CHAIN_BREADTH = 3
"""First-step alternatives a Lin-Kernighan chain tries before it gives up on a node."""


class Workspace(NamedTuple):
    """Preallocated arrays the kernel works in (see the module docstring)."""

    queue: np.ndarray
    """Ring buffer of nodes to look at; ``queue_state`` holds its head and size."""
    queue_state: np.ndarray
    queued: np.ndarray
    """Whether each node is in the queue (the complement of its don't-look bit)."""
    journal: np.ndarray
    """``(depth + 1, 2)`` reversals (positions ``i .. j``) of the chain being tried."""
    journal_size: np.ndarray
    """Reversals in ``journal``; ``-1`` when none is being recorded."""
    added: np.ndarray
    """Arcs the chain added, as ``a * n + b`` both ways round."""
    touched: np.ndarray
    """End nodes of the arcs the last move changed."""
    first_gain: np.ndarray
    first_t3: np.ndarray
    first_t4: np.ndarray
    step_gain: np.ndarray
    step_t3: np.ndarray
    step_t4: np.ndarray
    scratch: np.ndarray
    """``n`` nodes, for the kicks' rotation."""


def workspace(n: int, m: int, depth: int) -> Workspace:
    """Arrays for ``n`` nodes, candidate lists of ``m`` and chains of up to ``depth`` steps."""
    return Workspace(
        queue=np.zeros(n, dtype=np.int64),
        queue_state=np.zeros(2, dtype=np.int64),
        queued=np.zeros(n, dtype=np.bool_),
        journal=np.zeros((depth + 1, 2), dtype=np.int64),
        journal_size=np.full(1, -1, dtype=np.int64),
        added=np.zeros(2 * depth + 2, dtype=np.int64),
        touched=np.zeros(2 * depth + 8, dtype=np.int64),
        first_gain=np.zeros(max(m, 1)),
        first_t3=np.zeros(max(m, 1), dtype=np.int64),
        first_t4=np.zeros(max(m, 1), dtype=np.int64),
        step_gain=np.zeros(max(m, 1)),
        step_t3=np.zeros(max(m, 1), dtype=np.int64),
        step_t4=np.zeros(max(m, 1), dtype=np.int64),
        scratch=np.zeros(n, dtype=np.int64),
    )


# -- the costs -------------------------------------------------------------------------------
def _arc(d, a, b):
    """The cost of arc ``a -> b``: ``d[a, b]`` for a matrix, else computed from the packed
    geodesics (only ever called from compiled code, through the overload below)."""
    return d[a, b] if d.ndim == 2 else geodesic_kernel.arc(d, a, b)


@overload(_arc)
def _arc_compiled(d, a, b):
    # Not inlined: an inlined body takes a reference to ``d`` at every use, which costs more
    # than the lookup itself; a call borrows it.
    if d.ndim == 2:
        return lambda d, a, b: d[a, b]
    return lambda d, a, b: geodesic_kernel.arc(d, a, b)


# -- the cycle -------------------------------------------------------------------------------
@njit(cache=True)
def _succ(tour, pos, v):
    q = pos[v] + 1
    return tour[0] if q == tour.shape[0] else tour[q]


@njit(cache=True)
def _pred(tour, pos, v):
    q = pos[v] - 1
    return tour[tour.shape[0] - 1] if q < 0 else tour[q]


@njit(cache=True)
def _removable(a, b, fa, fb):
    return not ((a == fa and b == fb) or (a == fb and b == fa))


@njit(cache=True, nogil=True)
def cycle_length(d, tour):
    """Length of the cycle ``tour``."""
    n = tour.shape[0]
    total = 0.0
    for q in range(n - 1):
        total += _arc(d, tour[q], tour[q + 1])
    return total + _arc(d, tour[n - 1], tour[0])


@njit(cache=True)
def _reverse_positions(tour, pos, i, j, length):
    """Reverse positions ``i .. j`` (forward, wrapping; ``length`` of them) in place."""
    n = tour.shape[0]
    a, b = i, j
    for _ in range(length // 2):
        va, vb = tour[a], tour[b]
        tour[a], tour[b] = vb, va
        pos[vb], pos[va] = a, b
        a += 1
        if a == n:
            a = 0
        b -= 1
        if b < 0:
            b = n - 1


@njit(cache=True)
def _reverse(tour, pos, i, j, journal, journal_size):
    """Reverse the stretch of positions ``i .. j`` (forward, wrapping), or the rest of the cycle
    when that is shorter (the same cycle, mirrored); recorded while a chain is tried."""
    n = tour.shape[0]
    length = (j - i) % n + 1
    if 2 * length > n:
        i, j = (j + 1) % n, (i - 1) % n
        length = n - length
    if length < 2:
        return
    size = journal_size[0]
    if size >= 0:
        journal[size, 0] = i
        journal[size, 1] = j
        journal_size[0] = size + 1
    _reverse_positions(tour, pos, i, j, length)


@njit(cache=True)
def _two_opt(tour, pos, u1, v1, u2, v2, journal, journal_size):
    """Replace the arcs ``{u1, v1}``, ``{u2, v2}`` by ``{u1, u2}``, ``{v1, v2}``; the arcs run
    the same way round the cycle (``u1 -> v1`` and ``u2 -> v2``, or both backwards)."""
    if _succ(tour, pos, u1) == v1:
        _reverse(tour, pos, pos[v1], pos[u2], journal, journal_size)
    else:
        _reverse(tour, pos, pos[u1], pos[v2], journal, journal_size)


# -- moves -----------------------------------------------------------------------------------
@njit(cache=True)
def _try_two_opt(d, near, tour, pos, fa, fb, a, work):
    for forward in (True, False):
        b = _succ(tour, pos, a) if forward else _pred(tour, pos, a)
        if not _removable(a, b, fa, fb):
            continue
        dab = _arc(d, a, b)
        for r in range(near.shape[1]):
            c = near[a, r]
            if c < 0:
                break
            dac = _arc(d, a, c)
            if dac >= dab - EPS:
                break
            e = _succ(tour, pos, c) if forward else _pred(tour, pos, c)
            if c == b or e == a or not _removable(c, e, fa, fb):
                continue
            gain = dab + _arc(d, c, e) - dac - _arc(d, b, e)
            if gain > EPS:
                # forward: a->b, c->e become a-c, b-e; backward: b->a, e->c likewise.
                if forward:
                    _two_opt(tour, pos, a, b, c, e, work.journal, work.journal_size)
                else:
                    _two_opt(tour, pos, b, a, e, c, work.journal, work.journal_size)
                t = work.touched
                t[0], t[1], t[2], t[3] = a, b, c, e
                return 4, gain
    return 0, 0.0


@njit(cache=True)
def _move_segment(tour, pos, p, s1, s2, nx, x, y, keep, work):
    """Move ``s1 .. s2`` (between ``p`` and ``nx``) between ``x -> y``: ``x s1..s2 y`` when
    ``keep``, else ``x s2..s1 y``. Done as two or three 2-opt moves."""
    j, js = work.journal, work.journal_size
    _two_opt(tour, pos, p, s1, x, y, j, js)  # p - x, s1 - y
    _two_opt(tour, pos, p, x, nx, s2, j, js)  # p - nx, x - s2: x s2 .. s1 y
    if keep and s1 != s2:
        _two_opt(tour, pos, x, s2, s1, y, j, js)  # x - s1, s2 - y


@njit(cache=True)
def _try_or_opt(d, near, tour, pos, fa, fb, a, work):
    n = tour.shape[0]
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
            p = _pred(tour, pos, s1)
            nx = _succ(tour, pos, s2)
            if not (_removable(p, s1, fa, fb) and _removable(s2, nx, fa, fb)):
                continue
            removal = _arc(d, p, s1) + _arc(d, s2, nx) - _arc(d, p, nx)
            if removal <= EPS:
                continue
            first = pos[s1]
            for side in range(2):
                end_node, other = (s1, s2) if side == 0 else (s2, s1)
                for r in range(near.shape[1]):
                    c = near[end_node, r]
                    if c < 0 or _arc(d, end_node, c) >= removal - EPS:
                        break
                    if (pos[c] - first) % n < length:
                        continue  # inside the segment
                    # c next to end_node: insert between (c, succ c) or (pred c, c).
                    for option in range(2):
                        if option == 0:
                            x, y = c, _succ(tour, pos, c)
                        else:
                            x, y = _pred(tour, pos, c), c
                        if (pos[x] - first) % n < length or (pos[y] - first) % n < length:
                            continue
                        if not _removable(x, y, fa, fb):
                            continue
                        if x == c:  # x - end_node ... other - y
                            added = _arc(d, end_node, c) + _arc(d, other, y) - _arc(d, x, y)
                            near_x = end_node
                        else:  # x - other ... end_node - c
                            added = _arc(d, x, other) + _arc(d, end_node, c) - _arc(d, x, y)
                            near_x = other
                        gain = removal - added
                        if gain > EPS:
                            _move_segment(tour, pos, p, s1, s2, nx, x, y, near_x == s1, work)
                            t = work.touched
                            t[0], t[1], t[2], t[3], t[4], t[5] = p, nx, s1, s2, x, y
                            return 6, gain
    return 0, 0.0


@njit(cache=True)
def _chain_steps(d, near, tour, pos, fa, fb, t1, t2, gain, nadded, work, out_gain, out_t3, out_t4):
    """Next steps of a chain at ``t1 .. t2``: ``(gain after removing t3 - t4, t3, t4)`` written
    to the ``out_`` arrays; returns how many."""
    n = tour.shape[0]
    forward = _succ(tour, pos, t1) == t2
    count = 0
    for r in range(near.shape[1]):
        t3 = near[t2, r]
        if t3 < 0:
            break
        g1 = gain - _arc(d, t2, t3)
        if g1 <= EPS:
            break
        if t3 == t1:
            continue
        t4 = _pred(tour, pos, t3) if forward else _succ(tour, pos, t3)
        if t4 in (t1, t2) or not _removable(t3, t4, fa, fb):
            continue  # the fixed arc stays
        code = t3 * n + t4
        seen = False
        for q in range(nadded):
            if work.added[q] == code:
                seen = True  # never remove an arc the chain added
                break
        if seen:
            continue
        out_gain[count] = g1 + _arc(d, t3, t4)
        out_t3[count] = t3
        out_t4[count] = t4
        count += 1
    return count


@njit(cache=True)
def _chain_from(d, near, tour, pos, fa, fb, t1, t2, t3, t4, depth_max, work):
    """Follow a chain whose first step is ``t2 - t3``, ``t3 - t4`` removed; a step is applied
    only when the chain closes with a gain there or goes on from it. A chain that never closes
    with a gain is undone from the journal."""
    n = tour.shape[0]
    journal, journal_size = work.journal, work.journal_size
    journal_size[0] = 0
    gain = _arc(d, t1, t2)
    nadded = 0
    touched = work.touched
    touched[0], touched[1] = t1, t2
    count = 2
    depth = 0
    while True:
        gain += _arc(d, t3, t4) - _arc(d, t2, t3)
        closed_gain = gain - _arc(d, t4, t1)
        depth += 1
        if closed_gain > EPS or depth < depth_max:
            if _succ(tour, pos, t1) == t2:
                _two_opt(tour, pos, t1, t2, t4, t3, journal, journal_size)
            else:
                _two_opt(tour, pos, t2, t1, t3, t4, journal, journal_size)
            touched[count], touched[count + 1] = t3, t4
            count += 2
        if closed_gain > EPS:
            journal_size[0] = -1
            return count, closed_gain
        if depth >= depth_max:
            break
        work.added[nadded] = t2 * n + t3
        work.added[nadded + 1] = t3 * n + t2
        nadded += 2
        t2 = t4
        steps = _chain_steps(
            d, near, tour, pos, fa, fb, t1, t2, gain, nadded, work,
            work.step_gain, work.step_t3, work.step_t4,
        )  # fmt: skip
        if steps == 0:
            break
        best = 0
        for q in range(1, steps):
            if work.step_gain[q] > work.step_gain[best]:
                best = q
        t3, t4 = work.step_t3[best], work.step_t4[best]
    for r in range(journal_size[0] - 1, -1, -1):
        i, j = journal[r, 0], journal[r, 1]
        _reverse_positions(tour, pos, i, j, (j - i) % n + 1)
    journal_size[0] = -1
    return 0, 0.0


@njit(cache=True)
def _try_chain(d, near, tour, pos, fa, fb, t1, depth, work):
    """A Lin-Kernighan chain of up to ``depth`` 2-opt moves with ``t1`` fixed.

    Remove ``t1 - t2``; join ``t2`` to a near ``t3`` and remove the arc from ``t3`` to the
    neighbour ``t4`` on the side that keeps one cycle when ``t4`` closes to ``t1``. If closing
    ``t4 - t1`` shortens the route, keep it; else, while the running gain (removed minus added,
    without the closing arc) stays positive, go on from ``t2 := t4``. At the first step the
    :data:`CHAIN_BREADTH` best ``t3`` are tried in turn, later only the best.
    """
    if depth == 0:
        return 0, 0.0
    for forward in (True, False):
        t2 = _succ(tour, pos, t1) if forward else _pred(tour, pos, t1)
        if not _removable(t1, t2, fa, fb):
            continue
        firsts = _chain_steps(
            d, near, tour, pos, fa, fb, t1, t2, _arc(d, t1, t2), np.int64(0), work,
            work.first_gain, work.first_t3, work.first_t4,
        )  # fmt: skip
        gains = work.first_gain
        for _ in range(min(firsts, CHAIN_BREADTH)):
            q = 0  # the best first step not tried yet (tried ones are set to -inf)
            for r in range(1, firsts):
                if gains[r] > gains[q]:
                    q = r
            gains[q] = -np.inf
            count, gain = _chain_from(
                d, near, tour, pos, fa, fb, t1, t2, work.first_t3[q], work.first_t4[q], depth, work
            )
            if count:
                return count, gain
    return 0, 0.0


# -- local search and kicks ------------------------------------------------------------------
@njit(cache=True)
def push(work, v):
    """Put ``v`` in the queue of nodes to look at (clear its don't-look bit)."""
    if work.queued[v]:
        return
    work.queued[v] = True
    n = work.queue.shape[0]
    state = work.queue_state
    work.queue[(state[0] + state[1]) % n] = v
    state[1] += 1


@njit(cache=True, nogil=True)
def local_search(d, near, tour, pos, fa, fb, depth, work, max_steps):
    """Improve from the queued nodes until none improves, or for ``max_steps`` nodes: 2-opt,
    else Or-opt, else a chain of up to ``depth`` steps.

    Returns the total gain and whether the queue is empty (a local optimum).
    """
    n = tour.shape[0]
    state = work.queue_state
    total = 0.0
    steps = 0
    while state[1] > 0 and steps < max_steps:
        steps += 1
        a = work.queue[state[0]]
        state[0] = (state[0] + 1) % n
        state[1] -= 1
        work.queued[a] = False
        count, gain = _try_two_opt(d, near, tour, pos, fa, fb, a, work)
        if count == 0:
            count, gain = _try_or_opt(d, near, tour, pos, fa, fb, a, work)
        if count == 0:
            count, gain = _try_chain(d, near, tour, pos, fa, fb, a, depth, work)
        if count:
            total += gain
            for q in range(count):
                push(work, work.touched[q])
    return total, state[1] == 0


@njit(cache=True)
def _kick(d, tour, pos, fa, fb, i, lb, lc, work):
    """Double bridge: swap the stretches ``B`` (``lb`` long) and ``C`` (``lc``) that follow
    position ``i``: ``a B C e`` -> ``a C B e``. Returns the change in length, or NaN when the
    kick would remove the fixed arc (nothing is changed then)."""
    n = tour.shape[0]
    if lb + lc + 2 > n:
        return np.nan
    a = tour[i]
    b1 = tour[(i + 1) % n]
    b2 = tour[(i + lb) % n]
    c1 = tour[(i + lb + 1) % n]
    c2 = tour[(i + lb + lc) % n]
    e = tour[(i + lb + lc + 1) % n]
    if not (_removable(a, b1, fa, fb) and _removable(b2, c1, fa, fb) and _removable(c2, e, fa, fb)):
        return np.nan
    added = _arc(d, a, c1) + _arc(d, c2, b1) + _arc(d, b2, e)
    delta = added - _arc(d, a, b1) - _arc(d, b2, c1) - _arc(d, c2, e)
    scratch = work.scratch
    total = lb + lc
    for q in range(total):
        scratch[q] = tour[(i + 1 + (q + lb) % total) % n]
    for q in range(total):
        p = (i + 1 + q) % n
        tour[p] = scratch[q]
        pos[scratch[q]] = p
    t = work.touched
    t[0], t[1], t[2], t[3], t[4], t[5] = a, b1, b2, c1, c2, e
    return delta


@njit(cache=True)
def _copy(src, dst):
    """``dst[:] = src`` for arrays of one length. (The slice assignment compiles a shape check
    whose error message formats tuples: about 2 of the kernel's 10 seconds of compile.)"""
    for q in range(src.shape[0]):
        dst[q] = src[q]


@njit(cache=True, nogil=True)
def kicks(d, near, tour, pos, fa, fb, depth, work, draws, best, state):
    """Iterated local search: for each row ``(i, lb, lc)`` of ``draws``, kick, repair by local
    search, and keep the result if it is no longer than before (else go back to ``best``).

    ``state`` is ``[current length, best length]``; ``best`` the best cycle (equal to ``tour``
    between kicks). Returns how many kicks found a shorter cycle.
    """
    n = tour.shape[0]
    better = 0
    for r in range(draws.shape[0]):
        before = state[0]
        delta = _kick(d, tour, pos, fa, fb, draws[r, 0], draws[r, 1], draws[r, 2], work)
        if np.isnan(delta):
            continue
        for q in range(6):
            push(work, work.touched[q])
        gain, _ = local_search(d, near, tour, pos, fa, fb, depth, work, np.iinfo(np.int64).max)
        current = before + delta - gain
        if current <= before + EPS:
            state[0] = current
            _copy(tour, best)
            if current < state[1] - EPS:
                state[1] = current
                better += 1
        else:
            _copy(best, tour)
            for q in range(n):
                pos[tour[q]] = q
            state[0] = before
    return better


def _compile(sparse: bool = False) -> None:
    """Compile every entry point (or load it from numba's cache) on a tiny problem, with the
    argument types the polish uses (a first compile takes :data:`COMPILE_SECONDS`, a load from
    the cache about 0.3 s); ``sparse``: for costs given as geodesics rather than a matrix."""
    n = 9
    angles = 2 * np.pi * np.arange(n) / n
    points = np.column_stack([np.cos(angles), np.sin(angles)])
    d = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
    d.flags.writeable = False  # as Problem.cost is: numba compiles read-only arrays apart
    near = np.argsort(d + np.diag(np.full(n, np.inf)), axis=1)[:, :3].astype(np.int64)
    costs = geodesic_kernel.open_floor(points) if sparse else d
    tour = (np.arange(n, dtype=np.int64) * 4) % n  # 0 4 8 3 7 ...: far from the circle
    pos = np.empty(n, dtype=np.int64)
    pos[tour] = np.arange(n)
    work = workspace(n, near.shape[1], 2)
    for v in range(n):
        push(work, v)
    local_search(costs, near, tour, pos, -1, -1, 2, work, 100)
    state = np.full(2, cycle_length(costs, tour))
    draws = np.array([[0, 1, 2]], dtype=np.int64)
    kicks(costs, near, tour, pos, -1, -1, 2, work, draws, tour.copy(), state)


COMPILE_SECONDS = {False: 7.0, True: 8.5}
"""CPU seconds a first compile takes (matrix costs, geodesic costs) on these machines with an
empty numba cache (``benchmarks/startup.py`` measures it); a load from the cache takes about
0.3 s. What :func:`seconds_left` estimates from."""

CACHE_LOAD_SECONDS = 0.5
"""Longer than a load from numba's cache takes: a kernel not ready by then is compiling."""


class _Warm(NamedTuple):
    done: threading.Event
    threads: list[threading.Thread]
    failures: list[BaseException]
    started: list[float]


_warm = {kind: _Warm(threading.Event(), [], [], []) for kind in (False, True)}
_warm_lock = threading.Lock()


def warm_up(sparse: bool = False) -> None:
    """Start compiling (or loading) the kernel in a background thread; return at once.

    Idempotent: later calls, and calls once it is ready, do nothing. ``sparse``: the kernel
    for geodesic costs (:mod:`mdpp_opt.geometry.geodesic_kernel`) instead of a matrix.
    """
    warm = _warm[sparse]
    with _warm_lock:
        if warm.threads:
            return

        def work() -> None:
            try:
                _compile(sparse)
            except BaseException as exc:  # re-raised by ready() in the caller's thread
                warm.failures.append(exc)
            finally:
                warm.done.set()

        thread = threading.Thread(target=work, name="mdpp-polish-compile", daemon=True)
        warm.threads.append(thread)
        warm.started.append(time.monotonic())
        thread.start()


def seconds_left(sparse: bool = False) -> float:
    """About how many seconds the compile started by :func:`warm_up` still needs (at least
    one; :data:`COMPILE_SECONDS` when it has not started)."""
    warm = _warm[sparse]
    if warm.done.is_set():
        return 0.0
    elapsed = time.monotonic() - warm.started[0] if warm.started else 0.0
    return max(1.0, COMPILE_SECONDS[sparse] - elapsed)


def ready(timeout: float | None = None, sparse: bool = False) -> bool:
    """Whether the kernel is compiled, waiting up to ``timeout`` seconds (``None``: until it
    is); starts :func:`warm_up` if nobody has.

    Raises
    ------
    BaseException
        Whatever the compile raised.
    """
    warm_up(sparse)
    warm = _warm[sparse]
    done = warm.done.wait(timeout)
    if done and warm.failures:
        raise warm.failures[0]
    return done
