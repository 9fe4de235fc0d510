"""Uploaded ROS maps: a map_server YAML and its image, checked by the CLI's own reader.

An upload is written to a staging folder under ``DATA/maps`` with names the service chooses
(the YAML under its uploaded file name made safe, the image as ``image.png`` or
``image.pgm`` by its content), the YAML's ``image`` field rewritten to that name, and then
read with :func:`mdpp_opt.readers.rosmap.read_map` exactly as ``mdpp solve`` reads a map: YAML
tags, decompression bombs, bad fields and images are refused with the CLI's one line. Only a
map that reads is renamed into ``DATA/maps/<id>/``; the id is the start of the SHA-256 of the
upload, so uploading the same map twice gives the same id.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Any

from mdpp_opt.errors import InstanceError
from mdpp_opt.service.instances import MAP_PREFIX, map_folder

DISPLAY = "display.png"
"""The map as the web page shows it: free white, occupied black, unknown grey (a PNG, as
browsers draw no PGM)."""

META = "map.json"

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_yaml_name(name: str | None) -> str:
    """The uploaded YAML's file name reduced to ``[A-Za-z0-9._-]``, ending in ``.yaml``.

    Only its last component counts; messages name the map by it (``map warehouse.yaml``), as
    the CLI names the file it was given.
    """
    base = (name or "").replace("\\", "/").rsplit("/", 1)[-1]
    stem = _UNSAFE.sub("_", base.rsplit(".", 1)[0] if "." in base else base).strip("._")
    return f"{stem[:60] or 'map'}.yaml"


def image_name(data: bytes) -> str:
    """``image.png`` or ``image.pgm`` by the content's signature (else ``image.bin``, which
    the reader then refuses as no supported image)."""
    if data.startswith(b"\x89PNG"):
        return "image.png"
    if data[:2] in (b"P2", b"P5", b"P1", b"P4", b"P3", b"P6"):
        return "image.pgm"
    return "image.bin"


def save_map(
    maps: Path, yaml_data: bytes, yaml_filename: str | None, image_data: bytes
) -> dict[str, Any]:
    """Check an uploaded map and keep it under ``maps/<id>/``; its description.

    Returns
    -------
    dict
        ``id``, ``name`` (the YAML's file name), ``resolution``, ``origin``, ``width`` and
        ``height`` (cells): what :class:`mdpp_opt.service.models.MapInfo` holds.

    Raises
    ------
    InstanceError
        With the CLI's one-line message for a YAML or image it would refuse.
    """
    from mdpp_opt.readers.rosmap import _label, _load_yaml, parse_map_yaml, read_map

    name = safe_yaml_name(yaml_filename)
    map_id = hashlib.sha256(
        name.encode() + b"\0" + hashlib.sha256(yaml_data).digest() + image_data
    ).hexdigest()[:16]
    folder = map_folder(maps, map_id)
    if (folder / META).is_file():
        return json.loads((folder / META).read_text())
    maps.mkdir(parents=True, exist_ok=True)
    staging = maps / f".upload-{secrets.token_hex(6)}"
    staging.mkdir()
    try:
        raw = staging / "upload.yaml"
        raw.write_bytes(yaml_data)
        label = _label(Path(name), name)
        fields = _load_yaml(raw, label)  # tags, syntax, size: as the CLI reads a map
        parse_map_yaml(fields, label)
        image = image_name(image_data)
        (staging / image).write_bytes(image_data)
        import yaml

        rewritten = {str(k): v for k, v in fields.items()}
        rewritten["image"] = image  # the service's name, never the upload's path
        (staging / name).write_text(yaml.safe_dump(rewritten, sort_keys=False))
        raw.unlink()
        grid = read_map(staging / name, shown=name)
        _write_display(grid, staging / DISPLAY)
        height, width = grid.state.shape
        info = {
            "id": map_id,
            "reference": f"{MAP_PREFIX}{map_id}",
            "name": name,
            "resolution": grid.resolution,
            "origin": list(grid.origin),
            "width": int(width),
            "height": int(height),
            "known": _known_extent(grid),
        }
        (staging / META).write_text(json.dumps(info))
        try:
            os.rename(staging, folder)
        except OSError:
            if not (folder / META).is_file():  # not just the same map uploaded meanwhile
                raise
        return json.loads((folder / META).read_text())
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def map_info(maps: Path, map_id: str) -> dict[str, Any] | None:
    """The description of uploaded map ``map_id``, or ``None`` if there is none."""
    try:
        folder = map_folder(maps, map_id)
    except InstanceError:
        return None
    with contextlib.suppress(OSError, ValueError):
        return json.loads((folder / META).read_text())
    return None


def _known_extent(grid: Any) -> list[float] | None:
    """``[x0, y0, x1, y1]`` around the cells that are not unknown (what a view should show of
    a map that is mostly unexplored), or ``None`` when every cell is unknown."""
    import numpy as np

    from mdpp_opt.occupancy import UNKNOWN

    rows, cols = np.nonzero(grid.state != UNKNOWN)
    if rows.size == 0:
        return None
    height = grid.state.shape[0]
    ox, oy, res = grid.origin[0], grid.origin[1], grid.resolution
    return [
        ox + int(cols.min()) * res,
        oy + (height - int(rows.max()) - 1) * res,
        ox + (int(cols.max()) + 1) * res,
        oy + (height - int(rows.min())) * res,
    ]


def _write_display(grid: Any, path: Path) -> None:
    """The grid's three states as an 8-bit grey PNG (row 0 at the top, as the image)."""
    import numpy as np
    from PIL import Image

    from mdpp_opt.occupancy import FREE, OCCUPIED

    shades = np.full(grid.state.shape, 205, dtype=np.uint8)  # unknown: map_server's grey
    shades[grid.state == FREE] = 254
    shades[grid.state == OCCUPIED] = 0
    Image.fromarray(shades, mode="L").save(path, format="PNG")
