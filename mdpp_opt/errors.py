"""The one family of errors the library raises; the CLI turns each into a one-line message."""

from __future__ import annotations


class MdppError(Exception):
    """Base class of every error mdpp-opt raises on purpose.

    The CLI prints ``error: <message>`` and exits with :attr:`exit_code`.
    """

    exit_code = 2


class InstanceError(MdppError):
    """The instance is malformed or infeasible.

    Parameters
    ----------
    message
        One line that names the offending element.
    element
        The element at fault, e.g. ``"task 7"`` or ``"obstacle 2"``.
    """

    def __init__(self, message: str, element: str | None = None) -> None:
        super().__init__(message)
        self.element = element


class UnreachableError(InstanceError):
    """A terminal cannot be reached from the start through free space."""


class SolverFault(RuntimeError):  # noqa: N818 - a bug, named as one
    """A solver broke its own promise: routes that miss or repeat a task, leave from the wrong
    node or break a limit. A bug in mdpp-opt, not in the input, so it is deliberately no
    :class:`MdppError`: the CLI reports it as an internal error (exit 70), not as bad input
    (exit 2), and no plan is built from the routes.
    """


class SolverError(MdppError):
    """A solver was asked for something it cannot do (unknown name, too many tasks, bad limit)."""


class OutputError(MdppError):
    """An output file (plan, matrix, figure) cannot be written.

    Parameters
    ----------
    message
        One line naming the file and the reason.
    element
        The file at fault.
    """

    def __init__(self, message: str, element: str | None = None) -> None:
        super().__init__(message)
        self.element = element


class SearchInterrupted(MdppError):  # noqa: N818 - it is a signal, not a failure
    """The search was interrupted (Ctrl-C); :attr:`plan` holds the best plan found, if any."""

    exit_code = 130

    def __init__(self, message: str, plan: object | None = None) -> None:
        super().__init__(message)
        self.plan = plan


class InternalError(RuntimeError):
    """A result contradicts itself (e.g. a proven lower bound above a found route): a bug.

    Deliberately not an :class:`MdppError`: it is no fault of the input, so the CLI reports it
    as it does every unexpected exception, ``error: internal error: ...`` and exit code 70,
    with the traceback under ``-v``; and nothing is written.
    """
