"""planner.opening: the launch opening's path search, and the launch_opening wrapper flying it until something is sensed."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import make_policy, make_updater
from planner.belief import BayesUpdater, DiscreteBelief, ParticleUpdater
from planner.config import PomcpConfig, SearchConfig
from planner.early import expected_early_score, first_find_times
from planner.errors import PlannerConfigError
from planner.model import ACTION_DELTAS, Obs, SearchProblem
from planner.opening import plan_opening, predicted_beliefs
from planner.pomcp import POMCPPlanner
from planner.simulate import run_episode
from planner.wrappers import LaunchOpening


def _score(path: np.ndarray, prob: np.ndarray, delay: float = 1.3) -> float:
    """The opening's objective by planner.early (an independent implementation)."""
    return expected_early_score(first_find_times(path, prob.shape, neighbour_delay=delay), prob)


def _all_paths(start: tuple[int, int], shape: tuple[int, int], n: int) -> list[np.ndarray]:
    """Every in-grid path of exactly n moves (no stay), by brute force."""
    out = []
    for moves in itertools.product(range(4), repeat=n):
        cells = [start]
        for a in moves:
            r, c = cells[-1][0] + int(ACTION_DELTAS[a, 0]), cells[-1][1] + int(ACTION_DELTAS[a, 1])
            if not (0 <= r < shape[0] and 0 <= c < shape[1]):
                break
            cells.append((r, c))
        else:
            out.append(np.array(cells))
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    rows=st.integers(2, 4),
    cols=st.integers(2, 4),
    horizon=st.integers(1, 5),
    delay=st.sampled_from([0.0, 1.0, 1.3]),
)
def test_a_wide_beam_finds_the_best_path_of_brute_force(seed, rows, cols, horizon, delay):
    rng = np.random.default_rng(seed)
    prob = rng.random((rows, cols)) ** 3  # uneven masses
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    path = plan_opening(prob, start, horizon=horizon, width=4**horizon, neighbour_delay=delay)
    assert path.shape == (horizon + 1, 2) and tuple(path[0]) == start
    best = max(_score(p, prob, delay) for p in _all_paths(start, (rows, cols), horizon))
    assert _score(path, prob, delay) == pytest.approx(best, rel=1e-12, abs=1e-15)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), width=st.integers(1, 8), horizon=st.integers(0, 12))
def test_a_narrow_beam_still_gives_a_valid_path(seed, width, horizon):
    rng = np.random.default_rng(seed)
    prob = rng.random((5, 6))
    path = plan_opening(prob, (2, 3), horizon=horizon, width=width)
    assert path.shape == (horizon + 1, 2)
    steps = np.abs(np.diff(path, axis=0)).sum(axis=1)
    assert np.all(steps == 1)  # one grid move a step, never a stay
    assert np.all((path >= 0) & (path < np.array([5, 6])))


def test_opening_by_hand_heads_for_the_mass():
    # 1 x 7 corridor, launch in the middle, all mass at the east end: the path runs east; the
    # end cell is sensed from (0, 5) at step 2, so it counts at 2 + 1.3 (entering it adds nothing)
    prob = np.zeros((1, 7))
    prob[0, 6] = 1.0
    path = plan_opening(prob, (0, 3), horizon=3)
    np.testing.assert_array_equal(path[:3], [[0, 3], [0, 4], [0, 5]])
    assert _score(path, prob) == pytest.approx(1000.0 * 0.95**3.3 / 3.3)
    # mass split east 1 : west 3 -> west first
    prob[0, 0] = 3.0
    assert tuple(plan_opening(prob, (0, 3), horizon=2)[1]) == (0, 2)
    # a 1 x 1 grid has no moves
    np.testing.assert_array_equal(plan_opening(np.ones((1, 1)), (0, 0), horizon=3), [[0, 0]])
    # no mass: no opening
    np.testing.assert_array_equal(plan_opening(np.zeros((3, 3)), (1, 1), horizon=4), [[1, 1]])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"horizon": -1}, "horizon"), ({"horizon": 2, "width": 0}, "width"), ({"horizon": 2, "d_obs": 0}, "d_obs"),
     ({"horizon": 2, "discount": 0.0}, "discount"), ({"horizon": 2, "neighbour_delay": -1.0}, "neighbour_delay")],
)
def test_plan_opening_errors_name_the_field(kwargs, field):
    with pytest.raises(PlannerConfigError, match=field):
        plan_opening(np.ones((3, 3)), (1, 1), **kwargs)
    with pytest.raises(PlannerConfigError, match="start"):
        plan_opening(np.ones((3, 3)), (3, 0), horizon=1)
    with pytest.raises(PlannerConfigError, match="prob"):
        plan_opening(-np.ones((3, 3)), (1, 1), horizon=1)


