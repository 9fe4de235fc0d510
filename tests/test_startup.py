"""Start-up: what each command imports (every ``mdpp`` command is a new process).

Only which modules get loaded is checked here, never how long it takes: the times are
measured by ``benchmarks/startup.py``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "instances" / "paper.json")

HEAVY = {"ortools", "numba", "matplotlib", "pandas"}
SERVICE = {"fastapi", "starlette", "uvicorn", "pydantic", "httpx"}
"""What only ``mdpp serve`` may load."""

PROBE = """
import json, sys
import mdpp_opt.cli
try:
    code = mdpp_opt.cli.main(json.loads(sys.argv[1]))
except SystemExit as stop:  # --help
    code = stop.code
loaded = {name.partition(".")[0] for name in sys.modules}
print(json.dumps({"code": code, "loaded": sorted(loaded & set(json.loads(sys.argv[2])))}))
"""


def loaded_by(argv: list[str], watched: set[str], cwd: Path) -> list[str]:
    """Run ``mdpp_opt.cli.main(argv)`` in a fresh interpreter; the ``watched`` modules it loaded."""
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(sorted(watched))],
        capture_output=True,
        text=True,
        check=False,
        cwd=cwd,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["code"] == 0, done.stderr
    return result["loaded"]


COMMANDS = {
    "help": ["--help"],
    "validate": ["validate", PAPER],
    "matrix": ["matrix", PAPER, "-o", "F.csv"],
    "matrix-npy": ["matrix", PAPER, "--all-nodes", "-o", "E.npy"],
    "generate": ["generate", "--obstacles", "3", "--tasks", "4", "-o", "g.json"],
    "plot": ["plot", PAPER, "-o", "fig.png"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_commands_that_never_order_load_no_solver_and_draw_only_in_plot(tmp_path, command):
    loaded = loaded_by(COMMANDS[command], HEAVY, tmp_path)
    assert loaded == (["matplotlib"] if command == "plot" else [])


def test_only_serve_loads_the_service_libraries(tmp_path):
    assert loaded_by(COMMANDS["validate"], SERVICE, tmp_path) == []
    assert loaded_by(["serve", "--help"], SERVICE | {"numpy", "shapely"}, tmp_path) == []


def test_help_and_the_package_load_neither_numpy_nor_shapely(tmp_path):
    assert loaded_by(["--help"], {"numpy", "shapely", "scipy", *HEAVY}, tmp_path) == []
    done = subprocess.run(
        [sys.executable, "-c", "import sys, mdpp_opt; print(sorted(sys.modules))"],
        capture_output=True,
        text=True,
        check=True,
    )
    loaded = {name.partition(".")[0] for name in ast.literal_eval(done.stdout)}
    assert not loaded & {"numpy", "shapely", "scipy", *HEAVY}


def test_static_choices_agree_with_the_generator():
    from mdpp_opt import cli
    from mdpp_opt.generate import KINDS

    assert cli.GENERATE_KINDS == KINDS


def test_every_public_name_resolves_and_is_listed():
    import mdpp_opt

    for name in mdpp_opt.__all__:
        assert getattr(mdpp_opt, name) is not None
        assert name in dir(mdpp_opt)
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = mdpp_opt.no_such_name  # type: ignore[attr-defined]


def test_solve_stays_the_function_when_its_module_is_imported_first():
    # Importing the submodule mdpp_opt.solve binds it on the package under the function's name.
    code = (
        "import mdpp_opt.solve, mdpp_opt\n"
        "from mdpp_opt import solve\n"
        "assert callable(solve) and solve.__module__ == 'mdpp_opt.solve', solve\n"
        "assert mdpp_opt.solve is solve\n"
        "from mdpp_opt.solve import MAX_TASKS\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
