"""Instance readers, chosen by file extension."""

from __future__ import annotations

import os
from pathlib import Path

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance
from mdpp_opt.readers.base import (  # re-exported: the batch's bytes reach every reader here
    GIVEN_FILES as GIVEN_FILES,
)
from mdpp_opt.readers.base import MAX_FILE_BYTES as MAX_FILE_BYTES  # re-exported: its old home
from mdpp_opt.readers.base import (
    FileTooLargeError as FileTooLargeError,
)
from mdpp_opt.readers.base import (
    NotARegularFileError as NotARegularFileError,
)
from mdpp_opt.readers.base import _display, _read_text
from mdpp_opt.readers.base import fetch_bytes as fetch_bytes
from mdpp_opt.readers.base import given_key as given_key


def load_instance(path: str | os.PathLike[str], check: bool = True) -> Instance:
    """Read an instance file (``.json``, ``.geojson``, ``.tsp``) and check it.

    Parameters
    ----------
    path
        The file; its extension chooses the reader. A ``map`` it names is read relative to its
        folder.
    check
        Also check the geometry (every terminal in free space); structure is always checked.
        The free space built for the check is remembered for this instance object
        (:func:`~mdpp_opt.geometry.freespace.free_space_of`), so planning it does not build
        it again.

    Raises
    ------
    InstanceError
        Naming the offending element, for unreadable, malformed or infeasible files.
    """
    file = Path(path)
    shown = _display(file)
    text = _read_text(file)
    suffix = file.suffix.lower()
    name = file.stem
    if suffix == ".tsp":
        from mdpp_opt.readers.tsplib import read_tsplib

        instance = read_tsplib(text, name)
    elif suffix == ".geojson":
        from mdpp_opt.readers.geojson_instance import read_geojson_instance

        instance = read_geojson_instance(text, name, base=file.parent)
    elif suffix == ".json":
        from mdpp_opt.readers.json_instance import read_json_instance

        instance = read_json_instance(text, name, base=file.parent)
    else:
        raise InstanceError(
            f"{shown}: unknown instance format {suffix or '(no extension)'!r}"
            " (use .json, .geojson or .tsp)",
            "file",
        )
    instance = _with_source(instance, str(file))
    if check and instance.graph is None:  # a graph's terminals are its nodes by construction
        from mdpp_opt.geometry.freespace import free_space_of

        free_space_of(instance)
    return instance


def _with_source(instance: Instance, source: str) -> Instance:
    from dataclasses import replace

    return replace(instance, source=source)
