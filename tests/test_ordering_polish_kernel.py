"""The compiled polish moves: the cycle, its positions and its tracked length stay consistent."""

from __future__ import annotations

import numpy as np
import pytest

from mdpp_opt.ordering import Problem, Stop
from mdpp_opt.ordering.candidates import candidate_lists
from mdpp_opt.ordering.problem import sequence_length
from mdpp_opt.ordering.search import polish as polish_module
from mdpp_opt.ordering.search import polish_kernel as kernel
from mdpp_opt.ordering.search.polish import polish
from tests.test_ordering_exact import assert_valid, problem
from tests.test_ordering_polish import random_route


def assert_consistent(d: np.ndarray, tour: np.ndarray, pos: np.ndarray) -> None:
    assert sorted(tour.tolist()) == list(range(len(d)))
    assert (pos[tour] == np.arange(len(d))).all()


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_kicks_keep_the_cycle_its_positions_and_its_length(closed: bool, seed: int) -> None:
    n = 70
    d, start, end = problem(40 + seed, n, closed)
    if closed:
        d, fa, fb = d[:-1, :-1].copy(), -1, -1  # the returning copy of the start goes
        n -= 1
    else:
        fa, fb = end, start
    near = polish_module._candidate_array(candidate_lists(d))
    rng = np.random.default_rng(seed)
    tour = rng.permutation(n).astype(np.int64)
    if not closed:  # the fixed arc end -> start must be an arc of the cycle
        tour = np.concatenate([[start], tour[(tour != start) & (tour != end)], [end]])
    pos = np.empty(n, dtype=np.int64)
    pos[tour] = np.arange(n)
    work = kernel.workspace(n, near.shape[1], 5)
    for v in range(n):
        kernel.push(work, v)
    gain, done = kernel.local_search(d, near, tour, pos, fa, fb, 5, work, 10**9)
    assert done and gain > 0
    assert_consistent(d, tour, pos)
    length = kernel.cycle_length(d, tour)
    state = np.array([length, length])
    best = tour.copy()
    draws = np.column_stack(
        [rng.integers(n, size=400), rng.integers(1, n // 3, size=(400, 2))]
    ).astype(np.int64)
    better = kernel.kicks(d, near, tour, pos, fa, fb, 5, work, draws, best, state)
    assert_consistent(d, tour, pos)
    assert (best == tour).all()
    assert state[0] == pytest.approx(kernel.cycle_length(d, tour), abs=1e-6)
    assert state[1] <= length + 1e-9
    assert (better > 0) == (state[1] < length - 1e-9)  # counted exactly the improvements
    if not closed:  # the fixed arc survives every move
        assert abs(int(pos[start]) - int(pos[end])) in (1, n - 1)


def test_batching_does_not_change_a_bounded_run(monkeypatch: pytest.MonkeyPatch) -> None:
    cost, start, end = problem(8, 120, closed=False)
    route = random_route(120, start, end, 2)
    usual = polish(Problem.single(cost, start, end), route, Stop(solution_limit=700), seed=3)
    with monkeypatch.context() as patch:
        patch.setattr(polish_module, "BATCH_SECONDS", 0.0)  # batches of one kick after the first
        single = polish(Problem.single(cost, start, end), route, Stop(solution_limit=700), seed=3)
    assert usual == single


def test_a_node_among_its_own_candidates_is_ignored() -> None:
    # Such a "move" from a node to itself reports a gain it does not make; the search would
    # then never end. Duplicate points (zero costs) make it likely in a hand-made list.
    cost, start, end = problem(9, 40, closed=False)
    lists = [[i, *row] for i, row in enumerate(candidate_lists(cost))]
    near = polish_module._candidate_array(lists)
    assert not (near == np.arange(40)[:, None]).any()
    route = random_route(40, start, end, 0)
    ordering = Problem.single(cost, start, end)
    ordering.candidates = lists  # the polish takes its candidate lists from the problem
    assert ordering.candidates is lists
    out = polish(ordering, route, Stop(solution_limit=50))
    assert_valid(cost, start, end, out)
    assert sequence_length(cost, out) < sequence_length(cost, route)
