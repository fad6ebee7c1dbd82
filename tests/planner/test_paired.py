"""Common-random-number rollouts at the root (``POMCPPlanner.paired_values``) and the fallback's paired check."""

from __future__ import annotations

import naive
import numpy as np
import pytest
from _flat import flat_pomcp
from test_pomcp import _small_problem

from planner import make_policy
from planner.baselines.greedy import GreedyPolicy
from planner.belief import DiscreteBelief
from planner.config import PomcpConfig
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.pomcp import POMCPPlanner
from planner.pomcp.solver import credited_cells
from planner.wrappers import GreedyFallback


@pytest.mark.parametrize(
    ("rollout", "op_credit", "extra"),
    [
        ("random", "visit", {}),
        ("greedy", "visit", {"greedy_candidates": 6, "greedy_epsilon": 0.2}),
        ("greedy", "sensed", {"greedy_candidates": 9, "greedy_epsilon": 0.1, "greedy_tail": True}),
    ],
)
def test_paired_returns_equal_the_textbook_ones(rollout, op_credit, extra):
    p, s, b = _small_problem(seed=4, z_neg=0.1, z_true=0.7, z_prox=0.1)
    planner = flat_pomcp(p, max_depth=9, rollout=rollout, op_credit=op_credit, **extra)
    actions = [0, 3, 4]
    got = planner.paired_values(s, b, actions, 60, seed=77)
    ball = planner._ball
    credited = credited_cells(s.visited, *ball[:2]) if op_credit == "sensed" else s.visited
    cand_cells, cand_values = planner._candidates(credited, b.probabilities(), s.robot)
    ref = naive.naive_paired_returns(
        p, s.robot, s.battery, {tuple(x) for x in np.argwhere(credited)}, b.probabilities(), actions, 60,
        max_depth=9, seed=77, kind=rollout, cand_cells=cand_cells.tolist(), cand_values=cand_values.tolist(),
        epsilon=planner._roll.epsilon, ball=tuple(zip(ball[0].tolist(), ball[1].tolist(), ball[2].tolist(), strict=True)),
        tail=planner._roll.tail,
    )
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_paired_rows_share_their_draws():
    # the same action twice gives the same row; another seed gives other draws
    p, s, b = _small_problem(seed=5)
    planner = flat_pomcp(p, max_depth=12, rollout="greedy", greedy_epsilon=0.3)
    out = planner.paired_values(s, b, [2, 2, 1], 200, seed=3)
    np.testing.assert_array_equal(out[0], out[1])
    np.testing.assert_array_equal(out, planner.paired_values(s, b, [2, 2, 1], 200, seed=3))
    assert not np.array_equal(out, planner.paired_values(s, b, [2, 2, 1], 200, seed=4))
    with pytest.raises(PlannerConfigError, match="paired_values"):
        planner.paired_values(s, b, [5], 10, seed=0)
    with pytest.raises(PlannerConfigError, match="paired_values"):
        planner.paired_values(s, b, [1], 0, seed=0)


def test_paired_value_of_a_sure_find_hand_worked():
    # the target is certainly in the west neighbour: west finds it at once (r_time + r_target and the
    # cell's operator reward), every pair; the pairs' mean advantage of west over east is large
    reward = np.zeros((5, 5))
    reward[2, 1] = 3.0
    p = SearchProblem(reward, (2, 2))
    s = p.initial_state()
    w = np.zeros((5, 5))
    w[2, 1] = 1.0
    planner = flat_pomcp(p, max_depth=10, rollout="greedy", op_credit="visit")
    out = planner.paired_values(s, DiscreteBelief.from_weights(w), [2, 3], 50, seed=1)
    cfg = p.config
    np.testing.assert_allclose(out[0], cfg.r_time + cfg.r_target + 3.0)
    assert (out[0] > out[1]).all()


