"""The POMDP model: moves, rewards, termination, the sensor, and the config's validation."""

from __future__ import annotations

import naive
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.config import PlannerSettings, SearchConfig, apply_overrides
from planner.errors import PlannerConfigError
from planner.model import Obs, SearchProblem
from planner.pomcp import _kernels
from planner.presets import settings_for


def _problem(rows=3, cols=3, start=(1, 1), **cfg) -> SearchProblem:
    reward = np.arange(rows * cols, dtype=float).reshape(rows, cols) - 2.0
    return SearchProblem(reward, start, SearchConfig(**cfg))


def test_moves_are_clamped_and_spend_battery():
    p = _problem(start=(0, 0))
    s0 = p.initial_state()
    assert s0.visited.sum() == 1 and s0.visited[0, 0] and s0.battery == 1000
    assert p.move((0, 0), 0) == (0, 0)  # north at the top edge
    assert p.move((0, 0), 2) == (0, 0)  # west at the left edge
    assert p.move((0, 0), 1) == (1, 0)
    assert p.move((0, 0), 3) == (0, 1)
    assert p.move((2, 2), 1) == (2, 2) and p.move((2, 2), 3) == (2, 2)
    s1 = p.transition(s0, 3)
    assert s1.robot == (0, 1) and s1.battery == 999 and s1.step == 1
    assert s1.visited[0, 1] and not s0.visited[0, 1]  # the old state is untouched
    with pytest.raises(PlannerConfigError, match=r"^action:"):
        p.move((0, 0), 5)


def test_reward_is_time_plus_target_plus_new_cell():
    p = _problem(start=(0, 0))  # reward map: value(r, c) = 3r + c - 2
    s0 = p.initial_state()
    s1 = p.transition(s0, 1)  # into (1, 0): op reward 1
    assert p.reward(s0, s1, target=(2, 2)) == -1.0 + 1.0
    s2 = p.transition(s1, 0)  # back to (0, 0): visited, no op reward
    assert p.reward(s1, s2, target=(2, 2)) == -1.0
    s3 = p.transition(s1, 3)  # into (1, 1) = target: -1 + 1000 + 2
    assert p.reward(s1, s3, target=(1, 1)) == -1.0 + 1000.0 + 2.0
    neg = SearchProblem(-np.ones((2, 2)), (0, 0), SearchConfig(abs_reward=True))
    s = neg.initial_state()
    assert neg.reward(s, neg.transition(s, 1), target=(1, 1)) == -1.0 + 1.0
    signed = SearchProblem(-np.ones((2, 2)), (0, 0))
    s = signed.initial_state()
    assert signed.reward(s, signed.transition(s, 1), target=(1, 1)) == -2.0


def test_battery_terminal_rule():
    p = SearchProblem(np.zeros((1, 10)), (0, 0), SearchConfig(battery_max=6))
    s = p.initial_state()
    assert not p.battery_terminal(s)
    # after k steps east: battery 6 - k, home distance k; terminal when 6 - 2k <= 1, i.e. k = 3
    for k in range(1, 4):
        s = p.transition(s, 3)
        assert p.battery_terminal(s) == (k == 3)
    assert p.is_terminal(p.initial_state(), target=(0, 0))


def test_observation_probabilities_hand_worked():
    p = _problem()
    assert p.observation_probabilities((1, 1), (1, 1)).tolist() == [0, 1, 0, 0, 0, 0]
    west = p.observation_probabilities((1, 1), (1, 0))
    assert west[Obs.WEST] == 0.8 and west[Obs.NORTH] == 0.1 and west[Obs.SOUTH] == 0.1
    assert west[Obs.EAST] == 0 and west[Obs.NONE] == 0
    north = p.observation_probabilities((1, 1), (0, 1))
    assert north[Obs.NORTH] == 0.8 and north[Obs.WEST] == 0.1 and north[Obs.EAST] == 0.1
    assert p.observation_probabilities((1, 1), (0, 0)).tolist() == [1, 0, 0, 0, 0, 0]
    # d_obs = 2: a diagonal neighbour mixes the two axis models 50/50
    p2 = _problem(d_obs=2, z_true=0.6, z_prox=0.15, z_neg=0.1)
    diag = p2.observation_probabilities((1, 1), (0, 0))
    np.testing.assert_allclose(
        diag[[Obs.NONE, Obs.NORTH, Obs.WEST, Obs.SOUTH, Obs.EAST]],
        [0.1, 0.5 * 0.6 + 0.5 * 0.15, 0.5 * 0.6 + 0.5 * 0.15, 0.5 * 0.15, 0.5 * 0.15],
    )
    two_south = p2.observation_probabilities((0, 1), (2, 1))
    np.testing.assert_allclose(two_south[[Obs.NONE, Obs.SOUTH, Obs.WEST, Obs.EAST]], [0.1, 0.6, 0.15, 0.15])


