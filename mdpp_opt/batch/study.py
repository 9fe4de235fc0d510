"""``mdpp batch --compare``: every applicable solver on every instance, as one study.

Each worker runs :func:`mdpp_opt.compare.compare` on its instance (what ``mdpp compare``
runs); this module turns the rows of all instances into the study's files in OUTDIR:

- ``compare.csv``: long format, one line per instance and solver:
  ``instance,solver,length,status,bound,seconds,note`` (``instance``: the input's stem, the
  name of its files in OUTDIR, so two inputs holding instances of one name stay apart, as
  their summary rows do; ``bound``: the solver's own proven
  lower bound; ``status`` ``optimal``, ``feasible``, ``skipped`` (the solver refuses the size;
  ``note`` says why) or ``error`` (a bad instance: one line with an empty ``solver`` and the
  message in ``note``));
- ``compare.md``: a Markdown table of the lengths (instances down, solvers across), then one
  line per solver: on how many instances it ran, found the best length, came within 1% of it,
  the geometric mean of its ratio to the best and its total time (when no solver ran at all,
  a table of the instances and why instead);
- ``profile.png`` (or ``.svg`` with ``--plot svg``): the performance profile.

Notes
-----
Performance profile (Dolan and More, "Benchmarking optimization software with performance
profiles", Math. Program. 91, 2002), on tour length. For the set :math:`P` of instances on
which some solver found a route, solver :math:`s` and instance :math:`p` with length
:math:`l_{p,s}` (:math:`\\infty` when :math:`s` was skipped on :math:`p`):

.. math::

    r_{p,s} = \\frac{l_{p,s}}{\\min_{s'} l_{p,s'}}, \\qquad
    \\rho_s(\\tau) = \\frac{|\\{p \\in P : r_{p,s} \\le \\tau\\}|}{|P|}, \\quad \\tau \\ge 1,

the share of instances on which :math:`s` is within a factor :math:`\\tau` of the best.
:math:`\\rho_s(1)` is the share on which it is (one of) the best; :math:`\\lim \\rho_s` the
share it solved at all. When the best length is 0 (no tasks, every terminal on one point)
:math:`r = 1` for the solvers that found 0 too. Two lengths that tie by the one objective
rule (:func:`mdpp_opt.ordering.objective.ties`) count as equal.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

from mdpp_opt.batch.summary import ERROR, csv_field
from mdpp_opt.compare import SKIPPED
from mdpp_opt.ordering.objective import below

STUDY_COLUMNS = ("instance", "solver", "length", "status", "bound", "seconds", "note")
CSV_FILE = "compare.csv"
MARKDOWN_FILE = "compare.md"
PROFILE_STEM = "profile"
WITHIN = 0.01
"""The Markdown summary's "within 1%" column."""


@dataclass(frozen=True)
class StudyRow:
    """One line of ``compare.csv`` (the fields are :data:`STUDY_COLUMNS`)."""

    instance: str
    solver: str
    length: float | None
    status: str
    bound: float | None
    seconds: float | None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyRow:
        """The row :meth:`to_dict` wrote.

        Raises
        ------
        ValueError
            If the data are not such a row.
        """
        if not isinstance(data, Mapping) or set(data) != {f.name for f in fields(cls)}:
            raise ValueError("not a compare row")
        return cls(**data)


def study_rows(instance: str, rows: Iterable[Any]) -> list[StudyRow]:
    """The study's rows of one instance from :func:`mdpp_opt.compare.compare`'s rows."""
    return [
        StudyRow(
            instance,
            row.solver,
            _number(row.value),  # a fleet's objective: its makespan, or its total
            row.status,
            _number(row.lower_bound),
            _number(row.seconds),
            " ".join(row.note.split()),
        )
        for row in rows
    ]


def _number(value: float | None) -> float | None:
    """A plain float (solvers may report numpy's), or ``None``."""
    return None if value is None else float(value)


def error_row(instance: str, message: str) -> StudyRow:
    """The one row of a bad instance."""
    return StudyRow(instance, "", None, ERROR, None, None, " ".join(message.split()))


