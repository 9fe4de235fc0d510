"""The seeds every solver accepts, checked once for the CLI and for :func:`mdpp_opt.solve`.

Seeds reach numpy's ``default_rng`` (which refuses negative numbers) and CP-SAT's
``random_seed`` (a signed 32-bit integer), so the common range is ``0 <= seed < 2**31``.
Unchecked, a seed outside it fails deep inside a search with a traceback.
"""

from __future__ import annotations

import numbers

from mdpp_opt.errors import SolverError

SEED_LIMIT = 2**31
"""Seeds are whole numbers from 0 up to, not including, this."""


def check_seed(seed: object) -> int:
    """``seed`` as an ``int``, if it is a whole number in ``[0, 2**31)``.

    Raises
    ------
    SolverError
        For anything else (a negative or too large number, a float, a bool, a string).
    """
    if (
        isinstance(seed, bool)
        or not isinstance(seed, numbers.Integral)
        or not 0 <= int(seed) < SEED_LIMIT
    ):
        raise SolverError(f"seed must be a whole number from 0 to {SEED_LIMIT - 1}, got {seed!r}")
    return int(seed)
