"""TSPLIB ``.tsp`` files (``EUC_2D`` / ``CEIL_2D``) as closed-tour instances without obstacles."""

from __future__ import annotations

import math
import re

from mdpp_opt.errors import InstanceError
from mdpp_opt.instance import Instance, Task
from mdpp_opt.readers.base import MAX_MAGNITUDE

SUPPORTED_METRICS = ("EUC_2D", "CEIL_2D")

# Header lines are ``KEY : value`` (the colon is optional in some files, e.g. ``EOF``).
_HEADER = re.compile(r"^\s*([A-Z_]+)\s*:?\s*(.*?)\s*$")
_SECTIONS = {
    "NODE_COORD_SECTION",
    "DEPOT_SECTION",
    "DEMAND_SECTION",
    "EDGE_DATA_SECTION",
    "FIXED_EDGES_SECTION",
    "DISPLAY_DATA_SECTION",
    "TOUR_SECTION",
    "EDGE_WEIGHT_SECTION",
}


def read_tsplib(text: str, default_name: str) -> Instance:
    """Parse a symmetric TSPLIB file into a closed tour from node 1 through all other nodes.

    A file with one fixed edge ``a b`` (``FIXED_EDGES_SECTION``, as in linhp318) becomes the
    Hamiltonian path from ``a`` to ``b`` instead, which is what its published optimum measures.

    Parameters
    ----------
    text
        The file's contents.
    default_name
        The instance name when the file has no ``NAME``.

    Returns
    -------
    Instance
        ``start = end =`` node 1, ``tasks`` = nodes 2..n in node order with ``id`` the node
        number, no obstacles, ``metric`` the file's ``EDGE_WEIGHT_TYPE`` (with a fixed edge
        ``a b``: ``start`` = a, ``end`` = b, tasks the other nodes).

    Raises
    ------
    InstanceError
        With a one-line message naming what is wrong: an unsupported ``TYPE`` or
        ``EDGE_WEIGHT_TYPE``, a missing or bad ``DIMENSION``, a missing ``NODE_COORD_SECTION``,
        a malformed, duplicate or out-of-range node line, or fewer nodes than ``DIMENSION``.
    """
    lines = text.splitlines()
    header: dict[str, str] = {}
    fixed: list[tuple[int, int]] = []
    other_section: str | None = None
    row = 0
    while row < len(lines):
        line = lines[row].strip()
        row += 1
        if not line:
            continue
        match = _HEADER.match(line)
        if match is None:
            raise InstanceError(f"TSPLIB line {row}: cannot read {_short(line)}", "header")
        key, value = match.groups()
        if key == "NODE_COORD_SECTION":
            break
        if key == "EOF":
            row = len(lines) + 1
            break
        if key == "FIXED_EDGES_SECTION":
            row, fixed = _fixed_edges(lines, row)
            continue
        if key in _SECTIONS:
            other_section = key  # reported after the header checks, which name the cause
            break
        header[key] = value
    else:
        row = len(lines) + 1
    problem_type = header.get("TYPE", "TSP").split()[0] if header.get("TYPE") else "TSP"
    if problem_type != "TSP":
        raise InstanceError(f"unsupported TSPLIB TYPE {problem_type} (only TSP)", "TYPE")
    metric = header.get("EDGE_WEIGHT_TYPE")
    if metric is None:
        raise InstanceError("TSPLIB file has no EDGE_WEIGHT_TYPE", "EDGE_WEIGHT_TYPE")
    if metric not in SUPPORTED_METRICS:
        raise InstanceError(
            f"unsupported EDGE_WEIGHT_TYPE {metric} (supported: {', '.join(SUPPORTED_METRICS)})",
            "EDGE_WEIGHT_TYPE",
        )
    dimension = _dimension(header.get("DIMENSION"))
    if other_section is not None:
        raise InstanceError(
            f"TSPLIB {other_section} before NODE_COORD_SECTION is not supported", other_section
        )
    if row > len(lines):
        raise InstanceError("TSPLIB file has no NODE_COORD_SECTION", "NODE_COORD_SECTION")

    coords: dict[int, tuple[float, float]] = {}
    for offset, raw in enumerate(lines[row:], start=row + 1):
        line = raw.strip()
        if not line:
            continue
        first = line.split()[0].rstrip(":")
        if first == "FIXED_EDGES_SECTION":
            # Also valid after the coordinates: ignoring it would plan a different problem.
            _, more = _fixed_edges(lines, offset)
            fixed = [*fixed, *more]
            break
        if first == "EOF" or first in _SECTIONS:
            break
        parts = line.split()
        node_text = parts[0]
        if len(parts) != 3 or not node_text.isdigit():
            raise InstanceError(
                f"NODE_COORD_SECTION line {offset}: expected 'node x y', got {_short(line)}",
                "NODE_COORD_SECTION",
            )
        node = int(node_text)
        element = f"node {node}"
        if not 1 <= node <= dimension:
            raise InstanceError(
                f"NODE_COORD_SECTION line {offset}: node {node} outside 1..{dimension}", element
            )
        if node in coords:
            raise InstanceError(
                f"NODE_COORD_SECTION line {offset}: node {node} given twice", element
            )
        coords[node] = (_coordinate(parts[1], offset), _coordinate(parts[2], offset))
    if len(coords) < dimension:
        raise InstanceError(
            f"NODE_COORD_SECTION has {len(coords)} of {dimension} nodes", "NODE_COORD_SECTION"
        )
    name = header.get("NAME") or default_name
    if not fixed:
        first = last = 1
    elif len(fixed) == 1:
        # One fixed edge (linhp318): the optimum published for it is the Hamiltonian path
        # between the edge's ends, i.e. the tour without that edge.
        first, last = fixed[0]
        for node in (first, last):
            if not 1 <= node <= dimension:
                raise InstanceError(
                    f"FIXED_EDGES_SECTION node {node} outside 1..{dimension}", f"node {node}"
                )
        if first == last:
            raise InstanceError(
                f"FIXED_EDGES_SECTION edge {first} {last} is a loop", "FIXED_EDGES_SECTION"
            )
    else:
        raise InstanceError(
            f"FIXED_EDGES_SECTION with {len(fixed)} edges is not supported (at most one)",
            "FIXED_EDGES_SECTION",
        )
    tasks = tuple(
        Task(coords[n], id=str(n)) for n in range(1, dimension + 1) if n not in (first, last)
    )
    return Instance(name=name, start=coords[first], end=coords[last], tasks=tasks, metric=metric)


