"""Run a blocking OR-Tools search in a worker thread that the calling thread can cancel.

OR-Tools searches hold the calling thread inside C++ for their whole length, where Python
signal handlers (Ctrl-C) cannot run and a stop request cannot be noticed. Running the search in
a worker keeps the calling thread free to do both.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

POLL_SECONDS = 0.05
"""How often the waiting thread asks ``should_cancel`` while the search runs."""


def run_cancellable(
    search: Callable[[], T],
    cancel: Callable[[], None],
    should_cancel: Callable[[], bool],
    name: str,
) -> T:
    """Run ``search()`` in a worker thread; call ``cancel()`` once ``should_cancel()`` holds.

    Parameters
    ----------
    search
        The blocking search; its result is returned, its exception re-raised here.
    cancel
        The engine's thread-safe way to end the search early (it still returns its best).
    should_cancel
        Polled every :data:`POLL_SECONDS` while the search runs.
    name
        Thread name, for debuggers and ``py-spy``.

    Notes
    -----
    An exception raised in the waiting thread (KeyboardInterrupt from Ctrl-C) cancels the
    search and waits for the worker before it propagates, so no search outlives its caller.
    """
    outcome: list[T] = []
    failure: list[BaseException] = []

    def work() -> None:
        try:
            outcome.append(search())
        except BaseException as exc:  # re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=work, name=name, daemon=True)
    worker.start()
    cancelled = False
    try:
        while worker.is_alive():
            worker.join(POLL_SECONDS)
            if not cancelled and should_cancel():
                cancel()
                cancelled = True
    except BaseException:
        cancel()
        worker.join()
        raise
    if failure:
        raise failure[0]
    return outcome[0]
