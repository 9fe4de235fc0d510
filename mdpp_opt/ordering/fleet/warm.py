"""The fleet search's compiled kernel made ready before the search's clock starts: compiled
(first run after installation) or loaded from numba's cache, in a background thread, on a tiny
problem whose arguments are built exactly as the search builds them."""

from __future__ import annotations

import threading

import numpy as np

from mdpp_opt.ordering.fleet.kernel_inputs import kernel_arrays, objective_code
from mdpp_opt.ordering.fleet.moves import (
    better,
    copy_routes,
    iterate,
    local_search,
    push,
    recreate,
    routes_arrays,
    workspace,
)
from mdpp_opt.ordering.problem import Problem


def _compile() -> None:
    """Compile every entry point (or load it from numba's cache) on a tiny problem, with the
    arguments built exactly as the search builds them (:func:`~mdpp_opt.ordering.fleet.search.
    kernel_arrays` of a :class:`~mdpp_opt.ordering.problem.Problem`: read-only costs and
    tasks), so that the first search compiles nothing inside its clock (numba compiles a
    read-only array apart from a writable one)."""
    points = np.array([[0, 0], [4, 0], [1, 1], [2, 3], [3, 1], [1, 3], [3, 3], [2, 0]], float)
    d = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
    routes = [(0, 2, 3, 4, 0), (1, 5, 6, 7, 1)]
    for objective in ("makespan", "total"):
        problem = Problem(d, (0, 1), (0, 1), objective=objective, max_lengths=(100.0, None))
        near, adj, tasks, limit = kernel_arrays(problem)
        code = objective_code(problem)
        cost = problem.cost
        size = problem.size
        current = routes_arrays(size, routes, cost)
        trial = routes_arrays(size, routes, cost)
        best = routes_arrays(size, routes, cost)
        work = workspace(size, current.seq.shape[1], 0)
        for v in tasks:
            push(current, work, v)
        local_search(cost, near, current, limit, code, problem.symmetric, tasks, work, True)
        iterate(
            cost, near, adj, limit, code, problem.symmetric, tasks, current, trial, best,
            2, 0.01, 0.001, 3, 2, 0.01, 0.001, work,
        )  # fmt: skip
        better(trial, best, code)
        copy_routes(trial, current)
        work.removed[: len(tasks)] = tasks
        empty = routes_arrays(size, [(0, 0), (1, 1)], cost)
        recreate(cost, empty, limit, code, len(tasks), 0.0, work)


_compiled = threading.Event()
_warm_lock = threading.Lock()
_warm_thread: list[threading.Thread] = []
_warm_failure: list[BaseException] = []


def warm_up() -> None:
    """Start compiling (or loading) the kernel in a background thread; return at once."""
    with _warm_lock:
        if _warm_thread:
            return

        def work() -> None:
            try:
                _compile()
            except BaseException as exc:  # re-raised by ready() in the caller's thread
                _warm_failure.append(exc)
            finally:
                _compiled.set()

        thread = threading.Thread(target=work, name="mdpp-fleet-compile", daemon=True)
        _warm_thread.append(thread)
        thread.start()


def ready(timeout: float | None = None) -> bool:
    """Whether the kernel is compiled, waiting up to ``timeout`` seconds (``None``: until it
    is); starts :func:`warm_up` if nobody has.

    Raises
    ------
    BaseException
        Whatever the compile raised.
    """
    warm_up()
    done = _compiled.wait(timeout)
    if done and _warm_failure:
        raise _warm_failure[0]
    return done
