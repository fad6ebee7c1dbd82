"""``fuse``: operator inputs + scenario layers -> posterior reward map (paper section III-A).

Reward of cell g: ``r_g = theta . Phi_g + Delta . Psi_g`` with geographic features Phi (one per
layer) and semantic features Psi (one per distinct semantic observation, including the "inside"
observation implied by a priority that names a sketch). The weights' posterior given the
priorities and waypoints is the Laplace approximation of ``fusion.laplace``; the reward map is
its mean ``F mu`` and variance ``diag(F Sigma F^T)``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from fusion.errors import FusionInputError
from fusion.features import geographic_features
from fusion.grid import Grid
from fusion.inputs import ResolvedInputs, resolve_inputs
from fusion.laplace import FusionPrior, laplace_fit, prior_moments, reward_moments
from fusion.semantic import SemanticConfig, SketchModel, build_sketch_model, semantic_features


@dataclass(frozen=True)
class FusionResult:
    """The fused reward map. Arrays over the grid are (rows, cols), row 0 as the grid says."""

    feature_names: list[str]  # layers first (scenario order), then "label(sketch)" per observation
    weights_mean: np.ndarray  # (F,) MAP weights
    weights_cov: np.ndarray  # (F, F) Laplace covariance
    reward_mean: np.ndarray  # (rows, cols) F mu
    reward_var: np.ndarray  # (rows, cols) diag(F Sigma F^T)
    fusion_ms: float  # wall time of this fuse call (features + inference), milliseconds
    feature_stack: np.ndarray  # (F, rows, cols) the features of every cell, in feature_names order
    prior_mean: np.ndarray  # (F,) combined prior mean of each weight
    prior_var: np.ndarray  # (F,) combined prior variance of each weight
    prioritized: list[bool]  # (F,) whether the priority factor is on the weight
    visit_cells: np.ndarray  # (V, 2) int (row, col)
    avoid_cells: np.ndarray  # (A, 2) int (row, col)
    sketches: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (V, 2) vertices (row, col) as drawn
    reduced_sketch_polygons: dict[str, np.ndarray] = field(default_factory=dict)  # name -> the sketch model's reduced polygon (row, col)
    newton_iterations: int = 0
    converged: bool = True
    features: str = "all"  # which features were fused: "all" or "geographic" (the fuse() argument)

    @property
    def reward_sd(self) -> np.ndarray:
        """(rows, cols) standard deviation of the reward, ``sqrt(reward_var)`` (rounding below 0 clipped)."""
        return np.sqrt(np.maximum(self.reward_var, 0.0))

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (lists, finite floats) with the contract's keys and the extras."""
        return {
            "feature_names": list(self.feature_names),
            "weights_mean": self.weights_mean.tolist(),
            "weights_cov": self.weights_cov.tolist(),
            "reward_mean": self.reward_mean.tolist(),
            "reward_var": self.reward_var.tolist(),
            "fusion_ms": float(self.fusion_ms),
            "prior_mean": self.prior_mean.tolist(),
            "prior_var": self.prior_var.tolist(),
            "prioritized": list(self.prioritized),
            "visit_cells": self.visit_cells.tolist(),
            "avoid_cells": self.avoid_cells.tolist(),
            "reduced_sketch_polygons": {k: v.tolist() for k, v in self.reduced_sketch_polygons.items()},
            "newton_iterations": int(self.newton_iterations),
            "converged": bool(self.converged),
            "features": self.features,
        }


def fuse(
    inputs: Sequence[Any],
    grid: Grid,
    layer_distances_m: Mapping[str, np.ndarray],
    *,
    features: Literal["all", "geographic"] = "all",
    prior: FusionPrior | None = None,
    semantic: SemanticConfig | None = None,
) -> FusionResult:
    """Fuse an operator input set into a reward map over ``grid``; deterministic.

    ``inputs``: OperatorInput models (or their JSON dicts), in the order given; the whole set is
    validated first (FusionInputError naming the field). ``layer_distances_m``: layer ->
    (rows, cols) metres. ``features="geographic"`` uses only the layers (the paper's stored
    maps): sketch priorities and observations are then validated but add no feature.
    """
    t0 = time.perf_counter()
    return _fuse(inputs, grid, layer_distances_m, features, prior, semantic, t0)


