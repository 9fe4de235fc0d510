"""The geometry caches: round trips, damaged files, concurrent writers, where the files go."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from mdpp_opt.readers import load_instance
from mdpp_opt.replan.disk_cache import DiskCache, MemoryCache, default_directory
from mdpp_opt.replan.geometry import CornerTables, TerminalTable, build_corner_tables, geometry_key

ROOT = Path(__file__).resolve().parents[1]
KINDS = (CornerTables, TerminalTable)


@pytest.fixture(scope="module")
def warehouse():
    instance = load_instance(ROOT / "instances" / "warehouse.json", check=False)
    return instance, geometry_key(instance), build_corner_tables(instance)


def same_tables(a: CornerTables, b: CornerTables) -> None:
    np.testing.assert_array_equal(a.corner_dist, b.corner_dist)
    np.testing.assert_array_equal(a.corner_pred, b.corner_pred)
    np.testing.assert_array_equal(a.free.corners, b.free.corners)
    assert a.free.region.equals_exact(b.free.region, 0.0)
    assert a.free.tolerance == b.free.tolerance


def test_a_second_process_reads_what_the_first_wrote(tmp_path, warehouse):
    _, key, tables = warehouse
    first = DiskCache(tmp_path, kinds=KINDS)
    assert first.get(key, lambda: tables) is tables
    assert first.misses == 1 and first.path(key).exists()
    second = DiskCache(tmp_path, kinds=KINDS)  # a new process: nothing in memory
    read = second.get(key, lambda: pytest.fail("built again"))
    assert second.hits == 1
    same_tables(read, tables)


@pytest.mark.parametrize("damage", ["flip", "truncate", "garbage", "other-key"])
def test_a_damaged_file_is_built_again_and_replaced(tmp_path, warehouse, damage):
    _, key, tables = warehouse
    DiskCache(tmp_path, kinds=KINDS).get(key, lambda: tables)
    file = DiskCache(tmp_path).path(key)
    data = bytearray(file.read_bytes())
    if damage == "flip":
        data[-100] ^= 0xFF
    elif damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = bytearray(b"not a cache file")
    else:
        other = DiskCache(tmp_path, kinds=KINDS)
        other.get("0" * 64, lambda: tables)
        data = bytearray(other.path("0" * 64).read_bytes())
    file.write_bytes(bytes(data))
    cache = DiskCache(tmp_path, kinds=KINDS)
    built = []
    read = cache.get(key, lambda: built.append(1) or tables)
    assert built == [1] and cache.misses == 1
    same_tables(read, tables)
    # ...and the file is whole again.
    same_tables(DiskCache(tmp_path, kinds=KINDS).get(key, lambda: pytest.fail("rebuilt")), tables)


def test_concurrent_writers_of_one_key_leave_a_whole_file(tmp_path, warehouse):
    _, key, tables = warehouse
    barrier = threading.Barrier(6)
    errors: list[BaseException] = []

    def writer() -> None:
        try:
            cache = DiskCache(tmp_path, kinds=KINDS)
            barrier.wait()
            for _ in range(3):
                cache.memory = MemoryCache()  # as separate processes: each writes or reads
                same_tables(cache.get(key, lambda: tables), tables)
        except BaseException as exc:  # reported in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=writer) for _ in range(6)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    assert [p.name for p in tmp_path.iterdir()] == [f"{key}.bin"]  # no temporary file left
    same_tables(DiskCache(tmp_path, kinds=KINDS).get(key, lambda: pytest.fail("rebuilt")), tables)


def test_an_unwritable_folder_still_gives_the_value(tmp_path, warehouse):
    _, key, tables = warehouse
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cache = DiskCache(blocker / "cache", kinds=KINDS)
    assert cache.get(key, lambda: tables) is tables


def test_the_least_recently_used_files_go_first(tmp_path):
    import os

    cache = DiskCache(tmp_path, kinds=KINDS)
    table = TerminalTable(
        np.zeros((10, 2)),
        np.zeros(11, dtype=np.int64),
        np.zeros(0, dtype=np.int64),
        np.zeros(0),
        np.zeros((10, 10)),
    )
    keys = [f"{i:064d}" for i in range(4)]
    for when, key in zip((4, 1, 3, 2), keys, strict=True):
        cache.get(key, lambda: table)
        os.utime(cache.path(key), (when, when))
    size = cache.path(keys[0]).stat().st_size
    cache.max_bytes = 2 * size
    cache._evict()
    assert sorted(p.name for p in tmp_path.glob("*.bin")) == [f"{keys[0]}.bin", f"{keys[2]}.bin"]


def test_the_default_folder_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_directory() == tmp_path / "mdpp-opt"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_directory() == tmp_path / "home" / ".cache" / "mdpp-opt"
