"""The ROS map_server reader: fields, modes, image kinds, the real maps, instance integration.

Images are written with Pillow into ``tmp_path`` with known grey levels, so every expected
class follows from the map_server rule by hand: occupancy ``p = (255 - v) / 255`` (``v / 255``
with ``negate``), occupied when ``p > occupied_thresh``, free when ``p < free_thresh``.
Refusals (one ``error:`` line, exit 2) are in ``tests/test_bad_inputs.py``.
"""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from mdpp_opt.errors import InstanceError
from mdpp_opt.occupancy import FREE, OCCUPIED, UNKNOWN
from mdpp_opt.readers import load_instance
from mdpp_opt.readers.rosmap import read_map

MAPS = Path("/work/shared/maps")
ROOT = Path(__file__).resolve().parents[1]
FR, OC, UN = FREE, OCCUPIED, UNKNOWN

# grey level -> class with negate 0, occupied_thresh 0.65, free_thresh 0.196
# (p = 1.0, 0.80, 0.651, 0.647, 0.41, 0.2, 0.196078, 0.098, 0.004, 0.0)
LEVELS = [0, 50, 89, 90, 150, 204, 205, 230, 254, 255]
TRINARY = [OC, OC, OC, UN, UN, UN, UN, FR, FR, FR]


def write_yaml(folder: Path, image: str, name: str = "map.yaml", **fields: object) -> Path:
    """A map YAML naming ``image``, with map_saver's usual values unless ``fields`` says."""
    values: dict[str, object] = {
        "image": image,
        "resolution": 0.05,
        "origin": "[0.0, 0.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    values.update(fields)
    path = folder / name
    path.write_text("".join(f"{key}: {value}\n" for key, value in values.items()))
    return path


def grey_map(folder: Path, levels: list[int], fmt: str = "PGM", **fields: object) -> Path:
    """A one-row grey image of ``levels`` and its YAML."""
    name = "row.pgm" if fmt == "PGM" else "row.png"
    Image.fromarray(np.array([levels], dtype=np.uint8), mode="L").save(folder / name)
    return write_yaml(folder, name, **fields)


def row(path: Path) -> list[int]:
    return read_map(path).state[0].tolist()


# --- fields and modes ------------------------------------------------------------------------


def test_trinary_classes_follow_map_server(tmp_path: Path) -> None:
    grid = read_map(grey_map(tmp_path, LEVELS))
    assert grid.state[0].tolist() == TRINARY
    assert grid.grey[0].tolist() == LEVELS
    assert grid.mode == "trinary" and grid.negate is False
    assert (grid.occupied_thresh, grid.free_thresh) == (0.65, 0.196)
    assert grid.state.dtype == np.uint8 and grid.grey.dtype == np.uint8
    assert not grid.state.flags.writeable and not grid.grey.flags.writeable


def test_png_reads_like_pgm(tmp_path: Path) -> None:
    assert row(grey_map(tmp_path, LEVELS, fmt="PNG")) == TRINARY


def test_plain_ascii_pgm_p2(tmp_path: Path) -> None:
    (tmp_path / "plain.pgm").write_text("P2\n# a comment\n4 1\n255\n0 100 205 254\n")
    assert row(write_yaml(tmp_path, "plain.pgm")) == [OC, UN, UN, FR]


def test_pgm_with_small_maxval_is_scaled_to_eight_bits(tmp_path: Path) -> None:
    # maxval 15: 0, 15 -> 0, 255 (Pillow and ImageMagick both scale to full range)
    (tmp_path / "four_bit.pgm").write_bytes(b"P5\n2 1\n15\n\x00\x0f")
    assert row(write_yaml(tmp_path, "four_bit.pgm")) == [OC, FR]


def test_thresholds_are_strict_comparisons(tmp_path: Path) -> None:
    # p = 1.0 for black is not above occupied_thresh 1.0, p = 0.0 for white not below 0.0:
    # both stay unknown (ROS 1 and nav2 up to Humble compare strictly).
    path = grey_map(tmp_path, [0, 128, 255], occupied_thresh=1.0, free_thresh=0.0)
    assert row(path) == [UN, UN, UN]


def test_thresholds_move_the_classes(tmp_path: Path) -> None:
    # free_thresh 0.25 (nav2's depot map) makes 205 free: p = 0.196 < 0.25
    assert row(grey_map(tmp_path, [205, 150], free_thresh=0.25)) == [FR, UN]
    assert row(grey_map(tmp_path, [205, 150], occupied_thresh=0.4)) == [UN, OC]


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    path = grey_map(tmp_path, LEVELS, negate=1)
    expected = [
        OC if v / 255 > 0.65 else FR if v / 255 < 0.196 else UN for v in LEVELS
    ]  # p = v/255
    assert row(path) == expected == [FR, UN, UN, UN, UN, OC, OC, OC, OC, OC]
    assert read_map(path).negate is True
    assert row(grey_map(tmp_path, LEVELS, negate="true")) == expected


def test_scale_mode_counts_in_between_as_unknown(tmp_path: Path) -> None:
    assert row(grey_map(tmp_path, LEVELS, mode="scale")) == TRINARY
    assert read_map(grey_map(tmp_path, LEVELS, mode="Scale")).mode == "scale"  # as nav2


def test_raw_mode_reads_the_value_as_occupancy(tmp_path: Path) -> None:
    levels = [0, 1, 50, 99, 100, 101, 200, 254, 255]
    expected = [FR, UN, UN, UN, OC, UN, UN, UN, UN]
    assert row(grey_map(tmp_path, levels, mode="raw")) == expected
    # nav2 ignores negate in raw mode
    assert row(grey_map(tmp_path, levels, mode="raw", negate=1)) == expected


def test_trinary_is_the_default_mode_and_extra_keys_are_ignored(tmp_path: Path) -> None:
    Image.fromarray(np.array([LEVELS], dtype=np.uint8)).save(tmp_path / "m.pgm")
    path = tmp_path / "m.yaml"
    path.write_text(
        "image: m.pgm\nresolution: 5e-2\norigin: [-1, '2.5', 0.3]\nnegate: false\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nelevation_image: e.pgm\nbinary: false\n"
    )
    grid = read_map(path)
    assert grid.state[0].tolist() == TRINARY
    # 5e-2 is a string to YAML 1.1, a number to yaml-cpp: read as ROS reads it
    assert grid.resolution == 0.05
    # the yaw is read (a string too), then ignored as Nav2 ignores it
    assert grid.origin == (-1.0, 2.5, 0.0) and grid.ignored_yaw == 0.3


# --- image kinds ---------------------------------------------------------------------------


def test_rgb_is_averaged_like_map_server(tmp_path: Path) -> None:
    pixels = np.array([[[255, 0, 0], [0, 255, 255], [255, 255, 250], [10, 20, 30]]], np.uint8)
    Image.fromarray(pixels, mode="RGB").save(tmp_path / "rgb.png")
    grid = read_map(write_yaml(tmp_path, "rgb.png"))
    # averages 85, 170, 253.33, 20 -> p = 0.667, 0.333, 0.0065, 0.92
    assert grid.state[0].tolist() == [OC, UN, FR, OC]
    assert grid.grey[0].tolist() == [85, 170, 253, 20]


def test_rgba_transparent_pixels_are_unknown(tmp_path: Path) -> None:
    pixels = np.array(
        [[[0, 0, 0, 255], [0, 0, 0, 254], [255, 255, 255, 255], [255, 255, 255, 0]]], np.uint8
    )
    Image.fromarray(pixels, mode="RGBA").save(tmp_path / "rgba.png")
    for mode in ("trinary", "scale"):
        grid = read_map(write_yaml(tmp_path, "rgba.png", mode=mode))
        assert grid.state[0].tolist() == [OC, UN, FR, UN], mode
    assert read_map(write_yaml(tmp_path, "rgba.png")).grey[0].tolist() == [0, 0, 255, 255]
    # raw ignores alpha, as nav2 does
    assert row(write_yaml(tmp_path, "rgba.png", mode="raw")) == [FR, FR, UN, UN]


def test_grey_with_alpha_and_grey_with_a_transparent_value(tmp_path: Path) -> None:
    la = np.array([[[0, 255], [254, 255], [254, 100]]], np.uint8)
    Image.fromarray(la, mode="LA").save(tmp_path / "la.png")
    assert row(write_yaml(tmp_path, "la.png")) == [OC, FR, UN]
    Image.fromarray(np.array([[0, 254, 255]], np.uint8)).save(tmp_path / "t.png", transparency=254)
    assert row(write_yaml(tmp_path, "t.png")) == [OC, UN, FR]


def test_palette_images(tmp_path: Path) -> None:
    image = Image.new("P", (3, 1))
    image.putpalette([0, 0, 0, 205, 205, 205, 254, 254, 254])
    for x in range(3):
        image.putpixel((x, 0), x)
    image.save(tmp_path / "p.png")
    grid = read_map(write_yaml(tmp_path, "p.png"))
    assert grid.state[0].tolist() == [OC, UN, FR]
    assert grid.grey[0].tolist() == [0, 205, 254]
    image.save(tmp_path / "pt.png", transparency=0)
    assert row(write_yaml(tmp_path, "pt.png")) == [UN, UN, FR]


def test_bilevel_images(tmp_path: Path) -> None:
    image = Image.new("1", (3, 1))
    image.putpixel((1, 0), 1)
    image.save(tmp_path / "b.png")
    image.save(tmp_path / "b.pbm")
    assert row(write_yaml(tmp_path, "b.png")) == [OC, FR, OC]
    assert row(write_yaml(tmp_path, "b.pbm")) == [OC, FR, OC]


def test_row_zero_is_the_image_top(tmp_path: Path) -> None:
    pixels = np.array([[0, 0, 0], [254, 254, 254]], np.uint8)  # black top row, white bottom
    Image.fromarray(pixels).save(tmp_path / "two.pgm")
    grid = read_map(write_yaml(tmp_path, "two.pgm"))
    assert grid.shape == (2, 3)
    assert grid.state.tolist() == [[OC, OC, OC], [FR, FR, FR]]


def test_unsupported_pixel_types_are_refused_before_decoding() -> None:
    from mdpp_opt.readers.rosmap import _check_pixel_type

    for mode, message in [
        ("CMYK", "colour mode CMYK is not supported"),
        ("F", "floating-point images are not supported"),
        ("I", "integer images \\(mode I\\) are not supported"),  # 32-bit, not from a PGM
        ("YCbCr", "colour mode YCbCr"),
    ]:
        with pytest.raises(InstanceError, match=message):
            _check_pixel_type(Image.new(mode, (1, 1)), "map m.yaml: image x")


# --- paths ---------------------------------------------------------------------------------


def test_relative_image_is_found_from_the_yaml_folder_not_the_cwd(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    maps = tmp_path / "maps" / "site"
    (maps / "img").mkdir(parents=True)
    Image.fromarray(np.array([[0, 254]], np.uint8)).save(maps / "img" / "floor.pgm")
    yaml_path = write_yaml(maps, "img/floor.pgm", name="floor.yaml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    Image.fromarray(np.array([[254, 254, 254]], np.uint8)).save(elsewhere / "floor.pgm")
    monkeypatch.chdir(elsewhere)
    grid = read_map(yaml_path)
    assert grid.state.tolist() == [[OC, FR]]
    assert Path(grid.image) == maps / "img" / "floor.pgm"
    assert grid.source == str(yaml_path) and grid.name == "floor.yaml"


def test_absolute_image_path(tmp_path: Path) -> None:
    Image.fromarray(np.array([[0]], np.uint8)).save(tmp_path / "abs.pgm")
    (tmp_path / "yamls").mkdir()
    yaml_path = write_yaml(tmp_path / "yamls", str(tmp_path / "abs.pgm"))
    assert read_map(yaml_path).state.tolist() == [[OC]]


# --- the real maps -------------------------------------------------------------------------

# folder/yaml -> (rows, cols), (free, occupied, unknown). The PGMs hold only the grey levels
# map_saver writes: 0 (occupied), 205 (unknown: p = 0.196078 > 0.196) and 254 (free).
REAL_MAPS = {
    "turtlebot3_world/map.yaml": ((384, 384), (7939, 795, 138722)),
    # depot.yaml has free_thresh 0.25, so its 205-grey pixels (p = 0.196) are free, in ROS too
    "nav2_depot/depot.yaml": ((307, 604), (170587 + 8894, 5947, 0)),
    "aws_small_warehouse_005/map.yaml": ((423, 286), (93698, 3673, 23607)),
    "freiburg_intel/intel.yaml": ((848, 888), (212980, 12855, 527189)),
}


@pytest.mark.skipif(not MAPS.is_dir(), reason="needs the shared real maps")
@pytest.mark.parametrize("name", sorted(REAL_MAPS))
def test_real_maps(name: str) -> None:
    shape, counts = REAL_MAPS[name]
    grid = read_map(MAPS / name, shown=name)
    assert grid.shape == shape
    assert tuple(np.bincount(grid.state.ravel(), minlength=3)) == counts
    assert grid.resolution == 0.05
    with Image.open(grid.image) as image:
        assert image.size == (shape[1], shape[0])  # width x height


@pytest.mark.skipif(not MAPS.is_dir(), reason="needs the shared real maps")
def test_the_warehouse_png_is_rgb_with_grey_pixels() -> None:
    grid = read_map(MAPS / "aws_small_warehouse_005/map.yaml")
    assert grid.image.endswith("map_rotated.png") and grid.origin == (-7.0, -10.5, 0.0)
    with Image.open(grid.image) as image:
        assert image.mode == "RGB"
        assert (np.asarray(image)[..., 0] == grid.grey).all()


# --- frames --------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / 2, -2.0])
def test_map_and_lattice_round_trip(tmp_path: Path, yaw: float) -> None:
    Image.fromarray(np.zeros((3, 5), np.uint8)).save(tmp_path / "g.pgm")
    path = write_yaml(tmp_path, "g.pgm", origin=f"[1.5, -2.0, {yaw!r}]", resolution=0.5)
    grid = read_map(path, yaw="rotate")  # map_server's rotated frame (the opt-in)
    rows, cols = grid.shape
    assert (rows, cols) == (3, 5)
    i = np.array([0.0, 3.0, 3.0, 1.25, 0.0])
    j = np.array([0.0, 0.0, 5.0, 2.5, 5.0])
    x, y = grid.to_map(i, j)
    # the lower-left corner of the image (lattice row = rows, column 0) is the origin
    assert (x[1], y[1]) == pytest.approx((1.5, -2.0))
    # the bottom edge runs along the yaw direction, resolution * cols long
    assert (x[2] - x[1], y[2] - y[1]) == pytest.approx((2.5 * math.cos(yaw), 2.5 * math.sin(yaw)))
    back_i, back_j = grid.to_lattice(x, y)
    assert back_i == pytest.approx(i) and back_j == pytest.approx(j)


# --- instances that name a map -------------------------------------------------------------


def make_site(folder: Path) -> Path:
    """``folder/maps/site.yaml`` naming ``site.pgm``: a 4 x 6 map, a wall down column 2."""
    maps = folder / "maps"
    maps.mkdir(parents=True)
    pixels = np.full((4, 6), 254, np.uint8)
    pixels[:, 2] = 0
    pixels[0, 5] = 205
    Image.fromarray(pixels).save(maps / "site.pgm")
    return write_yaml(maps, "site.pgm", name="site.yaml", origin="[-1.0, -1.0, 0.0]")


def test_instance_json_map_is_relative_to_the_instance_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    make_site(tmp_path / "project")
    instance_file = tmp_path / "project" / "job.json"
    instance_file.write_text(
        json.dumps({"map": "maps/site.yaml", "unknown": "free", "start": [0, 0], "tasks": [[1, 1]]})
    )
    monkeypatch.chdir(tmp_path)
    instance = load_instance(instance_file, check=False)
    assert instance.grid is not None and instance.grid.shape == (4, 6)
    assert instance.grid.state[0, 5] == UNKNOWN and instance.grid.state[1, 2] == OCCUPIED
    assert instance.grid.name == "site.yaml"
    assert instance.unknown_free is True
    assert load_instance(tmp_path / "project" / "job.json", check=False).grid is not None


def test_instance_map_defaults_and_absolute_path(tmp_path: Path) -> None:
    yaml_path = make_site(tmp_path)
    instance_file = tmp_path / "elsewhere" / "job.json"
    instance_file.parent.mkdir()
    obstacles = [[[3, 3], [4, 3], [4, 4]]]
    instance_file.write_text(
        json.dumps(
            {"map": str(yaml_path), "obstacles": obstacles, "start": [0, 0], "tasks": [[1, 1]]}
        )
    )
    instance = load_instance(instance_file, check=False)
    assert instance.grid is not None and instance.unknown_free is False
    assert len(instance.obstacles) == 1
    assert pickle.loads(pickle.dumps(instance)).grid.state.tolist() == instance.grid.state.tolist()


def test_geojson_collection_properties_may_name_a_map(tmp_path: Path) -> None:
    make_site(tmp_path)
    document = {
        "type": "FeatureCollection",
        "properties": {"name": "site", "map": "maps/site.yaml", "unknown": "blocked"},
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [0, 0]},
                "properties": {"role": "start"},
            },
        ],
    }
    (tmp_path / "job.geojson").write_text(json.dumps(document))
    instance = load_instance(tmp_path / "job.geojson", check=False)
    assert instance.grid is not None and instance.grid.shape == (4, 6)
    assert instance.unknown_free is False


