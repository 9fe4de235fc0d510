"""Speed of two grid steps issue 21 made fast, against the figures the review measured.

- Corner-contact separation on a crafted 800 x 800 chain (each closed contact makes the next
  one block row up): 6.9 s in rounds before, target under a second.
- Extraction of a speckled map at r = 0 (5% of the cells blocked at random: tens of thousands
  of one-cell holes): 6.6 s of CPU at 600 x 600 and 36 s at 1000 x 1000 before.

CPU seconds of this process (the grid steps are single-threaded), median of ``--runs``::

    python benchmarks/grid_speed.py
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mdpp_opt.geometry.grid import _separate_corner_contacts, grid_free_space
from mdpp_opt.occupancy import FREE, OCCUPIED
from tests.grid_support import grid_from_state


def contact_chain(rows: int, cols: int) -> np.ndarray:
    """Chains of cells where closing one corner contact makes the next, one block row up."""
    state = np.full((rows, cols), FREE, dtype=np.uint8)
    for j in range(1, cols - 3, 4):
        state[rows - 2, j + 1] = OCCUPIED
        for i in range(rows - 3, 0, -2):
            state[i, j] = OCCUPIED
            state[i - 1, j + 2] = OCCUPIED
    return state


def cpu_seconds(run: object, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.process_time()
        run()  # type: ignore[operator]
        times.append(time.process_time() - started)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    chain = contact_chain(800, 800)

    def separate() -> None:
        _separate_corner_contacts(np.pad(chain != FREE, 1, constant_values=True), None)

    print(f"corner-contact chain 800 x 800   {cpu_seconds(separate, args.runs):7.3f} s CPU"
          "  (review: 6.9 s; target < 1 s)")  # fmt: skip
    terminals = np.array([[0.025, 0.025], [0.075, 0.075]])
    for side, before in ((600, "6.6 s"), (1000, "36 s")):
        rng = np.random.default_rng(0)
        state = np.where(rng.random((side, side)) < 0.05, OCCUPIED, FREE).astype(np.uint8)
        state[-3:, :3] = FREE
        grid = grid_from_state(state, resolution=0.05)
        seconds = cpu_seconds(lambda g=grid: grid_free_space(g, 0.0, terminals=terminals), 1)
        print(f"speckled map {side} x {side} at r = 0 {seconds:7.3f} s CPU  (review: {before})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
