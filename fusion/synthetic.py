"""Synthetic rescuers whose true preferences are known, to validate the fusion (paper Table I).

The real rescuers' scores of the paper's 21 locations and their Likert ratings of the features
are not in the data, so Table I can only be reproduced on rescuers drawn from the fusion's own
generative model (paper section III-A and appendix):

1. Inputs that shape the prior: ``n_priorities`` layers chosen at random, and ``n_sketches``
   random convex sketches, each prioritised (a priority naming a sketch is the observation
   "inside <sketch>" with the positive prior, as in the shipped rescuer files) and given
   ``n_observations`` further semantic observations with random labels ("N of S1", "near S1").
   The feature set is then whatever ``fuse`` builds from these inputs (layers first, then one
   semantic feature per observation), so the truth lives in exactly the model's feature space.
2. True weights drawn from the model's prior given those priorities: prioritised weights from
   the combined Gaussian ``N(0, v) x N(m_p, v_p)``, the others from ``N(0, v)``
   (``fusion.laplace.FusionPrior``). Draws are repeated until some relevance is positive and
   some negative, so both MCnDCGs are defined.
3. Waypoints from the logistic likelihood: cells are chosen where the rescuer feels strongly
   (``extreme_fraction`` of the grid at each end of the true reward, as the paper assumes a
   waypoint must pass a threshold of preference) plus a share of uniformly random cells; each
   is labelled visit with probability ``sigmoid(r_true)``, else avoid. Selecting cells by their
   features only does not bias the logistic likelihood, so this is the model's own data.
4. Scores: 21 geographically separated locations, stratified over the four range-quartile
   levels of the true reward map (the paper's were "hand selected to be geographically
   separated and to contain a diverse set of features"), with their true levels in
   {-1, 0, 1, 2}; Likert relevances ``round(7 w / max|w|)``.

Then ``fuse`` on the generated inputs and :mod:`fusion.metrics` score the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from fusion import fixed_order as fo
from fusion.errors import FusionInputError
from fusion.fuse import FusionResult, fuse
from fusion.grid import Grid
from fusion.inputs import LABELS
from fusion.laplace import FusionPrior, prior_moments, sigmoid
from fusion.metrics import (
    DEFAULT_SAMPLES,
    LIKERT_MAX,
    _quartile_scores,
    mc_ndcg,
    random_mc_ndcg,
    random_total_error,
    total_error,
)

_MAX_DRAWS = 200  # rejection-sampling attempts for a weight vector with both signs


class SyntheticConfig(BaseModel):
    """How synthetic rescuers are drawn; every field has a documented default."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    n_priorities: int = Field(default=2, ge=0)  # prioritised layers
    n_sketches: int = Field(default=1, ge=0)  # random convex sketches, each prioritised ("inside")
    n_observations: int = Field(default=1, ge=0)  # extra semantic observations per sketch ("N of S1", ...)
    sketch_radius_cells: tuple[float, float] = (3.0, 7.0)  # range of a sketch's circumradius
    n_waypoints: int = Field(default=80, ge=1)  # visit + avoid waypoints together
    extreme_fraction: float = Field(default=0.15, gt=0.0, le=0.5)  # share of cells at each end of r_true
    uniform_share: float = Field(default=0.25, ge=0.0, le=1.0)  # share of waypoints on uniform random cells
    n_scored: int = Field(default=21, ge=1)  # scored locations (the paper's 21)
    samples: int = Field(default=DEFAULT_SAMPLES, ge=1)  # MCnDCG weight samples (the paper's N)
    error_random_draws: int = Field(default=100, ge=1)  # random maps averaged for e's baseline

    @field_validator("sketch_radius_cells")
    @classmethod
    def _radius_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (0 < v[0] <= v[1] and np.isfinite(v[1])):
            raise ValueError(f"must be (low, high) with 0 < low <= high, got {v}")
        return v


