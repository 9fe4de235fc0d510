"""When a search stops: a deadline, a solution limit and stop requests, in one object.

Every solver takes a :class:`Stop` and hands parts of it to its phases (``stop.share(0.5)``
gives the first phase half of what is left, with the same requests). Criteria combine with
``|``: the combined stop comes as soon as either would. A :class:`StopRequest` is the handle a
signal handler or another thread sets to end a running search within about a second; the
search then returns its best result so far.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

from mdpp_opt.errors import SolverError


def check_time_limit(seconds: object) -> float | None:
    """``seconds`` as a float time limit (``None``: none), checked before any work.

    Raises
    ------
    SolverError
        If it is not a positive, finite number of seconds (``True`` is not a number here).
    """
    if seconds is None:
        return None
    if (
        isinstance(seconds, bool)
        or not isinstance(seconds, int | float)
        or not 0 < seconds < math.inf
    ):
        raise SolverError(f"time limit must be a positive number of seconds, got {seconds!r}")
    return float(seconds)


class StopRequest:
    """A thread-safe flag: set once (Ctrl-C, another thread), read by running searches."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def set(self) -> None:
        self._event.set()

    @property
    def is_set(self) -> bool:
        return self._event.is_set()


@dataclass(frozen=True)
class Stop:
    """Stopping criteria of a search.

    Attributes
    ----------
    deadline
        ``time.monotonic()`` at which to stop; ``None`` when the caller set no time limit (the
        solver then applies its own default with :meth:`or_within`; unbounded solvers run to
        the end).
    solution_limit
        For repeatable runs: stop after this many units of the search's main loop (solutions of
        OR-Tools' local search, region steps, polish kicks: each solver documents its unit).
        A search bounded by it does not depend on the machine's speed.
    requests
        Stop requests; once any is set the search ends with its best so far.
    """

    deadline: float | None = None
    solution_limit: int | None = None
    requests: tuple[StopRequest, ...] = ()

    @classmethod
    def within(cls, seconds: float | None, request: StopRequest | None = None) -> Stop:
        """A stop ``seconds`` from now (``None``: no time limit), with an optional request.

        Raises
        ------
        SolverError
            If ``seconds`` is not a positive number.
        """
        requests = () if request is None else (request,)
        seconds = check_time_limit(seconds)
        if seconds is None:
            return cls(requests=requests)
        return cls(deadline=time.monotonic() + seconds, requests=requests)

    def __or__(self, other: Stop) -> Stop:
        """The stop that comes as soon as ``self`` or ``other`` would."""
        deadlines = [d for d in (self.deadline, other.deadline) if d is not None]
        limits = [n for n in (self.solution_limit, other.solution_limit) if n is not None]
        return Stop(
            deadline=min(deadlines) if deadlines else None,
            solution_limit=min(limits) if limits else None,
            requests=self.requests + tuple(r for r in other.requests if r not in self.requests),
        )

    @property
    def requested(self) -> bool:
        """Whether a stop has been requested."""
        return any(request.is_set for request in self.requests)

    @property
    def timed(self) -> bool:
        """Whether there is a deadline."""
        return self.deadline is not None

    def remaining(self) -> float:
        """Seconds until the deadline (``inf`` without one; ``0`` once it has passed)."""
        if self.deadline is None:
            return math.inf
        return max(0.0, self.deadline - time.monotonic())

    def expired(self) -> bool:
        """Whether the search must stop now: requested, or past the deadline."""
        return self.requested or (self.deadline is not None and time.monotonic() >= self.deadline)

    def or_within(self, seconds: float) -> Stop:
        """This stop, with a deadline ``seconds`` from now if it had none (a solver's default)."""
        if self.deadline is not None:
            return self
        return replace(self, deadline=time.monotonic() + seconds)

    def until(self, deadline: float) -> Stop:
        """The same requests and limit, and the earlier of the two deadlines."""
        if self.deadline is not None:
            deadline = min(deadline, self.deadline)
        return replace(self, deadline=deadline)

    def share(self, fraction: float) -> Stop:
        """A phase's stop: ``fraction`` of the time that is left (all of it without a deadline)."""
        if self.deadline is None:
            return self
        return replace(self, deadline=time.monotonic() + fraction * self.remaining())

    def limited(self, solution_limit: int | None) -> Stop:
        """The same deadline and requests with another solution limit."""
        return replace(self, solution_limit=solution_limit)

    def untimed(self) -> Stop:
        """The same requests and limit without a deadline (for a run bounded by its limit)."""
        return replace(self, deadline=None)
