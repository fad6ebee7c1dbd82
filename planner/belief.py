"""Beliefs over the target's cell and their updaters: the exact Bayes filter and a bootstrap particle filter.

The target is static and the sensor depends only on the robot's cell after a move and the
target's cell, so the exact posterior is ``b'(t) ∝ b(t) P(o | robot', t)``, a vector over the
grid's cells (paper III-C uses a particle filter; the exact filter is the default here). Both
updaters share one interface: ``initial(problem)``, ``update(belief, state_after, action, obs, *,
seed)``, and beliefs expose ``probabilities()``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from planner.errors import PlannerConfigError
from planner.model import AgentState, SearchProblem


class BeliefImpossibleError(PlannerConfigError):
    """An observation has probability zero under the belief (the model and the world disagree)."""


@runtime_checkable
class Belief(Protocol):
    """A distribution over the target's cell."""

    def probabilities(self) -> np.ndarray:
        """(rows, cols) float64, non-negative, summing to 1."""
        ...


@runtime_checkable
class Updater(Protocol):
    """Turns a belief and one step's (state after, action, observation) into the next belief."""

    def initial(self, problem: SearchProblem) -> Belief:
        """The belief before the first step."""
        ...

    def update(self, belief: Belief, state_after: AgentState, action: int, obs: int, *, seed: int) -> Belief:
        """The belief after observing ``obs`` in ``state_after`` (reached by ``action``)."""
        ...


