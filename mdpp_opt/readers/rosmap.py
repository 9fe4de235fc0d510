"""ROS map_server maps: a YAML file and the image it names, read into an occupancy grid.

This module imports Pillow, PyYAML and numpy at the top: it is imported only when an instance
names a ``map``, so that commands on other instances (and ``mdpp --help``) never load them.

The YAML is read with :func:`yaml.safe_load` only: a language tag such as
``!!python/object/apply:...`` is refused, never constructed. Before that its events are
scanned: aliases (``*name``, a few hundred bytes of which stand for 10^8 values), lists or
mappings of more than :data:`MAX_YAML_ITEMS` entries and scalars above :data:`MAX_YAML_SCALAR`
characters are refused by line; a map file needs none of them.

Fields, as ROS 2 ``nav2_map_server`` (``map_io.cpp``, ``loadMapYaml``) and ROS 1
``map_server`` read them:

``image``
    Required, a non-empty file name: relative to the YAML's folder, or absolute.
``resolution``
    Required, metres per cell; must be finite and positive (ROS does not check).
``origin``
    Required, ``[x, y, yaw]``: exactly three finite numbers, as both ROS versions require (a
    two-element origin is refused, not completed with yaw 0). The yaw is ignored by default, as
    Nav2's static costmap layer and AMCL ignore it (they place cells from origin x and y only),
    with a warning naming it; ``read_map(..., yaw="rotate")`` (an instance's ``"map_yaw":
    "rotate"``) rotates the map about the origin as map_server publishes it.
``negate``, ``occupied_thresh``, ``free_thresh``
    Required, as in both ROS versions (there is no load-time default to follow: map_server
    refuses a YAML without them). ``negate`` is ``0``/``1`` or a boolean, quoted or not, as
    yaml-cpp converts it (``"1"``, ``'yes'``, ``"On"``...); the thresholds lie in
    ``[0, 1]`` with ``free_thresh < occupied_thresh`` (ROS only checks that when saving). A
    trinary-looking image (only the grey levels 0, 205 and 254) whose ``free_thresh`` makes
    the unknown grey 205 free (above 0.196, as Humble's map_saver writes 0.25) gets a warning;
    the YAML is followed.
``mode``
    Optional: ``trinary`` (default), ``scale`` or ``raw``, in any letter case as nav2 accepts.

Other keys are ignored, as ROS ignores them. A number may also be written as a string
(``5e-2``, which YAML 1.1 reads as a string): yaml-cpp converts such scalars too.

Image: PNG, PGM/PPM/PBM (``P5`` and ``P2``) or BMP (the formats map_saver writes), 8 bits per
channel: grey, bilevel, palette, grey+alpha, RGB and RGBA; and 16-bit grey (PGM, PNG), scaled
to 8 bits as GraphicsMagick scales it (``v // 257``). 16-bit colour images are refused (Pillow
keeps only their high byte, which differs from that scaling), and so are floating-point images
and images of more than :data:`MAX_MAP_CELLS` cells, judged from the header before any pixel
is decoded.

Cells, following nav2_map_server:

- The shade of a pixel is the average of its colour channels over 255 (ROS 1, and nav2 up to
  Humble; nav2 from Jazzy 1.3.7 on takes Rec.601 luma, the same for grey pixels: map_saver
  writes only grey, so the two differ only on hand-coloured maps; the mean is kept to read
  maps as ROS 1 and Humble, the most deployed versions, do).
  Occupancy ``p`` is ``1 - shade``, or ``shade`` with ``negate``.
- ``trinary``: occupied when ``p > occupied_thresh``, free when ``p < free_thresh``, else
  unknown. The comparisons are strict, as in ROS 1 and nav2 up to Humble; nav2 from Jazzy on
  uses ``>=`` and ``<=``, which differs only for a pixel exactly on a threshold, and the strict
  form leaves such a pixel unknown (blocked by default), the safe side for a planner.
- ``scale``: the same classes; the in-between cells, which ROS turns into occupancy values
  1..99, are unknown here: the planner has no partial costs, and calling them free would let
  routes through cells that are nearly occupied.
- Alpha (``trinary`` and ``scale``): a pixel that is not fully opaque is unknown, as nav2 does
  from Jazzy on in both modes and up to Humble in ``scale`` mode. nav2 up to Humble (and ROS 1)
  average the alpha into the shade in ``trinary`` mode, which turns opaque grey "unknown"
  pixels into free ones; that is not followed.
- ``raw``: the rounded average grey level is the occupancy value itself, ``negate`` ignored
  and alpha ignored (as nav2; ROS 1 applied ``negate``). ``0`` is free, ``100`` occupied;
  everything else is unknown: ``101..255`` (including ``255``, how map_saver writes unknown) is
  ``-1`` in ROS, and ``1..99`` are partial occupancies, unknown here for the same reason as in
  ``scale`` mode.
"""