@dataclass(frozen=True)
class SyntheticRescuer:
    """A rescuer with known preferences and the inputs they would give."""

    index: int
    feature_names: list[str]  # as fuse orders them
    true_weights: np.ndarray  # (F,)
    true_reward: np.ndarray  # (rows, cols) features . true_weights
    relevance: np.ndarray  # (F,) Likert ratings in -7..7
    inputs: list[dict[str, Any]]  # operator inputs (fusion.inputs JSON): priorities, sketches, waypoints
    scored_cells: np.ndarray  # (K, 2) int (row, col)
    true_scores: np.ndarray  # (K,) in {-1, 0, 1, 2}

    def to_rescuer_file(self) -> dict[str, Any]:
        """The inputs in the shipped ``rescuers/rescuer-K.json`` format (cells as row/col).

        That format has no field for explicit semantic observations (only "inside", as a
        priority naming a sketch); a rescuer drawn with ``n_observations > 0`` raises
        FusionInputError: save ``inputs`` (a JSON list of operator inputs) instead.
        """
        if any(item["kind"] == "observation" for item in self.inputs):
            raise FusionInputError("inputs: explicit observations cannot be written in the rescuer-K.json format")
        out: dict[str, Any] = {"rescuer": self.index, "priorities": [], "sketches": [],
                               "waypoints_visit": [], "waypoints_avoid": []}
        for item in self.inputs:
            if item["kind"] == "priority":
                out["priorities"].append(item["name"])
            elif item["kind"] == "sketch":
                out["sketches"].append({"name": item["name"], "vertices": item["vertices"]})
            elif item["kind"] == "waypoint":
                key = "waypoints_visit" if item["visit"] else "waypoints_avoid"
                out[key].append({"row": item["row"], "col": item["col"]})
        return out


@dataclass(frozen=True)
class AlignmentScores:
    """Table I's figures for one rescuer, each beside its random baseline."""

    rescuer: int
    error: float
    error_random: float
    pos_mcndcg: float
    pos_mcndcg_random: float
    neg_mcndcg: float
    neg_mcndcg_random: float

    def to_json(self) -> dict[str, float | int]:
        """The contract's keys of ``missionlog evaluate alignment --json``."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _random_sketch(grid: Grid, rng: np.random.Generator, radius: tuple[float, float], name: str) -> dict[str, Any]:
    """A convex quadrilateral wholly inside the grid, as a sketch input with row/col vertices."""
    lo, hi = radius
    r = float(rng.uniform(lo, hi))
    r = min(r, 0.45 * (min(grid.rows, grid.cols) - 1))
    if r < 1.0:
        raise FusionInputError(f"n_sketches: the {grid.rows} x {grid.cols} grid is too small for a sketch")
    cr = float(rng.uniform(r, grid.rows - 1 - r))
    cc = float(rng.uniform(r, grid.cols - 1 - r))
    # four corners a quarter turn apart, turned at random and each jittered by < 1/8 turn: convex
    angles = rng.uniform(0.0, 2 * np.pi) + np.arange(4) * (np.pi / 2) + rng.uniform(-np.pi / 9, np.pi / 9, 4)
    # math's sin/cos: libm, not numpy's SIMD variants; rounded to 0.01 cell, so a last-bit difference
    # between machines' libm could only matter at an exact tie of the rounding
    verts = [{"row": round(cr - r * math.sin(a), 2), "col": round(cc + r * math.cos(a), 2)} for a in angles]
    return {"kind": "sketch", "name": name, "vertices": verts}


def _farthest_cell(candidates: np.ndarray, chosen: list[np.ndarray], rng: np.random.Generator) -> np.ndarray | None:
    """The candidate cell farthest from the already chosen ones (random when none is chosen)."""
    if len(candidates) == 0:
        return None
    if not chosen:
        return candidates[int(rng.integers(len(candidates)))]
    picked = np.asarray(chosen, dtype=float)
    d2 = ((candidates[:, None, :] - picked[None, :, :]) ** 2).sum(-1).min(1)
    return candidates[int(np.argmax(d2))]


def _scored_locations(levels: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` cells spread over the grid, taken round-robin from the four quartile levels."""
    taken = np.zeros(levels.shape, dtype=bool)
    chosen: list[np.ndarray] = []
    n = min(n, int(levels.size))
    while len(chosen) < n:
        progressed = False
        for lv in (-1, 0, 1, 2):
            if len(chosen) >= n:
                break
            cell = _farthest_cell(np.argwhere((levels == lv) & ~taken), chosen, rng)
            if cell is None:
                continue
            chosen.append(cell)
            taken[cell[0], cell[1]] = True
            progressed = True
        if not progressed:
            break
    return np.asarray(chosen, dtype=np.int64)


def _relevance(weights: np.ndarray) -> np.ndarray:
    """Likert ratings -7..7: the weights scaled so the strongest is +-7, rounded."""
    top = float(np.abs(weights).max())
    if top <= 0:
        return np.zeros_like(weights)
    return np.clip(np.round(LIKERT_MAX * weights / top), -LIKERT_MAX, LIKERT_MAX) + 0.0  # + 0.0: no -0.0


