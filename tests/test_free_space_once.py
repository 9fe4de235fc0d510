"""Free space is built once per instance: reading checks it, planning reuses it.

The builder is counted under every name a module bound it to, so the count holds whether a
caller imported ``build_free_space`` at module level or looks it up when called.
"""

from __future__ import annotations

import dataclasses
import gc
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest

import mdpp_opt.geometry.freespace as freespace
from mdpp_opt import distance_matrix, load_instance, solve
from mdpp_opt.cli import main
from mdpp_opt.instance import Instance

PAPER = Path(__file__).resolve().parent.parent / "instances" / "paper.json"


@pytest.fixture
def builds(monkeypatch: pytest.MonkeyPatch) -> list[Instance]:
    """The instances free space is built for from now on, one entry per build."""
    original = freespace.build_free_space
    calls: list[Instance] = []

    def counting(instance: Instance) -> freespace.FreeSpace:
        calls.append(instance)
        return original(instance)

    for module in list(sys.modules.values()):
        name = getattr(module, "__name__", "")
        if name.startswith("mdpp_opt") and getattr(module, "build_free_space", None) is original:
            monkeypatch.setattr(module, "build_free_space", counting)
    return calls


def test_solving_a_loaded_instance_builds_free_space_once(builds: list[Instance]) -> None:
    solve(load_instance(PAPER), solver="held-karp")
    assert len(builds) == 1


@pytest.mark.parametrize(
    "command", [["validate"], ["solve", "--solver", "held-karp"]], ids=["validate", "solve"]
)
def test_the_cli_builds_free_space_once(
    command: list[str], builds: list[Instance], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([command[0], str(PAPER), *command[1:]]) == 0, capsys.readouterr().err
    assert len(builds) == 1


def test_free_space_is_never_reused_for_another_instance(builds: list[Instance]) -> None:
    instance = load_instance(PAPER)
    wider = dataclasses.replace(instance, robot_radius=0.3)
    same_values = dataclasses.replace(instance)
    assert freespace.free_space_of(instance) is freespace.free_space_of(instance)
    assert len(builds) == 1
    # Another object, even an equal one, gets its own free space, built for it.
    assert freespace.free_space_of(same_values) is not freespace.free_space_of(instance)
    assert builds[-1] is same_values
    f = distance_matrix(instance).distances
    g = distance_matrix(wider).distances
    assert builds[-1] is wider and len(builds) == 3
    assert np.all(g[np.isfinite(f)] >= f[np.isfinite(f)])
    assert np.any(g > f)


def test_a_forgotten_instance_takes_its_free_space_with_it() -> None:
    instance = load_instance(PAPER)
    free = weakref.ref(freespace.free_space_of(instance))
    assert free() is not None
    del instance
    gc.collect()
    assert free() is None