from __future__ import annotations

import logging
import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image

from mdpp_opt.errors import InstanceError
from mdpp_opt.occupancy import FREE, MODES, OCCUPIED, UNKNOWN, OccupancyGrid
from mdpp_opt.readers import MAX_FILE_BYTES, _display, _read_bytes, _read_text
from mdpp_opt.readers.fields import BOUNDED_REPR, MAX_MAGNITUDE

MAX_MAP_CELLS = 40_000_000
"""Largest image accepted, in cells (about 6300 x 6300: 316 m square at 5 cm)."""

MAX_YAML_BYTES = 64 << 10
"""Largest map YAML read: real ones are a few hundred bytes, and PyYAML is slow on big text
(64 KiB parse in well under a second)."""

MAX_YAML_ITEMS = 256
"""Most entries one YAML list or mapping of a map file may hold (``origin`` holds three)."""

MAX_YAML_SCALAR = 4096
"""Longest YAML scalar of a map file, in characters (a long image path is a few hundred)."""

IMAGE_FORMATS = ("PNG", "PPM", "BMP")
"""Pillow plugins tried (``PPM`` reads PGM and PBM too): the formats map_saver writes (bmp, pgm,
png); no other decoder ever sees the file."""

SIXTEEN_BIT_STEP = 257
"""A 16-bit sample ``v`` is the 8-bit level ``v // 257``, as GraphicsMagick (nav2 up to Humble)
scales it (``ScaleQuantumToChar`` of a Q16 build, ``ScaleShortToQuantum`` of a Q8 one)."""

TRINARY_LEVELS = (0, 205, 254)
"""The grey levels map_saver writes in trinary mode: occupied, unknown, free."""

UNKNOWN_GREY = 205
"""map_saver's unknown grey: occupancy (255 - 205) / 255 = 0.196078, free under a
``free_thresh`` above that (Humble's map_saver writes 0.25)."""

REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
"""The keys map_server requires, in the order they are checked."""

OPAQUE = 255

YAW_MODES = ("ignore", "rotate")
"""What the origin's yaw does: nothing, as Nav2 drives a map (default), or rotate the map."""

LOGGER = logging.getLogger(__name__)

_NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?")
_YAML_TAG = re.compile(r"constructor for the tag '([^']*)'")
_SIXTEEN_BIT = re.compile(r"16")


@dataclass(frozen=True)
class MapYaml:
    """The checked fields of a map YAML (see the module notes)."""

    image: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