def _fuse(
    inputs: Sequence[Any],
    grid: Grid,
    layer_distances_m: Mapping[str, np.ndarray],
    features: str,
    prior: FusionPrior | None,
    semantic: SemanticConfig | None,
    t0: float,
) -> FusionResult:
    """The body of :func:`fuse` (no BLAS: fusion.fixed_order does every product)."""
    if features not in ("all", "geographic"):
        raise FusionInputError(f"features: must be 'all' or 'geographic', got {features!r}")
    prior = prior or FusionPrior()
    names, phi = geographic_features(layer_distances_m, grid.cell_size_m, grid.shape)
    resolved = resolve_inputs(
        inputs, grid, names, observations_are_priorities=prior.observations_are_priorities
    )
    prioritized = [n in resolved.layer_priorities for n in names]
    stacks = [phi]
    models: dict[str, SketchModel] = {}
    if features == "all" and resolved.observations:
        psi = np.empty((len(resolved.observations), *grid.shape))
        centers = grid.cell_centers_xy()
        by_sketch: dict[str, list[int]] = {}
        for i, ob in enumerate(resolved.observations):
            by_sketch.setdefault(ob.sketch, []).append(i)
            names.append(ob.feature_name)
            prioritized.append(ob.prioritized)
        for name, rows in by_sketch.items():  # one model per sketch, all its labels at once
            sk = resolved.sketches[name]
            model = build_sketch_model(sk.name, sk.vertices_rc, grid, semantic)
            models[name] = model
            labels = [resolved.observations[i].label for i in rows]
            psi[rows] = semantic_features(model, labels, grid, centers)
        stacks.append(psi)
    stack = np.concatenate(stacks, axis=0) if len(stacks) > 1 else phi
    return _infer(stack, names, prioritized, resolved, prior, models, grid, features, t0)


def _infer(
    stack: np.ndarray,
    names: list[str],
    prioritized: list[bool],
    resolved: ResolvedInputs,
    prior: FusionPrior,
    models: dict[str, SketchModel],
    grid: Grid,
    mode: str,
    t0: float,
) -> FusionResult:
    """Laplace inference on a feature stack (F, rows, cols); assumes validated input."""
    n_feat = stack.shape[0]
    flat = stack.reshape(n_feat, -1).T  # (cells, F)
    cells = np.concatenate([resolved.visit_cells, resolved.avoid_cells], axis=0)
    idx = cells[:, 0] * grid.cols + cells[:, 1]
    X = flat[idx]
    y = np.concatenate([np.ones(len(resolved.visit_cells)), np.zeros(len(resolved.avoid_cells))])
    mean0, prec0 = prior_moments(np.array(prioritized, dtype=bool), prior)
    fit = laplace_fit(X, y, mean0, prec0)
    mu, var = reward_moments(flat, fit.mean, fit.cov)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    return FusionResult(
        feature_names=names,
        weights_mean=fit.mean,
        weights_cov=fit.cov,
        reward_mean=mu.reshape(grid.shape),
        reward_var=var.reshape(grid.shape),
        fusion_ms=elapsed_ms,
        feature_stack=stack,
        prior_mean=mean0,
        prior_var=1.0 / prec0,
        prioritized=list(prioritized),
        visit_cells=resolved.visit_cells,
        avoid_cells=resolved.avoid_cells,
        sketches={k: s.vertices_rc for k, s in resolved.sketches.items()},
        reduced_sketch_polygons={k: m.polygon_rc for k, m in models.items()},
        newton_iterations=fit.iterations,
        converged=fit.converged,
        features=mode,
    )
