"""The compiled search of the fleet routing solver: moves within and between routes, ruin and
recreate, and the iterated search that uses them.

:mod:`mdpp_opt.ordering.fleet.search` drives these in batches; the moves and the acceptance rule
are written down in ``models/fleet.md`` ("Routing, moves between routes, and the lower bound").
Everything works on numpy arrays so that numba can compile it (``cache=True``; the cache
location is the polish kernel's, :mod:`mdpp_opt.ordering.search.polish_kernel`); the entry points
release the GIL, so two lanes in two threads use two cores. Nothing is compiled at import:
:func:`~mdpp_opt.ordering.fleet.warm.warm_up` compiles (or loads) in a background thread,
:func:`~mdpp_opt.ordering.fleet.warm.ready` waits for it.

The routes (:class:`Routes`)
    ``seq[r, :cnt[r]]`` is route ``r`` from its start to its end (a closed tour's start first
    and last); ``cum[r, i]`` the length from the start to position ``i`` and ``length[r]`` the
    whole route's; ``rt[v]``, ``ix[v]`` the route and position of node ``v`` (``rt = -1`` for a
    task taken out by a ruin; a closed tour's start has ``ix = 0``).
``d``
    The float costs, symmetric or not (the moves that reverse a stretch of a route on the
    assumption that its length does not change run only when ``symmetric``).
``near``
    Every node's candidate neighbours (tasks and route ends), padded with ``-1``.
``limit``
    Each route's length limit with its tolerance (``inf`` without one).
``objective``
    :data:`MAKESPAN` (``(longest, total)`` lexicographically) or :data:`TOTAL`.

A move is made only when it keeps every limit and improves the objective (:func:`_accepts`);
what "improves" means is the one objective rule (:mod:`mdpp_opt.ordering.objective`), of which
:func:`ties` and :func:`improves` are the compiled copy (tested equal), with one more condition:
a move never raises the longest route, so that makespans within a tie cannot creep upwards.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from mdpp_opt.ordering.search import polish_kernel  # noqa: F401 - sets numba's cache location

TIE = 1e-5
""":data:`mdpp_opt.ordering.objective.TIE`, restated here (tested equal): numba's cache checks
only this file, so a constant read from another module would stay compiled at its old value."""

EPS = 1e-10
"""Insertion costs closer than this are equal to the recreate (float noise); the comparison of
solutions is :func:`improves`."""

MAKESPAN = 0
TOTAL = 1

SEGMENT_MAX = 3
"""Longest stretch of a route that relocate and exchange move at once."""


class Routes(NamedTuple):
    """A fleet solution in the arrays the kernel works on (see the module docstring)."""

    seq: np.ndarray
    cnt: np.ndarray
    cum: np.ndarray
    length: np.ndarray
    rt: np.ndarray
    ix: np.ndarray


class Work(NamedTuple):
    """Scratch arrays of one search lane."""

    queue: np.ndarray
    """Ring buffer of tasks the local search looks at; ``queue_state`` holds head and size."""
    queue_state: np.ndarray
    queued: np.ndarray
    tmp: np.ndarray
    """``(3, cap)`` rows to build new routes in."""
    touched: np.ndarray
    """End nodes of the arcs the last move changed."""
    removed: np.ndarray
    """Tasks taken out by the last ruin."""
    ruined: np.ndarray
    rng: np.ndarray
    """The lane's xorshift64* state (one ``uint64``)."""


def routes_arrays(size: int, routes: list[tuple[int, ...]], cost: np.ndarray) -> Routes:
    """The :class:`Routes` of ``routes`` over a ``size``-node matrix ``cost``."""
    m = len(routes)
    cap = max(2, size + 2)
    s = Routes(
        seq=np.zeros((m, cap), dtype=np.int64),
        cnt=np.zeros(m, dtype=np.int64),
        cum=np.zeros((m, cap)),
        length=np.zeros(m),
        rt=np.full(size, -1, dtype=np.int64),
        ix=np.zeros(size, dtype=np.int64),
    )
    for r, route in enumerate(routes):
        s.seq[r, : len(route)] = route
        s.cnt[r] = len(route)
        reindex(cost, s, r)
    return s