def read_map(path: Path, shown: str | None = None, yaw: str = "ignore") -> OccupancyGrid:
    """Read a map_server YAML and its image into a classified :class:`OccupancyGrid`.

    Parameters
    ----------
    path
        The YAML file (relative paths are taken from the current directory).
    shown
        How the user named the YAML; messages say ``map <its file name>``. Default: ``path``.
    yaw
        ``"ignore"`` (the default): the origin's yaw is dropped, as Nav2's static costmap layer
        and AMCL drop it, with one warning logged when it is not 0; ``"rotate"``: the map is
        rotated by it about the origin, as map_server publishes it (:data:`YAW_MODES`).

    Returns
    -------
    OccupancyGrid
        ``source`` is ``path``, ``image`` the image path resolved against the YAML's folder;
        ``state`` and ``grey`` are read-only, row 0 at the image top; ``origin`` is the pose
        the planner uses (its yaw 0 when ignored, the file's yaw in ``ignored_yaw``).

    Notes
    -----
    Warnings go to this module's logger (the CLI prints them as ``warning:`` lines): the
    ignored yaw, and a trinary-looking image (only the grey levels 0, 205, 254) whose
    ``free_thresh`` makes map_saver's unknown grey free, as Humble's map_saver writes it.

    Raises
    ------
    InstanceError
        One line naming the YAML file and the field or image at fault, for every unreadable,
        malformed, unsupported or too large input.
    """
    path = Path(path)
    label = _label(path, shown)
    fields = parse_map_yaml(_load_yaml(path, label), label)
    image_path = _image_path(path, fields.image)
    sums, count, alpha = _read_pixels(image_path, fields.image, label)
    _check_extent(sums.shape, fields, label)
    state, grey = classify(sums, count, alpha, fields)
    state.setflags(write=False)
    grey.setflags(write=False)
    _warn_unknown_grey_free(state, grey, fields, label)
    origin, ignored = _planned_origin(fields.origin, yaw, label)
    return OccupancyGrid(
        source=str(path),
        image=str(image_path),
        resolution=fields.resolution,
        origin=origin,
        ignored_yaw=ignored,
        state=state,
        grey=grey,
        mode=fields.mode,
        negate=fields.negate,
        occupied_thresh=fields.occupied_thresh,
        free_thresh=fields.free_thresh,
    )


def _planned_origin(
    origin: tuple[float, float, float], yaw: str, label: str
) -> tuple[tuple[float, float, float], float]:
    """``(origin the planner uses, the yaw it ignores)`` for the YAML's ``origin``."""
    if yaw not in YAW_MODES:
        raise ValueError(f"yaw must be one of {YAW_MODES}, got {yaw!r}")
    x, y, angle = origin
    if yaw == "rotate" or angle == 0:
        return origin, 0.0
    LOGGER.warning(
        "%s: origin yaw %g rad (%.1f degrees) ignored, as Nav2's costmap and AMCL ignore it; "
        '"map_yaw": "rotate" in the instance plans in map_server\'s rotated frame instead',
        label,
        angle,
        math.degrees(angle),
    )
    return (x, y, 0.0), angle


def _warn_unknown_grey_free(
    state: np.ndarray, grey: np.ndarray, fields: MapYaml, label: str
) -> None:
    """Warn when a map_saver trinary image's unknown grey reads as free (Humble's 0.25)."""
    if fields.mode != "trinary":
        return
    counts = np.bincount(grey.ravel(), minlength=256)
    if counts[UNKNOWN_GREY] == 0 or counts.sum() != counts[list(TRINARY_LEVELS)].sum():
        return
    unknown = grey == UNKNOWN_GREY
    if not (state[unknown] == FREE).any():
        return
    LOGGER.warning(
        "%s: free_thresh %g makes the unknown grey 205 of this trinary map free, as Humble's "
        "map_saver writes it (0.25; fixed from Jazzy 1.3.8); following the YAML: set "
        "free_thresh: 0.196 to keep unknown space blocked",
        label,
        fields.free_thresh,
    )


def _label(path: Path, shown: str | None) -> str:
    """``map depot.yaml``: how every message names the map."""
    name = (shown if shown is not None else str(path)).replace("\\", "/").rsplit("/", 1)[-1]
    return f"map {_display(Path(name)) if name else _display(path)}"


# --- the YAML ------------------------------------------------------------------------------


def _load_yaml(path: Path, label: str) -> Mapping[Any, Any]:
    """The YAML document, which must be a mapping; every failure is one line."""
    text = _read_text(
        path,
        label=label,
        what="a map YAML file",
        limit=MAX_YAML_BYTES,
        missing=f"{label}: no such file (looked for {_display(path)})",
    )
    try:
        _check_yaml_events(text, label)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        raise InstanceError(_yaml_problem(exc, label), "map") from None
    except RecursionError:
        raise InstanceError(f"{label}: invalid YAML: nested too deeply", "map") from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError) as exc:
        # safe_load raises ValueError for impossible dates (2020-13-45) or a bad !!float.
        raise InstanceError(f"{label}: invalid YAML: {_one_line(exc)}", "map") from None
    if data is None:
        raise InstanceError(f"{label} holds no YAML document (only comments?)", "map")
    if not isinstance(data, Mapping):
        raise InstanceError(
            f"{label} must be a YAML mapping of map_server fields, got {_kind(data)}", "map"
        )
    return data