def test_the_instance_writer_keeps_the_map_relative_to_the_new_file(tmp_path: Path) -> None:
    from mdpp_opt.writers.instance_json import instance_to_json

    make_site(tmp_path / "project")
    source = tmp_path / "project" / "job.json"
    source.write_text(
        json.dumps({"map": "maps/site.yaml", "unknown": "free", "start": [0, 0], "tasks": [[1, 1]]})
    )
    instance = load_instance(source, check=False)
    out = tmp_path / "out" / "deeper"
    out.mkdir(parents=True)
    text = instance_to_json(instance, base=out)
    data = json.loads(text)
    assert data["map"] == "../../project/maps/site.yaml"
    assert data["unknown"] == "free"
    (out / "copy.json").write_text(text)
    again = load_instance(out / "copy.json", check=False)
    assert again.grid is not None and again.unknown_free
    assert again.grid.state.tolist() == instance.grid.state.tolist()
    assert (again.start, again.tasks) == (instance.start, instance.tasks)


def test_instances_without_a_map_write_no_map_keys() -> None:
    from mdpp_opt.readers.json_instance import instance_from_mapping
    from mdpp_opt.writers.instance_json import instance_to_dict

    data = instance_to_dict(instance_from_mapping({"start": [0, 0], "tasks": [[1, 1]]}))
    assert "map" not in data and "unknown" not in data


