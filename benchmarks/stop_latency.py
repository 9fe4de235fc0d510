"""How fast every solver honours a stop request (Ctrl-C), as seconds from request to return.

Run by hand, never from the tests (about a minute)::

    python benchmarks/stop_latency.py > benchmarks/results/stop_latency.txt

Each solver gets a problem that keeps it busy well past the request (the sizes of
``tests/test_interrupt.py``) and a 60 s limit; the request comes 0.5 s in. The contract is
"within about a second"; the tests check only that the request, not the limit, ended the
search. Medians of ``--runs`` runs; these shared machines make single seconds noise.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time

import numpy as np

from mdpp_opt.ordering import Problem, Stop, StopRequest
from mdpp_opt.ordering.registry import prepared_solver

BUSY_SIZES = {"routing": 400, "held-karp": 23, "cp-sat": 120, "auto": 400}
REQUEST_AFTER = 0.5


def latency(name: str, k: int) -> float:
    points = np.random.default_rng(k).uniform(0, 100, (k, 2))
    cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    solver = prepared_solver(name, k)  # imports outside the measurement
    request = StopRequest()
    asked: list[float] = []

    def ask() -> None:
        asked.append(time.monotonic())
        request.set()

    threading.Timer(REQUEST_AFTER, ask).start()
    solver(Problem.single(cost, 0, k - 1), Stop.within(60) | Stop(requests=(request,)))
    return time.monotonic() - asked[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    from mdpp_opt.ordering.search import polish_kernel

    polish_kernel.ready()
    print(f"seconds from the stop request to the solver's return, median of {args.runs}")
    for name, k in BUSY_SIZES.items():
        runs = [latency(name, k) for _ in range(args.runs)]
        print(f"{name:10} {k:5} nodes  {statistics.median(runs):6.3f} s  (max {max(runs):.3f})")


if __name__ == "__main__":
    main()