def _check_yaml_events(text: str, label: str) -> None:
    """Refuse aliases and oversized nodes before anything is constructed.

    An alias shares a node, so a few hundred bytes of nested aliases stand for 10^8 strings
    ("billion laughs"): constructing them is cheap, but anything that walks the value (a
    check, an error message) never ends. A map file has no use for them. Without aliases the
    constructed value is no larger than the text, and the caps on entries and scalar length
    keep every value a message might show small.

    Raises
    ------
    InstanceError
        Naming the first alias or oversized node and its line.
    yaml.MarkedYAMLError
        For text that is not YAML (the caller words it).
    """
    # Per open collection: [nodes seen, nodes per entry] (a mapping entry is a key and a value).
    open_nodes: list[list[int]] = []
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        where = f" at line {event.start_mark.line + 1}" if event.start_mark is not None else ""
        if isinstance(event, yaml.AliasEvent):
            raise InstanceError(
                f"{label}: YAML alias *{event.anchor}{where} is not allowed "
                "(map files hold plain values)",
                "map",
            )
        if isinstance(event, yaml.CollectionEndEvent):
            open_nodes.pop()
            continue
        if not isinstance(event, yaml.NodeEvent):
            continue
        if open_nodes:
            parent = open_nodes[-1]
            parent[0] += 1
            if parent[0] > parent[1] * MAX_YAML_ITEMS:
                raise InstanceError(
                    f"{label}: a YAML node{where} holds more than {MAX_YAML_ITEMS} items "
                    "(map files hold a few fields)",
                    "map",
                )
        if isinstance(event, yaml.SequenceStartEvent):
            open_nodes.append([0, 1])
        elif isinstance(event, yaml.MappingStartEvent):
            open_nodes.append([0, 2])
        elif isinstance(event, yaml.ScalarEvent) and len(event.value) > MAX_YAML_SCALAR:
            raise InstanceError(
                f"{label}: a YAML value{where} is {len(event.value):,} characters long, "
                f"more than the {MAX_YAML_SCALAR:,} a map file needs",
                "map",
            )


def _yaml_problem(exc: yaml.MarkedYAMLError, label: str) -> str:
    mark = exc.problem_mark or exc.context_mark
    where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
    problem = exc.problem or exc.context or "cannot parse"
    tag = _YAML_TAG.search(problem)
    if tag is not None:
        shown_tag = tag.group(1).replace("tag:yaml.org,2002:", "!!")
        return (
            f"{label}: YAML tag {shown_tag!r}{where} is not allowed (map files hold plain values)"
        )
    return f"{label}: invalid YAML{where}: {_one_line(problem)}"


def parse_map_yaml(data: Mapping[Any, Any], label: str = "map") -> MapYaml:
    """Check the fields of a decoded map YAML (see the module notes for the rules).

    Raises
    ------
    InstanceError
        ``<label>: <field> ...`` for the first missing or bad field.
    """
    for key in REQUIRED:
        if key not in data:
            raise InstanceError(f"{label} has no '{key}' (map_server requires it)", "map")
    image = data["image"]
    if not isinstance(image, str):
        raise InstanceError(f"{label}: image must be a file name, got {_short(image)}", "map")
    if not image.strip():
        raise InstanceError(f"{label}: image is empty", "map")
    resolution = _number(data["resolution"], "resolution", label)
    if resolution <= 0:
        raise InstanceError(f"{label}: resolution must be positive, got {resolution:g}", "map")
    occupied = _threshold(data["occupied_thresh"], "occupied_thresh", label)
    free = _threshold(data["free_thresh"], "free_thresh", label)
    if not free < occupied:
        raise InstanceError(
            f"{label}: free_thresh {free:g} must be below occupied_thresh {occupied:g}", "map"
        )
    return MapYaml(
        image=image,
        resolution=resolution,
        origin=_origin(data["origin"], label),
        negate=_negate(data["negate"], label),
        occupied_thresh=occupied,
        free_thresh=free,
        mode=_mode(data.get("mode", "trinary"), label),
    )


