"""``mdpp serve``: the planning service (HTTP API and web page). The command is written beside
what it runs, in :mod:`mdpp_opt.service.command`; FastAPI and uvicorn load only when it runs."""

from __future__ import annotations

import argparse


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp serve``'s sub-parser (imports nothing heavy)."""
    from mdpp_opt.service.command import add_parser

    add_parser(commands)
