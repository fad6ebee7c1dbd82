"""fusion.fixed_order.log_positive: the same bits as fixed_order.log on positive finite input, in place."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fusion import fixed_order as fo

_positive = st.floats(min_value=5e-324, max_value=1.7976931348623157e308, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(x=arrays(np.float64, st.integers(0, 300), elements=_positive))
def test_bit_for_bit_equal_to_log_on_any_positive_finite_values(x: np.ndarray) -> None:
    """Subnormals, the largest double, values either side of sqrt(1/2): every bit as fo.log gives it."""
    assert fo.log_positive(x).tobytes() == fo.log(x).tobytes()


def test_bit_for_bit_on_beliefs_and_edges() -> None:
    rng = np.random.default_rng(11)
    p = rng.random(44 * 59) ** 8
    p /= p.sum()
    edges = np.array([5e-324, 1e-310, 2.2250738585072014e-308, 0.5, 0.7071067811865475, 0.7071067811865476,
                      1.0, 2.0, 1.7976931348623157e308])
    for x in (p, edges, np.exp(rng.uniform(-744.0, 709.0, 100_000))):
        got = fo.log_positive(x)
        assert got.dtype == np.float64 and got.shape == x.shape
        assert got.tobytes() == fo.log(x).tobytes()
    assert fo.log_positive(np.array([1.0, 2.0, 8.0])).tolist() == [0.0, 0.6931471805599453, 2.0794415416798357]


def test_input_is_left_as_it_was() -> None:
    x = np.array([0.25, 3.0, 1e-300])
    before = x.copy()
    fo.log_positive(x)
    assert x.tobytes() == before.tobytes()