def read_optima(text: str) -> dict[str, int]:
    """Published optimal tour lengths from a ``solutions`` file (lines ``name : length``)."""
    optima = {}
    for line in text.splitlines():
        if ":" in line:
            name, value = line.split(":", 1)
            optima[name.strip()] = int(value.split()[0])
    return optima


def _fixed_edges(lines: list[str], row: int) -> tuple[int, list[tuple[int, int]]]:
    """The edges of a ``FIXED_EDGES_SECTION`` starting at ``row``, up to its ``-1``."""
    edges: list[tuple[int, int]] = []
    while row < len(lines):
        line = lines[row].strip()
        row += 1
        if not line:
            continue
        if line == "-1":
            return row, edges
        parts = line.split()
        if len(parts) != 2 or not all(part.isdigit() for part in parts):
            raise InstanceError(
                f"FIXED_EDGES_SECTION line {row}: expected 'node node', got {_short(line)}",
                "FIXED_EDGES_SECTION",
            )
        edges.append((int(parts[0]), int(parts[1])))
    raise InstanceError("FIXED_EDGES_SECTION has no closing -1", "FIXED_EDGES_SECTION")


def _dimension(value: str | None) -> int:
    if value is None:
        raise InstanceError("TSPLIB file has no DIMENSION", "DIMENSION")
    if not value.isdigit() or int(value) < 2:
        raise InstanceError(
            f"DIMENSION must be an integer of at least 2, got {_short(value)}", "DIMENSION"
        )
    return int(value)


def _coordinate(text: str, line: int) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InstanceError(
            f"NODE_COORD_SECTION line {line}: bad coordinate {_short(text)}",
            "NODE_COORD_SECTION",
        )
    if abs(value) > MAX_MAGNITUDE:  # the geometry's tolerances (and squares) break down
        raise InstanceError(
            f"NODE_COORD_SECTION line {line}: coordinate {_short(text)} is too large"
            f" (at most {MAX_MAGNITUDE:g} in magnitude)",
            "NODE_COORD_SECTION",
        )
    return value


def _short(text: str, limit: int = 40) -> str:
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")
