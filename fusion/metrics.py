"""Validation metrics of the fusion (paper section IV-A, Table I, appendix "Validation Metrics").

Two metrics compare what fusion inferred with what the rescuer really wants:

* **Total error** ``e``: the inferred reward map, cut by range into four quartile bins mapped to
  the operator's score scale {-1, 0, 1, 2}, against the operator's own scores of a few (21 in
  the paper) scored locations, each squared difference divided by the reward variance there.
* **MCnDCG**: a normalised discounted cumulative gain of the feature ranking implied by weight
  samples from the Laplace posterior ``N(mean, cov)``, against the operator's Likert relevances
  (-7 ... 7), averaged over N (1000) samples; once for the positive features (ranked by weight,
  descending) and once for the negative ones (ascending).

Each has a random baseline as the paper defines it. How we read the paper where it is
ambiguous is written in each function's docstring; ``docs/alignment.md`` sums it up.
All randomness comes from a ``numpy.random.Generator`` passed by the caller.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from fusion import fixed_order as fo
from fusion.errors import FusionInputError

#: The operator's score scale for the scored locations, lowest quartile first.
SCORE_LEVELS: tuple[int, int, int, int] = (-1, 0, 1, 2)
#: The Likert scale of the feature relevances.
LIKERT_MIN, LIKERT_MAX = -7, 7
#: Monte Carlo samples of the MCnDCG (the paper's N).
DEFAULT_SAMPLES = 1000

Reduction = Literal["mean", "sum"]
Sign = Literal["positive", "negative"]


# --- validation helpers (public functions validate once, private helpers assume valid input) --
def _finite_array(name: str, value: object, ndim: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if ndim is not None and arr.ndim != ndim:
        raise FusionInputError(f"{name}: expected a {ndim}-d array, got shape {arr.shape}")
    if arr.size == 0:
        raise FusionInputError(f"{name}: is empty")
    if not np.isfinite(arr).all():
        raise FusionInputError(f"{name}: contains NaN or infinite values")
    return arr


def _cells(name: str, cells: object, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(cells)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise FusionInputError(f"{name}: expected a non-empty list of (row, col) pairs, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        as_float = arr.astype(float)
        if not np.isfinite(as_float).all() or (as_float != np.round(as_float)).any():
            raise FusionInputError(f"{name}: rows and cols must be integers")
        arr = as_float.astype(np.int64)
    rows, cols = arr[:, 0], arr[:, 1]
    bad = (rows < 0) | (rows >= shape[0]) | (cols < 0) | (cols >= shape[1])
    if bad.any():
        i = int(np.argmax(bad))
        raise FusionInputError(f"{name}[{i}]: cell ({rows[i]}, {cols[i]}) is outside the {shape[0]} x {shape[1]} grid")
    flat = rows * shape[1] + cols
    if len(np.unique(flat)) != len(flat):
        raise FusionInputError(f"{name}: a cell is scored twice")
    return rows, cols


def _rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise FusionInputError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng


# --- total error --------------------------------------------------------------------------
def quartile_scores(reward: np.ndarray) -> np.ndarray:
    """Map every value to {-1, 0, 1, 2} by which quarter of the map's *range* it falls in.

    "Partition r_hat across G by range into quartiles" is read as four bins of equal width
    between the minimum and maximum of the whole map (not four bins of equal cell count):
    ``[min, min + R/4)`` -> -1, ..., ``[min + 3R/4, max]`` -> 2, with ``R = max - min``.
    Bin edges belong to the upper bin; the maximum is in the top bin. A constant map (R = 0)
    has no ordering at all and is mapped to -1 everywhere. The mapping is invariant under
    positive affine changes of the reward scale. Returns an int array of the input's shape.
    """
    r = _finite_array("reward", reward)
    return _quartile_scores(r)


def _quartile_scores(r: np.ndarray) -> np.ndarray:
    lo, hi = float(r.min()), float(r.max())
    span = hi - lo
    if span <= 0.0:
        return np.full(r.shape, SCORE_LEVELS[0], dtype=np.int64)
    idx = np.floor((r - lo) / span * 4.0).astype(np.int64)
    idx = np.clip(idx, 0, 3)  # the maximum itself lands in bin 4 before clipping
    return np.asarray(SCORE_LEVELS, dtype=np.int64)[idx]


def _check_true_scores(true_scores: object, n: int) -> np.ndarray:
    s = _finite_array("true_scores", true_scores, ndim=1)
    if s.shape[0] != n:
        raise FusionInputError(f"true_scores: {s.shape[0]} scores for {n} scored cells")
    if not np.isin(s, SCORE_LEVELS).all():
        raise FusionInputError(f"true_scores: every score must be one of {list(SCORE_LEVELS)}")
    return s


def total_error(
    reward_mean: np.ndarray,
    reward_var: np.ndarray,
    cells: np.ndarray | list[tuple[int, int]],
    true_scores: np.ndarray | list[int],
    *,
    reduction: Reduction = "mean",
) -> float:
    """The paper's total error ``e`` of an inferred reward map at the scored cells (optimal 0).

    ``reward_mean``, ``reward_var``: (rows, cols). ``cells``: (K, 2) integer (row, col) of the
    scored locations; ``true_scores``: (K,) the operator's scores in {-1, 0, 1, 2}.

    ``e = sum_g (q(r_hat_g) - r_true_g)^2 / var(r_hat_g)``, where ``q`` is
    :func:`quartile_scores` over the *whole* grid (the partition is "across G") and the
    variance is the Laplace reward variance at g, so an uncertain estimate weighs less.
    The paper writes a sum over the 21 locations, but its random baselines (2.06 ... 2.95 in
    Table I) are what the *mean* gives (two independent uniform scores on {-1, 0, 1, 2} differ
    by 2.5 in mean square), so ``reduction="mean"`` (the default) divides the sum by K;
    ``reduction="sum"`` gives the sum as printed. A variance <= 0 at a scored cell is an error.
    """
    mean = _finite_array("reward_mean", reward_mean, ndim=2)
    var = _finite_array("reward_var", reward_var, ndim=2)
    if var.shape != mean.shape:
        raise FusionInputError(f"reward_var: shape {var.shape} differs from reward_mean's {mean.shape}")
    rows, cols = _cells("cells", cells, mean.shape)
    truth = _check_true_scores(true_scores, len(rows))
    v = var[rows, cols]
    if (v <= 0).any():
        i = int(np.argmax(v <= 0))
        raise FusionInputError(f"reward_var: variance {v[i]:.3g} <= 0 at scored cell ({rows[i]}, {cols[i]})")
    if reduction not in ("mean", "sum"):
        raise FusionInputError(f"reduction: must be 'mean' or 'sum', got {reduction!r}")
    return _total_error(_quartile_scores(mean)[rows, cols], v, truth, reduction)


def _total_error(q: np.ndarray, v: np.ndarray, truth: np.ndarray, reduction: Reduction) -> float:
    terms = (q - truth) ** 2 / v
    return float(terms.mean() if reduction == "mean" else terms.sum())


def random_total_error(
    shape: tuple[int, int],
    cells: np.ndarray | list[tuple[int, int]],
    true_scores: np.ndarray | list[int],
    rng: np.random.Generator,
    *,
    draws: int = 100,
    reduction: Reduction = "mean",
) -> float:
    """The paper's random baseline of ``e``: a random reward map with variance 1 everywhere.

    The paper says only "a randomly selected r_hat with a variance of 1". We draw every cell's
    value independently from the uniform distribution on ``[-sqrt 3, sqrt 3]`` (variance 1),
    which makes the four range-quartile levels about equally likely, set ``var = 1`` at every
    cell, apply :func:`total_error`, and average over ``draws`` independent maps (the paper used
    one draw; the average is that draw's expectation, and stable).
    """
    if len(shape) != 2 or min(shape) <= 0:
        raise FusionInputError(f"shape: expected (rows, cols) > 0, got {shape}")
    rows, cols = _cells("cells", cells, (int(shape[0]), int(shape[1])))
    truth = _check_true_scores(true_scores, len(rows))
    if draws < 1:
        raise FusionInputError(f"draws: must be >= 1, got {draws}")
    gen = _rng(rng)
    ones = np.ones(len(rows))
    half = np.sqrt(3.0)
    total = 0.0
    for _ in range(draws):
        r = gen.uniform(-half, half, size=(int(shape[0]), int(shape[1])))
        total += _total_error(_quartile_scores(r)[rows, cols], ones, truth, reduction)
    return total / draws


# --- MCnDCG -------------------------------------------------------------------------------
def _discounts(n: int) -> np.ndarray:
    """1 / log2(i + 1) for ranks i = 1..n."""
    return 1.0 / fo.log2(np.arange(2, n + 2, dtype=float))


def _gains(relevance: np.ndarray, sign: Sign) -> np.ndarray:
    """Per-feature gains of one ranking: the relevance toward ``sign``, others count zero."""
    return np.clip(relevance if sign == "positive" else -relevance, 0.0, None)


def _check_relevance(relevance: object) -> np.ndarray:
    rel = _finite_array("relevance", relevance, ndim=1)
    if ((rel < LIKERT_MIN) | (rel > LIKERT_MAX)).any():
        raise FusionInputError(f"relevance: Likert values must lie in [{LIKERT_MIN}, {LIKERT_MAX}]")
    return rel


def ndcg(scores: np.ndarray, relevance: np.ndarray, *, sign: Sign) -> np.ndarray:
    """nDCG of the feature ranking(s) given by ``scores`` ((F,) or (N, F)) against ``relevance`` (F,).

    For ``sign="positive"`` features are ranked by score, highest first, and a feature's gain
    is ``max(rel, 0)``; for ``"negative"`` they are ranked lowest score first and the gain is
    ``max(-rel, 0)``. ``DCG = sum_i gain_(i) / log2(i + 1)`` over all F ranks, and IDCG is the
    DCG of the operator's own order (gains sorted descending), so the value lies in [0, 1] with
    1 optimal. Reading of the paper: its IDCG "ranks the available features by rel_i, descending
    for positive preferences and ascending for negative ones"; we score each direction only with
    the features of that sign (the others gain nothing wherever they are ranked). The paper's
    negative values exceed 1, which no normalised DCG can; we keep the normalised form.
    Returns an array of shape ``scores.shape[:-1]``. Raises when no feature has that sign.
    """
    rel = _check_relevance(relevance)
    s = _finite_array("scores", scores)
    if s.shape[-1] != rel.shape[0] or s.ndim not in (1, 2):
        raise FusionInputError(f"scores: shape {s.shape} does not match {rel.shape[0]} features")
    if sign not in ("positive", "negative"):
        raise FusionInputError(f"sign: must be 'positive' or 'negative', got {sign!r}")
    return _ndcg(s, rel, sign)


def _ndcg(s: np.ndarray, rel: np.ndarray, sign: Sign) -> np.ndarray:
    gains = _gains(rel, sign)
    disc = _discounts(rel.shape[0])
    idcg = fo.dot(np.sort(gains)[::-1], disc)
    if idcg <= 0.0:
        raise FusionInputError(f"relevance: no feature has a {sign} relevance, so its nDCG is undefined")
    key = -s if sign == "positive" else s
    order = np.argsort(key, axis=-1, kind="stable")
    ranked = gains[order]
    return fo.matvec(ranked.reshape(-1, ranked.shape[-1]), disc).reshape(ranked.shape[:-1]) / idcg


def _check_posterior(mean: object, cov: object, n_features: int) -> tuple[np.ndarray, np.ndarray]:
    mu = _finite_array("weights_mean", mean, ndim=1)
    sigma = _finite_array("weights_cov", cov, ndim=2)
    if mu.shape[0] != n_features:
        raise FusionInputError(f"weights_mean: {mu.shape[0]} weights for {n_features} relevances")
    if sigma.shape != (n_features, n_features):
        raise FusionInputError(f"weights_cov: shape {sigma.shape}, expected ({n_features}, {n_features})")
    scale = max(float(np.abs(sigma).max()), 1.0)
    if not np.allclose(sigma, sigma.T, atol=1e-9 * scale):
        raise FusionInputError("weights_cov: not symmetric")
    if float(np.linalg.eigvalsh(0.5 * (sigma + sigma.T)).min()) < -1e-9 * scale:
        raise FusionInputError("weights_cov: not positive semi-definite")
    return mu, 0.5 * (sigma + sigma.T)


def mc_ndcg(
    weights_mean: np.ndarray,
    weights_cov: np.ndarray,
    relevance: np.ndarray | list[float],
    rng: np.random.Generator,
    *,
    sign: Sign,
    samples: int = DEFAULT_SAMPLES,
) -> float:
    """The paper's MCnDCG: mean :func:`ndcg` over ``samples`` weight draws from ``N(mean, cov)``.

    ``weights_mean`` (F,) and ``weights_cov`` (F, F) are the Laplace posterior of the feature
    weights (``FusionResult.weights_mean`` / ``weights_cov``); ``relevance`` (F,) the operator's
    Likert ratings of the same features in the same order. Optimal 1.
    """
    rel = _check_relevance(relevance)
    mu, sigma = _check_posterior(weights_mean, weights_cov, rel.shape[0])
    if samples < 1:
        raise FusionInputError(f"samples: must be >= 1, got {samples}")
    gen = _rng(rng)
    draws = gen.multivariate_normal(mu, sigma, size=samples, method="eigh")
    return float(_ndcg(draws, rel, sign).mean())


def random_mc_ndcg(
    relevance: np.ndarray | list[float],
    rng: np.random.Generator,
    *,
    sign: Sign,
    samples: int = DEFAULT_SAMPLES,
) -> float:
    """The paper's random baseline of MCnDCG: F values drawn uniformly on [0, 1) and ranked.

    Each of the ``samples`` draws ranks the features by fresh uniform values (a uniformly random
    permutation), scores it with :func:`ndcg`, and the draws are averaged.
    """
    rel = _check_relevance(relevance)
    if samples < 1:
        raise FusionInputError(f"samples: must be >= 1, got {samples}")
    gen = _rng(rng)
    return float(_ndcg(gen.uniform(0.0, 1.0, size=(samples, rel.shape[0])), rel, sign).mean())