def _number(value: Any, key: str, label: str) -> float:
    """A finite number no larger than the coordinates mdpp accepts; numeric strings too."""
    number: float | None = None
    if isinstance(value, int | float) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        number = float(value.strip())
    if number is None:
        raise InstanceError(f"{label}: {key} must be a number, got {_short(value)}", "map")
    if not math.isfinite(number):
        raise InstanceError(f"{label}: {key} must be finite, got {number}", "map")
    if abs(number) > MAX_MAGNITUDE:
        raise InstanceError(
            f"{label}: {key} is too large, got {number:g} (at most {MAX_MAGNITUDE:g})", "map"
        )
    return number


def _threshold(value: Any, key: str, label: str) -> float:
    number = _number(value, key, label)
    if not 0 <= number <= 1:
        raise InstanceError(f"{label}: {key} must be between 0 and 1, got {number:g}", "map")
    return number


def _origin(value: Any, label: str) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise InstanceError(f"{label}: origin must be [x, y, yaw], got {_short(value)}", "map")
    x, y, yaw = (
        _number(v, f"origin {k}", label) for v, k in zip(value, ("x", "y", "yaw"), strict=True)
    )
    return (x, y, yaw)


def _negate(value: Any, label: str) -> bool:
    """``negate`` as nav2 reads it with yaml-cpp: an integer, else a boolean.

    yaml-cpp converts a scalar's text whatever its quoting, so ``"1"`` is 1 and ``'true'`` is
    true; its booleans are ``y``/``n``, ``yes``/``no``, ``true``/``false``, ``on``/``off`` in
    lower case, upper case or capitalised (``convert<bool>::decode``). PyYAML already turns
    the unquoted YAML 1.1 booleans into ``bool``; the rest arrive here as strings.
    """
    # nav2 takes any non-zero integer as true; 0/1 and booleans cover every map_saver file,
    # and a 2 or a 0.5 is more likely a mistake than a wish.
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        if _YAML_CPP_INT.fullmatch(value):
            value = int(value)
        elif _flexible_case(value) and value.lower() in YAML_CPP_BOOLS:
            return YAML_CPP_BOOLS[value.lower()]
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise InstanceError(
        f"{label}: negate must be 0 or 1 (or true/false), got {_short(value)}", "map"
    )


YAML_CPP_BOOLS = {
    **dict.fromkeys(("y", "yes", "true", "on"), True),
    **dict.fromkeys(("n", "no", "false", "off"), False),
}
"""The boolean words of yaml-cpp (``src/convert.cpp``), lower case."""

_YAML_CPP_INT = re.compile(r"[-+]?[0-9]+")


def _flexible_case(text: str) -> bool:
    """yaml-cpp's ``IsFlexibleCase``: all lower, all upper, or capitalised."""
    rest = text[1:]
    return text.islower() or text.isupper() or (text[:1].isupper() and rest.islower())


def _mode(value: Any, label: str) -> str:
    mode = value.strip().lower() if isinstance(value, str) else None
    if mode not in MODES:
        choices = ", ".join(MODES[:-1]) + f" or {MODES[-1]}"
        raise InstanceError(f"{label}: mode must be {choices}, got {_short(value)}", "map")
    return mode


def _image_path(yaml_path: Path, image: str) -> Path:
    """The image named in the YAML: absolute as given, else in the YAML's folder (as ROS)."""
    given = Path(image)
    return given if given.is_absolute() else yaml_path.parent / given


# --- the image -----------------------------------------------------------------------------


def _read_pixels(path: Path, given: str, label: str) -> tuple[np.ndarray, int, np.ndarray | None]:
    """``(sums, count, alpha)``: per pixel the sum of its ``count`` colour channels (uint16),
    and its alpha (uint8) or ``None`` when the image has no transparency."""
    where = f"{label}: image {_display(Path(given))}"
    data = _read_bytes(
        path,
        label=where,
        what="an image file",
        limit=MAX_FILE_BYTES,
        missing=f"{label}: no such image file {given!r} (looked for {_display(path)})",
    )
    with _open_image(data, where) as image:
        _check_pixel_type(image, where)
        _check_size(image.size, where)
        try:
            image.load()
            return _channels(image, where)
        except InstanceError:
            raise
        except Exception as exc:  # decoders raise many types on broken data
            raise InstanceError(f"{where} cannot be decoded ({_one_line(exc)})", "map") from None