@dataclass(frozen=True)
class DiscreteBelief:
    """An explicit probability per cell (read-only (rows, cols) float64 summing to 1)."""

    probs: np.ndarray

    def probabilities(self) -> np.ndarray:
        """(rows, cols) posterior over the target's cell."""
        return self.probs

    @classmethod
    def from_weights(cls, weights: np.ndarray) -> DiscreteBelief:
        """Normalise non-negative weights; PlannerConfigError if they are invalid or all zero."""
        w = np.array(weights, dtype=np.float64)
        if w.ndim != 2:
            raise PlannerConfigError(f"belief: must be a 2-D array, got shape {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise PlannerConfigError("belief: weights must be finite and non-negative")
        total = w.sum()
        if total <= 0:
            raise PlannerConfigError("belief: weights sum to zero")
        w /= total
        w.setflags(write=False)
        return cls(w)


def uniform_belief(problem: SearchProblem) -> DiscreteBelief:
    """Uniform over all cells (the paper's initial belief)."""
    return DiscreteBelief.from_weights(np.ones(problem.shape))


class BayesUpdater:
    """The exact discrete Bayes filter; deterministic (``seed`` is accepted and unused)."""

    def __init__(self, problem: SearchProblem | None = None, *, prior: np.ndarray | None = None) -> None:
        """``prior``: optional (rows, cols) initial weights (default uniform)."""
        self._prior = None if prior is None else DiscreteBelief.from_weights(prior)
        self._problem = problem

    def initial(self, problem: SearchProblem) -> DiscreteBelief:
        """The prior (uniform unless given)."""
        self._problem = problem
        if self._prior is not None:
            if self._prior.probs.shape != problem.shape:
                raise PlannerConfigError(f"prior: shape {self._prior.probs.shape} != grid {problem.shape}")
            return self._prior
        return uniform_belief(problem)

    def update(self, belief: object, state_after: AgentState, action: int, obs: int, *, seed: int = 0) -> DiscreteBelief:
        """b'(t) ∝ b(t) P(obs | robot', t)."""
        problem = self._require_problem()
        prior = _probabilities(belief, problem)
        post = prior * problem.observation_likelihood(state_after.robot, obs)
        total = post.sum()
        if total <= 0.0:
            raise BeliefImpossibleError(
                f"obs: observation {int(obs)} at cell {state_after.robot} has probability 0 under the belief"
            )
        post /= total
        post.setflags(write=False)
        return DiscreteBelief(post)

    def _require_problem(self) -> SearchProblem:
        if self._problem is None:
            raise PlannerConfigError("problem: call initial(problem) before update()")
        return self._problem


@dataclass(frozen=True)
class ParticleBelief:
    """A bag of target-cell particles (flat cell indices); the belief is their histogram."""

    particles: np.ndarray  # (N,) int64 flat cell indices, read-only
    shape: tuple[int, int]  # (rows, cols) of the grid

    def probabilities(self) -> np.ndarray:
        """(rows, cols) share of particles in each cell."""
        n = self.shape[0] * self.shape[1]
        counts = np.bincount(self.particles, minlength=n).astype(np.float64)
        return (counts / counts.sum()).reshape(self.shape)


class ParticleUpdater:
    """A bootstrap particle filter (the paper's belief): reweight by P(obs | robot', t), resample.

    Resampling is systematic with the step's seed. If every particle has weight zero, the
    filter is reinvigorated from the cells consistent with this observation (uniformly).
    """

    def __init__(self, n_particles: int = 10000, problem: SearchProblem | None = None) -> None:
        """``n_particles``: the filter size (the paper: 10000)."""
        if int(n_particles) < 1:
            raise PlannerConfigError(f"n_particles: must be >= 1, got {n_particles!r}")
        self.n_particles = int(n_particles)
        self._problem = problem

    def initial(self, problem: SearchProblem, *, seed: int = 0) -> ParticleBelief:
        """Particles spread uniformly over all cells (deterministic stratified placement)."""
        self._problem = problem
        n = problem.n_cells
        rng = np.random.default_rng(seed)
        # stratified: each particle i covers [i/N, (i+1)/N) of the cells, a random point inside
        u = (np.arange(self.n_particles) + rng.random(self.n_particles)) / self.n_particles
        parts = np.minimum((u * n).astype(np.int64), n - 1)
        parts.setflags(write=False)
        return ParticleBelief(parts, problem.shape)

    def update(self, belief: object, state_after: AgentState, action: int, obs: int, *, seed: int) -> ParticleBelief:
        """Weight each particle by the observation's likelihood and resample N of them."""
        problem = self._problem
        if problem is None:
            raise PlannerConfigError("problem: call initial(problem) before update()")
        if not isinstance(belief, ParticleBelief):
            raise PlannerConfigError(f"belief: ParticleUpdater needs a ParticleBelief, got {type(belief).__name__}")
        lik = problem.observation_likelihood(state_after.robot, obs).ravel()
        w = lik[belief.particles]
        rng = np.random.default_rng(seed)
        total = w.sum()
        if total <= 0.0:
            support = np.flatnonzero(lik > 0)
            if support.size == 0:
                raise BeliefImpossibleError(f"obs: observation {int(obs)} at cell {state_after.robot} is impossible")
            p = lik[support] / lik[support].sum()
            parts = support[_systematic(p, self.n_particles, rng)]
        else:
            parts = belief.particles[_systematic(w / total, self.n_particles, rng)]
        parts = np.ascontiguousarray(parts, dtype=np.int64)
        parts.setflags(write=False)
        return ParticleBelief(parts, belief.shape)


def _systematic(p: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling: n indices into p (p sums to 1)."""
    cdf = np.cumsum(p)
    cdf[-1] = 1.0
    u = (rng.random() + np.arange(n)) / n
    return np.searchsorted(cdf, u, side="right").clip(0, p.size - 1)


def _probabilities(belief: object, problem: SearchProblem) -> np.ndarray:
    """The belief's (rows, cols) probabilities, checked against the grid."""
    probs = getattr(belief, "probabilities", None)
    if probs is None:
        raise PlannerConfigError(f"belief: object of type {type(belief).__name__} has no probabilities()")
    arr = np.asarray(probs(), dtype=np.float64)
    if arr.shape != problem.shape:
        raise PlannerConfigError(f"belief: shape {arr.shape} != grid {problem.shape}")
    return arr