def workspace(size: int, cap: int, seed: int) -> Work:
    """Scratch arrays for ``size`` nodes and routes of up to ``cap`` positions."""
    state = np.random.default_rng(seed).integers(1, 2**63 - 1, dtype=np.int64)
    return Work(
        queue=np.zeros(size, dtype=np.int64),
        queue_state=np.zeros(2, dtype=np.int64),
        queued=np.zeros(size, dtype=np.bool_),
        tmp=np.zeros((3, cap), dtype=np.int64),
        touched=np.zeros(16, dtype=np.int64),
        removed=np.zeros(size, dtype=np.int64),
        ruined=np.zeros(size, dtype=np.bool_),
        rng=np.array([state], dtype=np.uint64),
    )


def as_routes(s: Routes) -> list[tuple[int, ...]]:
    """The routes held in ``s``, as tuples of nodes."""
    return [tuple(int(v) for v in s.seq[r, : s.cnt[r]]) for r in range(len(s.cnt))]


# -- basics ----------------------------------------------------------------------------------
@njit(cache=True)
def _random(rng):
    """Uniform in ``[0, 1)`` from the xorshift64* state ``rng[0]``."""
    x = rng[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    rng[0] = x
    return float((x * np.uint64(2685821657736338717)) >> np.uint64(11)) / 9007199254740992.0


@njit(cache=True)
def _randint(rng, n):
    """Uniform in ``0 .. n - 1``."""
    k = int(_random(rng) * n)
    return k if k < n else n - 1


@njit(cache=True)
def reindex(d, s, r):
    """Recompute route ``r``'s running lengths, length and node positions."""
    c = s.cnt[r]
    first = s.seq[r, 0]
    s.rt[first] = r
    s.ix[first] = 0
    total = 0.0
    s.cum[r, 0] = 0.0
    for i in range(1, c):
        v = s.seq[r, i]
        total += d[s.seq[r, i - 1], v]
        s.cum[r, i] = total
        if v != first:
            s.rt[v] = r
            s.ix[v] = i
    s.length[r] = total


@njit(cache=True)
def score(s, objective, weight):
    """The scalar the acceptance criterion compares: the total, or the longest route plus
    ``weight`` times the total."""
    total = 0.0
    longest = 0.0
    for r in range(s.length.shape[0]):
        total += s.length[r]
        longest = max(longest, s.length[r])
    if objective == TOTAL:
        return total
    return longest + weight * total


@njit(cache=True)
def ties(a, b):
    """:func:`mdpp_opt.ordering.objective.ties`, compiled: equal up to ``TIE`` of the larger."""
    if a == b:
        return True
    return abs(a - b) <= TIE * max(abs(a), abs(b))


@njit(cache=True)
def improves(ma, ta, mb, tb, objective):
    """Whether longest route ``ma`` and total ``ta`` improve on ``mb``, ``tb``: better by the
    objective rule (:meth:`mdpp_opt.ordering.objective.Objective.better`) and, for the
    makespan, no longer longest route."""
    if objective == TOTAL:
        return ta < tb and not ties(ta, tb)
    if not ties(ma, mb):
        return ma < mb
    return ma <= mb and ta < tb and not ties(ta, tb)


@njit(cache=True)
def better(a, b, objective):
    """Whether solution ``a`` improves on ``b`` (:func:`improves`)."""
    ta = 0.0
    tb = 0.0
    ma = 0.0
    mb = 0.0
    for r in range(a.length.shape[0]):
        ta += a.length[r]
        tb += b.length[r]
        ma = max(ma, a.length[r])
        mb = max(mb, b.length[r])
    return improves(ma, ta, mb, tb, objective)


@njit(cache=True)
def copy_routes(src, dst):
    """Copy solution ``src`` into ``dst`` (same shapes)."""
    for r in range(src.cnt.shape[0]):
        c = src.cnt[r]
        dst.cnt[r] = c
        dst.length[r] = src.length[r]
        for i in range(c):
            dst.seq[r, i] = src.seq[r, i]
            dst.cum[r, i] = src.cum[r, i]
    dst.rt[:] = src.rt
    dst.ix[:] = src.ix


@njit(cache=True)
def _accepts(s, objective, limit, r1, new1, r2, new2):
    """Whether routes ``r1`` (and ``r2`` unless ``-1``) at these new lengths keep their limits
    and improve the objective (:func:`improves`)."""
    if new1 > limit[r1] or (r2 >= 0 and new2 > limit[r2]):
        return False
    delta = new1 - s.length[r1]
    if r2 >= 0:
        delta += new2 - s.length[r2]
    old_total = 0.0
    old_max = 0.0
    new_max = 0.0
    for r in range(s.length.shape[0]):
        value = s.length[r]
        old_total += value
        old_max = max(old_max, value)
        if r == r1:
            value = new1
        elif r == r2:
            value = new2
        new_max = max(new_max, value)
    return improves(new_max, old_total + delta, old_max, old_total, objective)


@njit(cache=True)
def _stretch(d, s, r, i, j, reverse):
    """Length of positions ``i .. j`` of route ``r`` walked forwards or backwards."""
    if not reverse:
        return s.cum[r, j] - s.cum[r, i]
    total = 0.0
    for q in range(i, j):
        total += d[s.seq[r, q + 1], s.seq[r, q]]
    return total


@njit(cache=True)
def _is_task(s, v):
    r = s.rt[v]
    return r >= 0 and 1 <= s.ix[v] <= s.cnt[r] - 2


# -- relocate --------------------------------------------------------------------------------
@njit(cache=True)
def _apply_relocate(d, s, ru, iu, je, rv, ip, reverse, tmp):
    """Move positions ``iu .. je`` of route ``ru`` between positions ``ip`` and ``ip + 1`` of
    route ``rv`` (indices before the move), reversed if asked."""
    length = je - iu + 1
    for q in range(length):
        tmp[0, q] = s.seq[ru, je - q] if reverse else s.seq[ru, iu + q]
    c = s.cnt[ru]
    if rv == ru:
        w = 0
        for i in range(c):
            if iu <= i <= je:
                continue
            tmp[1, w] = s.seq[ru, i]
            w += 1
            if i == ip:
                for q in range(length):
                    tmp[1, w] = tmp[0, q]
                    w += 1
        for i in range(c):
            s.seq[ru, i] = tmp[1, i]
        reindex(d, s, ru)
        return
    for i in range(je + 1, c):
        s.seq[ru, i - length] = s.seq[ru, i]
    s.cnt[ru] = c - length
    cv = s.cnt[rv]
    for i in range(cv - 1, ip, -1):
        s.seq[rv, i + length] = s.seq[rv, i]
    for q in range(length):
        s.seq[rv, ip + 1 + q] = tmp[0, q]
    s.cnt[rv] = cv + length
    reindex(d, s, ru)
    reindex(d, s, rv)


@njit(cache=True)
def _try_relocate(d, near, s, limit, objective, u, work):
    """Move a stretch of up to :data:`SEGMENT_MAX` tasks starting at ``u`` next to one of
    ``u``'s candidates, in its own route or another, either way round (or-opt and relocate)."""
    ru = s.rt[u]
    iu = s.ix[u]
    cu = s.cnt[ru]
    for size in range(1, SEGMENT_MAX + 1):
        je = iu + size - 1
        if je > cu - 2:
            break
        x1 = u
        xl = s.seq[ru, je]
        a = s.seq[ru, iu - 1]
        b = s.seq[ru, je + 1]
        fwd = _stretch(d, s, ru, iu, je, False)
        rev = _stretch(d, s, ru, iu, je, True)
        removal = d[a, b] - d[a, x1] - fwd - d[xl, b]
        for t in range(near.shape[1]):
            v = near[u, t]
            if v < 0:
                break
            rv = s.rt[v]
            if rv < 0:
                continue
            iv = s.ix[v]
            if rv == ru and iu <= iv <= je:
                continue
            cv = s.cnt[rv]
            for side in range(2):
                ip = iv if side == 0 else iv - 1
                if ip < 0 or ip > cv - 2:
                    continue
                if rv == ru and not (ip <= iu - 2 or ip >= je + 1):
                    continue
                p = s.seq[rv, ip]
                q = s.seq[rv, ip + 1]
                for orient in range(2):
                    if orient == 0:
                        insertion = d[p, x1] + fwd + d[xl, q] - d[p, q]
                    else:
                        insertion = d[p, xl] + rev + d[x1, q] - d[p, q]
                    if rv == ru:
                        new = s.length[ru] + removal + insertion
                        ok = _accepts(s, objective, limit, ru, new, -1, 0.0)
                    else:
                        ok = _accepts(
                            s, objective, limit, ru, s.length[ru] + removal,
                            rv, s.length[rv] + insertion,
                        )  # fmt: skip
                    if ok:
                        _apply_relocate(d, s, ru, iu, je, rv, ip, orient == 1, work.tmp)
                        t_ = work.touched
                        t_[0], t_[1], t_[2], t_[3], t_[4], t_[5] = a, b, p, q, x1, xl
                        return 6
    return 0


# -- exchange --------------------------------------------------------------------------------
@njit(cache=True)
def _apply_exchange(d, s, ru, ia, ja, ra_rev, rv, ib, jb, rb_rev, tmp):
    """Swap positions ``ia .. ja`` of route ``ru`` with ``ib .. jb`` of route ``rv``; each
    stretch is reversed in its new place if asked."""
    cu = s.cnt[ru]
    cv = s.cnt[rv]
    w = 0
    for i in range(ia):
        tmp[0, w] = s.seq[ru, i]
        w += 1
    for q in range(jb - ib + 1):
        tmp[0, w] = s.seq[rv, jb - q] if rb_rev else s.seq[rv, ib + q]
        w += 1
    for i in range(ja + 1, cu):
        tmp[0, w] = s.seq[ru, i]
        w += 1
    new_cu = w
    w = 0
    for i in range(ib):
        tmp[1, w] = s.seq[rv, i]
        w += 1
    for q in range(ja - ia + 1):
        tmp[1, w] = s.seq[ru, ja - q] if ra_rev else s.seq[ru, ia + q]
        w += 1
    for i in range(jb + 1, cv):
        tmp[1, w] = s.seq[rv, i]
        w += 1
    new_cv = w
    for i in range(new_cu):
        s.seq[ru, i] = tmp[0, i]
    for i in range(new_cv):
        s.seq[rv, i] = tmp[1, i]
    s.cnt[ru] = new_cu
    s.cnt[rv] = new_cv
    reindex(d, s, ru)
    reindex(d, s, rv)


@njit(cache=True)
def _try_exchange(d, near, s, limit, objective, u, work):
    """Swap a stretch of up to :data:`SEGMENT_MAX` tasks from ``u`` with one of another route
    that starts right after, or ends right before, one of ``u``'s candidates (swap and
    cross-exchange); each stretch goes in whichever way round is shorter."""
    ru = s.rt[u]
    iu = s.ix[u]
    cu = s.cnt[ru]
    for size_a in range(1, SEGMENT_MAX + 1):
        ja = iu + size_a - 1
        if ja > cu - 2:
            break
        x1 = u
        xl = s.seq[ru, ja]
        a = s.seq[ru, iu - 1]
        b = s.seq[ru, ja + 1]
        fa = _stretch(d, s, ru, iu, ja, False)
        ra = _stretch(d, s, ru, iu, ja, True)
        out_a = d[a, x1] + fa + d[xl, b]
        for t in range(near.shape[1]):
            v = near[u, t]
            if v < 0:
                break
            rv = s.rt[v]
            if rv < 0 or rv == ru:
                continue
            iv = s.ix[v]
            cv = s.cnt[rv]
            for mode in range(2):
                for size_b in range(1, SEGMENT_MAX + 1):
                    ib = iv + 1 if mode == 0 else iv - size_b
                    jb = ib + size_b - 1
                    if ib < 1 or jb > cv - 2:
                        continue
                    y1 = s.seq[rv, ib]
                    yl = s.seq[rv, jb]
                    c = s.seq[rv, ib - 1]
                    e = s.seq[rv, jb + 1]
                    fb = _stretch(d, s, rv, ib, jb, False)
                    rb = _stretch(d, s, rv, ib, jb, True)
                    out_b = d[c, y1] + fb + d[yl, e]
                    in_a = d[a, y1] + fb + d[yl, b]
                    in_a_rev = d[a, yl] + rb + d[y1, b]
                    in_b = d[c, x1] + fa + d[xl, e]
                    in_b_rev = d[c, xl] + ra + d[x1, e]
                    b_rev = in_a_rev < in_a
                    a_rev = in_b_rev < in_b
                    new_a = s.length[ru] - out_a + (in_a_rev if b_rev else in_a)
                    new_b = s.length[rv] - out_b + (in_b_rev if a_rev else in_b)
                    if _accepts(s, objective, limit, ru, new_a, rv, new_b):
                        _apply_exchange(d, s, ru, iu, ja, a_rev, rv, ib, jb, b_rev, work.tmp)
                        t_ = work.touched
                        t_[0], t_[1], t_[2], t_[3] = a, b, c, e
                        t_[4], t_[5], t_[6], t_[7] = x1, xl, y1, yl
                        return 8
    return 0


# -- 2-opt within a route --------------------------------------------------------------------
@njit(cache=True)
def _try_two_opt(d, near, s, limit, objective, u, work):
    """Reverse a stretch of ``u``'s route so that ``u`` and a candidate become neighbours
    (symmetric costs only: the reversed stretch is counted at its old length)."""
    ru = s.rt[u]
    iu = s.ix[u]
    cu = s.cnt[ru]
    for t in range(near.shape[1]):
        v = near[u, t]
        if v < 0:
            break
        if s.rt[v] != ru or v == u:
            continue
        iv = s.ix[v]
        for variant in range(2):
            i = min(iu, iv) - variant
            j = max(iu, iv) - variant
            if i < 0 or j > cu - 2 or j <= i + 1:
                continue
            xi = s.seq[ru, i]
            xi1 = s.seq[ru, i + 1]
            xj = s.seq[ru, j]
            xj1 = s.seq[ru, j + 1]
            delta = d[xi, xj] + d[xi1, xj1] - d[xi, xi1] - d[xj, xj1]
            if _accepts(s, objective, limit, ru, s.length[ru] + delta, -1, 0.0):
                lo = i + 1
                hi = j
                while lo < hi:
                    s.seq[ru, lo], s.seq[ru, hi] = s.seq[ru, hi], s.seq[ru, lo]
                    lo += 1
                    hi -= 1
                reindex(d, s, ru)
                t_ = work.touched
                t_[0], t_[1], t_[2], t_[3] = xi, xi1, xj, xj1
                return 4
    return 0


# -- 2-opt* between routes -------------------------------------------------------------------
@njit(cache=True)
def _apply_tails(d, s, rp, ip, rq, iq, variant, tmp):
    """Variant 0: route ``rp`` keeps its head to ``ip`` and takes ``rq``'s tail from ``iq``;
    ``rq`` keeps its head before ``iq`` and takes ``rp``'s tail. Variant 1 (symmetric): ``rp``
    keeps its head and takes ``rq``'s head to ``iq`` reversed; ``rq`` starts with ``rp``'s tail
    reversed and keeps its own tail. Every route keeps its own start and end."""
    ca = s.cnt[rp]
    cb = s.cnt[rq]
    w = 0
    for i in range(ip + 1):
        tmp[0, w] = s.seq[rp, i]
        w += 1
    if variant == 0:
        for i in range(iq, cb - 1):
            tmp[0, w] = s.seq[rq, i]
            w += 1
    else:
        for i in range(iq, 0, -1):
            tmp[0, w] = s.seq[rq, i]
            w += 1
    tmp[0, w] = s.seq[rp, ca - 1]
    w += 1
    new_ca = w
    w = 0
    if variant == 0:
        for i in range(iq):
            tmp[1, w] = s.seq[rq, i]
            w += 1
        for i in range(ip + 1, ca - 1):
            tmp[1, w] = s.seq[rp, i]
            w += 1
        tmp[1, w] = s.seq[rq, cb - 1]
        w += 1
    else:
        tmp[1, w] = s.seq[rq, 0]
        w += 1
        for i in range(ca - 2, ip, -1):
            tmp[1, w] = s.seq[rp, i]
            w += 1
        for i in range(iq + 1, cb):
            tmp[1, w] = s.seq[rq, i]
            w += 1
    new_cb = w
    for i in range(new_ca):
        s.seq[rp, i] = tmp[0, i]
    for i in range(new_cb):
        s.seq[rq, i] = tmp[1, i]
    s.cnt[rp] = new_ca
    s.cnt[rq] = new_cb
    reindex(d, s, rp)
    reindex(d, s, rq)


@njit(cache=True)
def _try_tails(d, near, s, limit, objective, symmetric, u, work):
    """Join ``u`` to a candidate task of another route and exchange what follows (2-opt*),
    in both roles; on symmetric costs also the variant that joins the heads reversed."""
    for t in range(near.shape[1]):
        v = near[u, t]
        if v < 0:
            break
        if not _is_task(s, v) or s.rt[v] == s.rt[u]:
            continue
        for role in range(2):
            p = u if role == 0 else v
            q = v if role == 0 else u
            rp = s.rt[p]
            ip = s.ix[p]
            rq = s.rt[q]
            iq = s.ix[q]
            ca = s.cnt[rp]
            cb = s.cnt[rq]
            ea = s.seq[rp, ca - 1]
            eb = s.seq[rq, cb - 1]
            y = s.seq[rq, iq - 1]
            bl = s.seq[rq, cb - 2]
            tail_a = ip < ca - 2
            x = s.seq[rp, ip + 1]
            al = s.seq[rp, ca - 2]
            inner_a = s.cum[rp, ca - 2] - s.cum[rp, ip + 1] if tail_a else 0.0
            new_a = s.cum[rp, ip] + d[p, q] + (s.cum[rq, cb - 2] - s.cum[rq, iq]) + d[bl, ea]
            if tail_a:
                new_b = s.cum[rq, iq - 1] + d[y, x] + inner_a + d[al, eb]
            else:
                new_b = s.cum[rq, iq - 1] + d[y, eb]
            variant = -1
            if _accepts(s, objective, limit, rp, new_a, rq, new_b):
                variant = 0
            elif symmetric:
                b1 = s.seq[rq, 1]
                sb = s.seq[rq, 0]
                t1 = s.seq[rq, iq + 1]
                new_a = s.cum[rp, ip] + d[p, q] + (s.cum[rq, iq] - s.cum[rq, 1]) + d[b1, ea]
                rest = s.length[rq] - s.cum[rq, iq + 1]
                join = d[sb, al] + inner_a + d[x, t1] if tail_a else d[sb, t1]
                new_b = join + rest
                if _accepts(s, objective, limit, rp, new_a, rq, new_b):
                    variant = 1
            if variant >= 0:
                t_ = work.touched
                t_[0], t_[1], t_[2], t_[3] = p, q, y, x
                t_[4], t_[5], t_[6], t_[7] = al, bl, s.seq[rq, 1], s.seq[rq, iq + 1]
                _apply_tails(d, s, rp, ip, rq, iq, variant, work.tmp)
                return 8
    return 0


# -- local search ----------------------------------------------------------------------------
@njit(cache=True)
def push(s, work, v):
    """Put task ``v`` in the local search's queue (nodes that are no task are left out)."""
    if work.queued[v] or not _is_task(s, v):
        return
    work.queued[v] = True
    n = work.queue.shape[0]
    state = work.queue_state
    work.queue[(state[0] + state[1]) % n] = v
    state[1] += 1


@njit(cache=True)
def _improve(d, near, s, limit, objective, symmetric, u, work):
    count = _try_relocate(d, near, s, limit, objective, u, work)
    if count == 0:
        count = _try_exchange(d, near, s, limit, objective, u, work)
    if count == 0 and symmetric:
        count = _try_two_opt(d, near, s, limit, objective, u, work)
    if count == 0:
        count = _try_tails(d, near, s, limit, objective, symmetric, u, work)
    return count


@njit(cache=True, nogil=True)
def local_search(d, near, s, limit, objective, symmetric, tasks, work, sweep):
    """Improve from the queued tasks until none improves (relocate, else exchange, else 2-opt,
    else 2-opt*); with ``sweep``, then look at every task once more and go on while that finds
    a move (a local optimum for every task, not only those near the last changes).

    Returns the number of moves made. Every move keeps the limits and improves the objective,
    so the result is never worse than the start.
    """
    moves = 0
    n = work.queue.shape[0]
    state = work.queue_state
    while True:
        while state[1] > 0:
            u = work.queue[state[0]]
            state[0] = (state[0] + 1) % n
            state[1] -= 1
            work.queued[u] = False
            if not _is_task(s, u):
                continue
            count = _improve(d, near, s, limit, objective, symmetric, u, work)
            if count:
                moves += 1
                push(s, work, u)
                for q in range(count):
                    push(s, work, work.touched[q])
        if not sweep:
            return moves
        found = False
        for k in range(tasks.shape[0]):
            u = tasks[k]
            count = _improve(d, near, s, limit, objective, symmetric, u, work)
            if count:
                moves += 1
                found = True
                push(s, work, u)
                for q in range(count):
                    push(s, work, work.touched[q])
        if not found:
            return moves


# -- ruin and recreate -----------------------------------------------------------------------
@njit(cache=True)
def _remove_stretch(d, s, r, i, j):
    length = j - i + 1
    c = s.cnt[r]
    for q in range(i, j + 1):
        s.rt[s.seq[r, q]] = -1
    for q in range(j + 1, c):
        s.seq[r, q - length] = s.seq[r, q]
    s.cnt[r] = c - length
    reindex(d, s, r)


@njit(cache=True)
def ruin(d, adj, s, tasks, objective, max_remove, max_string, work):
    """Take out strings of consecutive tasks near a random seed task (at most one string per
    route, each of up to ``max_string`` tasks, together up to ``max_remove``), the seed from the
    longest route half of the time under the makespan objective. Returns how many were taken
    out (``work.removed``)."""
    rng = work.rng
    m = s.cnt.shape[0]
    target = 1 + _randint(rng, max_remove)
    seed = tasks[_randint(rng, tasks.shape[0])]
    if objective == MAKESPAN and _random(rng) < 0.5:
        longest = -1
        for r in range(m):
            if s.cnt[r] > 2 and (longest < 0 or s.length[r] > s.length[longest]):
                longest = r
        if longest >= 0:
            seed = s.seq[longest, 1 + _randint(rng, s.cnt[longest] - 2)]
    for r in range(m):
        work.ruined[r] = False
    count = 0
    for t in range(-1, adj.shape[1]):
        if count >= target:
            break
        v = seed if t < 0 else adj[seed, t]
        if v < 0:
            break
        r = s.rt[v]
        if r < 0 or work.ruined[r]:
            continue
        c = s.cnt[r]
        inside = c - 2
        if inside <= 0:
            continue
        size = 1 + _randint(rng, min(max_string, inside, target - count))
        iv = s.ix[v]
        lo = max(1, iv - size + 1)
        hi = min(iv, c - 1 - size)
        first = lo + _randint(rng, hi - lo + 1)
        for q in range(size):
            work.removed[count] = s.seq[r, first + q]
            count += 1
        _remove_stretch(d, s, r, first, first + size - 1)
        work.ruined[r] = True
    return count


@njit(cache=True)
def recreate(d, s, limit, objective, count, blink, work):
    """Insert the removed tasks one by one, in random order, each where it keeps its route's
    limit and gives the best objective (for the makespan: the smallest longest route, then the
    smallest increase), skipping each position with probability ``blink``. Returns whether
    every task found a place."""
    rng = work.rng
    removed = work.removed
    m = s.cnt.shape[0]
    for k in range(count - 1, 0, -1):
        j = _randint(rng, k + 1)
        removed[k], removed[j] = removed[j], removed[k]
    for k in range(count):
        x = removed[k]
        top = -1
        for r in range(m):
            if top < 0 or s.length[r] > s.length[top]:
                top = r
        second = 0.0
        for r in range(m):
            if r != top:
                second = max(second, s.length[r])
        best1 = np.inf
        best2 = np.inf
        best_r = -1
        best_i = -1
        for r in range(m):
            other = second if r == top else s.length[top]
            for i in range(s.cnt[r] - 1):
                if blink > 0.0 and _random(rng) < blink:
                    continue
                p = s.seq[r, i]
                q = s.seq[r, i + 1]
                delta = d[p, x] + d[x, q] - d[p, q]
                new = s.length[r] + delta
                if new > limit[r]:
                    continue
                if objective == TOTAL:
                    k1 = delta
                    k2 = 0.0
                else:
                    k1 = max(new, other)
                    k2 = delta
                if k1 < best1 - EPS or (k1 <= best1 + EPS and k2 < best2):
                    best1 = k1
                    best2 = k2
                    best_r = r
                    best_i = i
        if best_r < 0:
            return False
        c = s.cnt[best_r]
        for i in range(c - 1, best_i, -1):
            s.seq[best_r, i + 1] = s.seq[best_r, i]
        s.seq[best_r, best_i + 1] = x
        s.cnt[best_r] = c + 1
        reindex(d, s, best_r)
    return True


# -- the iterated search ---------------------------------------------------------------------
@njit(cache=True, nogil=True)
def iterate(
    d, near, adj, s_limit, objective, symmetric, tasks, current, trial, best,
    iterations, temp_from, temp_to, max_remove, max_string, blink, weight, work,
):  # fmt: skip
    """``iterations`` rounds of ruin, recreate and local search from ``current``.

    A round's result replaces ``current`` when its :func:`score` (the total weighted by
    ``weight`` under the makespan objective) is below ``current``'s plus
    ``-T log(U)`` (simulated annealing; ``T`` runs geometrically from ``temp_from`` to
    ``temp_to`` times ``best``'s score over the batch), and ``best`` when it is better in the
    objective's order. Returns how many rounds improved ``best``.
    """
    improved = 0
    for it in range(iterations):
        copy_routes(current, trial)
        count = ruin(d, adj, trial, tasks, objective, max_remove, max_string, work)
        if not recreate(d, trial, s_limit, objective, count, blink, work):
            continue
        for k in range(count):
            x = work.removed[k]
            push(trial, work, x)
            r = trial.rt[x]
            i = trial.ix[x]
            push(trial, work, trial.seq[r, i - 1])
            push(trial, work, trial.seq[r, i + 1])
        local_search(d, near, trial, s_limit, objective, symmetric, tasks, work, False)
        fraction = it / max(1, iterations)
        scale = score(best, objective, weight)
        temperature = temp_from * (temp_to / temp_from) ** fraction * scale
        threshold = score(current, objective, weight) - temperature * np.log(
            1.0 - _random(work.rng)
        )
        if score(trial, objective, weight) < threshold:
            copy_routes(trial, current)
        if better(trial, best, objective):
            copy_routes(trial, best)
            improved += 1
    return improved
