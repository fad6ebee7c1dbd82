"""Laplace approximation: prior moments by hand, MAP against scipy, gradient/Hessian by finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from fusion.laplace import (
    FusionPrior,
    gradient,
    hessian,
    laplace_fit,
    neg_log_posterior,
    prior_moments,
    reward_moments,
)


def _problem(seed: int, n: int = 40, f: int = 5):
    rng = np.random.default_rng(seed)
    X = rng.random((n, f))
    y = (rng.random(n) < 0.6).astype(float)
    pr = rng.random(f) < 0.4
    mean, prec = prior_moments(pr, FusionPrior())
    return X, y, mean, prec


def _plain_objective(w, X, y, mean, prec):
    """The same negative log posterior, written naively (independent of fusion.laplace)."""
    total = 0.0
    for i in range(len(w)):
        total += 0.5 * prec[i] * (w[i] - mean[i]) ** 2
    for xg, yg in zip(X, y, strict=True):
        s = 1.0 / (1.0 + np.exp(-float(xg @ w)))
        total -= np.log(s) if yg == 1.0 else np.log(1.0 - s)
    return total


def test_prior_moments_hand_worked():
    mean, prec = prior_moments(np.array([True, False]), FusionPrior())
    # N(0, 2.5) * N(22.5, 7.5): precision 0.4 + 0.1333..., mean (22.5 / 7.5) / precision = 5.625.
    assert prec[0] == pytest.approx(1 / 2.5 + 1 / 7.5)
    assert mean[0] == pytest.approx(5.625)
    assert 1 / prec[0] == pytest.approx(1.875)
    assert prec[1] == pytest.approx(0.4)
    assert mean[1] == 0.0


def test_objective_matches_naive_version():
    X, y, mean, prec = _problem(1)
    w = np.linspace(-2, 3, X.shape[1])
    assert neg_log_posterior(w, X, y, mean, prec) == pytest.approx(_plain_objective(w, X, y, mean, prec), rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_and_hessian_against_finite_differences(seed):
    X, y, mean, prec = _problem(seed)
    rng = np.random.default_rng(100 + seed)
    w = rng.normal(0, 2, X.shape[1])
    h = 1e-6
    f = X.shape[1]
    num_g = np.array([(neg_log_posterior(w + h * e, X, y, mean, prec) - neg_log_posterior(w - h * e, X, y, mean, prec)) / (2 * h) for e in np.eye(f)])
    np.testing.assert_allclose(gradient(w, X, y, mean, prec), num_g, rtol=1e-6, atol=1e-6)
    num_h = np.array([(gradient(w + h * e, X, y, mean, prec) - gradient(w - h * e, X, y, mean, prec)) / (2 * h) for e in np.eye(f)])
    np.testing.assert_allclose(hessian(w, X, y, mean, prec), num_h, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_map_matches_scipy_on_the_same_objective(seed):
    X, y, mean, prec = _problem(seed, n=60, f=6)
    fit = laplace_fit(X, y, mean, prec)
    assert fit.converged
    ref = minimize(_plain_objective, x0=np.zeros(X.shape[1]), args=(X, y, mean, prec), method="BFGS", options={"gtol": 1e-9})
    np.testing.assert_allclose(fit.mean, ref.x, atol=1e-4)
    assert fit.objective <= ref.fun + 1e-9
    # Covariance = inverse of the Hessian at the MAP.
    np.testing.assert_allclose(fit.cov @ hessian(fit.mean, X, y, mean, prec), np.eye(X.shape[1]), atol=1e-9)


def test_no_waypoints_returns_the_prior():
    mean, prec = prior_moments(np.array([True, False, True]), FusionPrior())
    fit = laplace_fit(np.zeros((0, 3)), np.zeros(0), mean, prec)
    np.testing.assert_allclose(fit.mean, mean)
    np.testing.assert_allclose(fit.cov, np.diag(1 / prec))
    assert fit.iterations == 0


def test_newton_is_robust_to_separable_data_far_from_the_prior():
    # One feature, 200 visit cells with feature 5 and a prior pulling the weight to 0:
    # the undamped Newton step from 0 overshoots; the line search must still converge.
    X = np.full((200, 1), 5.0)
    y = np.ones(200)
    mean, prec = prior_moments(np.array([False]), FusionPrior())
    fit = laplace_fit(X, y, mean, prec)
    assert fit.converged
    ref = minimize(_plain_objective, x0=np.zeros(1), args=(X, y, mean, prec), method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12})
    assert fit.mean[0] == pytest.approx(ref.x[0], abs=1e-5)


def test_reward_moments_are_f_mu_and_diag_f_sigma_ft():
    rng = np.random.default_rng(5)
    F = rng.random((700, 4))  # enough rows to exercise the blocked product
    A = rng.normal(size=(4, 4))
    cov = A @ A.T + np.eye(4)
    mu = rng.normal(size=4)
    m, v = reward_moments(F, mu, cov)
    np.testing.assert_allclose(m, F @ mu)
    np.testing.assert_allclose(v, np.diag(F @ cov @ F.T))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(0, 30),
    f=st.integers(1, 8),
    scale=st.floats(0.1, 20.0),
)
def test_property_fit_is_a_stationary_point_with_spd_covariance(seed, n, f, scale):
    rng = np.random.default_rng(seed)
    X = rng.random((n, f)) * scale
    y = (rng.random(n) < 0.5).astype(float)
    mean, prec = prior_moments(rng.random(f) < 0.5, FusionPrior())
    fit = laplace_fit(X, y, mean, prec)
    assert fit.converged
    assert np.all(np.isfinite(fit.mean)) and np.all(np.isfinite(fit.cov))
    g = gradient(fit.mean, X, y, mean, prec)
    assert np.abs(g).max() < 1e-5 * (1 + np.abs(X).sum())
    assert np.all(np.linalg.eigvalsh(fit.cov) > 0)


def test_prior_is_validated():
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        FusionPrior(weight_var=0.0)
    with pytest.raises(ValidationError):
        FusionPrior(extra_field=1)  # type: ignore[call-arg]
