"""Seeds outside ``0 <= seed < 2**31`` (numpy refuses negatives, CP-SAT wants an int32) are
refused up front, by the CLI as a usage error and by :func:`mdpp_opt.solve` as a SolverError.
"""

from __future__ import annotations

import numpy as np
import pytest

from mdpp_opt.cli import main
from mdpp_opt.errors import SolverError
from mdpp_opt.readers import load_instance
from mdpp_opt.solve import solve
from tests.cli_support import PAPER, one_error_line

COMMANDS = {
    "solve-routing": ["solve", PAPER, "--solver", "routing", "--time-limit", "1"],
    "solve-cp-sat": ["solve", PAPER, "--solver", "cp-sat"],
    "compare": ["compare", PAPER, "--time-limit", "1"],
    "generate": ["generate", "--obstacles", "2", "--tasks", "2"],
}


@pytest.mark.parametrize("seed", ["-1", "2147483648", "99999999999", "1.5"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_seed_out_of_range_is_a_usage_error(tmp_path, capsys, command, seed):
    argv = [*COMMANDS[command], "--seed", seed]
    if command == "generate":
        argv += ["-o", str(tmp_path / "g.json")]
    assert main(argv) == 2
    assert "--seed" in one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_the_largest_seed_is_accepted(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["solve", PAPER, "--solver", "cp-sat", "--seed", "2147483647", "-o", str(out)]) == 0
    assert out.exists()


@pytest.mark.parametrize("seed", [-1, 2**31, 99999999999, True, 1.0, "3"])
def test_solve_refuses_a_seed_out_of_range(seed):
    instance = load_instance(PAPER)
    with pytest.raises(SolverError, match="seed must be a whole number from 0 to 2147483647"):
        solve(instance, solver="auto", seed=seed)


def test_solve_takes_any_integer_type_in_range():
    instance = load_instance(PAPER)
    assert solve(instance, solver="cp-sat", seed=np.int64(2**31 - 1)).status == "optimal"
