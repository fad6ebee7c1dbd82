"""Tests of fusion.metrics against hand-worked numbers and naive independent versions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.errors import FusionInputError
from fusion.metrics import (
    mc_ndcg,
    ndcg,
    quartile_scores,
    random_mc_ndcg,
    random_total_error,
    total_error,
)


def naive_ndcg(scores: list[float], rel: list[float], sign: str) -> float:
    """Obvious loop version: rank, sum gains over log2 discounts, divide by the ideal."""
    n = len(rel)
    gains = [max(r, 0.0) if sign == "positive" else max(-r, 0.0) for r in rel]
    order = sorted(range(n), key=lambda i: -scores[i] if sign == "positive" else scores[i])
    dcg = sum(gains[i] / math.log2(rank + 2) for rank, i in enumerate(order))
    idcg = sum(g / math.log2(rank + 2) for rank, g in enumerate(sorted(gains, reverse=True)))
    return dcg / idcg


# --- quartiles and total error --------------------------------------------------------------
def test_quartile_scores_by_range_hand_worked() -> None:
    r = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 0.999]])
    # range 0..4, bins of width 1: [0,1) -1, [1,2) 0, [2,3) 1, [3,4] 2
    assert quartile_scores(r).tolist() == [[-1, 0, 1], [2, 2, -1]]


def test_quartile_scores_by_range_not_by_count() -> None:
    # 9 values near 0 and one outlier: by range they all fall into the lowest quarter
    r = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 10.0])
    assert quartile_scores(r).tolist() == [-1] * 9 + [2]


def test_quartile_scores_affine_invariant_and_constant() -> None:
    rng = np.random.default_rng(3)
    r = rng.normal(size=(6, 7))
    assert np.array_equal(quartile_scores(r), quartile_scores(3.5 * r - 12.0))
    assert (quartile_scores(np.full((2, 2), 5.0)) == -1).all()


def test_total_error_hand_worked() -> None:
    mean = np.array([[0.0, 4.0], [1.0, 3.0]])  # quartiles [[-1, 2], [0, 2]]
    var = np.array([[2.0, 4.0], [0.5, 1.0]])
    cells = [(0, 0), (0, 1), (1, 0), (1, 1)]
    truth = [-1, 0, 2, 2]
    # squared differences 0, 4, 4, 0 over variances 2, 4, 0.5, 1 -> 0 + 1 + 8 + 0 = 9
    assert total_error(mean, var, cells, truth, reduction="sum") == pytest.approx(9.0)
    assert total_error(mean, var, cells, truth) == pytest.approx(9.0 / 4)


def test_total_error_zero_when_quartiles_match() -> None:
    rng = np.random.default_rng(0)
    mean = rng.normal(size=(5, 7))
    var = rng.uniform(0.1, 2.0, size=(5, 7))
    cells = np.array([(r, c) for r in range(5) for c in range(0, 7, 2)])
    truth = quartile_scores(mean)[cells[:, 0], cells[:, 1]]
    assert total_error(mean, var, cells, truth) == 0.0


def test_total_error_rejects_bad_input() -> None:
    mean = np.zeros((2, 2))
    mean[0, 0] = 1.0
    var = np.ones((2, 2))
    with pytest.raises(FusionInputError, match=r"^cells\[0\]: cell \(2, 0\) is outside"):
        total_error(mean, var, [(2, 0)], [0])
    with pytest.raises(FusionInputError, match=r"^true_scores: every score"):
        total_error(mean, var, [(0, 0)], [3])
    with pytest.raises(FusionInputError, match=r"^true_scores: 1 scores for 2"):
        total_error(mean, var, [(0, 0), (1, 1)], [0])
    with pytest.raises(FusionInputError, match=r"^reward_var: variance"):
        total_error(mean, np.zeros((2, 2)), [(0, 0)], [0])
    with pytest.raises(FusionInputError, match=r"^reward_mean: contains NaN"):
        total_error(np.full((2, 2), np.nan), var, [(0, 0)], [0])
    with pytest.raises(FusionInputError, match=r"^cells: a cell is scored twice"):
        total_error(mean, var, [(0, 0), (0, 0)], [0, 0])


def test_random_total_error_matches_expectation() -> None:
    # With uniform maps the quartile level is (nearly) uniform on {-1, 0, 1, 2}, so the expected
    # squared difference to a score s is mean((l - s)^2 for l in levels).
    levels = np.array([-1, 0, 1, 2])
    truth = [-1, 0, 1, 2, 2, 2]
    expected = np.mean([np.mean((levels - s) ** 2) for s in truth])
    cells = [(i, i) for i in range(6)]
    got = random_total_error((40, 40), cells, truth, np.random.default_rng(1), draws=400)
    assert got == pytest.approx(expected, abs=0.08)
    again = random_total_error((40, 40), cells, truth, np.random.default_rng(1), draws=400)
    assert got == again  # seeded: deterministic


# --- nDCG ---------------------------------------------------------------------------------
def test_ndcg_hand_worked() -> None:
    rel = np.array([3.0, -2.0, 1.0, 0.0])
    scores = np.array([0.1, 0.9, 0.5, 0.2])
    # positive: order 1, 2, 3, 0 -> gains 0, 1, 0, 3; ideal 3, 1, 0, 0
    dcg = 1 / math.log2(3) + 3 / math.log2(5)
    idcg = 3 + 1 / math.log2(3)
    assert ndcg(scores, rel, sign="positive") == pytest.approx(dcg / idcg)
    # negative: lowest first: order 0, 3, 2, 1 -> gains 0, 0, 0, 2; ideal 2 at rank 1
    assert ndcg(scores, rel, sign="negative") == pytest.approx((2 / math.log2(5)) / 2)


def test_ndcg_perfect_rankings_score_one() -> None:
    rel = np.array([5.0, -7.0, 2.0, -1.0, 0.0])
    assert ndcg(rel, rel, sign="positive") == pytest.approx(1.0)
    assert ndcg(rel, rel, sign="negative") == pytest.approx(1.0)
    assert ndcg(-rel, rel, sign="positive") < 0.6


@settings(max_examples=60, deadline=None)
@given(
    data=st.lists(
        st.tuples(st.floats(-5, 5, allow_nan=False), st.integers(-7, 7)), min_size=2, max_size=9
    ),
    sign=st.sampled_from(["positive", "negative"]),
)
def test_ndcg_matches_naive_and_is_bounded(data: list[tuple[float, int]], sign: str) -> None:
    scores = [d[0] + 1e-6 * i for i, d in enumerate(data)]  # break ties deterministically
    rel = [float(d[1]) for d in data]
    if not any((r > 0) if sign == "positive" else (r < 0) for r in rel):
        with pytest.raises(FusionInputError, match="^relevance: no feature"):
            ndcg(np.array(scores), np.array(rel), sign=sign)
        return
    got = float(ndcg(np.array(scores), np.array(rel), sign=sign))
    assert got == pytest.approx(naive_ndcg(scores, rel, sign))
    assert -1e-12 <= got <= 1.0 + 1e-12


def test_ndcg_rejects_bad_input() -> None:
    with pytest.raises(FusionInputError, match=r"^relevance: Likert"):
        ndcg(np.zeros(2), np.array([8.0, 1.0]), sign="positive")
    with pytest.raises(FusionInputError, match=r"^scores: shape"):
        ndcg(np.zeros(3), np.array([1.0, -1.0]), sign="positive")


# --- MCnDCG -------------------------------------------------------------------------------
def test_mc_ndcg_matches_naive_loop_on_same_draws() -> None:
    mean = np.array([2.0, -1.0, 0.5, -3.0])
    a = np.array([[1.0, 0.3, 0.0, 0.1], [0.3, 2.0, 0.2, 0.0], [0.0, 0.2, 0.5, 0.0], [0.1, 0.0, 0.0, 1.5]])
    rel = [6.0, -2.0, 1.0, -5.0]
    got = mc_ndcg(mean, a, rel, np.random.default_rng(7), sign="positive", samples=500)
    draws = np.random.default_rng(7).multivariate_normal(mean, a, size=500, method="eigh")
    expected = np.mean([naive_ndcg(list(w), rel, "positive") for w in draws])
    assert got == pytest.approx(expected)


def test_mc_ndcg_zero_covariance_is_ndcg_of_mean() -> None:
    mean = np.array([2.0, -1.0, 0.5, -3.0])
    rel = np.array([1.0, 4.0, -2.0, -6.0])
    for sign in ("positive", "negative"):
        got = mc_ndcg(mean, np.zeros((4, 4)), rel, np.random.default_rng(0), sign=sign, samples=20)
        assert got == pytest.approx(float(ndcg(mean, rel, sign=sign)))


def test_mc_ndcg_rejects_bad_posterior() -> None:
    rel = [1.0, -1.0]
    with pytest.raises(FusionInputError, match=r"^weights_cov: not symmetric"):
        mc_ndcg(np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]), rel, np.random.default_rng(0), sign="positive")
    with pytest.raises(FusionInputError, match=r"^weights_cov: not positive"):
        mc_ndcg(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]), rel, np.random.default_rng(0), sign="positive")
    with pytest.raises(FusionInputError, match=r"^weights_mean: 3 weights for 2"):
        mc_ndcg(np.zeros(3), np.eye(3), rel, np.random.default_rng(0), sign="positive")
    with pytest.raises(FusionInputError, match=r"^rng: expected"):
        mc_ndcg(np.zeros(2), np.eye(2), rel, 42, sign="positive")  # type: ignore[arg-type]


def test_random_mc_ndcg_matches_exact_permutation_average() -> None:
    rel = [3.0, -2.0, 1.0, 0.0, -5.0]
    for sign in ("positive", "negative"):
        exact = np.mean(
            [naive_ndcg([-float(p.index(i)) for i in range(5)], rel, sign) for p in map(list, itertools.permutations(range(5)))]
        )
        got = random_mc_ndcg(rel, np.random.default_rng(11), sign=sign, samples=20000)
        assert got == pytest.approx(exact, abs=0.01)


@settings(max_examples=50, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.floats(0.01, 100.0),
    shift=st.floats(-1e3, 1e3),
)
def test_total_error_depends_on_the_map_only_through_its_range_quartiles(seed: int, scale: float, shift: float) -> None:
    rng = np.random.default_rng(seed)
    mean = rng.normal(size=(6, 8))
    var = rng.uniform(0.1, 3.0, size=(6, 8))
    cells = np.argwhere(np.ones((6, 8), bool))[rng.choice(48, size=10, replace=False)]
    truth = rng.integers(-1, 3, size=10)
    e = total_error(mean, var, cells, truth)
    assert e >= 0.0
    assert total_error(scale * mean + shift, var, cells, truth) == pytest.approx(e)
    q = quartile_scores(mean)[cells[:, 0], cells[:, 1]]
    assert (e == 0.0) == bool(np.all(q == truth))
    # each term is bounded by 9 / var (scores differ by at most 3)
    assert e <= np.mean(9.0 / var[cells[:, 0], cells[:, 1]]) + 1e-12
