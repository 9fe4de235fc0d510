"""A solver that breaks its promise is a bug: exit 70 with one line, never exit 2 like bad input
(issue 22, "Also"), and no plan file."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

import mdpp_opt.ordering.exact.enumeration as single_enumeration
import mdpp_opt.ordering.fleet.enumeration as fleet_enumeration
from mdpp_opt.cli import main
from mdpp_opt.errors import MdppError

DATA = Path(__file__).parent / "data"
FLEET = str(DATA / "fleet" / "two_robots.json")
PAPER = str(Path(__file__).parents[1] / "instances" / "paper.json")


def repeating(solver):
    """``solver``, but its first route repeats its first task instead of visiting its last."""

    def broken(problem, *args, **kwargs):
        result = solver(problem, *args, **kwargs)
        routes = list(result.routes)
        for r, route in enumerate(routes):
            if len(route) > 3:
                routes[r] = (*route[:-2], route[1], route[-1])
                break
        return replace(result, routes=tuple(routes))

    return broken


def test_solver_fault_is_no_mdpp_error() -> None:
    from mdpp_opt.errors import SolverFault

    assert not issubclass(SolverFault, MdppError)  # MdppError is exit 2: the user's fault


@pytest.mark.parametrize(
    ("module", "name", "instance"),
    [
        (fleet_enumeration, "enumerate_fleet", FLEET),
        (single_enumeration, "enumerate_orders", PAPER),
    ],
)
def test_routes_that_repeat_a_task_exit_70(
    module, name, instance, monkeypatch, capsys, tmp_path: Path
) -> None:
    monkeypatch.setattr(module, name, repeating(getattr(module, name)))
    out = tmp_path / "plan.json"
    assert main(["solve", instance, "--solver", "enumerate", "-o", str(out), "-q"]) == 70
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: internal error: SolverFault: ")
    assert "enumerate" in err[0]
    assert not out.exists()
