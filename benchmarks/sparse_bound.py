"""The sparse lower bound against the dense one and the Euclidean minimum spanning tree.

Run by hand, never from the tests (about four minutes with the defaults)::

    python benchmarks/sparse_bound.py > benchmarks/results/sparse_bound.txt
    python benchmarks/sparse_bound.py --sizes 1000 10000 --dense-seconds 300

Random points in a 1000 x 1000 square (``uniform``), or around 1 cluster centre per 50 points
(``clustered``, Gaussian spread 10), an open path from node 0 to the last node, Euclidean
costs. Each line gives the sparse bound
(:func:`~mdpp_opt.ordering.sparse.sparse_bound.sparse_lower_bound`
with its default time, :func:`~mdpp_opt.ordering.sparse.sparse_bound.sparse_bound_time`) and its
seconds; up to ``--dense-max`` nodes the dense Held-Karp bound
(:func:`~mdpp_opt.ordering.bounds.lower_bound.lower_bound` on the full matrix, ``--dense-seconds``
or its own default) and the ratio sparse / dense; and the ratio to the Euclidean minimum
spanning tree (from the Delaunay triangulation, which contains it). Seconds on these shared
machines are noise; the ratios are what to compare.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay

from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.bounds.lower_bound import bound_time, lower_bound
from mdpp_opt.ordering.sparse.sparse_bound import sparse_bound_time, sparse_lower_bound


def instance(kind: str, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(0, 1000, (k, 2))
    centres = rng.uniform(0, 1000, (max(1, k // 50), 2))
    return centres[rng.integers(0, len(centres), k)] + rng.normal(0, 10, (k, 2))


def euclidean_mst(points: np.ndarray) -> float:
    simplices = Delaunay(points).simplices
    a = simplices.ravel()
    b = np.roll(simplices, 1, axis=1).ravel()
    length = np.hypot(*(points[a] - points[b]).T) + 1e-300  # explicit zeros would vanish
    graph = coo_matrix((length, (a, b)), shape=(len(points), len(points))).tocsr()
    return float(minimum_spanning_tree(graph).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--kinds", nargs="+", default=["uniform", "clustered"])
    parser.add_argument("--dense-max", type=int, default=10000)
    parser.add_argument("--dense-seconds", type=float, default=None)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    small = instance("uniform", 50, 0)  # compile or load the kernels outside the clock
    sparse_lower_bound(small, 0, 49, lambda r, c: np.hypot(*(small[r] - small[c]).T), Stop())
    print(
        f"{'kind':10} {'k':>7} {'sparse':>12} {'s':>6} {'dense':>12} {'s':>6}"
        f" {'sparse/dense':>12} {'sparse/EMST':>11}"
    )
    for kind in args.kinds:
        for k in args.sizes:
            points = instance(kind, k, args.seed)

            def arcs(rows: np.ndarray, cols: np.ndarray, points: np.ndarray = points) -> np.ndarray:
                return np.hypot(*(points[rows] - points[cols]).T)

            started = time.perf_counter()
            sparse = sparse_lower_bound(points, 0, k - 1, arcs, Stop())
            sparse_seconds = time.perf_counter() - started
            dense_text = f"{'-':>12} {'-':>6} {'-':>12}"
            if k <= args.dense_max:
                cost = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
                seconds = args.dense_seconds or bound_time(k)
                started = time.perf_counter()
                dense = lower_bound(Problem.single(cost, 0, k - 1), Stop.within(seconds))
                dense_seconds = time.perf_counter() - started
                del cost
                dense_text = f"{dense:12.2f} {dense_seconds:6.1f} {sparse / dense:12.5f}"
            print(
                f"{kind:10} {k:7} {sparse:12.2f} {sparse_seconds:6.1f} {dense_text}"
                f" {sparse / euclidean_mst(points):11.5f}",
                flush=True,
            )
    print(f"(sparse_bound_time: {', '.join(f'{sparse_bound_time(k):.1f} s' for k in args.sizes)})")


if __name__ == "__main__":
    main()