def test_reading_other_instances_loads_neither_pillow_nor_yaml() -> None:
    probe = (
        "import sys, mdpp_opt.cli\n"
        f"code = mdpp_opt.cli.main(['validate', {str(ROOT / 'instances' / 'paper.json')!r}])\n"
        "print(code, sorted({m.partition('.')[0] for m in sys.modules} & {'PIL', 'yaml'}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120
    )
    assert done.stdout.strip().splitlines()[-1] == "0 []", done.stderr


# --- whatever the YAML holds, the reader succeeds or raises one InstanceError line ----------

YAML_LINES = [
    "image: m.pgm",
    "image: [m.pgm]",
    "image: ''",
    "resolution: 0.05",
    "resolution: -1",
    "resolution: .inf",
    "resolution: 1e400",
    "resolution: 2020-13-45",
    "origin: [0, 0, 0]",
    "origin: [0, 0]",
    "origin: {x: 1}",
    "origin: [0, .nan, 0]",
    "negate: 0",
    "negate: yes",
    "negate: 0.5",
    "occupied_thresh: 0.65",
    "occupied_thresh: '0.65'",
    "free_thresh: 0.196",
    "free_thresh: 0.9",
    "mode: raw",
    "mode: [scale]",
    "- a list item",
    "  indented: 1",
    "key: !!binary zzz",
    "key: !!float abc",
    "key: &a [*a]",
    "? [1]\n: 2",
    "{unclosed: 1",
    "---",
    "# comment",
    "",
]