def _open_image(data: bytes, where: str) -> Image.Image:
    """Pillow's image of ``data``, header only; bombs and unknown formats are refused."""
    with warnings.catch_warnings():
        # Pillow only warns between MAX_IMAGE_PIXELS and twice that: make it an error, so
        # that whatever Pillow thinks too large is refused whatever MAX_MAP_CELLS says.
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        try:
            return Image.open(BytesIO(data), formats=IMAGE_FORMATS)
        except Image.UnidentifiedImageError:
            raise InstanceError(
                f"{where} is not a PNG, PGM or BMP image (unknown format or broken header)",
                "map",
            ) from None
        except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
            raise InstanceError(f"{where} is too large ({_one_line(exc)})", "map") from None
        except Exception as exc:  # plugins raise SyntaxError, ValueError...
            raise InstanceError(
                f"{where} is not a PNG, PGM or BMP image Pillow can read ({_one_line(exc)})",
                "map",
            ) from None


def _check_pixel_type(image: Image.Image, where: str) -> None:
    """Refuse what is neither 8 bits per channel nor 16-bit grey, before decoding."""
    mode = image.mode
    if mode == "F":
        raise InstanceError(f"{where}: floating-point images are not supported", "map")
    if _is_sixteen_bit_grey(image):
        return
    if mode == "I" or mode.startswith("I;"):
        raise InstanceError(
            f"{where}: integer images (mode {mode}) are not supported; use 8 or 16-bit grey",
            "map",
        )
    if _stored_as_16_bit(image):
        # Pillow keeps only the high byte of 16-bit colour samples, not GraphicsMagick's
        # v // 257, so such an image would read differently from nav2 in 1 level of 257.
        raise InstanceError(
            f"{where}: 16-bit colour images are not supported (save the map as 16-bit grey "
            "or with 8 bits per channel)",
            "map",
        )
    if mode not in ("1", "L", "LA", "P", "PA", "RGB", "RGBA", "RGBX"):
        raise InstanceError(
            f"{where}: colour mode {mode} is not supported (use grey, RGB or RGBA)", "map"
        )


def _is_sixteen_bit_grey(image: Image.Image) -> bool:
    """A 16-bit grey PGM (Pillow mode ``I``, samples scaled to 0..65535 from any maxval) or PNG
    (mode ``I;16``, ``I;16B``...; or ``I`` with a 16-bit raw mode)."""
    mode = image.mode
    if mode.startswith("I;16"):
        return True
    return mode == "I" and (image.format == "PPM" or _stored_as_16_bit(image))


def _stored_as_16_bit(image: Image.Image) -> bool:
    """Whether the file holds 16-bit samples Pillow would quietly cut to 8 bits (16-bit RGB,
    RGBA or grey+alpha PNGs open as 8-bit modes; their raw mode tells)."""
    for tile in getattr(image, "tile", None) or ():
        args = tile[3] if len(tile) > 3 else None
        raw = args if isinstance(args, str) else (args[0] if isinstance(args, tuple) else None)
        if isinstance(raw, str) and _SIXTEEN_BIT.search(raw):
            return True
    return False


def _check_size(size: tuple[int, int], where: str) -> None:
    width, height = size
    if width <= 0 or height <= 0:
        raise InstanceError(f"{where} has no pixels ({width} x {height})", "map")
    if width * height > MAX_MAP_CELLS:
        raise InstanceError(
            f"{where} is too large: {width} x {height} = {width * height:,} cells, "
            f"at most {MAX_MAP_CELLS:,}",
            "map",
        )


def _channels(image: Image.Image, where: str) -> tuple[np.ndarray, int, np.ndarray | None]:
    """Colour sums, channel count and alpha of a decoded image (see :func:`_read_pixels`)."""
    if _is_sixteen_bit_grey(image):
        return _sixteen_bit_grey(image, where)
    if "transparency" in image.info:
        # A tRNS chunk: ImageMagick (nav2) reads it as an alpha channel, so do we.
        image = image.convert("LA" if image.mode in ("1", "L") else "RGBA")
    elif image.mode == "1":
        image = image.convert("L")
    elif image.mode in ("P", "RGBX"):
        image = image.convert("RGB")
    elif image.mode == "PA":
        image = image.convert("RGBA")
    pixels = np.asarray(image)
    if pixels.ndim == 2:
        return pixels.astype(np.uint16), 1, None
    if image.mode not in ("LA", "RGB", "RGBA"):
        raise InstanceError(f"{where}: colour mode {image.mode} is not supported", "map")
    count = 1 if image.mode == "LA" else 3
    sums = pixels[..., :count].sum(axis=2, dtype=np.uint16)
    alpha = pixels[..., -1] if image.mode in ("LA", "RGBA") else None
    return sums, count, alpha