def study_csv(rows: Sequence[StudyRow]) -> str:
    """``compare.csv``'s text (numbers in full precision, unknown values empty)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(STUDY_COLUMNS)
    for row in rows:
        writer.writerow([csv_field(getattr(row, name)) for name in STUDY_COLUMNS])
    return out.getvalue()


def solvers_of(rows: Sequence[StudyRow]) -> list[str]:
    """The solvers in the order they first appear."""
    return list(dict.fromkeys(row.solver for row in rows if row.solver))


def ratios(rows: Sequence[StudyRow]) -> dict[str, dict[str, float]]:
    """:math:`r_{p,s}` for every instance ``p`` in :math:`P` and solver ``s`` (see Notes):
    ``{instance: {solver: ratio}}``, ``inf`` where the solver found no route."""
    by_instance: dict[str, dict[str, float | None]] = {}
    for row in rows:
        if row.solver:
            by_instance.setdefault(row.instance, {})[row.solver] = row.length
    result: dict[str, dict[str, float]] = {}
    for instance, lengths in by_instance.items():
        found = [length for length in lengths.values() if length is not None]
        if not found:
            continue
        best = min(found)
        result[instance] = {solver: _ratio(length, best) for solver, length in lengths.items()}
    return result


def _ratio(length: float | None, best: float) -> float:
    if length is None:
        return math.inf
    if not below(best, length):
        return 1.0
    return length / best if best > 0 else math.inf


def profile(rows: Sequence[StudyRow], taus: Sequence[float]) -> dict[str, list[float]]:
    """:math:`\\rho_s(\\tau)` for each solver at each ``tau`` (see Notes)."""
    table = ratios(rows)
    count = len(table)
    return {
        solver: [
            sum(1 for r in table.values() if r.get(solver, math.inf) <= tau) / count
            if count
            else 0.0
            for tau in taus
        ]
        for solver in solvers_of(rows)
    }


def profile_breaks(rows: Sequence[StudyRow]) -> list[float]:
    """Every ``tau`` where some :math:`\\rho_s` steps: 1 and each finite ratio, ascending."""
    values = {1.0}
    for per_solver in ratios(rows).values():
        values.update(r for r in per_solver.values() if math.isfinite(r))
    return sorted(values)


def study_markdown(rows: Sequence[StudyRow]) -> str:
    """``compare.md``: the lengths per instance and solver, then one line per solver."""
    solvers = solvers_of(rows)
    table = ratios(rows)
    if not solvers:  # every instance bad or interrupted: no table of lengths to draw
        return _without_solvers(rows)
    lines = [
        "| instance | " + " | ".join(solvers) + " |",
        "|---|" + "---:|" * len(solvers),
    ]
    by_instance: dict[str, dict[str, StudyRow]] = {}
    errors: dict[str, str] = {}
    for row in rows:
        if row.status == ERROR:
            errors[row.instance] = row.note
        else:
            by_instance.setdefault(row.instance, {})[row.solver] = row
    for instance in dict.fromkeys(row.instance for row in rows):
        if instance in errors:
            lines.append(f"| {_cell(instance)} | " + " | ".join(["error"] * len(solvers)) + " |")
            continue
        cells = [
            _length_cell(by_instance[instance].get(s), table.get(instance, {}).get(s))
            for s in solvers
        ]
        lines.append(f"| {_cell(instance)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Lengths; **bold**: the best on the instance, `*`: proven optimal, `-`: skipped "
        "(the solver refuses the size).",
        "",
        "| solver | ran | best | within 1% | ratio to best (geometric mean) | seconds |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for solver in solvers:
        own = [r for r in rows if r.solver == solver]
        ran = [r for r in own if r.length is not None]
        mine = [t[solver] for t in table.values() if solver in t]
        finite = [r for r in mine if math.isfinite(r)]
        mean = math.exp(sum(map(math.log, finite)) / len(finite)) if finite else math.nan
        seconds = sum(r.seconds or 0.0 for r in own)
        lines.append(
            f"| {solver} | {len(ran)} | {sum(r == 1.0 for r in mine)} | "
            f"{sum(r <= 1 + WITHIN for r in mine)} | "
            f"{'' if math.isnan(mean) else f'{mean:.4f}'} | {seconds:.2f} |"
        )
    if errors:
        lines += ["", f"{len(errors)} bad instance(s):", ""]
        lines += [f"- {_cell(name)}: {_cell(message)}" for name, message in errors.items()]
    return "\n".join(lines) + "\n"


def _length_cell(row: StudyRow | None, ratio: float | None) -> str:
    if row is None or row.length is None:
        return "-"
    text = f"{row.length:.6g}" + ("*" if row.status == "optimal" else "")
    return f"**{text}**" if ratio == 1.0 else text


def _without_solvers(rows: Sequence[StudyRow]) -> str:
    """``compare.md`` when no solver ran on any instance: one line per instance saying why."""
    lines = ["No solver ran: no instance could be compared.", ""]
    lines += ["| instance | status | note |", "|---|---|---|"]
    for row in rows:
        lines.append(f"| {_cell(row.instance)} | {_cell(row.status)} | {_cell(row.note)} |")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return " ".join(text.split()).replace("|", "\\|")


__all__ = [
    "CSV_FILE",
    "MARKDOWN_FILE",
    "PROFILE_STEM",
    "SKIPPED",
    "STUDY_COLUMNS",
    "StudyRow",
    "error_row",
    "profile",
    "profile_breaks",
    "ratios",
    "solvers_of",
    "study_csv",
    "study_markdown",
    "study_rows",
]