class _Overrules:
    """A POMCP whose own values claim ``action`` is far better than the rest (a noisy tree, made up)."""

    def __init__(self, planner: POMCPPlanner, action: int) -> None:
        self.planner = planner
        self.action = action

    def plan(self, state, belief, *, seed):
        values = [0.0] * 5
        values[self.action] = 500.0
        return self.action, {"action_values": values, "action_visits": [100] * 5, "action_sd": [50.0] * 5}

    def paired_values(self, state, belief, actions, n_pairs, *, seed):
        return self.planner.paired_values(state, belief, actions, n_pairs, seed=seed)


def _target_west() -> tuple[SearchProblem, object, DiscreteBelief]:
    """A flat 5 x 5 map, the drone in the middle, the target certainly in its west neighbour."""
    p = SearchProblem(np.zeros((5, 5)), (2, 2))
    w = np.zeros((5, 5))
    w[2, 1] = 1.0
    return p, p.initial_state(), DiscreteBelief.from_weights(w)


def test_paired_check_vetoes_an_overrule_the_pairs_do_not_support():
    # target certainly west; greedy flies west; the inner policy's made-up values say east.
    p, s, b = _target_west()
    g, _ = GreedyPolicy(p).plan(s, b)
    assert g == 2
    inner = _Overrules(POMCPPlanner(p, PomcpConfig(max_depth=10, rollout="greedy")), 3)
    assert GreedyFallback(inner, p, margin=10.0).plan(s, b, seed=0)[0] == 3  # the values alone: overruled
    action, info = GreedyFallback(inner, p, margin=10.0, paired=64).plan(s, b, seed=0)
    assert action == g and info["fallback"]
    assert info["paired"]["diff"] < 0


def test_paired_check_keeps_an_overrule_the_pairs_support():
    # the reverse: greedy's action is replaced by a made-up one that the pairs show is better
    p, s, b = _target_west()
    fb = GreedyFallback(_Overrules(POMCPPlanner(p, PomcpConfig(max_depth=10, rollout="greedy")), 2), p,
                        margin=10.0, paired=64)

    class East:
        def plan(self, state, belief):
            return 3, {"mode": "explore"}

    fb._greedy = East()  # greedy (made up) flies east; the inner action, west, finds the target
    action, info = fb.plan(s, b, seed=0)
    assert action == 2 and not info["fallback"]
    assert info["paired"]["diff"] > info["paired"]["se"]


def test_paired_setting_reaches_the_wrapper_and_is_validated():
    p, _, _ = _small_problem(seed=3, battery=40)
    policy = make_policy("pomcp", p, overrides={"greedy_fallback.paired": 32, "greedy_fallback.paired_z": 2.0,
                                                "tree_queries": 50})
    assert (policy.inner.paired, policy.inner.paired_z) == (32, 2.0)
    with pytest.raises(PlannerConfigError, match="greedy_fallback.paired"):
        make_policy("pomcp", p, overrides={"greedy_fallback.paired": -1})


def test_paired_values_after_a_search_reuse_nothing_stale():
    """The kernels' inputs cached by a search are those a fresh planner builds; another belief rebuilds them."""
    p, s, b = _small_problem(seed=4, z_neg=0.1, z_true=0.7, z_prox=0.1)
    cfg = dict(max_depth=9, rollout="greedy", op_credit="sensed", greedy_candidates=9, tree_queries=200)
    warm = flat_pomcp(p, **cfg)
    warm.search(s, b, seed=3)
    cold = flat_pomcp(p, **cfg)
    np.testing.assert_array_equal(warm.paired_values(s, b, [0, 3], 40, seed=9), cold.paired_values(s, b, [0, 3], 40, seed=9))
    other = DiscreteBelief.from_weights(np.roll(b.probabilities(), 1, axis=1) + 1e-3)
    fresh = flat_pomcp(p, **cfg)
    np.testing.assert_array_equal(warm.paired_values(s, other, [0, 3], 40, seed=9),
                                  fresh.paired_values(s, other, [0, 3], 40, seed=9))
