"""Command line: ``mdpp solve|compare|matrix|plot|validate|generate|map|batch``.

One module per command (:mod:`~mdpp_opt.cli.solve`, :mod:`~mdpp_opt.cli.compare`, ...), each
with ``add_command`` (its sub-parser) and its ``run_<command>``; :mod:`~mdpp_opt.cli.main`
builds the parser from them and :mod:`~mdpp_opt.cli.common` holds what several share.

The only package that prints, reads arguments or chooses an exit code. Library errors
(:class:`~mdpp_opt.errors.MdppError`) become one ``error: ...`` line on stderr and exit code 2;
Ctrl-C during a search writes the best plan found so far and exits with 130; any other
exception is a bug: one ``error: internal error: ...`` line (the traceback with ``-v``) and
exit code 70.

Every command is a new process, so start-up time matters: loading this package imports only
the standard library, :mod:`mdpp_opt.errors`, :mod:`mdpp_opt.instance` and
:mod:`mdpp_opt.seed`, the parser is built from static tuples, and each command imports what it
needs when it runs (``validate`` never loads OR-Tools, numba or matplotlib; ``--help`` not
even numpy).
"""

from __future__ import annotations

from mdpp_opt.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SOFTWARE,
    UsageError,
)
from mdpp_opt.cli.generate import GENERATE_KINDS
from mdpp_opt.cli.main import build_parser, main

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_SOFTWARE",
    "GENERATE_KINDS",
    "UsageError",
    "build_parser",
    "main",
]
