"""POMCP against the exact solution of a tiny POMDP (3 x 3 grid, short battery) by search over beliefs.

The exact value is the finite-horizon Bellman recursion over (robot, battery, visited set,
belief), the belief an exact posterior, to the same depth as POMCP's ``max_depth``. POMCP's
root value (the best Q) and action must agree with it.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from planner.belief import DiscreteBelief
from planner.config import PomcpConfig, SearchConfig
from planner.model import N_OBS, Obs, SearchProblem
from planner.pomcp import POMCPPlanner


def exact_q_values(problem: SearchProblem, belief: np.ndarray, depth: int) -> np.ndarray:
    """Q(b0, a) for the five actions at the initial state, horizon ``depth`` steps."""
    cfg = problem.config
    rows, cols = problem.shape
    lik = {
        (r, c): np.stack([problem.observation_likelihood((r, c), o).ravel() for o in range(N_OBS)])
        for r in range(rows)
        for c in range(cols)
    }

    def q(robot, battery, visited, bel, d, a):
        nxt = problem.move(robot, a)
        nb = battery - cfg.battery_cost
        i = problem.flat(nxt)
        value = cfg.r_time + cfg.r_target * bel[i]
        if nxt not in visited:
            value += float(problem.op_reward[nxt])
        if d + 1 >= depth or nb - int(problem.home_distance[nxt]) <= cfg.home_margin:
            return value
        vis = visited | {nxt}
        future = 0.0
        b = np.asarray(bel)
        for o in range(N_OBS):
            if o == Obs.FOUND:
                continue  # terminal
            joint = b * lik[nxt][o]
            p_o = joint.sum()
            if p_o <= 1e-15:
                continue
            post = tuple(np.round(joint / p_o, 12))
            future += p_o * v(nxt, nb, vis, post, d + 1)
        return value + cfg.discount * future

    @cache
    def v(robot, battery, visited, bel, d):
        return max(q(robot, battery, visited, bel, d, a) for a in range(5))

    s = problem.initial_state()
    visited = frozenset(map(tuple, np.argwhere(s.visited).tolist()))
    bel = tuple(np.asarray(belief, dtype=float).ravel())
    return np.array([q(s.robot, s.battery, visited, bel, 0, a) for a in range(5)])


@pytest.mark.parametrize(
    ("start", "weights"),
    [
        ((2, 2), None),  # uniform belief, corner start
        ((2, 0), [[5, 1, 1], [1, 1, 1], [0, 1, 1]]),  # mass in the far corner
        ((1, 1), [[1, 1, 1], [1, 0, 1], [1, 1, 9]]),  # central start, mass south-east
    ],
)
def test_pomcp_agrees_with_exhaustive_belief_search(start, weights):
    depth = 4
    reward = np.array([[0.0, 1.0, 3.0], [0.5, 0.0, -2.0], [2.5, 0.2, 0.0]])
    problem = SearchProblem(reward, start, SearchConfig(battery_max=8, r_target=20.0))
    w = np.ones((3, 3)) if weights is None else np.array(weights, dtype=float)
    w[start] = 0.0  # the start cell was seen at launch
    belief = DiscreteBelief.from_weights(w)
    exact = exact_q_values(problem, belief.probabilities(), depth)
    best = int(np.argmax(exact))
    assert np.sort(exact)[-1] - np.sort(exact)[-2] > 0.5  # a well-posed test: a clear best action
    # UCB's c of the order of the return's range (r_target = 20); the root Q of the best action is
    # a mean over all its simulations, exploratory ones included, so it converges from below.
    planner = POMCPPlanner(problem, PomcpConfig(tree_queries=200_000, c=25.0, max_depth=depth, rollout="random"))
    action, info = planner.plan(problem.initial_state(), belief, seed=11)
    assert action == best, (exact, info)
    assert info["root_value"] == pytest.approx(exact[best], rel=0.03)
    assert info["root_value"] <= exact[best] + 0.1


def test_exact_solver_hand_worked_one_step():
    # 1 x 2 grid, target surely in the east cell, one step of horizon: Q(east) = -1 + 1000 + 4
    problem = SearchProblem(np.array([[0.0, 4.0]]), (0, 0))
    q = exact_q_values(problem, np.array([[0.0, 1.0]]), 1)
    assert q.tolist() == [-1.0, -1.0, -1.0, 1003.0, -1.0]
