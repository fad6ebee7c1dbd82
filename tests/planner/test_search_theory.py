"""POA / POD / POS (planner.search_theory) against hand-worked small grids and the Bayes filter."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.belief import BayesUpdater, DiscreteBelief
from planner.config import SearchConfig
from planner.errors import PlannerConfigError
from planner.model import Obs, SearchProblem
from planner.search_theory import (
    SearchTracker,
    look_pod,
    map_poa,
    poa_prior,
    pos_along,
)

CFG = SearchConfig()  # d_obs 1, z_neg 0
NOISY = SearchConfig(z_true=0.6, z_prox=0.1, z_neg=0.2)


def test_look_pod_by_hand():
    # 3 x 3, a look from the centre: the centre and its 4 neighbours, never the corners
    assert look_pod(CFG, (1, 1), (3, 3)).tolist() == [[0, 1, 0], [1, 1, 1], [0, 1, 0]]
    # a look from a corner with a sensor that misses neighbours 20% of the time
    np.testing.assert_allclose(look_pod(NOISY, (0, 0), (2, 3)), [[1.0, 0.8, 0.0], [0.8, 0.0, 0.0]])


def test_uniform_3x3_one_look_by_hand():
    tr = SearchTracker(CFG, poa_prior("uniform", (3, 3)))
    assert tr.look((1, 1), Obs.NONE) == pytest.approx(5 / 9)
    poa = tr.poa()
    np.testing.assert_allclose(poa, [[0.25, 0, 0.25], [0, 0, 0], [0.25, 0, 0.25]])
    assert tr.searched().sum() == 5


def test_noisy_sensor_two_looks_by_hand():
    # prior over a 1 x 3 strip: 0.5, 0.3, 0.2; looks from col 0, then col 1 (z_neg 0.2)
    prior = np.array([[0.5, 0.3, 0.2]])
    tr = SearchTracker(NOISY, prior)
    # look 1 from (0, 0): POD 1, 0.8, 0 -> POS = 0.5 + 0.3 * 0.8 = 0.74
    assert tr.look((0, 0)) == pytest.approx(0.74)
    # look 2 from (0, 1): POD 0.8, 1, 0.8 on cells whose miss is 0, 0.2, 1
    # new POS = 0.74 + 0.3 * 0.2 * 1 + 0.2 * 1 * 0.8 = 0.96
    assert tr.look((0, 1)) == pytest.approx(0.96)
    np.testing.assert_allclose(tr.cumulative_pod(), [[1.0, 1.0, 0.8]])
    # only 0.2 * 0.2 of the prior is left, all in cell 2
    np.testing.assert_allclose(tr.poa(), [[0.0, 0.0, 1.0]])
    # pos_along gives the same numbers, and holds them after the path ends
    np.testing.assert_allclose(pos_along(NOISY, prior, np.array([[0, 2], [0, 0], [0, 1]]), horizon=4),
                               [0.0, 0.74, 0.96, 0.96, 0.96])


def test_map_poa_by_hand():
    reward = np.array([[2.0, -1.0], [0.0, 1.0]])
    # max(r, 0) + 0.01 * 2 = 2.02, 0.02, 0.02, 1.02; sum 3.08
    np.testing.assert_allclose(map_poa(reward), np.array([[2.02, 0.02], [0.02, 1.02]]) / 3.08)
    np.testing.assert_allclose(map_poa(-np.ones((2, 2))), np.full((2, 2), 0.25))
    assert poa_prior("map", (2, 2), reward=reward).sum() == pytest.approx(1.0)


def test_prior_errors_name_the_field():
    with pytest.raises(PlannerConfigError, match="^poa_prior: prior 'truth' needs a truth model"):
        poa_prior("truth", (2, 2))
    with pytest.raises(PlannerConfigError, match="^poa_prior: unknown prior 'best'"):
        poa_prior("best", (2, 2))
    with pytest.raises(PlannerConfigError, match="^poa_prior: truth has shape"):
        poa_prior("truth", (2, 2), truth=np.ones((3, 3)))


grids = st.tuples(st.integers(2, 6), st.integers(2, 6))


@settings(max_examples=40, deadline=None)
@given(shape=grids, seed=st.integers(0, 2**32 - 1), z_neg=st.sampled_from([0.0, 0.1, 0.5]))
def test_poa_after_unsuccessful_looks_is_the_bayes_update(shape, seed, z_neg):
    rng = np.random.default_rng(seed)
    cfg = SearchConfig(z_true=0.8 - z_neg, z_prox=0.1, z_neg=z_neg)
    prior = rng.random(shape) + 0.01
    problem = SearchProblem(np.zeros(shape), (0, 0), cfg)
    upd = BayesUpdater(prior=prior)
    belief = upd.initial(problem)
    tr = SearchTracker(cfg, prior)
    state = problem.initial_state()
    for _ in range(4):
        state = problem.transition(state, int(rng.integers(0, 5)))
        if not problem.observation_likelihood(state.robot, Obs.NONE).dot(np.ones(shape[1])).any():
            break
        try:
            belief = upd.update(belief, state, 0, Obs.NONE)
        except PlannerConfigError:
            break  # every cell searched with certainty
        tr.look(state.robot, Obs.NONE)
        np.testing.assert_allclose(tr.poa(), belief.probabilities(), atol=1e-12)
        # the search-theory formula: POA_0 (1 - cumPOD) / (1 - POS)
        np.testing.assert_allclose(tr.poa(), prior / prior.sum() * (1 - tr.cumulative_pod()) / (1 - tr.pos),
                                   atol=1e-9)


def test_poa_after_a_detection_is_the_bayes_posterior():
    shape = (4, 5)
    prior = np.arange(1.0, 21.0).reshape(shape)
    problem = SearchProblem(np.zeros(shape), (0, 0), CFG)
    upd = BayesUpdater(prior=prior)
    belief = upd.initial(problem)
    tr = SearchTracker(CFG, prior)
    state = problem.transition(problem.initial_state(), 1)  # to (1, 0)
    belief = upd.update(belief, state, 1, Obs.EAST)
    tr.look(state.robot, Obs.EAST)
    np.testing.assert_allclose(tr.poa(), belief.probabilities(), atol=1e-12)
    assert isinstance(belief, DiscreteBelief)


@settings(max_examples=40, deadline=None)
@given(shape=grids, seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40))
def test_pos_is_monotone_and_reaches_the_truth_mass_of_the_covered_cells(shape, seed, n):
    rng = np.random.default_rng(seed)
    truth = rng.random(shape)
    truth /= truth.sum()
    problem = SearchProblem(np.zeros(shape), (int(rng.integers(shape[0])), int(rng.integers(shape[1]))), CFG)
    state = problem.initial_state()
    path = [state.robot]
    for _ in range(n):
        state = problem.transition(state, int(rng.integers(0, 5)))
        path.append(state.robot)
    curve = pos_along(CFG, truth, np.array(path))
    assert np.all(np.diff(curve) >= -1e-15)
    covered = np.zeros(shape, dtype=bool)
    for r, c in path[1:]:
        covered |= look_pod(CFG, (r, c), shape) > 0
    assert curve[-1] == pytest.approx(float(truth[covered].sum()), abs=1e-12)
    tr = SearchTracker(CFG, truth)
    for cell in path[1:]:
        tr.look(cell)
    assert tr.pos == pytest.approx(curve[-1], abs=1e-12)
    np.testing.assert_array_equal(tr.searched(), covered)


def test_rebase_puts_a_new_prior_under_the_same_looks():
    tr = SearchTracker(CFG, poa_prior("uniform", (3, 3)))
    tr.look((1, 1))
    prior = np.zeros((3, 3))
    prior[0, 0], prior[1, 1] = 3.0, 1.0  # 3/4 in an unsearched corner, 1/4 in the searched centre
    assert tr.rebase(prior) == pytest.approx(0.25)
    np.testing.assert_allclose(tr.poa()[0, 0], 1.0)
    assert tr.look((0, 1)) == pytest.approx(1.0)  # the corner is now searched too
