"""Progress and diagnostics through :mod:`logging`: library modules log, only the CLI shows.

Library modules never print. They log through ``logging.getLogger(__name__)``; the start of
a long stage (building the visibility graph, a long search) is logged with :func:`stage`, which
marks the record so that the CLI can show just those as one-line progress messages.

The CLI installs one of two handlers on the package logger for the length of a command
(:func:`reporting`):

- ``--verbose``: every INFO record (``-vv``: DEBUG too), timestamped, on stderr;
- otherwise, when stderr is a terminal and ``--quiet`` is not given: stage lines only, as
  ``mdpp: building visibility graph...``. Redirected or piped stderr stays clean of them.

Warnings (a terminal moved onto a route graph's node, say) are for the user whatever the
stream: without ``--verbose`` they are written as ``warning: <message>`` lines
(:class:`WarningHandler`), on a terminal or not, ``--quiet`` or not.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

PACKAGE = "mdpp_opt"

_STAGE = "mdpp_stage"
"""Attribute set on the log records that announce a stage."""


def stage(logger: logging.Logger, message: str, *args: object) -> None:
    """Log the start of a long stage at INFO, marked for the terminal progress display."""
    logger.info(message, *args, extra={_STAGE: True})


class StageHandler(logging.Handler):
    """Writes stage records as ``mdpp: <message>`` lines; ignores every other record."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__(logging.INFO)
        self.stream = stream

    def emit(self, record: logging.LogRecord) -> None:
        if not getattr(record, _STAGE, False):
            return
        try:
            self.stream.write(f"mdpp: {record.getMessage()}\n")
            self.stream.flush()
        except Exception:  # a closed terminal must not break the run
            self.handleError(record)


class WarningHandler(logging.Handler):
    """Writes WARNING (and worse) records as ``warning: <message>`` lines."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__(logging.WARNING)
        self.stream = stream

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.stream.write(f"warning: {record.getMessage()}\n")
            self.stream.flush()
        except Exception:  # a closed terminal must not break the run
            self.handleError(record)


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an interactive terminal (false for files, pipes, captures)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


@contextmanager
def reporting(
    verbosity: int = 0, quiet: bool = False, stream: TextIO | None = None
) -> Iterator[None]:
    """Show the package's progress or log on ``stream`` (stderr) while the block runs.

    Parameters
    ----------
    verbosity
        0: progress only (on a terminal); 1: INFO log; 2 or more: DEBUG log.
    quiet
        No progress lines (an explicit ``--verbose`` still logs).
    stream
        Where to write; ``sys.stderr`` at the time of the call by default.
    """
    out = stream if stream is not None else sys.stderr
    logger = logging.getLogger(PACKAGE)
    handler: logging.Handler | None = None
    level = logging.NOTSET
    if verbosity > 0:
        handler = logging.StreamHandler(out)
        handler.setFormatter(
            logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s", "%H:%M:%S")
        )
        level = logging.DEBUG if verbosity > 1 else logging.INFO
    elif not quiet and is_terminal(out):
        handler = StageHandler(out)
        level = logging.INFO
    handlers: list[logging.Handler] = [] if handler is None else [handler]
    if verbosity <= 0:
        handlers.append(WarningHandler(out))
        level = level or logging.WARNING
    previous = logger.level
    if handler is not None:
        handler.setLevel(level)
    for each in handlers:
        logger.addHandler(each)
    logger.setLevel(level)
    try:
        yield
    finally:
        for each in handlers:
            logger.removeHandler(each)
        logger.setLevel(previous)
