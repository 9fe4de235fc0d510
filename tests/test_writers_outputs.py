"""A command's outputs written all together or not at all (``mdpp_opt.writers.outputs``)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mdpp_opt.errors import OutputError
from mdpp_opt.writers import atomic
from mdpp_opt.writers.outputs import write_all


def test_write_all_writes_nothing_when_one_output_fails(tmp_path: Path) -> None:
    (tmp_path / "old.json").write_text("old")
    outputs = [(tmp_path / "old.json", "new"), (tmp_path / "missing" / "fig.svg", "<svg/>")]
    with pytest.raises(OutputError, match=r"fig\.svg"):
        write_all(outputs)
    assert os.listdir(tmp_path) == ["old.json"]
    assert (tmp_path / "old.json").read_text() == "old"


def test_write_all_removes_every_temporary_file_on_ctrl_c(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    staged = []
    real_stage = atomic.stage

    def stage_then_interrupt(path: Path, data: bytes | str) -> atomic.StagedFile:
        if staged:
            raise KeyboardInterrupt
        staged.append(real_stage(path, data))
        return staged[-1]

    monkeypatch.setattr("mdpp_opt.writers.outputs.stage", stage_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_all([(tmp_path / "plan.json", "{}"), (tmp_path / "fig.png", b"png")])
    assert staged and os.listdir(tmp_path) == []


def test_write_all_refuses_one_file_named_twice(tmp_path: Path) -> None:
    (tmp_path / "alias.json").symlink_to("plan.json")
    with pytest.raises(OutputError, match="same file"):
        write_all([(tmp_path / "plan.json", "a"), (tmp_path / "alias.json", "b")])
    assert os.listdir(tmp_path) == ["alias.json"]
