"""Per-edge rounding of distances the way a TSPLIB file's ``EDGE_WEIGHT_TYPE`` defines them."""

from __future__ import annotations

import numpy as np

from mdpp_opt.errors import SolverError


def metric_cost(distances: np.ndarray, metric: str) -> np.ndarray:
    """The ordering cost matrix for ``metric``.

    Parameters
    ----------
    distances
        Euclidean distances (any shape).
    metric
        ``"euclidean"`` (unchanged), ``"EUC_2D"`` (TSPLIB ``nint``: ``floor(d + 0.5)``) or
        ``"CEIL_2D"`` (``ceil(d)``).

    Returns
    -------
    numpy.ndarray
        Float64 array of the same shape; integer-valued for the TSPLIB metrics, so published
        optimal tour lengths compare exactly.

    Raises
    ------
    SolverError
        For any other metric name.
    """
    d = np.asarray(distances, dtype=np.float64)
    if metric == "euclidean":
        return d.copy()
    if metric == "EUC_2D":
        return np.floor(d + 0.5)
    if metric == "CEIL_2D":
        # A distance that is an integer up to float noise (e.g. 5.000000000000001 from hypot)
        # must not round up to the next integer.
        return np.ceil(d - 1e-9 * np.maximum(1.0, d))
    raise SolverError(f"unknown metric {metric!r} (choose from euclidean, EUC_2D, CEIL_2D)")
