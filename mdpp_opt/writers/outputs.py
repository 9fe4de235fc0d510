"""A command's output files, written all together or not at all.

``mdpp solve -o plan.json --plot fig.png`` must not leave the plan behind when the figure
fails: every payload is rendered before this module is called, then :func:`write_all` stages
every file (temporary file beside its target, flushed to disk; see
:mod:`mdpp_opt.writers.atomic`) and only when all are staged renames them into place.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from mdpp_opt.errors import OutputError
from mdpp_opt.writers.atomic import StagedFile, stage

Output = tuple[str | os.PathLike[str], bytes | str]
"""One output file: its path and its whole content (text is written as UTF-8)."""


def write_all(outputs: Sequence[Output]) -> None:
    """Write every output atomically: all of them, or (on any failure before the renames) none.

    Each payload goes to a temporary file beside its target and is flushed to disk; if any of
    them cannot be written, or Ctrl-C arrives meanwhile, every temporary file is removed and no
    target is touched. Then the temporary files are renamed over their targets, one rename per
    file. A rename fails only when the directory itself changed under us; the files renamed
    before it stay, the rest are removed.

    Raises
    ------
    OutputError
        If a file cannot be written (naming it), or two outputs are the same file.
    """
    _refuse_duplicates(outputs)
    staged: list[StagedFile] = []
    try:
        for path, data in outputs:
            staged.append(stage(path, data))
    except BaseException:
        for done in staged:
            done.discard()
        raise
    for i, done in enumerate(staged):
        try:
            done.commit()
        except BaseException:
            for waiting in staged[i + 1 :]:
                waiting.discard()
            raise


def _refuse_duplicates(outputs: Sequence[Output]) -> None:
    """Two outputs naming one file (directly or through a link) would overwrite each other."""
    seen: dict[str, Path] = {}
    for path, _ in outputs:
        real = os.path.realpath(path)
        if real in seen:
            raise OutputError(
                f"cannot write {str(path)!r}: it is the same file as {str(seen[real])!r}",
                str(path),
            )
        seen[real] = Path(path)
