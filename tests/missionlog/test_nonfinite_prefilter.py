"""The writer's NaN pre-check, in both of its ways (separators for base64-heavy text, substrings for
separator-dense text): it never misses a bare NaN/Infinity, and the writer refuses what it flags."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.core.errors import InputError
from missionlog.log import MissionWriter, topics
from missionlog.log.schemas import Timing
from missionlog.log.synthetic import synthetic_start
from missionlog.log.writer import _may_hold_non_finite

_leaf = st.one_of(st.sampled_from([float("nan"), float("inf"), float("-inf")]),
                  st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                  st.text(alphabet="NaInfity:,[-\"\\ab", max_size=12), st.booleans(), st.none())
_doc = st.recursive(_leaf, lambda kids: st.one_of(st.lists(kids, max_size=6),
                                                  st.dictionaries(st.text(max_size=6), kids, max_size=4)),
                    max_leaves=30)


def _bare(doc: object) -> bool:
    if isinstance(doc, float):
        return doc != doc or doc in (float("inf"), float("-inf"))
    if isinstance(doc, list):
        return any(_bare(x) for x in doc)
    if isinstance(doc, dict):
        return any(_bare(x) for x in doc.values())
    return False


@settings(max_examples=300, deadline=None)
@given(doc=_doc, pad=st.binary(min_size=0, max_size=3000), dense=st.integers(0, 400))
def test_never_misses_a_bare_token_whatever_the_density(doc: object, pad: bytes, dense: int) -> None:
    """A base64 pad (full of N and I, no separators) or a long list of numbers around the document."""
    data = json.dumps({"pad": base64.b64encode(pad).decode(), "m": doc, "n": list(range(dense))},
                      separators=(",", ":")).encode()
    if _bare(doc):
        assert _may_hold_non_finite(data)
    if not _may_hold_non_finite(data):
        json.loads(data, parse_constant=lambda c: pytest.fail(f"missed {c}"))


@pytest.mark.parametrize("dense", [False, True])
def test_the_writer_refuses_a_nan_either_way(tmp_path: Path, dense: bool) -> None:
    """A NaN in a sparse (one long key) or a comma-dense message: the same InputError either way."""
    other = {f"k{i}": 1.0 for i in range(5000)} if dense else {"N" * 5000: 1.0}
    data = Timing(other_ms=other).model_dump_json().encode().replace(b'"plan_ms":null', b'"plan_ms":NaN')
    assert b"NaN" in data and (data.count(b",") * 32 > len(data)) == dense
    with MissionWriter(tmp_path / "m.mcap") as log:
        log.start(synthetic_start())
        with pytest.raises(InputError, match="^message: /timing message holds a non-finite number"):
            log.write_json(topics.TIMING, Timing, data, step=0)
