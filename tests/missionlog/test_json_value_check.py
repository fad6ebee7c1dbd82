"""The log's JSON-value check: its fast walk accepts exactly what the full, path-naming check accepts."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.log.schemas.base import _check_json_value, _explain_json_value, _plain_json

_leaf = st.one_of(st.none(), st.booleans(), st.integers(), st.text(max_size=4),
                  st.floats(allow_nan=True, allow_infinity=True), st.builds(np.float64, st.floats()),
                  st.builds(bytes, st.binary(max_size=2)))
_key = st.one_of(st.text(max_size=3), st.integers(0, 3))
_value = st.recursive(_leaf, lambda kids: st.one_of(st.lists(kids, max_size=4), st.dictionaries(_key, kids, max_size=4),
                                                     st.builds(tuple, st.lists(kids, max_size=3))), max_leaves=25)


def _verdict(fn, value) -> str | None:
    try:
        fn(value, "")
    except ValueError as exc:
        return str(exc)
    return None


@settings(max_examples=600, deadline=None)
@given(_value)
def test_fast_walk_agrees_with_the_full_check(value) -> None:
    full = _verdict(_explain_json_value, value)
    assert _verdict(_check_json_value, value) == full  # same verdict, same message naming the same path
    if _plain_json(value):
        assert full is None  # the fast walk never accepts what the full check refuses


def test_hand_made_cases() -> None:
    assert _verdict(_check_json_value, {"a": [1, 2.5, {"b": None}]}) is None
    assert _verdict(_check_json_value, {"a": [1, {"b": math.nan}]}) == "a[1].b: non-finite number nan"
    assert _verdict(_check_json_value, {"a": {3: 1}}) == "a: key 3 is not a string"
    assert _verdict(_check_json_value, {"x": np.float64(2.0)}) is None  # a float subclass, finite: accepted as before
    assert _verdict(_check_json_value, {"x": b"z"}) == "x: bytes is not a JSON value"
