"""``--resume``: how a batch recognises that an input's plan in OUTDIR is for the same input.

Beside every plan the worker writes a record, ``<stem>.batch.json`` (``<stem>.compare.json``
for ``--compare``), last of the input's files, so a record exists only when everything before
it was written. It holds:

- ``instance``: the SHA-256 of the instance file's bytes, and ``files``: the SHA-256 of every
  other file the instance read (a map's YAML and image), by their path relative to the
  instance file's folder (as the instance names them): the bytes the batch read and sent to
  the worker, hashed before planning, so a file edited while it was planned is planned again;
- ``options``: what else decides the plan: the solver, the time limit, the seed (and whether
  a figure was drawn, in which format);
- ``outputs``: the SHA-256 of each file written for the input (plan, figure);
- the summary ``row`` (or, for ``--compare``, the solvers' ``rows``), so the summary of a
  resumed batch lists a skipped input exactly as the run that planned it did.

An input counts as done, and is skipped, when its record reads back, the instance file has
the recorded content (wherever it now lies: moving the folder keeps the plans), every other
recorded file has too, the options are equal, and every output is still there, unchanged.
Anything else (no record, a changed instance or map, other options, a plan edited or removed,
a record of an older format) plans the input again. Failed inputs have no record: they are
always tried again. The mdpp-opt version is recorded but not compared: upgrading does not throw
away a finished batch.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mdpp_opt.readers.from_bytes import InstanceFiles

RECORD_FORMAT = "mdpp-batch-record"
RECORD_VERSION = 1

SOLVE = "solve"
COMPARE = "compare"


@dataclass(frozen=True)
class Options:
    """What every input of one batch is planned with.

    Attributes
    ----------
    mode
        ``"solve"`` (one plan per input) or ``"compare"`` (every applicable solver).
    solver, time_limit, seed
        As for :func:`mdpp_opt.solve` (``time_limit`` ``None``: the solver's default).
    plot
        ``"png"`` or ``"svg"``: a figure per plan (for ``compare``: the profile's format).
    """

    mode: str = SOLVE
    solver: str = "auto"
    time_limit: float | None = None
    seed: int = 0
    plot: str | None = None

    def identity(self) -> dict[str, Any]:
        """The options that make two runs of an input the same (see the module docstring)."""
        if self.mode == COMPARE:  # every solver runs; the profile's format is not per input
            return {"mode": self.mode, "time_limit": self.time_limit, "seed": self.seed}
        return asdict(self)


def record_name(stem: str, mode: str) -> str:
    """The record's file name in OUTDIR."""
    return f"{stem}.{'compare' if mode == COMPARE else 'batch'}.json"


def digest(data: bytes | str) -> str:
    """SHA-256 of a payload (text as UTF-8), in hex."""
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def file_digest(path: str | os.PathLike[str]) -> str | None:
    """SHA-256 of a file's bytes, or ``None`` if it cannot be read."""
    sha = hashlib.sha256()
    try:
        with open(path, "rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                sha.update(block)
    except OSError:
        return None
    return sha.hexdigest()


def input_identity(files: InstanceFiles) -> dict[str, Any]:
    """The record's ``instance`` and ``files`` entries for the bytes that were read and planned
    (hashed before planning, so a file changed meanwhile does not pass for the planned one).

    The named files go by their path relative to the instance file's folder, as the instance
    names them; one that could not be read has ``None``.
    """
    folder = os.path.dirname(os.path.abspath(files.path))
    return {
        "instance": digest(files.data),
        "files": {
            _relative(path, folder): None if isinstance(content, Exception) else digest(content)
            for path, content in files.files.items()
        },
    }


def make_record(
    identity: Mapping[str, Any],
    options: Options,
    outputs: Sequence[tuple[str, bytes | str]],
    content: Mapping[str, Any],
) -> str:
    """The record of one finished input (JSON text).

    Parameters
    ----------
    identity
        :func:`input_identity` of what was planned.
    options
        The batch's options.
    outputs
        The input's files (name in OUTDIR, payload), already rendered.
    content
        ``{"row": ...}`` or ``{"rows": ...}``: what the summary shows for the input.
    """
    record = {
        "format": RECORD_FORMAT,
        "version": RECORD_VERSION,
        "mdpp_opt": installed_version(),
        "instance": identity["instance"],
        "files": dict(identity["files"]),
        "options": options.identity(),
        "outputs": {name: digest(data) for name, data in outputs},
        **content,
    }
    return json.dumps(record, indent=2) + "\n"


def recorded_outputs(outdir: str | os.PathLike[str], stem: str, mode: str) -> list[str]:
    """The names of the files an existing record in ``outdir`` lists as the input's outputs
    (none when there is no readable record)."""
    try:
        record = json.loads((Path(outdir) / record_name(stem, mode)).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    outputs = record.get("outputs") if isinstance(record, dict) else None
    if not isinstance(outputs, dict):
        return []
    return [name for name in outputs if isinstance(name, str) and Path(name).name == name]


def done_content(
    outdir: str | os.PathLike[str], stem: str, instance_file: str, options: Options
) -> dict[str, Any] | None:
    """The recorded ``row``/``rows`` of a finished input, or ``None`` when it must run again.

    See the module docstring for what "finished, for the same input" means.
    """
    path = Path(outdir) / record_name(stem, options.mode)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("format") != RECORD_FORMAT:
        return None
    if record.get("version") != RECORD_VERSION or record.get("options") != options.identity():
        return None
    if record.get("instance") is None or record.get("instance") != file_digest(instance_file):
        return None
    folder = Path(instance_file).absolute().parent
    files, outputs = record.get("files"), record.get("outputs")
    if not isinstance(files, dict) or not isinstance(outputs, dict):
        return None
    if not outputs and options.mode != COMPARE:  # a plan record without its plan
        return None
    for name, expected in files.items():
        if expected is None or file_digest(folder / name) != expected:
            return None
    for name, expected in outputs.items():
        if Path(name).name != name or file_digest(Path(outdir) / name) != expected:
            return None
    return {key: record[key] for key in ("row", "rows", "disagreements") if key in record}


def _relative(path: str, folder: str) -> str:
    return os.path.relpath(os.path.abspath(path), folder)


def installed_version() -> str | None:
    """The installed mdpp-opt version (``None`` for a checkout that was never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mdpp-opt")
    except PackageNotFoundError:
        return None
