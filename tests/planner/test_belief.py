"""Belief updaters: the exact Bayes filter against hand-worked updates, the particle filter against it."""

from __future__ import annotations

import numpy as np
import pytest

from planner import make_updater
from planner.belief import BayesUpdater, BeliefImpossibleError, DiscreteBelief, ParticleUpdater
from planner.errors import PlannerConfigError
from planner.model import Obs, SearchProblem


def _problem(rows=3, cols=3, start=(1, 1)) -> SearchProblem:
    return SearchProblem(np.zeros((rows, cols)), start)


def test_uniform_prior_and_none_observation():
    p = _problem()
    up = BayesUpdater()
    b0 = up.initial(p)
    np.testing.assert_allclose(b0.probabilities(), np.full((3, 3), 1 / 9))
    s = p.initial_state()  # at (1, 1); "stay" and observe nothing
    b1 = up.update(b0, p.transition(s, 4), 4, Obs.NONE, seed=0)
    expected = np.zeros((3, 3))
    expected[[0, 0, 2, 2], [0, 2, 0, 2]] = 0.25  # only the corners are out of range of the sensor
    np.testing.assert_allclose(b1.probabilities(), expected)


def test_direction_observation_hand_worked():
    p = _problem()
    up = BayesUpdater()
    b0 = up.initial(p)
    s1 = p.transition(p.initial_state(), 4)
    # "target west" from (1, 1): P = 0.8 if target at (1, 0); 0.1 if at (0, 1) or (2, 1) (north or
    # south, whose perpendiculars are west and east); 0 elsewhere. Uniform prior -> 0.8, 0.1, 0.1.
    b1 = up.update(b0, s1, 4, Obs.WEST, seed=0)
    expected = np.zeros((3, 3))
    expected[1, 0], expected[0, 1], expected[2, 1] = 0.8, 0.1, 0.1
    np.testing.assert_allclose(b1.probabilities(), expected)
    # a non-uniform prior: weights 1..9 row-major; same observation
    prior = np.arange(1.0, 10.0).reshape(3, 3)
    b = BayesUpdater(prior=prior)
    post = b.update(b.initial(p), s1, 4, Obs.WEST, seed=0).probabilities()
    w = {(1, 0): 4 * 0.8, (0, 1): 2 * 0.1, (2, 1): 8 * 0.1}
    total = sum(w.values())
    for cell, v in w.items():
        assert post[cell] == pytest.approx(v / total)
    assert post.sum() == pytest.approx(1.0)


def test_found_collapses_and_impossible_raises():
    p = _problem()
    up = BayesUpdater()
    b0 = up.initial(p)
    s1 = p.transition(p.initial_state(), 3)  # to (1, 2)
    found = up.update(b0, s1, 3, Obs.FOUND, seed=0).probabilities()
    assert found[1, 2] == 1.0 and found.sum() == 1.0
    only_corner = DiscreteBelief.from_weights(np.eye(3)[::-1] * np.array([0, 0, 1]))  # all mass on (0, 2)
    with pytest.raises(BeliefImpossibleError, match=r"^obs:"):
        up.update(only_corner, p.transition(p.initial_state(), 3), 3, Obs.NONE, seed=0)  # (0, 2) is adjacent
    with pytest.raises(PlannerConfigError, match=r"^belief:"):
        DiscreteBelief.from_weights(np.zeros((2, 2)))


def _script(p: SearchProblem, target, actions, seed):
    """States and observations of a scripted flight with a fixed target."""
    rng = np.random.default_rng(seed)
    s = p.initial_state()
    out = []
    for a in actions:
        step = p.step(s, target, a, rng)
        out.append((step.state, a, step.obs))
        s = step.state
        if step.found:
            break
    return out


def test_particle_filter_agrees_with_exact_posterior():
    p = SearchProblem(np.zeros((6, 6)), (0, 0))
    flight = _script(p, target=(4, 3), actions=[1, 1, 3, 3, 1, 3, 1, 1, 2], seed=3)
    exact = BayesUpdater()
    pf = ParticleUpdater(40000)
    be, bp = exact.initial(p), pf.initial(p, seed=1)
    for t, (s, a, o) in enumerate(flight):
        be = exact.update(be, s, a, o, seed=t)
        bp = pf.update(bp, s, a, o, seed=1000 + t)
        tv = 0.5 * np.abs(be.probabilities() - bp.probabilities()).sum()
        assert tv < 0.03, (t, tv)
    assert np.count_nonzero(be.probabilities()) < 36  # the flight did learn something


def test_particle_filter_is_seeded_and_reinvigorates():
    p = _problem()
    pf = ParticleUpdater(500)
    b0 = pf.initial(p, seed=2)
    assert b0.particles.shape == (500,)
    np.testing.assert_allclose(b0.probabilities(), np.full((3, 3), 1 / 9), atol=0.01)  # stratified
    s1 = p.transition(p.initial_state(), 4)
    a = pf.update(b0, s1, 4, Obs.NORTH, seed=7)
    b = pf.update(b0, s1, 4, Obs.NORTH, seed=7)
    np.testing.assert_array_equal(a.particles, b.particles)
    assert set(np.unique(a.particles)) <= {p.flat((0, 1)), p.flat((1, 0)), p.flat((1, 2))}
    # every particle on (2, 2) and the observation says "north of (1, 1)": reinvigorate
    stuck = type(b0)(np.full(50, p.flat((2, 2)), dtype=np.int64), p.shape)
    r = pf.update(stuck, s1, 4, Obs.NORTH, seed=1)
    assert set(np.unique(r.particles)) <= {p.flat((0, 1)), p.flat((1, 0)), p.flat((1, 2))}


def test_make_updater_follows_the_preset():
    assert isinstance(make_updater("default"), BayesUpdater)
    pf = make_updater("paper")
    assert isinstance(pf, ParticleUpdater) and pf.n_particles == 10000
    assert isinstance(make_updater("default", {"belief": "particle", "n_particles": 50}), ParticleUpdater)
