"""The package's shape: no circle of imports, folders that name jobs, no module too long.

The import graph is read from the source with :mod:`ast` (no extra tool): every ``import`` and
``from ... import`` of an ``mdpp_opt`` module, at the top or inside a function, counts, since
an import deferred into a function is still a dependency and still a circle when the other
side imports back. Importing a submodule also runs its package's ``__init__``; that implicit
step is not counted (a package that re-exports its submodules is not a circle).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mdpp_opt"

MAX_LINES = 900
"""No module longer than this."""

MAX_ORDERING_MODULES = 12
"""Modules directly in ``mdpp_opt/ordering/`` (``__init__`` included); the rest in folders."""

ORDERING_FOLDERS = {"exact", "search", "sparse", "bounds", "fleet"}

CLI_COMMANDS = {
    "solve",
    "compare",
    "matrix",
    "plot",
    "validate",
    "generate",
    "map",
    "batch",
    "replan",
    "serve",
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The ``mdpp_opt`` modules ``path`` imports (``from a import b`` counts ``a.b`` when it is
    a module, else ``a``)."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                found.add(sub if sub in known else source)
    return {m for m in found if m in known and m != name}


def import_graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports_of(name, path, known) for name, path in known.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_the_walk_finds_a_circle_when_there_is_one() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_circle_of_imports_inside_the_package() -> None:
    graph = import_graph()
    assert len(graph) > 100  # the walk saw the package
    assert "mdpp_opt.geometry.freespace" in graph["mdpp_opt.geometry.distances"]
    found = cycles(graph)
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_no_module_is_longer_than_the_limit() -> None:
    long = {
        name: n
        for name, path in modules().items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"modules above {MAX_LINES} lines: {long}"


def test_ordering_keeps_its_core_at_the_top_and_its_jobs_in_folders() -> None:
    ordering = PACKAGE / "ordering"
    top = sorted(p.name for p in ordering.glob("*.py"))
    assert len(top) <= MAX_ORDERING_MODULES, top
    for core in ("problem", "stop", "result", "registry", "metric", "candidates"):
        assert f"{core}.py" in top
    folders = {p.name for p in ordering.iterdir() if (p / "__init__.py").is_file()}
    assert folders == ORDERING_FOLDERS


def test_the_cli_has_one_module_per_command() -> None:
    cli = {p.stem for p in (PACKAGE / "cli").glob("*.py")}
    assert cli >= CLI_COMMANDS
    from mdpp_opt.cli.main import COMMANDS, build_parser

    assert {m.__name__.rsplit(".", 1)[1] for m in COMMANDS} == CLI_COMMANDS
    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert set(choices) == CLI_COMMANDS
