"""planner.early: first-find times along a flight, the expected early score and its upper bound."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.early import early_score_bound, expected_early_score, first_find_times
from planner.errors import PlannerConfigError


def test_first_find_times_by_hand():
    # 3 x 4 grid, launch (1, 0) (it senses nothing), then east twice
    t = first_find_times(np.array([[1, 0], [1, 1], [1, 2]]), (3, 4), neighbour_delay=1.5)
    inf = np.inf
    expected = np.array(
        [
            [inf, 2.5, 3.5, inf],  # (0, 1) sensed from (1, 1) at step 1, (0, 2) from (1, 2) at 2
            [inf, 1.0, 2.5, 3.5],  # launch never; (1, 1) entered unsensed at 1; (1, 2) sensed at 1
            [inf, 2.5, 3.5, inf],
        ]
    )
    np.testing.assert_array_equal(t, expected)
    # a wider sensor senses more at once
    t2 = first_find_times(np.array([[1, 0], [1, 1]]), (3, 4), d_obs=2, neighbour_delay=1.0)
    assert t2[1, 3] == 2.0 and t2[0, 0] == 2.0 and t2[1, 1] == 1.0


def test_expected_early_score_weights_by_mass():
    times = np.array([[1.0, 2.0], [np.inf, 0.0]])  # 0 (launch-like) and inf never count
    prob = np.array([[1.0, 1.0], [1.0, 1.0]])
    got = expected_early_score(times, prob, r_target=100.0, discount=0.5)
    assert got == pytest.approx(0.25 * (100 * 0.5 / 1) + 0.25 * (100 * 0.25 / 2))
    with pytest.raises(PlannerConfigError, match="shape"):
        expected_early_score(times[:1], prob)
    with pytest.raises(PlannerConfigError, match="prob"):
        expected_early_score(times, -prob)


def test_bound_by_hand_and_above_every_flight():
    # 1 x 5 corridor, launch in the middle: slot 1 takes one cell at distance 1, slot 2 up to four
    prob = np.array([[0.1, 0.2, 0.0, 0.3, 0.4]])
    g, rt = 0.9, 10.0
    got = early_score_bound(prob, (0, 2), r_target=rt, discount=g)
    # step 1: the heaviest cell at distance 1 is (0, 3), 0.3; step 2: (0, 4) 0.4, (0, 1) 0.2, (0, 0) 0.1
    assert got == pytest.approx(0.3 * rt * g / 1 + (0.4 + 0.2 + 0.1) * rt * g**2 / 2)
    # no flight on a small grid does better than the bound
    rng = np.random.default_rng(3)
    prob = rng.random((3, 3))
    bound = early_score_bound(prob, (1, 1), r_target=rt, discount=g)
    moves = ((-1, 0), (1, 0), (0, -1), (0, 1), (0, 0))
    best = 0.0
    for seq in itertools.product(range(5), repeat=5):
        cell, path = (1, 1), [(1, 1)]
        for a in seq:
            cell = (min(max(cell[0] + moves[a][0], 0), 2), min(max(cell[1] + moves[a][1], 0), 2))
            path.append(cell)
        t = first_find_times(np.array(path), (3, 3), neighbour_delay=1.0)
        best = max(best, expected_early_score(t, prob, r_target=rt, discount=g))
    assert 0.0 < best <= bound


def test_errors_name_the_argument():
    with pytest.raises(PlannerConfigError, match="start"):
        early_score_bound(np.ones((2, 2)), (5, 5))
    with pytest.raises(PlannerConfigError, match="neighbour_delay"):
        first_find_times(np.array([[0, 0]]), (2, 2), neighbour_delay=-1.0)
    with pytest.raises(PlannerConfigError, match="path"):
        first_find_times(np.zeros((0, 2)), (2, 2))