@settings(max_examples=150, deadline=None)
@given(lines=st.lists(st.sampled_from(YAML_LINES), max_size=8))
def test_random_yaml_raises_only_one_line_instance_errors(
    lines: list[str], tmp_path_factory: pytest.TempPathFactory
) -> None:
    folder = tmp_path_factory.mktemp("fuzz", numbered=True)
    Image.fromarray(np.array([[0, 254]], np.uint8)).save(folder / "m.pgm")
    path = folder / "m.yaml"
    path.write_text("\n".join(lines))
    try:
        read_map(path)
    except InstanceError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("map m.yaml")


# --- fault 5: a YAML of aliases -----------------------------------------------------------


def alias_bomb() -> str:
    """A few hundred bytes of YAML whose ``image`` expands to 9**9 strings ("billion laughs")."""
    names = "abcdefgh"
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip(names, names[1:] + "i", strict=True):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    lines += ["image: *i", "resolution: 0.05", "origin: [0.0, 0.0, 0.0]", "negate: 0"]
    lines += ["occupied_thresh: 0.65", "free_thresh: 0.196"]
    return "\n".join(lines) + "\n"


def test_a_yaml_of_aliases_is_refused_at_once(tmp_path: Path) -> None:
    text = alias_bomb()
    assert len(text) < 700
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    # In a child process with 4 GB of address space and 20 s: the old reader hung there,
    # filling the memory with the expanded value's repr.
    probe = (
        "import resource, time\n"
        "resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))\n"
        "from mdpp_opt.errors import InstanceError\n"
        "from mdpp_opt.readers.rosmap import read_map\n"
        "began = time.perf_counter()\n"
        "try:\n"
        f"    read_map({str(path)!r})\n"
        "except InstanceError as exc:\n"
        "    print(f'{time.perf_counter() - began:.3f}', exc)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=20,
        env={"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
    )
    seconds, _, message = done.stdout.strip().partition(" ")
    assert float(seconds) < 0.5, done.stderr
    assert message.startswith("map bomb.yaml: YAML alias") and "line 2" in message
    assert len(message) < 200


def test_a_huge_yaml_node_is_refused_and_messages_stay_short(tmp_path: Path) -> None:
    from mdpp_opt.readers.rosmap import MAX_YAML_ITEMS

    path = write_yaml(tmp_path, "m.pgm", origin="[" + ", ".join(["0"] * (MAX_YAML_ITEMS + 1)) + "]")
    with pytest.raises(InstanceError, match=f"more than {MAX_YAML_ITEMS} items") as refused:
        read_map(path)
    assert len(str(refused.value)) < 200
    # Below the cap, what a message shows of a bad value is cut short however large it is.
    row = "[" + ", ".join(["0"] * 100) + "]"
    path = write_yaml(tmp_path, "m.pgm", origin="[" + ", ".join([row] * 100) + "]")
    with pytest.raises(InstanceError, match="origin must be") as refused:
        read_map(path)
    assert len(str(refused.value)) < 200


# --- the maps as Nav2 reads them: BMP, 16-bit grey, quoted negate, Humble's free_thresh ------


def test_bmp_images_read_like_pgm(tmp_path: Path) -> None:
    # map_saver offers bmp, pgm and png (map_io.cpp's BLESSED_FORMATS).
    Image.fromarray(np.array([LEVELS], dtype=np.uint8), mode="L").save(tmp_path / "grey.bmp")
    assert row(write_yaml(tmp_path, "grey.bmp")) == TRINARY
    rgb = np.repeat(np.array([LEVELS], dtype=np.uint8)[..., None], 3, axis=2)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "rgb.bmp")
    grid = read_map(write_yaml(tmp_path, "rgb.bmp", name="rgb.yaml"))
    assert grid.state[0].tolist() == TRINARY and grid.grey[0].tolist() == LEVELS


