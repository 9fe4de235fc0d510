"""The compiled polish: cached wherever the package is installed, never waited for past a
deadline, never compiled for small work."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mdpp_opt
from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.search import polish_kernel as kernel

PACKAGE = Path(mdpp_opt.__file__).parent

# Import the kernel in a fresh process (which sets where numba caches), compile one of its
# entry points (or load it) and report where numba cached it and whether it was loaded from
# that cache. One small entry point proves the cache's location as the whole kernel would, for
# a second of compile instead of ten (the whole kernel's compile is tested in-process).
PROBE = """
import json, sys
import numpy as np
from mdpp_opt.ordering.search import polish_kernel as kernel
d = np.ones((3, 3))
d.flags.writeable = False
kernel.cycle_length(d, np.arange(3, dtype=np.int64))
hits = sum(kernel.cycle_length.stats.cache_hits.values())
print(json.dumps({"hits": hits, "package": kernel.__file__}))
"""


def installed_read_only(tmp_path: Path) -> Path:
    """A copy of the package where nothing can be cached beside the source, as in a
    site-packages directory the user may not write (``__pycache__`` is a file: root ignores
    permission bits, but nobody can create files inside a file)."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "mdpp_opt", ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [site / "mdpp_opt", *(p for p in (site / "mdpp_opt").rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("not a directory")
    return site


def probe(site: Path, env: dict[str, str]) -> dict[str, object]:
    full = {**os.environ, **env, "PYTHONPATH": str(site), "PYTHONDONTWRITEBYTECODE": "1"}
    full.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run(
        [sys.executable, "-c", PROBE],
        capture_output=True,
        text=True,
        env=full,
        check=True,
        cwd=site.parent,  # not the development tree, which "-c" would put first on sys.path
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def cached_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")]


def test_read_only_package_caches_in_the_user_cache_directory(tmp_path: Path) -> None:
    site = installed_read_only(tmp_path)
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache"), "HOME": str(tmp_path / "home")}
    first = probe(site, env)
    assert first["package"].startswith(str(site))  # the copy, not the development tree
    assert cached_files(tmp_path / "cache" / "numba")
    again = probe(site, env)
    assert again["hits"] > 0  # the second process loaded the kernel instead of compiling


@pytest.mark.slow
def test_no_writable_cache_directory_falls_back_to_the_temporary_directory(
    tmp_path: Path,
) -> None:
    site = installed_read_only(tmp_path)
    (tmp_path / "blocked").write_text("a file, so no cache directory can be made below it")
    env = {
        "XDG_CACHE_HOME": str(tmp_path / "blocked" / "cache"),
        "HOME": str(tmp_path / "blocked" / "home"),
        "TMPDIR": str(tmp_path / "tmp"),
    }
    (tmp_path / "tmp").mkdir()
    probe(site, env)  # before the fallback numba refused cache=True: the import failed
    assert cached_files(tmp_path / "tmp")
    assert probe(site, env)["hits"] > 0


def test_routing_never_waits_for_the_compile_past_its_deadline(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On a cold cache the compile (about 15 s) may outlast the search: the routing solver
    waits for it only as long as its deadline allows, then returns OR-Tools' route."""
    import mdpp_opt.ordering.search.portfolio as portfolio
    from mdpp_opt.ordering.search.routing import routing

    waited: list[float | None] = []

    def still_compiling(timeout: float | None = None, sparse: bool = False) -> bool:
        waited.append(timeout)
        return False

    def no_polish(*args: object, **kwargs: object) -> None:
        raise AssertionError("polished before the kernel was ready")

    monkeypatch.setattr(kernel, "warm_up", lambda sparse=False: None)
    monkeypatch.setattr(kernel, "ready", still_compiling)
    monkeypatch.setattr(portfolio, "polish", no_polish)
    points = np.random.default_rng(2).uniform(0, 100, (80, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    limit = 1.0
    result = routing(Problem.single(cost, 0, 79), Stop.within(limit), bound=False)
    assert sorted(result.sequence[1:-1]) == list(range(1, 79))
    assert waited and all(t is not None and 0 <= t <= limit for t in waited)


def test_solve_waits_for_the_compile_before_the_search_clock_starts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On a cold cache ``solve`` waits for the kernel after the geometry and before the search,
    so the time limit is the search's own and the first plan is polished like every other."""
    import importlib

    solve_module = importlib.import_module("mdpp_opt.solve")  # not the package's function
    stages = importlib.import_module("mdpp_opt.pipeline.stages")  # where solve() prepares
    from mdpp_opt.readers.json_instance import instance_from_mapping

    events: list[str] = []
    compiled = [False]

    def ready(timeout: float | None = None, sparse: bool = False) -> bool:
        events.append(f"ready({timeout})")
        if timeout is None:
            compiled[0] = True
        return compiled[0]

    real = stages.prepared_solver

    def prepared(name: str, size: int) -> object:
        solver = real(name, size)

        def search(problem: Problem, stop: Stop, **options: object) -> object:
            events.append("search")
            return solver(problem, stop, **options)

        return search

    monkeypatch.setattr(kernel, "warm_up", lambda sparse=False: events.append("warm_up"))
    monkeypatch.setattr(kernel, "ready", ready)
    monkeypatch.setattr(stages, "prepared_solver", prepared)
    rng = np.random.default_rng(5)
    tasks = rng.uniform(1, 99, (60, 2)).round(3).tolist()
    instance = instance_from_mapping({"start": [0, 0], "end": [100, 100], "tasks": tasks})
    plan = solve_module.solve(instance, solver="routing", time_limit=1)
    assert sorted(plan.order) == list(range(60))
    grace = f"ready({kernel.CACHE_LOAD_SECONDS})"  # a load from the cache needs no message
    assert events[:4] == ["warm_up", grace, "ready(None)", "search"]