@settings(max_examples=60, deadline=None)
@given(
    d_obs=st.integers(1, 3),
    z=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)),
    robot=st.tuples(st.integers(0, 4), st.integers(0, 5)),
)
def test_observation_probabilities_sum_to_one(d_obs, z, robot):
    a, b, c = z
    total = a + 2 * b + c
    if total == 0:
        return
    cfg = SearchConfig(d_obs=d_obs, z_true=a / total, z_prox=b / total, z_neg=max(0.0, 1 - a / total - 2 * (b / total)))
    p = SearchProblem(np.zeros((5, 6)), (0, 0), cfg)
    table = np.stack([p.observation_likelihood(robot, o) for o in range(6)])
    assert np.all(table >= -1e-15)
    np.testing.assert_allclose(table.sum(axis=0), 1.0, atol=1e-12)
    # every layer, cell by cell, is the one-target sensor model (the cached windows change nothing)
    by_cell = np.stack([[p.observation_probabilities(robot, (r, c)) for c in range(6)] for r in range(5)])
    np.testing.assert_array_equal(table, np.moveaxis(by_cell, 2, 0))
    np.testing.assert_array_equal(table, p._likelihood_table(robot))
    p.observation_likelihood(robot, 0)[:] = 7.0  # a caller's copy: writing to it changes no later answer
    np.testing.assert_array_equal(p.observation_likelihood(robot, 0), table[0])


def test_sampled_observations_follow_the_model():
    p = _problem()
    rng = np.random.default_rng(5)
    draws = np.array([p.sample_observation((1, 1), (1, 2), rng) for _ in range(20000)])
    freq = np.bincount(draws, minlength=6) / draws.size
    expected = p.observation_probabilities((1, 1), (1, 2))
    # 4 sigma of a binomial with n = 20000
    assert np.all(np.abs(freq - expected) <= 4 * np.sqrt(expected * (1 - expected) / draws.size) + 1e-12)


def test_kernel_sensor_matches_naive_draw_for_draw():
    p = _problem(rows=5, cols=5, d_obs=2, z_true=0.6, z_prox=0.15, z_neg=0.1)
    cfg = p.config
    rng_k = np.array([123], dtype=np.uint64)
    rng_n = naive.SplitMix64(123)
    for tr in range(5):
        for tc in range(5):
            for _ in range(20):
                k = _kernels.sample_obs(2, 2, tr, tc, cfg.d_obs, cfg.z_true, cfg.z_prox, cfg.z_neg, rng_k)
                assert k == naive.sample_obs(p, (2, 2), (tr, tc), rng_n)
    assert int(rng_k[0]) == rng_n.state
    assert int(_kernels.next_u64(np.array([7], dtype=np.uint64))) == naive.SplitMix64(7).next_u64()


def test_kernel_sensor_frequencies_match_probabilities():
    p = _problem(rows=5, cols=5, d_obs=2, z_true=0.6, z_prox=0.15, z_neg=0.1)
    cfg = p.config
    rng = np.array([99], dtype=np.uint64)
    n = 20000
    draws = np.array([_kernels.sample_obs(2, 2, 1, 1, cfg.d_obs, cfg.z_true, cfg.z_prox, cfg.z_neg, rng) for _ in range(n)])
    freq = np.bincount(draws, minlength=6) / n
    expected = p.observation_probabilities((2, 2), (1, 1))
    assert np.all(np.abs(freq - expected) <= 4 * np.sqrt(expected * (1 - expected) / n) + 1e-12)


