"""The greedy rollout's goal table (planner.pomcp._kernels.next_goal) picks the scan's goal, the textbook argmax."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.pomcp import _kernels as K
from planner.pomcp.solver import pack_visited


def textbook_goal(r: int, c: int, credited: np.ndarray, cand_cells: np.ndarray, cand_values: np.ndarray,
                  cols: int) -> int:
    """tests/planner/naive.py's rule: the first goal of the highest value / (distance + 1), uncredited."""
    best, goal = -1.0, -1
    for k, cell in enumerate(cand_cells.tolist()):
        gr, gc = divmod(cell, cols)
        if credited.ravel()[cell]:
            continue
        score = cand_values[k] / (abs(gr - r) + abs(gc - c) + 1.0)
        if score > best:
            best, goal = score, k
    return goal


def _case(seed: int, rows: int, cols: int, n_goals: int, ties: bool):
    """Random goals (sorted by value, best first, as POMCPPlanner._candidates gives them) and credited sets."""
    rng = np.random.default_rng(seed)
    cells = np.sort(rng.choice(rows * cols, size=min(n_goals, rows * cols), replace=False)).astype(np.int64)
    values = rng.choice([1.0, 2.0, 3.0, 6.0], cells.size) if ties else rng.random(cells.size) * 10.0 ** rng.integers(-3, 3)
    order = np.lexsort((cells, -values))
    cells, values = cells[order], values[order].astype(np.float64)
    root = rng.random((rows, cols)) < 0.2
    return rng, cells, values, root


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 25), st.integers(1, 25), st.integers(0, 3), st.integers(1, 140),
       st.booleans())
def test_next_goal_equals_the_textbook_argmax(seed: int, rows: int, cols: int, radius: int, n_goals: int,
                                              ties: bool) -> None:
    rng, cells, values, root = _case(seed, rows, cols, n_goals, ties)
    cand_r, cand_c = cells // cols, cells % cols
    root_bits = pack_visited(root)
    goals = K.goal_table(rows * cols, True)
    bound_div = radius + 2.0
    for _ in range(30):  # one search's table, asked from many cells with growing credited sets
        r, c = int(rng.integers(rows)), int(rng.integers(cols))
        credited = root.copy()
        credited |= rng.random((rows, cols)) < rng.random() * 0.6
        rr, cc = np.indices((rows, cols))
        credited |= (np.abs(rr - r) + np.abs(cc - c)) <= radius  # the drone's ball is credited where it is
        vbuf = pack_visited(credited)
        got = K.next_goal(r, c, cols, vbuf, root_bits, cells, values, cand_r, cand_c, radius, bound_div, goals)
        want = textbook_goal(r, c, credited, cells, values, cols)
        assert got == want
        assert got == K.scan_goals(r, c, vbuf, cells, values, cand_r, cand_c, bound_div)


def test_build_goals_hand_worked() -> None:
    """A 1 x 8 strip, drone at column 0, radius 0: scores 8/8, 6/3, 6/5, 1/2; the goal at column 4 is credited at the root."""
    cols = 8
    cells = np.array([7, 2, 4, 1], dtype=np.int64)
    values = np.array([8.0, 6.0, 6.0, 1.0])
    root = np.zeros((1, cols), dtype=bool)
    root[0, 4] = True
    top, count, scores = K.goal_table(cols, True)
    n = K.build_goals(0, 0, 0, cells, values, cells // cols, cells % cols, pack_visited(root), 0, 2.0, top, scores)
    assert n == 3  # the root-credited goal is left out
    assert top[:3].tolist() == [1, 0, 3]  # 6/3 = 2, then 8/8 = 1, then 1/2 = 0.5
    assert scores[:3].tolist() == [2.0, 1.0, 0.5]
