"""Candidate lists of the polish: alpha-nearness against forced spanning trees, list contents."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import minimum_spanning_tree

from mdpp_opt.ordering.candidates import (
    ALPHA_NEAREST,
    NEAREST,
    alpha_values,
    candidate_lists,
    nearest,
)
from tests.test_ordering_exact import euclidean


def tree_weight(cost: np.ndarray) -> float:
    # scipy reads (near-)zero entries of a dense matrix as missing arcs: shift every arc.
    n = len(cost)
    return float(minimum_spanning_tree(cost + 10.0 - 10.0 * np.eye(n)).sum()) - 10.0 * (n - 1)


def forced_tree_weight(cost: np.ndarray, i: int, j: int) -> float:
    """Lightest spanning tree that holds ``i - j``: the arc made cheapest, then its cost back."""
    n = len(cost)
    shifted = cost + 10.0 - 10.0 * np.eye(n)
    shifted[i, j] = shifted[j, i] = 1.0  # below every other (shifted) arc
    return float(minimum_spanning_tree(shifted).sum()) - 1.0 - 10.0 * (n - 2) + cost[i, j]


@pytest.mark.parametrize("seed", range(3))
def test_alpha_is_the_growth_of_the_forced_spanning_tree(seed: int) -> None:
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 10, size=(25, 2))
    points[3] = points[7]  # a zero-cost arc
    cost = euclidean(points)
    alpha = alpha_values(cost)
    base = tree_weight(cost)
    for i, j in itertools.combinations(range(len(cost)), 2):
        expected = forced_tree_weight(cost, i, j) - base
        assert alpha[i, j] == pytest.approx(expected, abs=1e-9)
        assert alpha[j, i] == alpha[i, j]
    assert np.isinf(np.diag(alpha)).all()
    assert (alpha[~np.eye(len(cost), dtype=bool)] >= -1e-9).all()


def test_candidate_lists_hold_the_nearest_and_the_alpha_nearest() -> None:
    rng = np.random.default_rng(4)
    # Two far-apart clusters: the arc joining them is in no node's nearest eight, but it is a
    # tree arc (alpha 0), so the lists must hold it.
    points = np.vstack([rng.uniform(0, 10, (30, 2)), rng.uniform(500, 510, (30, 2))])
    cost = euclidean(points)
    lists = candidate_lists(cost)
    near = nearest(cost, NEAREST)
    alpha = alpha_values(cost)
    for i, row in enumerate(lists):
        assert i not in row and len(set(row)) == len(row)
        assert set(near[i].tolist()) <= set(row)
        assert len(row) <= NEAREST + ALPHA_NEAREST
        assert [cost[i, j] for j in row] == sorted(cost[i, j] for j in row)
        tree_arcs = [j for j in range(len(cost)) if j != i and alpha[i, j] <= 1e-12]
        if len(tree_arcs) <= ALPHA_NEAREST:
            assert set(tree_arcs) <= set(row)
    left, right = np.meshgrid(range(30), range(30, 60), indexing="ij")
    bridge = np.unravel_index(np.argmin(cost[left, right]), left.shape)
    a, b = int(left[bridge]), int(right[bridge])
    assert b in lists[a] and b not in near[a].tolist()


def test_nearest_is_sorted_and_excludes_the_node() -> None:
    cost = euclidean(np.random.default_rng(1).uniform(0, 100, (40, 2)))
    near = nearest(cost, 6)
    for i, row in enumerate(near.tolist()):
        others = sorted((j for j in range(40) if j != i), key=lambda j: cost[i, j])
        assert row == others[:6]
