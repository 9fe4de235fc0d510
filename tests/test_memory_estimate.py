"""The memory estimate (issue 21, fault 6): from terminals and corners, for the dense and the
sparse F, within 1.5x of the measured peaks in ``benchmarks/results/memory.txt``."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from mdpp_opt.errors import SolverError
from mdpp_opt.generate import generate_instance
from mdpp_opt.readers import load_instance

solve_module = importlib.import_module("mdpp_opt.solve")
limits = importlib.import_module("mdpp_opt.pipeline.limits")  # where the estimate is made
RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "memory.txt"
INSTANCES = Path(__file__).resolve().parents[1] / "instances"


def measured_rows() -> list[tuple[int, int, bool, float]]:
    """(terminals, corners, sparse, measured peak GiB) of each row of the results table."""
    rows = []
    pattern = re.compile(r"^(\S+)\s+([\d,]+)\s+([\d,]+)\s+(dense|sparse)\s+[\d.]+\s+([\d.]+)")
    for line in RESULTS.read_text().splitlines():
        match = pattern.match(line)
        if match:
            tasks, corners = (int(match[g].replace(",", "")) for g in (2, 3))
            rows.append((tasks + 2, corners, match[4] == "sparse", float(match[5])))
    return rows


def test_the_estimate_is_within_one_and_a_half_times_every_measured_peak() -> None:
    rows = measured_rows()
    assert len(rows) >= 6 and {sparse for *_, sparse, _ in rows} == {True, False}
    assert max(corners for _, corners, _, _ in rows) > 2000  # a real map among them
    for k, corners, sparse, peak in rows:
        estimate = limits.memory_estimate(k, corners, sparse) / 2**30
        assert peak / 1.5 <= estimate <= 1.5 * peak, (k, corners, sparse, estimate, peak)


def test_corners_count_in_a_sparse_estimate() -> None:
    # Issue 21: 0.4 GB + 3 kB per task was 17x low on freiburg-intel (2,650 corners).
    low = limits.memory_estimate(20_002, 0, True)
    high = limits.memory_estimate(20_002, 2_650, True)
    assert high - low >= 8 * 20_002 * 2_650  # at least the terminal-to-corner table


def test_a_dense_plan_the_memory_cannot_hold_is_refused_naming_the_corners(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(limits, "_physical_memory", lambda: 2**29)  # a 0.5 GiB machine
    instance = load_instance(INSTANCES / "tasks-1000.json")
    with pytest.raises(SolverError, match=r"1,000 tasks among [\d,]+ corners would need about"):
        solve_module.solve(instance, solver="routing", time_limit=1.0)


def test_a_million_tasks_on_an_empty_floor_fit_a_16_gib_machine(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Issue 21: such a list plans (4.1 GB measured); the estimate must not refuse it.
    monkeypatch.setattr(limits, "_physical_memory", lambda: 16 * 2**30)
    # Only the counts matter (a real million-task instance takes 15 s to build and check).
    instance = SimpleNamespace(tasks=range(1_000_000), terminals=range(1_000_002), fleet=False)
    solve_module.check_size(instance, "auto")
    solve_module.check_memory(instance, 0)
    measured = 4.06 * 2**30  # benchmarks/results/huge.txt, the million part
    assert measured / 1.5 <= limits.memory_estimate(1_000_002, 0, True) <= 1.5 * measured


def test_what_fits_is_let_through() -> None:
    instance = generate_instance(2, 20, seed=1)
    solve_module.check_memory(instance, 12)
