"""FiniteJson: the per-step encoders mark their bytes finite only when every float they formatted is,
and a non-finite value still reaches the writer's scan and is refused with the writer's own error."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.area.scenario import load_scenario
from missionlog.core.errors import InputError
from missionlog.log import MissionWriter, iter_mission, topics
from missionlog.log.synthetic import synthetic_start
from missionlog.log.writer import FiniteJson
from missionlog.mission.pos import PosLog
from missionlog.mission.step_json import StepEncoder
from planner.config import SearchConfig

SC = load_scenario("walker-ranch")


def _step(values: list[float] | None) -> list[tuple[str, type, bytes]]:
    p = np.full(SC.lon_deg.shape, 1.0 / SC.lon_deg.size)
    adv = SimpleNamespace(state=SimpleNamespace(robot=(2, 3), battery=5, visited=np.zeros(p.shape, bool)), obs=0,
                          belief=SimpleNamespace(probabilities=lambda: p))
    decision = SimpleNamespace(step=4, map_revision=0, action=1, plan_seed=9,
                               info={"action_values": values, "action_visits": [1, 2, 3, 4, 5]})
    return StepEncoder(SC).encode(SimpleNamespace(robot=(1, 3), battery=6), decision, adv, p, 4_000_000_000)


@settings(max_examples=60, deadline=None)
@given(values=st.none() | st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=5, max_size=5))
def test_step_messages_are_marked_exactly_when_every_float_is_finite(values: list[float] | None) -> None:
    """/planner/step is FiniteJson iff its action values are finite; the other four always (finite scenario)."""
    got = _step(values)
    finite = values is None or all(np.isfinite(values))
    assert (type(got[0][2]) is FiniteJson) == finite
    assert all(type(data) is FiniteJson for _t, _m, data in got[1:])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_a_non_finite_action_value_is_refused_by_the_writer_as_before(tmp_path: Path, bad: float) -> None:
    """Unmarked bytes are scanned: the writer's InputError, and nothing of the message in the file."""
    topic, model, data = _step([0.0, 1.0, bad, 2.0, 3.0])[0]
    assert type(data) is bytes
    with MissionWriter(tmp_path / "m.mcap") as log:
        log.start(synthetic_start())
        with pytest.raises(InputError, match=r"^message: /planner/step message holds a non-finite number"):
            log.write_json(topic, model, data, step=0)
    assert [e.topic for e in iter_mission(tmp_path / "m.mcap")] == [topics.MISSION_START]


def test_the_writer_skips_its_scan_only_for_marked_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What the mark buys: the NaN scan runs for plain bytes and not for FiniteJson."""
    import missionlog.log.writer as writer

    scanned = []
    original = writer._may_hold_non_finite
    monkeypatch.setattr(writer, "_may_hold_non_finite", lambda data: scanned.append(len(data)) or original(data))
    got = _step([0.5] * 5)
    with MissionWriter(tmp_path / "m.mcap") as log:
        log.start(synthetic_start())
        scanned.clear()
        for topic, model, data in got:
            log.write_json(topic, model, data, step=1)
        assert scanned == []
    assert [e.topic for e in iter_mission(tmp_path / "m.mcap")][1:] == [t for t, _m, _d in got]
    with MissionWriter(tmp_path / "plain.mcap") as log:
        log.start(synthetic_start())
        scanned.clear()
        log.write_json(*got[0][:2], bytes(got[0][2]), step=1)
        assert scanned == [len(got[0][2])]


def test_search_pos_is_marked_and_its_fallback_is_not(monkeypatch: pytest.MonkeyPatch) -> None:
    log = PosLog(SearchConfig(), "uniform", (3, 3))
    assert type(log.step_json(0, (1, 1), 0, revision=0, reward=np.ones((3, 3)))) is FiniteJson
    monkeypatch.setattr(log.tracker, "pos", float("nan"))  # the next look keeps it NaN: the model path
    with pytest.raises(ValueError, match="pos"):
        log.step_json(1, (0, 0), 0, revision=0, reward=np.ones((3, 3)))