SIXTEEN = np.array(
    # 90 * 257 and one less (89 after GraphicsMagick's v // 257: occupied, 90: unknown);
    # 205 * 256 (the high byte says 205, GraphicsMagick 204); 0 and 65535.
    [[0, 23129, 23130, 52480, 52685, 59110, 65535]],
    dtype=np.uint16,
)


def test_sixteen_bit_grey_is_scaled_to_eight_bits_as_graphicsmagick(tmp_path: Path) -> None:
    levels = (SIXTEEN // 257).astype(np.uint8)
    assert levels.tolist() == [[0, 89, 90, 204, 205, 230, 255]]
    expected = [OC, OC, UN, UN, UN, FR, FR]
    # A 16-bit PNG (Pillow mode I;16) and a 16-bit binary PGM (maxval 65535).
    Image.fromarray(SIXTEEN).save(tmp_path / "g16.png")
    (tmp_path / "g16.pgm").write_bytes(b"P5\n7 1\n65535\n" + SIXTEEN.astype(">u2").tobytes())
    for name in ("g16.png", "g16.pgm"):
        grid = read_map(write_yaml(tmp_path, name, name=f"{name}.yaml"))
        assert grid.grey.tolist() == levels.tolist(), name
        assert grid.state[0].tolist() == expected, name
    # Every 16-bit value: the grey level is v // 257.
    every = np.arange(65536, dtype=np.uint16).reshape(256, 256)
    Image.fromarray(every).save(tmp_path / "all.png")
    grid = read_map(write_yaml(tmp_path, "all.png", name="all.yaml"))
    assert (grid.grey == every // 257).all()


@pytest.mark.parametrize(
    ("text", "negate"),
    [
        ('"1"', True),
        ("'0'", False),
        ("'yes'", True),
        ('"On"', True),
        ("'n'", False),
        ('"TRUE"', True),
        ("'False'", False),
        ("y", True),
        ("'+1'", True),
    ],
)
def test_quoted_negate_reads_as_yaml_cpp_converts_it(
    tmp_path: Path, text: str, negate: bool
) -> None:
    assert read_map(grey_map(tmp_path, LEVELS, negate=text)).negate is negate


@pytest.mark.parametrize("text", ['"2"', "'tRUE'", "'maybe'", "''", '"1.0"'])
def test_negate_that_yaml_cpp_would_not_read_as_0_or_1_is_refused(
    tmp_path: Path, text: str
) -> None:
    with pytest.raises(InstanceError, match="negate must be 0 or 1"):
        read_map(grey_map(tmp_path, LEVELS, negate=text))


def free_thresh_warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if "free_thresh" in r.getMessage()]


def test_humble_free_thresh_on_a_trinary_image_warns_and_is_followed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    trinary = [0, 205, 254, 205]
    grid = read_map(grey_map(tmp_path, trinary, free_thresh=0.25))
    # Followed: the unknown grey 205 (p = 0.196078 < 0.25) is free, as in ROS.
    assert grid.state[0].tolist() == [OC, FR, FR, FR]
    (message,) = free_thresh_warnings(caplog)
    assert message.startswith("map map.yaml: free_thresh 0.25 makes the unknown grey 205")
    assert "free_thresh: 0.196" in message
    caplog.clear()
    # No warning: map_saver's own 0.196, an image with other greys, or 205 not made free.
    read_map(grey_map(tmp_path, trinary, free_thresh=0.196))
    read_map(grey_map(tmp_path, [*trinary, 128], free_thresh=0.25))
    read_map(grey_map(tmp_path, trinary, free_thresh=0.25, negate=1))
    read_map(grey_map(tmp_path, trinary, free_thresh=0.25, mode="raw"))
    assert free_thresh_warnings(caplog) == []


@pytest.mark.skipif(not MAPS.is_dir(), reason="needs the shared real maps")
def test_nav2s_own_depot_map_has_humbles_free_thresh(caplog: pytest.LogCaptureFixture) -> None:
    read_map(MAPS / "nav2_depot/depot.yaml")
    (message,) = free_thresh_warnings(caplog)
    assert "map depot.yaml: free_thresh 0.25" in message
    caplog.clear()
    read_map(MAPS / "turtlebot3_world/map.yaml")
    assert free_thresh_warnings(caplog) == []
