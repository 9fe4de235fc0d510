"""The performance-profile figure of ``mdpp batch --compare`` (PNG or SVG bytes).

Drawn as :mod:`mdpp_opt.plotting` draws plans: a bare :class:`~matplotlib.figure.Figure` on an
explicit Agg canvas (no GUI backend, no global state), without timestamps, so the same study
gives the same file. The curves are :func:`mdpp_opt.batch.study.profile`, drawn as steps
from :math:`\\tau = 1` to a little past the largest finite ratio.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mdpp_opt.batch.study import StudyRow, profile, profile_breaks, ratios

STYLES = ("-", "--", "-.", ":")

MARGIN = 0.02
"""How far past the largest finite ratio the axis runs (every curve's last step shows)."""


def render_profile(rows: Sequence[StudyRow], file_format: str) -> bytes:
    """The performance profile of the study's rows as a ``png`` or ``svg`` file's bytes."""
    breaks = profile_breaks(rows)
    right = max(breaks[-1] * (1 + MARGIN), 1 + MARGIN)
    taus = [*breaks, right]
    curves = profile(rows, taus)
    fig = Figure(figsize=(6.4, 4.2), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, (solver, shares) in enumerate(curves.items()):
        # Solvers often tie (every exact solver finds the optimum): wider lines drawn first
        # and a dash pattern each keep a curve visible under the ones drawn over it.
        ax.step(
            taus,
            shares,
            where="post",
            label=solver,
            linewidth=max(1.2, 4.0 - 0.9 * k),
            linestyle=STYLES[k % len(STYLES)],
        )
    ax.set_xlim(1.0, right)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("tau: length within this factor of the best")
    ax.set_ylabel("share of instances")
    ax.set_title(f"Performance profile ({len(ratios(rows))} instances)")
    ax.grid(True, alpha=0.3)
    if curves:  # no solver ran anywhere: no curve, and so no legend to draw
        ax.legend(loc="lower right")
    buffer = io.BytesIO()
    metadata = {"Date": None} if file_format == "svg" else {"Software": "mdpp-opt"}
    with matplotlib.rc_context({"svg.hashsalt": "mdpp-opt"}):
        fig.savefig(buffer, format=file_format, metadata=metadata)
    return buffer.getvalue()