def test_problem_validation_names_the_field():
    with pytest.raises(PlannerConfigError, match=r"^reward:"):
        SearchProblem(np.zeros(5), (0, 0))
    with pytest.raises(PlannerConfigError, match=r"^reward:"):
        SearchProblem(np.array([[0.0, np.nan]]), (0, 0))
    with pytest.raises(PlannerConfigError, match=r"^start:"):
        SearchProblem(np.zeros((2, 2)), (2, 0))


def test_config_validation_and_overrides():
    with pytest.raises(ValueError, match="z_true"):
        SearchConfig(z_true=0.9)
    with pytest.raises(ValueError):
        SearchConfig(unknown=1)
    with pytest.raises(ValueError):
        SearchConfig().battery_max = 3  # frozen
    s = apply_overrides(PlannerSettings(), {"pomcp.c": 2.5, "tree_queries": 7, "belief": "particle"})
    assert s.pomcp.c == 2.5 and s.pomcp.tree_queries == 7 and s.belief.kind == "particle"
    with pytest.raises(PlannerConfigError, match=r"^overrides\.nope:"):
        apply_overrides(PlannerSettings(), {"nope": 1})
    with pytest.raises(PlannerConfigError, match=r"^pomcp\.c:"):
        apply_overrides(PlannerSettings(), {"c": -1})
    with pytest.raises(PlannerConfigError, match=r"^search:"):
        apply_overrides(PlannerSettings(), {"z_true": 0.5})
    with pytest.raises(PlannerConfigError, match=r"^preset:"):
        settings_for("fast")


def test_paper_preset_is_the_papers_settings():
    s = settings_for("paper")
    assert (s.pomcp.tree_queries, s.pomcp.max_time_s, s.pomcp.c, s.pomcp.max_depth, s.pomcp.rollout) == (
        10000, 0.0, 5.0, 20, "random")
    assert s.belief.kind == "particle" and s.belief.n_particles == 10000
    assert s.search.abs_reward and s.search.discount == 0.95 and s.search.battery_max == 1000
    assert (s.search.d_obs, s.search.z_true, s.search.z_prox, s.search.r_time, s.search.r_target) == (
        1, 0.8, 0.1, -1.0, 1000.0)
    assert s.pomcp.leaf == "zero" and s.shaping.op_credit == "visit"  # the POMDP's own reward, no leaf value
    assert s.shaping == type(s.shaping)()  # no shaping at all
    assert PlannerSettings.model_validate(s.model_dump(mode="json")) == s  # JSON round trip


@settings(max_examples=80, deadline=None)
@given(
    d_obs=st.integers(1, 3),
    z_neg=st.sampled_from([0.0, 0.2, 1.0]),
    robot=st.tuples(st.integers(0, 4), st.integers(0, 5)),
    target=st.tuples(st.integers(0, 4), st.integers(0, 5)),
)
def test_certain_observation_is_what_every_draw_gives(d_obs, z_neg, robot, target):
    """The engine skips the draw when the observation is certain: it must be the draw's answer for any seed."""
    rest = 1.0 - z_neg
    p = SearchProblem(np.zeros((5, 6)), (0, 0), SearchConfig(d_obs=d_obs, z_true=rest, z_prox=0.0, z_neg=z_neg))
    certain = p.certain_observation(robot, target)
    probs = p.observation_probabilities(robot, target)
    draws = {p.sample_observation(robot, target, np.random.default_rng(s)) for s in range(40)}
    if certain is None:
        assert np.count_nonzero(probs) > 1
    else:
        assert probs[certain] == 1.0 and draws == {certain}
    far = abs(robot[0] - target[0]) + abs(robot[1] - target[1]) > d_obs
    assert (certain == Obs.NONE) if far else (certain is not None) == (np.count_nonzero(probs) == 1)
