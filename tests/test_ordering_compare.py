"""``compare``: every solver side by side, skips with reasons, disagreement detection."""

from __future__ import annotations

import pytest

from mdpp_opt.compare import SKIPPED, CompareRow, compare, disagreements, exact_solvers_disagree
from mdpp_opt.ordering import OPTIMAL, Problem
from tests.test_ordering_exact import problem


def test_compare_small_instance_all_agree() -> None:
    cost, start, end = problem(11, 8, closed=False)
    rows = compare(Problem.single(cost, start, end), time_limit=2)
    names = [row.solver for row in rows]
    assert names == ["enumerate", "cp-sat", "held-karp", "routing"]
    exact = [row for row in rows if row.solver != "routing"]
    assert all(row.status == OPTIMAL for row in exact)
    assert len({round(row.length, 9) for row in exact}) == 1
    assert all(row.gap is not None and row.gap < 1e-9 for row in rows)
    assert not exact_solvers_disagree(rows)


def test_compare_skips_refused_sizes_with_reason() -> None:
    cost, start, end = problem(12, 40, closed=True)
    rows = {row.solver: row for row in compare(Problem.single(cost, start, end), time_limit=1)}
    assert rows["enumerate"].status == SKIPPED
    assert "refuses more than 10 tasks" in rows["enumerate"].note
    assert rows["held-karp"].status == SKIPPED
    assert rows["routing"].length is not None
    assert rows["routing"].gap is not None and rows["routing"].gap >= 0


def row(
    solver: str, length: float, status: str = OPTIMAL, bound: float | None = None
) -> CompareRow:
    return CompareRow(solver, status, length, bound if bound is not None else length, 0.0, 0.1)


@pytest.mark.parametrize(
    ("rows", "expected"),
    [
        ([row("a", 10.0), row("b", 10.0 + 1e-9)], 0),
        ([row("a", 10.0), row("b", 10.1)], 1),
        ([row("a", 10.0), row("r", 9.0, "feasible", 8.0)], 1),  # route below a proven bound
        ([row("a", 10.0), row("r", 11.0, "feasible", 9.5)], 0),
    ],
)
def test_disagreements(rows: list[CompareRow], expected: int) -> None:
    found = disagreements(rows)
    assert len(found) >= expected if expected else not found
    assert exact_solvers_disagree(rows) == bool(expected)


def test_cli_compare_prints_every_solver(capsys: pytest.CaptureFixture[str]) -> None:
    from pathlib import Path

    from mdpp_opt.cli import main

    instance = Path(__file__).resolve().parents[1] / "instances" / "paper.json"
    assert main(["compare", str(instance), "--time-limit", "0.5"]) == 0
    out = capsys.readouterr().out
    for name in ("enumerate", "held-karp", "cp-sat", "routing"):
        assert name in out
    assert "optimal" in out


def test_cli_compare_exit_code_on_disagreement(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from pathlib import Path

    import mdpp_opt.compare as compare_module
    from mdpp_opt.cli import main

    rows = [row("enumerate", 10.0), row("held-karp", 11.0)]
    monkeypatch.setattr(compare_module, "compare", lambda *args, **kwargs: rows)
    instance = Path(__file__).resolve().parents[1] / "instances" / "paper.json"
    assert main(["compare", str(instance)]) == 1
    assert "both claim optimal but differ" in capsys.readouterr().err
