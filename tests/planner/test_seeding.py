"""The compiled seed hash equals numpy's SeedSequence bit for bit (so every recorded seed stays the same)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner._seeding_kernels import seed_sequence_u64
from planner.seeding import _entropy_words, step_seed, stream_id

_INTS = st.one_of(st.integers(0, 3), st.integers(0, 2**32 - 1), st.integers(0, 2**63 - 1), st.integers(0, 2**130))


def _numpy_seed(values: list[int]) -> int:
    return int(np.random.SeedSequence(values).generate_state(1, np.uint64)[0])


@settings(max_examples=400, deadline=None)
@given(st.lists(_INTS, min_size=1, max_size=7))
def test_kernel_equals_numpy_seed_sequence(values: list[int]) -> None:
    assert int(seed_sequence_u64(_entropy_words(tuple(values)))) == _numpy_seed(values)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**63 - 1), st.integers(0, 10**6),
       st.one_of(st.sampled_from(["plan", "observe", "belief", "target", "paired", "x"]), st.integers(0, 2**40)))
def test_step_seed_is_numpy_seed_sequence(mission_seed: int, step: int, stream: str | int) -> None:
    expected = _numpy_seed([mission_seed, step, stream_id(stream)]) & ((1 << 63) - 1)
    assert step_seed(mission_seed, step, stream) == expected


def test_entropy_words_hand_worked() -> None:
    assert _entropy_words((0, 1, 2**32 + 5)).tolist() == [0, 1, 5, 1]