def _sixteen_bit_grey(image: Image.Image, where: str) -> tuple[np.ndarray, int, np.ndarray | None]:
    """A 16-bit grey image as 8-bit levels ``v // 257`` (:data:`SIXTEEN_BIT_STEP`), with the
    pixels of a PNG's transparent grey (a ``tRNS`` value) as alpha 0."""
    samples = np.asarray(image).astype(np.int64)
    if samples.size and (samples.min() < 0 or samples.max() > 0xFFFF):
        raise InstanceError(f"{where}: samples beyond 16 bits are not supported", "map")
    alpha = None
    transparent = image.info.get("transparency")
    if isinstance(transparent, int):
        alpha = np.where(samples == transparent, 0, OPAQUE).astype(np.uint8)
    return (samples // SIXTEEN_BIT_STEP).astype(np.uint16), 1, alpha


def classify(
    sums: np.ndarray, count: int, alpha: np.ndarray | None, fields: MapYaml
) -> tuple[np.ndarray, np.ndarray]:
    """``(state, grey)`` of every pixel, by the rules in the module notes.

    Parameters
    ----------
    sums
        ``(rows, cols)`` sums of each pixel's ``count`` colour channels.
    count
        1 (grey) or 3 (RGB).
    alpha
        ``(rows, cols)`` alpha, or ``None`` for an image without transparency.
    fields
        The YAML's mode, negate and thresholds.

    Returns
    -------
    tuple of numpy.ndarray
        The cell states (:data:`~mdpp_opt.occupancy.FREE`, ``OCCUPIED``, ``UNKNOWN``) and the
        rounded average grey levels, both uint8.
    """
    # Every pixel's class depends only on its channel sum: one lookup table of at most 766
    # entries, computed in float64 as ROS computes each pixel, then indexed by the sums.
    average = np.arange(255 * count + 1, dtype=np.float64) / count
    grey_of = np.rint(average).astype(np.uint8)  # an average of 3 integers never ends in .5
    state_of = np.full(average.shape, UNKNOWN, dtype=np.uint8)
    if fields.mode == "raw":
        state_of[grey_of == 0] = FREE
        state_of[grey_of == 100] = OCCUPIED
    else:
        shade = average / 255.0
        occupancy = shade if fields.negate else 1.0 - shade
        state_of[occupancy > fields.occupied_thresh] = OCCUPIED
        state_of[occupancy < fields.free_thresh] = FREE
    state = state_of[sums]
    if alpha is not None and fields.mode != "raw":
        state[alpha < OPAQUE] = UNKNOWN
    return state, grey_of[sums]


def _check_extent(shape: tuple[int, ...], fields: MapYaml, label: str) -> None:
    """The map must fit in the coordinates mdpp accepts (a huge resolution would overflow)."""
    extent = max(shape[0], shape[1]) * fields.resolution
    if extent + max(abs(fields.origin[0]), abs(fields.origin[1])) > MAX_MAGNITUDE:
        raise InstanceError(
            f"{label}: resolution {fields.resolution:g} makes the map {extent:g} m across, "
            f"beyond the coordinates mdpp accepts ({MAX_MAGNITUDE:g})",
            "map",
        )


# --- message helpers -----------------------------------------------------------------------


def _one_line(value: object) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _short(value: Any) -> str:
    """At most 40 characters of ``value``'s repr, at a cost bounded whatever its size."""
    text = _one_line(BOUNDED_REPR.repr(value))
    return text if len(text) <= 40 else text[:37] + "..."


YAML_KINDS = {"list": "a list", "str": "a string", "int": "a number", "float": "a number"}


def _kind(value: Any) -> str:
    return YAML_KINDS.get(type(value).__name__, type(value).__name__)
