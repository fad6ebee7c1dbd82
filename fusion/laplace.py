"""Laplace approximation of the feature weights' posterior (paper appendix A).

Prior: independent Gaussians on every weight, N(0, 2.5), times an independent N(22.5, 7.5)
factor on each prioritised feature's weight (the authors' code, docs/reference.md; variances, not standard deviations).
The product of two Gaussians on one weight is a Gaussian with precision 1/2.5 + 1/7.5 and mean
(22.5/7.5)/precision = 5.625. Likelihood: a logistic Bernoulli per waypoint cell g with features
f_g: sigma(w . f_g) for a visit cell (S=1), 1 - sigma(w . f_g) for an avoid cell (S=0).

The negative log posterior is strictly convex; its minimiser (the MAP) is found by Newton's
method with the analytic gradient and Hessian and a backtracking (Armijo) line search. The
posterior is approximated by N(MAP, H^-1), H the Hessian at the MAP.

Every product, solve and exp/log is :mod:`fusion.fixed_order`'s, so the map is the same to the
last bit on every machine (no BLAS/LAPACK, whose kernels the CPU selects).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from fusion import fixed_order as fo


class FusionPrior(BaseModel):
    """Gaussian prior on the weights; the defaults are the authors' code's values (docs/reference.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    weight_var: float = Field(default=2.5, gt=0.0, allow_inf_nan=False)  # N(0, weight_var) on every weight
    priority_mean: float = Field(default=22.5, allow_inf_nan=False)  # extra factor on a prioritised weight
    priority_var: float = Field(default=7.5, gt=0.0, allow_inf_nan=False)
    # An explicit semantic observation ("search N of the Bridge") is an instruction to search
    # there, so by default it gets the priority factor too; False = only N(0, weight_var).
    observations_are_priorities: bool = True


def prior_moments(prioritized: np.ndarray, prior: FusionPrior) -> tuple[np.ndarray, np.ndarray]:
    """Mean (F,) and precision (F,) of the combined diagonal Gaussian prior on the weights."""
    pr = np.asarray(prioritized, dtype=bool)
    precision = np.full(pr.shape, 1.0 / prior.weight_var) + pr / prior.priority_var
    mean = (pr * (prior.priority_mean / prior.priority_var)) / precision
    return mean, precision


def _log1pexp(z: np.ndarray) -> np.ndarray:
    """log(1 + exp(z)) without overflow."""
    return fo.log1pexp(z)


def sigmoid(z: np.ndarray) -> np.ndarray:
    """The logistic function 1 / (1 + exp(-z)), elementwise, without overflow warnings."""
    z = np.asarray(z, dtype=np.float64)
    e = fo.exp(-np.abs(z))  # exp(-z) where z >= 0, exp(z) elsewhere
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def neg_log_posterior(w: np.ndarray, X: np.ndarray, y: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> float:
    """-log p(w | S) up to a constant: 0.5 sum p_i (w_i - m_i)^2 + sum_g [log(1 + e^z_g) - y_g z_g]."""
    z = fo.matvec(X, w)
    d = w - mean
    return float(0.5 * fo.dot(precision, d * d) + fo.sum0(_log1pexp(z) - y * z))


def gradient(w: np.ndarray, X: np.ndarray, y: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """(F,) gradient of :func:`neg_log_posterior`: P (w - m) + X^T (sigma(Xw) - y)."""
    return precision * (w - mean) + fo.vecmat(sigmoid(fo.matvec(X, w)) - y, X)


def hessian(w: np.ndarray, X: np.ndarray, y: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """(F, F) Hessian of :func:`neg_log_posterior`: P + X^T diag(s (1 - s)) X, s = sigma(Xw)."""
    return _gradient_hessian(w, X, y, mean, precision)[1]


def _gradient_hessian(w: np.ndarray, X: np.ndarray, y: np.ndarray, mean: np.ndarray,
                      precision: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`gradient` and :func:`hessian` at once (one sigma(Xw)); the same floats as each alone."""
    s = sigmoid(fo.matvec(X, w))
    g = precision * (w - mean) + fo.vecmat(s - y, X)
    return g, np.diag(precision) + fo.matmul(X.T * (s * (1.0 - s)), X)


@dataclass(frozen=True)
class LaplaceResult:
    """The Gaussian approximation N(mean, cov) and how Newton's method got there."""

    mean: np.ndarray  # (F,) the MAP weights
    cov: np.ndarray  # (F, F) inverse Hessian at the MAP
    hessian: np.ndarray  # (F, F) Hessian of the negative log posterior at the MAP
    iterations: int  # Newton steps taken
    converged: bool
    objective: float  # negative log posterior at the MAP (up to a constant)


def laplace_fit(
    X: np.ndarray,
    y: np.ndarray,
    mean: np.ndarray,
    precision: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> LaplaceResult:
    """MAP by damped Newton and the Laplace covariance for the logistic model with a diagonal prior.

    X (n, F) features of the waypoint cells, y (n,) 1 for visit and 0 for avoid; mean and
    precision (F,) of the prior (precision > 0). Stops when half the squared Newton decrement
    falls below ``tol``. Assumes validated, finite input.
    """
    X = np.ascontiguousarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    w = np.array(mean, dtype=float)
    f = neg_log_posterior(w, X, y, mean, precision)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - iteration count is reported
        g, H = _gradient_hessian(w, X, y, mean, precision)
        step = -fo.cho_solve(fo.cholesky(H), g)
        decrement = -fo.dot(g, step)  # lambda^2 >= 0 since H is positive definite
        if 0.5 * decrement <= tol:
            converged = True
            it -= 1
            break
        t = 1.0
        while True:  # Armijo backtracking: sufficient decrease along the Newton direction
            w_new = w + t * step
            f_new = neg_log_posterior(w_new, X, y, mean, precision)
            if f_new <= f - 1e-4 * t * decrement or t < 1e-12:
                break
            t *= 0.5
        w, f = w_new, f_new
    H = hessian(w, X, y, mean, precision)
    cov = fo.cho_solve(fo.cholesky(H), np.eye(len(w)))
    cov = 0.5 * (cov + cov.T)
    return LaplaceResult(mean=w, cov=cov, hessian=H, iterations=it, converged=converged, objective=f)


def reward_moments(features: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell reward mean F w and variance diag(F Sigma F^T) for a feature matrix F (n, F)."""
    mu = fo.matvec(features, mean)
    var = fo.rowdot(fo.matmul(features, cov), features)
    return mu, np.maximum(var, 0.0)