@pytest.mark.parametrize("z_neg", [0.0, 0.2])
def test_predicted_beliefs_are_the_bayes_filter_after_none(z_neg):
    cfg = SearchConfig(z_true=0.8 - z_neg, z_prox=0.1, z_neg=z_neg)
    p = SearchProblem(np.zeros((4, 5)), (1, 1), cfg)
    path = np.array([[1, 1], [1, 2], [2, 2], [2, 3], [2, 4]])
    want = predicted_beliefs(p, path)
    up = BayesUpdater()
    b = up.initial(p)
    s = p.initial_state()
    np.testing.assert_allclose(want[0], b.probabilities())
    for t in range(1, len(path)):
        a = int(np.flatnonzero((ACTION_DELTAS == path[t] - path[t - 1]).all(axis=1))[0])
        s = p.transition(s, a)
        b = up.update(b, s, a, int(Obs.NONE))
        np.testing.assert_allclose(want[t], b.probabilities(), rtol=1e-12, atol=1e-15)
    # a path that senses every cell of a 1 x 3 grid: "none" is impossible after its first move
    tiny = SearchProblem(np.zeros((1, 3)), (0, 0))
    assert predicted_beliefs(tiny, np.array([[0, 0], [0, 1], [0, 2]])).shape == (1, 1, 3)


def _corridor_problem() -> SearchProblem:
    # the operator's map rates the east side; POMCP without an opening may wander
    reward = np.zeros((5, 9))
    reward[:, 6:] = 5.0
    return SearchProblem(reward, (2, 1), SearchConfig(battery_max=60))


def test_pomcp_flies_the_opening_while_nothing_is_sensed():
    p = _corridor_problem()
    cfg = PomcpConfig(tree_queries=200, c=20.0, max_depth=12, rollout="greedy")
    planner = LaunchOpening(POMCPPlanner(p, cfg), p, steps=6, width=256)
    opening = planner.opening_path()
    assert opening.shape == (7, 2)
    seen: list[bool] = []
    res = run_episode(p, planner, make_updater(), (0, 0), seed=5, max_steps=10,
                      on_step=lambda rec: seen.append(rec.info["opening"]))
    np.testing.assert_array_equal(res.path[:7], opening)  # the target is far: all six moves flown
    assert seen[:6] == [True] * 6 and not any(seen[6:])
    # the same inputs give the same episode
    again = run_episode(p, LaunchOpening(POMCPPlanner(p, cfg), p, steps=6, width=256), make_updater(), (0, 0),
                        seed=5, max_steps=10)
    np.testing.assert_array_equal(again.path, res.path)


def test_pomcp_leaves_the_opening_when_the_sensor_reports():
    p = _corridor_problem()
    cfg = PomcpConfig(tree_queries=200, c=20.0, max_depth=12, rollout="greedy")
    opening = LaunchOpening(POMCPPlanner(p, cfg), p, steps=8, width=256).opening_path()
    # put the target beside the opening's third cell, off the path: the sensor reports it at step 2
    r, c = opening[2]
    off = [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
           if 0 <= r + dr < 5 and 0 <= c + dc < 9 and not any((opening[:4] == (r + dr, c + dc)).all(axis=1))]
    target = off[0]
    seen: list[bool] = []
    res = run_episode(p, LaunchOpening(POMCPPlanner(p, cfg), p, steps=8, width=256), make_updater(), target,
                      seed=2, max_steps=20,
                      on_step=lambda rec: seen.append(rec.info["opening"]))
    assert seen[:2] == [True, True]
    assert res.observations[1] != Obs.NONE and not seen[2]  # step 2 is POMCP's own choice
    assert res.found


def test_no_opening_without_the_exact_belief_or_when_off():
    p = _corridor_problem()
    cfg = PomcpConfig(tree_queries=100, rollout="greedy")
    s = p.initial_state()
    # a particle belief is not the exact posterior: POMCP decides from the first step
    particles = ParticleUpdater(500).initial(p, seed=1)
    _, info = LaunchOpening(POMCPPlanner(p, cfg), p, steps=5, width=256).plan(s, particles, seed=1)
    assert info["opening"] is False
    # a non-uniform prior neither
    w = np.ones(p.shape)
    w[0, 0] = 5.0
    _, info = LaunchOpening(POMCPPlanner(p, cfg), p, steps=5, width=256).plan(s, DiscreteBelief.from_weights(w), seed=1)
    assert info["opening"] is False
    # POMCP alone (the paper preset): no key, and the action is the tree's
    _, info = make_policy("pomcp", p, preset="paper").plan(s, make_updater().initial(p), seed=1)
    assert "opening" not in info
    _, info = make_policy("pomcp", p, overrides={"opening_steps": 0}).plan(s, make_updater().initial(p), seed=1)
    assert "opening" not in info and "fallback" in info  # the 0.1.0 key switches the wrapper off


def test_opening_settings_are_validated():
    p = _corridor_problem()
    cases = (("opening_steps", -1, "launch_opening.steps"), ("launch_opening.width", 0, "launch_opening.width"))
    for key, value, field in cases:
        with pytest.raises(PlannerConfigError, match=field):
            make_policy("pomcp", p, overrides={key: value})
