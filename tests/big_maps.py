"""Large deterministic maps for the reliability tests (interrupts, limits, determinism)."""

from __future__ import annotations

import random


def grid_instance(tasks: int, side: int, seed: int = 0) -> dict[str, object]:
    """A 1000 x 1000 room with ``side x side`` non-convex obstacles and random tasks between."""
    rng = random.Random(seed)
    cell = 1000 / side
    obstacles = []
    for i in range(side):
        for j in range(side):
            x, y, w = (i + 0.3) * cell, (j + 0.3) * cell, 0.4 * cell
            obstacles.append(
                [[x, y], [x + w, y], [x + w, y + 0.5 * w], [x + 0.5 * w, y + 0.6 * w], [x, y + w]]
            )
    points: list[list[float]] = []
    while len(points) < tasks:
        x, y = rng.uniform(1, 999), rng.uniform(1, 999)
        if 0.25 < (x % cell) / cell < 0.75 and 0.25 < (y % cell) / cell < 0.75:
            continue  # the obstacle's cell centre
        points.append([round(x, 3), round(y, 3)])
    return {
        "name": f"grid-{side}x{side}-{tasks}",
        "boundary": [[0, 0], [1000, 0], [1000, 1000], [0, 1000]],
        "obstacles": obstacles,
        "start": [5, 5],
        "end": [5, 5],
        "tasks": points,
    }