def _waypoints(true_reward: np.ndarray, cfg: SyntheticConfig, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Waypoint inputs on strongly felt and random cells, labelled by the logistic model."""
    flat = true_reward.ravel()
    n_cells = flat.size
    n = min(cfg.n_waypoints, n_cells)
    n_uniform = int(round(cfg.uniform_share * n))
    n_ext = n - n_uniform
    order = np.argsort(flat, kind="stable")
    k = max(1, int(round(cfg.extreme_fraction * n_cells)))
    low, high = order[:k], order[-k:]
    pick_low = rng.choice(low, size=min(n_ext // 2, len(low)), replace=False)
    pick_high = rng.choice(high, size=min(n_ext - len(pick_low), len(high)), replace=False)
    picked = np.union1d(pick_low, pick_high)
    rest = np.setdiff1d(np.arange(n_cells), picked)
    n_rest = min(n - len(picked), len(rest))
    pick_uni = rng.choice(rest, size=n_rest, replace=False) if n_rest > 0 else np.array([], dtype=np.int64)
    cells = np.sort(np.concatenate([picked, pick_uni]).astype(np.int64))
    visit = rng.uniform(size=len(cells)) < sigmoid(np.asarray(flat[cells], dtype=np.float64))
    cols = true_reward.shape[1]
    return [{"kind": "waypoint", "row": int(i // cols), "col": int(i % cols), "visit": bool(v)} for i, v in zip(cells, visit, strict=True)]


def draw_rescuer(
    index: int,
    grid: Grid,
    layer_distances_m: Mapping[str, np.ndarray],
    rng: np.random.Generator,
    *,
    config: SyntheticConfig | None = None,
    prior: FusionPrior | None = None,
    features: Literal["all", "geographic"] = "all",
) -> SyntheticRescuer:
    """Draw one synthetic rescuer on the scenario (steps 1-4 of the module docstring)."""
    cfg = config or SyntheticConfig()
    prior = prior or FusionPrior()
    layers = list(layer_distances_m)
    if cfg.n_priorities > len(layers):
        raise FusionInputError(f"n_priorities: {cfg.n_priorities} priorities but only {len(layers)} layers")
    prio_layers = [layers[i] for i in sorted(rng.choice(len(layers), size=cfg.n_priorities, replace=False))]
    shape_inputs: list[dict[str, Any]] = [{"kind": "priority", "name": name} for name in prio_layers]
    others = [lab for lab in LABELS if lab != "inside"]
    for j in range(cfg.n_sketches if features == "all" else 0):
        sketch = _random_sketch(grid, rng, cfg.sketch_radius_cells, f"S{j + 1}")
        shape_inputs += [sketch, {"kind": "priority", "name": sketch["name"]}]
        for lab in rng.choice(others, size=min(cfg.n_observations, len(others)), replace=False):
            shape_inputs.append({"kind": "observation", "sketch": sketch["name"], "label": str(lab)})
    if not shape_inputs:
        shape_inputs = [{"kind": "waypoint", "row": 0, "col": 0, "visit": True}]  # fuse needs some input
    skeleton = fuse(shape_inputs, grid, layer_distances_m, features=features, prior=prior)
    names = list(skeleton.feature_names)
    stack = skeleton.feature_stack.reshape(len(names), -1)
    mean0, prec0 = prior_moments(np.asarray(skeleton.prioritized, dtype=bool), prior)
    for _ in range(_MAX_DRAWS):
        w = mean0 + rng.standard_normal(len(names)) / np.sqrt(prec0)
        rel = _relevance(w)
        if (rel > 0).any() and (rel < 0).any():
            break
    else:
        raise FusionInputError(f"features: no weight draw with both positive and negative relevance in {_MAX_DRAWS} tries")
    true_reward = fo.vecmat(w, stack).reshape(grid.shape)
    waypoints = _waypoints(true_reward, cfg, rng)
    inputs = [i for i in shape_inputs if i["kind"] != "waypoint"] + waypoints
    levels = _quartile_scores(true_reward)
    cells = _scored_locations(levels, cfg.n_scored, rng)
    return SyntheticRescuer(
        index=index,
        feature_names=names,
        true_weights=w,
        true_reward=true_reward,
        relevance=rel,
        inputs=inputs,
        scored_cells=cells,
        true_scores=levels[cells[:, 0], cells[:, 1]],
    )


def score_alignment(
    rescuer: SyntheticRescuer,
    result: FusionResult,
    rng: np.random.Generator,
    *,
    config: SyntheticConfig | None = None,
) -> AlignmentScores:
    """Table I's figures of a fusion result against the rescuer's known preferences."""
    cfg = config or SyntheticConfig()
    if list(result.feature_names) != list(rescuer.feature_names):
        raise FusionInputError(
            f"feature_names: fusion gave {result.feature_names}, the rescuer rated {rescuer.feature_names}"
        )
    return score_result(result, rescuer.scored_cells, rescuer.true_scores, rescuer.relevance, rng,
                        rescuer=rescuer.index, config=cfg)


def score_result(
    result: FusionResult,
    cells: np.ndarray,
    true_scores: np.ndarray,
    relevance: np.ndarray,
    rng: np.random.Generator,
    *,
    rescuer: int = 0,
    config: SyntheticConfig | None = None,
) -> AlignmentScores:
    """Table I's figures of any fusion result against scores of locations and feature relevances.

    ``cells`` (K, 2) and ``true_scores`` (K,) in {-1, 0, 1, 2}; ``relevance`` (F,) Likert ratings
    in the order of ``result.feature_names``. Works for real rescuers' scores as for synthetic ones.
    """
    cfg = config or SyntheticConfig()
    truth, rel = np.asarray(true_scores), np.asarray(relevance, dtype=float)
    if rel.shape != (len(result.feature_names),):
        raise FusionInputError(f"relevance: {rel.shape[0] if rel.ndim else 0} ratings for {len(result.feature_names)} features")
    return AlignmentScores(
        rescuer=rescuer,
        error=total_error(result.reward_mean, result.reward_var, cells, truth),
        error_random=random_total_error(result.reward_mean.shape, cells, truth, rng, draws=cfg.error_random_draws),
        pos_mcndcg=mc_ndcg(result.weights_mean, result.weights_cov, rel, rng, sign="positive", samples=cfg.samples),
        pos_mcndcg_random=random_mc_ndcg(rel, rng, sign="positive", samples=cfg.samples),
        neg_mcndcg=mc_ndcg(result.weights_mean, result.weights_cov, rel, rng, sign="negative", samples=cfg.samples),
        neg_mcndcg_random=random_mc_ndcg(rel, rng, sign="negative", samples=cfg.samples),
    )


def evaluate_alignment(
    grid: Grid,
    layer_distances_m: Mapping[str, np.ndarray],
    *,
    seed: int = 0,
    n_rescuers: int = 5,
    config: SyntheticConfig | None = None,
    prior: FusionPrior | None = None,
    features: Literal["all", "geographic"] = "all",
    on_rescuer: Callable[[SyntheticRescuer], object] | None = None,
) -> list[AlignmentScores]:
    """Draw ``n_rescuers`` synthetic rescuers, fuse each one's inputs and score the result.

    Rescuer k (1-based) draws from ``default_rng([seed, k, 0])`` and is scored with
    ``default_rng([seed, k, 1])``, so each rescuer's figures depend only on (seed, k).
    ``on_rescuer`` is called with each drawn rescuer (to save its inputs, say).
    """
    if n_rescuers < 1:
        raise FusionInputError(f"n_rescuers: must be >= 1, got {n_rescuers}")
    if seed < 0:
        raise FusionInputError(f"seed: must be >= 0, got {seed}")
    cfg = config or SyntheticConfig()
    out = []
    for k in range(1, n_rescuers + 1):
        rescuer = draw_rescuer(k, grid, layer_distances_m, np.random.default_rng([seed, k, 0]),
                               config=cfg, prior=prior, features=features)
        if on_rescuer is not None:
            on_rescuer(rescuer)
        result = fuse(rescuer.inputs, grid, layer_distances_m, features=features, prior=prior)
        out.append(score_alignment(rescuer, result, np.random.default_rng([seed, k, 1]), config=cfg))
    return out


def average_scores(scores: list[AlignmentScores]) -> dict[str, float]:
    """Mean of every figure over the rescuers."""
    keys = [k for k in AlignmentScores.__dataclass_fields__ if k != "rescuer"]
    return {k: float(np.mean([getattr(s, k) for s in scores])) for k in keys}
