"""The heuristic search: the OR-Tools routing model and its region search, the polish and
its numba kernel, the portfolio of polish lanes and their merge."""
