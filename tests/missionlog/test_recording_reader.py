"""The one reader of a recording (missionlog.readback.reader.Recording), against hand-made recordings and,
for real ones, the mcap library as an independent reader: typed steps, inputs, revisions, outcome,
truth only when asked, streaming, unfinished files, integrity and every shipped recording version."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _export_fixtures import (
    ACTIONS,
    CELLS,
    INPUTS,
    OBS,
    REVISIONS,
    START,
    TARGET,
    beliefs,
    write_fixture,
)
from _mission_helpers import rewrite
from _reliability import make_small_recording
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from missionlog.core.errors import CorruptRecordingError, IntegrityError, RecordingError
from missionlog.log import topics
from missionlog.log.envelope import Envelope
from missionlog.log.schemas import FusionMap
from missionlog.readback.reader import Recording, TruthNotAsked, map_in_force
from planner.engine import revision_in_force

TESTS = Path(__file__).resolve().parents[1]
SHIPPED = sorted([*(TESTS / "missionlog" / "fixtures").glob("*.mcap"),
                  *(TESTS / "fixtures" / "recordings-0.1.0").glob("*.mcap")])


@pytest.fixture(scope="module")
def hand(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fixture(tmp_path_factory.mktemp("hand") / "hand.mcap")


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_small_recording(tmp_path_factory.mktemp("small"))


def raw_messages(path: Path) -> list[tuple[str, dict]]:
    """(topic, JSON payload) of every message in file order, by the mcap library."""
    with path.open("rb") as fh:
        return [(ch.topic, json.loads(m.data)) for _s, ch, m in make_reader(fh).iter_messages(log_time_order=False)]


def test_typed_access_is_the_hand_made_mission(hand: Path) -> None:
    rec = Recording(hand)
    assert (rec.start.start_row, rec.start.start_col) == START and rec.start.planner == "pomcp"
    inputs = rec.inputs()
    assert [m.input_index for m in inputs] == list(range(len(INPUTS)))
    assert [m.accepted for m in inputs] == [True, True, True, False]
    assert inputs[3].rejection_reason == "vertices: fewer than 3 distinct points"
    assert [m.input_index for m in rec.accepted_inputs()] == [0, 1, 2]
    maps = rec.revisions()
    assert [(m.revision, m.applies_from_step) for m in maps] == [(0, 0), (1, 3)]
    assert [map_in_force(maps, t).revision for t in range(len(ACTIONS))] == REVISIONS  # type: ignore[union-attr]
    steps = list(rec.steps())
    assert [s.step for s in steps] == list(range(len(ACTIONS)))
    assert [s.planner.action for s in steps] == ACTIONS  # type: ignore[union-attr]
    assert [s.planner.map_revision for s in steps] == REVISIONS  # type: ignore[union-attr]
    assert [(s.observation.robot_row, s.observation.robot_col) for s in steps] == CELLS  # type: ignore[union-attr]
    assert [s.observation.observation for s in steps] == OBS  # type: ignore[union-attr]
    for s, b in zip(steps, beliefs(), strict=True):
        np.testing.assert_array_equal(s.belief.probabilities.to_numpy(), b)  # type: ignore[union-attr]
    assert all(s.pos is None and s.location is None for s in steps)  # the hand-made file logs neither
    out = rec.outcome()
    assert out is not None and out.found and out.steps == len(ACTIONS) and (out.final_row, out.final_col) == CELLS[-1]


def test_truth_only_when_asked(hand: Path, tmp_path: Path) -> None:
    rec = Recording(hand)
    for ask in (lambda: rec.messages([topics.PLANNER_STEP, topics.SIM_TRUTH]), lambda: rec.read([topics.SIM_TRUTH])):
        with pytest.raises(TruthNotAsked, match="/sim/truth"):
            ask()
    truth = rec.truth()
    assert truth is not None and (truth.target_row, truth.target_col) == TARGET and rec.has_truth()
    with pytest.raises(ValueError, match="not the string '/sim/truth'"):
        rec.messages(topics.SIM_TRUTH, truth=True)
    with pytest.raises(ValueError, match="not the string"):
        rec.read(topics.PLANNER_STEP)
    got = rec.read([topics.PLANNER_STEP, topics.SIM_TRUTH], truth=True)
    assert len(got.of(topics.SIM_TRUTH)) == 1 and len(got.of(topics.PLANNER_STEP)) == len(ACTIONS)
    real = Recording(write_fixture(tmp_path / "real.mcap", truth=False))
    assert real.truth() is None and not real.has_truth()


def test_one_pass_grouped_by_topic(hand: Path) -> None:
    got = Recording(hand).read([topics.OPERATOR_INPUT, topics.FUSION_MAP, topics.UAS_OBSERVATION])
    assert got.start.seed == 7
    assert {t: len(v) for t, v in got.by_topic.items()} == {topics.OPERATOR_INPUT: 4, topics.FUSION_MAP: 2,
                                                             topics.UAS_OBSERVATION: 6}
    assert got.of(topics.PLANNER_STEP) == [] and got.of("/aircraft/1/uas/observation") == []  # not selected


def test_steps_with_only_some_parts(hand: Path) -> None:
    steps = list(Recording(hand).steps(parts=[topics.PLANNER_STEP]))
    assert [s.planner.robot_row for s in steps] == [START[0]] + [r for r, _ in CELLS[:-1]]  # type: ignore[union-attr]
    assert all(s.observation is None and s.belief is None for s in steps)


def test_steps_with_unknown_parts_are_refused(hand: Path) -> None:
    with pytest.raises(ValueError, match=r"parts: \['/sim/truth'\]"):
        Recording(hand).steps(parts=[topics.PLANNER_STEP, topics.SIM_TRUTH]).__next__()


def test_replay_and_the_console_never_read_the_truth(small: Path, tmp_path: Path) -> None:
    """A /sim/truth off the grid fails every reading of it; replay and the console replay never make one."""
    from missionlog.console.replay_view import RecordingTimeline
    from missionlog.readback.replay import replay

    def off_grid(env: Envelope) -> Envelope:
        if env.topic == topics.SIM_TRUTH:
            return env._replace(message=env.message.model_copy(update={"target_row": 10_000}))
        return env

    bad = rewrite(small, tmp_path / "truth.mcap", off_grid)
    with pytest.raises(IntegrityError, match="/sim/truth mission: target_row/target_col"):
        Recording(bad).truth()
    report = replay(bad)
    assert report.integrity and report.steps == len(list(Recording(small).steps())), report.to_json()
    assert RecordingTimeline.load(bad).n_steps == report.steps


def test_steps_of_a_real_recording_agree_with_the_mcap_library(small: Path) -> None:
    raw = raw_messages(small)
    rec = Recording(small)
    steps = list(rec.steps())
    by = {t: [d for tt, d in raw if tt == t] for t in (topics.PLANNER_STEP, topics.UAS_OBSERVATION,
                                                       topics.SEARCH_POS, topics.UAS_LOCATION)}
    assert len(steps) == len(by[topics.PLANNER_STEP]) == len(by[topics.UAS_LOCATION]) > 5
    for s, ps, ob, pos, fix in zip(steps, *by.values(), strict=True):
        assert s.step == ps["step"] == ob["step"] == pos["step"]
        assert (s.planner.robot_row, s.planner.action) == (ps["robot_row"], ps["action"])  # type: ignore[union-attr]
        assert (s.observation.robot_row, s.observation.robot_col) == (ob["robot_row"], ob["robot_col"])  # type: ignore[union-attr]
        assert s.pos.pos == pos["pos"]  # type: ignore[union-attr]
        assert (s.location.latitude, s.location.longitude) == (fix["latitude"], fix["longitude"])  # type: ignore[union-attr]
        assert s.belief is not None and s.belief.step == s.step
    start = next(d for t, d in raw if t == topics.MISSION_START)
    assert (rec.start.start_row, rec.start.start_col, rec.start.seed) == (start["start_row"], start["start_col"],
                                                                           start["seed"])
    logged = {t for t, _ in raw}
    for topic in logged | {topics.TIMING, "/no/such/topic"}:
        assert rec.has_topic(topic) == (topic in logged), topic


def test_steps_are_streamed(small: Path, tmp_path: Path) -> None:
    """A damaged last chunk is reached only when the stream gets there: the first steps come before."""
    data = bytearray(small.read_bytes())
    with small.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 3
    last = summary.chunk_indexes[-2]  # the last step's chunk (the outcome's is the very last)
    data[last.chunk_start_offset + last.chunk_length - 3] ^= 0x01
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    stream = Recording(bad).steps()
    assert next(stream).step == 0 and next(stream).step == 1
    with pytest.raises(CorruptRecordingError, match="CRC mismatch|cannot decompress"):
        list(stream)


def test_unfinished_recordings_only_when_allowed(tmp_path: Path) -> None:
    part = write_fixture(tmp_path / "cut.mcap", finished=False)
    with pytest.raises(RecordingError, match="not finished"):
        list(Recording(part).steps())
    rec = Recording(part, allow_incomplete=True)
    assert [s.step for s in rec.steps()] == list(range(len(ACTIONS))) and rec.outcome() is None
    assert rec.start.seed == 7 and rec.has_topic(topics.TIMING) and rec.has_topic("/no/such/topic")  # cannot tell


def test_every_message_is_integrity_checked(small: Path, tmp_path: Path) -> None:
    def off_grid(env: Envelope) -> Envelope:
        if env.topic == topics.UAS_OBSERVATION and env.message.step == 4:  # type: ignore[attr-defined]
            return env._replace(message=env.message.model_copy(update={"robot_col": 10_000}))
        return env

    bad = rewrite(small, tmp_path / "off.mcap", off_grid)
    rec = Recording(bad)
    assert rec.start.seed == 3  # the start is fine
    for read in (lambda: list(rec.steps()), lambda: rec.read([topics.UAS_OBSERVATION]),
                 lambda: list(rec.steps(parts=[topics.UAS_OBSERVATION]))):
        with pytest.raises(IntegrityError, match=r"/uas/observation step 4: robot_row/robot_col: cell \(\d+, 10000\)"):
            read()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shipped_version_reads(path: Path) -> None:
    raw = raw_messages(path)
    rec = Recording(path)
    count = {t: sum(1 for tt, _ in raw if tt == t) for t in (topics.PLANNER_STEP, topics.OPERATOR_INPUT,
                                                             topics.FUSION_MAP, topics.MISSION_OUTCOME)}
    steps = list(rec.steps())
    assert len(steps) == count[topics.PLANNER_STEP] > 0
    assert [s.step for s in steps] == [d["step"] for t, d in raw if t == topics.PLANNER_STEP]
    assert all(s.planner is not None and s.observation is not None for s in steps)
    assert len(rec.inputs()) == count[topics.OPERATOR_INPUT] and len(rec.revisions()) == count[topics.FUSION_MAP]
    assert (rec.outcome() is not None) == (count[topics.MISSION_OUTCOME] > 0)
    assert rec.start.scenario_name == next(d for t, d in raw if t == topics.MISSION_START)["scenario_name"]


def _maps(applies: list[int]) -> list[FusionMap]:
    return [FusionMap.model_construct(revision=i, applies_from_step=a) for i, a in enumerate(applies)]


def test_map_in_force_by_hand() -> None:
    maps = _maps([0, 3, 3, 7])
    assert [map_in_force(maps, t).revision for t in (-1, 0, 2, 3, 6, 7, 100)] == [0, 0, 0, 2, 2, 3, 3]  # type: ignore[union-attr]
    assert map_in_force(list(reversed(maps)), 5).revision == 2  # type: ignore[union-attr]  # any listed order
    assert map_in_force(_maps([2]), 1) is None and map_in_force([], 0) is None


@settings(max_examples=200, deadline=None)
@given(gaps=st.lists(st.integers(0, 4), min_size=1, max_size=8), step=st.integers(0, 40))
def test_map_in_force_is_the_engines_rule(gaps: list[int], step: int) -> None:
    applies = list(np.cumsum(gaps))  # non-decreasing, as revisions are logged
    got = map_in_force(_maps(applies), step)
    i = revision_in_force(applies, step)
    assert (got.revision if got is not None else -1) == i
    # independently: the newest revision whose applies_from_step <= step
    newest = max((r for r, a in enumerate(applies) if a <= step), default=-1)
    assert i == newest
