"""``mdpp replan``: plan again from where the robot stands after tasks were done, added or
removed. The command is written beside what it runs, in :mod:`mdpp_opt.replan.command`."""

from __future__ import annotations

import argparse


def add_command(commands: argparse._SubParsersAction) -> None:
    """``mdpp replan``'s sub-parser (imports nothing heavy)."""
    from mdpp_opt.replan.command import add_parser

    add_parser(commands)
