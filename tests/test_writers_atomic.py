"""Atomic output files: the mode of the result, symbolic links, the umask left alone."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from mdpp_opt.errors import OutputError
from mdpp_opt.writers.atomic import write_atomic

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX modes and links")


def mode(path: Path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_027() -> Iterator[int]:
    """A umask other than the usual 022, restored afterwards (set once, before any thread)."""
    previous = os.umask(0o027)
    try:
        yield 0o027
    finally:
        os.umask(previous)


def test_an_existing_file_keeps_its_mode(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.write_text("old")
    target.chmod(0o640)
    write_atomic(target, "new")
    assert target.read_text() == "new"
    assert mode(target) == 0o640
    assert os.listdir(tmp_path) == ["plan.json"]


def test_a_new_file_gets_the_mode_open_would_give(tmp_path: Path, umask_027: int) -> None:
    opened = tmp_path / "by-open.txt"
    opened.write_text("x")  # what a plain open() gives under this umask
    write_atomic(tmp_path / "plan.json", "new")
    assert mode(tmp_path / "plan.json") == mode(opened) == 0o640


def test_the_umask_is_never_touched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Setting the umask, even for a moment, changes the mode of every other thread's new files.
    def forbidden(mask: int) -> int:
        raise AssertionError("os.umask was called")

    monkeypatch.setattr(os, "umask", forbidden)
    write_atomic(tmp_path / "new.json", "a")
    write_atomic(tmp_path / "new.json", "b")
    assert (tmp_path / "new.json").read_text() == "b"


def test_a_symbolic_link_stays_a_link_to_the_rewritten_file(tmp_path: Path) -> None:
    real_dir, link_dir = tmp_path / "real", tmp_path / "links"
    real_dir.mkdir()
    link_dir.mkdir()
    real = real_dir / "plan.json"
    real.write_text("old")
    real.chmod(0o604)
    link = link_dir / "plan.json"
    link.symlink_to(Path("..") / "real" / "plan.json")
    write_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(Path("..") / "real" / "plan.json")
    assert real.read_text() == "new" and mode(real) == 0o604
    assert os.listdir(real_dir) == ["plan.json"] and os.listdir(link_dir) == ["plan.json"]


def test_a_dangling_link_gets_its_target_created(tmp_path: Path) -> None:
    link = tmp_path / "latest.json"
    link.symlink_to("plan-1.json")
    write_atomic(link, "new")
    assert link.is_symlink() and (tmp_path / "plan-1.json").read_text() == "new"


def test_a_link_to_a_directory_is_refused(tmp_path: Path) -> None:
    (tmp_path / "folder").mkdir()
    (tmp_path / "plan.json").symlink_to("folder")
    with pytest.raises(OutputError, match=r"plan\.json.*is a directory"):
        write_atomic(tmp_path / "plan.json", "{}")
    assert sorted(os.listdir(tmp_path)) == ["folder", "plan.json"]
