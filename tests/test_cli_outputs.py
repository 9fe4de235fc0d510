"""A command's output files appear together or not at all (``-o plan.json --plot fig.png``).

Every output is rendered in memory before any is written; a figure that fails to render, or
Ctrl-C while it is drawn, leaves no plan file and no temporary file behind.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from mdpp_opt.cli import main
from mdpp_opt.errors import OutputError

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "instances" / "paper.json")


def failing_savefig(exception: BaseException):
    def savefig(self: Figure, *args: object, **kwargs: object) -> None:
        raise exception

    return savefig


@pytest.mark.parametrize("plan", ["plan.json", "plan.geojson"])
def test_a_figure_that_fails_leaves_no_plan(tmp_path, capsys, monkeypatch, plan):
    monkeypatch.setattr(Figure, "savefig", failing_savefig(OutputError("cannot draw fig.png")))
    argv = ["solve", PAPER, "-o", str(tmp_path / plan), "--plot", str(tmp_path / "fig.png")]
    assert main(argv) == 2
    assert capsys.readouterr().err == "error: cannot draw fig.png\n"
    assert os.listdir(tmp_path) == []


def test_ctrl_c_while_drawing_leaves_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Figure, "savefig", failing_savefig(KeyboardInterrupt()))
    argv = ["solve", PAPER, "-o", str(tmp_path / "plan.json"), "--plot", str(tmp_path / "f.svg")]
    assert main(argv) == 130
    assert capsys.readouterr().err == "interrupted: nothing written\n"
    assert os.listdir(tmp_path) == []


def test_an_old_plan_is_kept_whole_when_the_figure_fails(tmp_path, monkeypatch):
    old = tmp_path / "plan.json"
    old.write_text('{"old": true}')
    monkeypatch.setattr(Figure, "savefig", failing_savefig(OutputError("cannot draw")))
    assert main(["solve", PAPER, "-o", str(old), "--plot", str(tmp_path / "fig.png")]) == 2
    assert json.loads(old.read_text()) == {"old": True}
    assert os.listdir(tmp_path) == ["plan.json"]


def test_a_figure_whose_directory_is_gone_leaves_no_plan(tmp_path, capsys, monkeypatch):
    # The directory check runs before solving; the figure's folder disappears afterwards.
    figures = tmp_path / "figures"
    figures.mkdir()
    solve_module = importlib.import_module("mdpp_opt.solve")  # the package exports solve()
    solve = solve_module.solve

    def solve_then_remove(*args: object, **kwargs: object) -> object:
        plan = solve(*args, **kwargs)
        figures.rmdir()
        return plan

    monkeypatch.setattr(solve_module, "solve", solve_then_remove)
    argv = ["solve", PAPER, "-o", str(tmp_path / "plan.json"), "--plot", str(figures / "f.png")]
    assert main(argv) == 2
    assert "f.png" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_solve_writes_both_outputs(tmp_path, capsys):
    argv = ["solve", PAPER, "-o", str(tmp_path / "plan.json"), "--plot", str(tmp_path / "f.svg")]
    assert main(argv) == 0
    assert sorted(os.listdir(tmp_path)) == ["f.svg", "plan.json"]
    assert (tmp_path / "f.svg").read_text().lstrip().startswith("<?xml")


def test_plot_command_writes_nothing_when_drawing_fails(tmp_path, monkeypatch):
    monkeypatch.setattr(Figure, "savefig", failing_savefig(KeyboardInterrupt()))
    assert main(["plot", PAPER, "-o", str(tmp_path / "fig.png")]) == 130
    assert os.listdir(tmp_path) == []
