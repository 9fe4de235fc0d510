"""Progress and diagnostics through :mod:`logging`: library modules log, only the CLI shows.

Library modules never print. They log through ``logging.getLogger(__name__)``; the start of
a long stage (building the visibility graph, a long search) is logged with :func:`stage`, which
marks the record so that the CLI can show just those as one-line progress messages.

The CLI installs one of two handlers on the package logger for the length of a command
(:func:`reporting`):

- ``--verbose``: every INFO record (``-vv``: DEBUG too), timestamped, on stderr;
- otherwise, unless ``--quiet`` is given: WARNING records as ``warning: <message>`` lines
  (a map's ignored yaw, a suspicious threshold), and, when stderr is a terminal, stage lines
  too, as ``mdpp: building visibility graph...``. Redirected or piped stderr gets only the
  warnings.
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
    """Writes stage records as ``mdpp: <message>`` lines (unless ``stages`` is false) and
    warnings as ``warning: <message>``; ignores every other record."""

    def __init__(self, stream: TextIO, stages: bool = True) -> None:
        super().__init__(logging.INFO if stages else logging.WARNING)
        self.stream = stream
        self.stages = stages

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.WARNING:
            line = f"warning: {record.getMessage()}"
        elif self.stages and getattr(record, _STAGE, False):
            line = f"mdpp: {record.getMessage()}"
        else:
            return
        try:
            self.stream.write(f"{line}\n")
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
        0: warnings, and progress on a terminal; 1: INFO log; 2 or more: DEBUG log.
    quiet
        No progress lines and no warnings (an explicit ``--verbose`` still logs).
    stream
        Where to write; ``sys.stderr`` at the time of the call by default.
    """
    out = stream if stream is not None else sys.stderr
    logger = logging.getLogger(PACKAGE)
    handler: logging.Handler
    if verbosity > 0:
        handler = logging.StreamHandler(out)
        handler.setFormatter(
            logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s", "%H:%M:%S")
        )
        level = logging.DEBUG if verbosity > 1 else logging.INFO
    elif not quiet:
        stages = is_terminal(out)
        handler = StageHandler(out, stages)
        level = logging.INFO if stages else logging.WARNING
    else:
        # Nothing shown, not even through logging's last-resort handler.
        handler = logging.NullHandler()
        level = logging.WARNING
    previous = logger.level
    handler.setLevel(level)
    logger.addHandler(handler)
    logger.setLevel(level)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous)
