"""The results file and the engines' batching: exact round trips, damaged lines, locking, errors per item."""

from __future__ import annotations

import json
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.core.errors import InputError
from missionlog.evaluation.executors import make_batches
from missionlog.evaluation.executors.base import Shared, auto_batch_size, run_batch
from missionlog.evaluation.executors.local import LocalExecutor
from missionlog.evaluation.results_store import ResultsStore, outcome_of, outcome_record
from planner.evaluate import EpisodeOutcome
from planner.fleet.evaluate import FleetOutcome

SETTINGS = {"scenario": "walker-ranch", "seed": 0, "preset": "default", "overrides": {}}


def _outcome(run: int = 0, reward: float = 1.5, planner: str = "pomcp") -> EpisodeOutcome:
    return EpisodeOutcome(rescuer=1, start="north", run=run, planner=planner, target=(3, 4), found=True,
                          steps=17, discounted_reward=reward, reward_per_step=reward / 17,
                          baseline_score_per_step=0.25, wall_s=0.01, end_reason="found",
                          pos_curve=(0.0, 0.125, 0.5, 1.0))


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False), st.floats(allow_nan=False, allow_infinity=False))
def test_an_outcome_survives_its_json_line_exactly(reward: float, rps: float) -> None:
    o = _outcome(reward=reward)
    o = EpisodeOutcome(**{**o.__dict__, "reward_per_step": rps})
    line = json.dumps(outcome_record(o, values={"c": 5}, seed=0, mission_seed=7), allow_nan=False)
    assert outcome_of(json.loads(line)) == o


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 16), st.booleans(), st.data())
def test_a_fleet_outcome_survives_its_json_line_exactly(k: int, found: bool, data: st.DataObject) -> None:
    """A fleet episode's line (``evaluate search --aircraft --results``) gives back the same FleetOutcome,
    and its checks pass: one entry an aircraft, found_by exactly when found."""
    from missionlog.evaluation.results_store import ResultLine

    counts = st.lists(st.integers(0, 10_000), min_size=k, max_size=k).map(tuple)
    base = _outcome().__dict__
    o = FleetOutcome(**{**base, "found": found, "end_reason": "found" if found else "max_steps"}, aircraft=k,
                     found_by=f"uas{data.draw(st.integers(1, k))}" if found else None,
                     flown_steps=data.draw(counts), sorties=data.draw(counts))
    line = json.dumps(outcome_record(o, values={"aircraft": k}, seed=0, mission_seed=7), allow_nan=False)
    assert outcome_of(json.loads(line)) == o
    assert ResultLine.model_validate_json(line).episode() == o


def test_append_reopen_and_resume(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    with ResultsStore.open(path, SETTINGS) as store:
        store.append(_outcome(0), values={}, seed=0, mission_seed=1)
        store.append(_outcome(1), values={"c": 5}, seed=0, mission_seed=2)
    with ResultsStore.open(path, SETTINGS) as store:
        assert store.has({}, 1, "north", 0, "pomcp") and store.has({"c": 5}, 1, "north", 1, "pomcp")
        assert not store.has({}, 1, "north", 1, "pomcp")
        assert store.get({}, 1, "north", 0, "pomcp") == _outcome(0)
    header, *lines = path.read_text().splitlines()
    assert json.loads(header)["settings"] == SETTINGS and len(lines) == 2


def test_a_partial_last_line_is_skipped_and_kept(tmp_path, capsys) -> None:
    """A writer killed mid-line: the partial line stays, is skipped, and the next line starts anew."""
    path = tmp_path / "r.jsonl"
    with ResultsStore.open(path, SETTINGS) as store:
        store.append(_outcome(0), values={}, seed=0, mission_seed=1)
    whole = path.read_bytes()
    line = json.dumps(outcome_record(_outcome(1), values={}, seed=0, mission_seed=2)).encode()
    path.write_bytes(whole + line[: len(line) // 2])
    with ResultsStore.open(path, SETTINGS) as store:
        assert store.damaged_lines == 1 and len(store.done) == 1
        store.append(_outcome(1), values={}, seed=0, mission_seed=2)
    assert "incomplete" in capsys.readouterr().err
    data = path.read_bytes()
    assert data.startswith(whole + line[: len(line) // 2] + b"\n")  # nothing overwritten
    with ResultsStore.open(path, SETTINGS) as store:
        assert len(store.done) == 2 and store.damaged_lines == 1


def test_other_settings_and_a_second_user_are_refused(tmp_path) -> None:
    path = tmp_path / "r.jsonl"
    with ResultsStore.open(path, SETTINGS):
        with pytest.raises(InputError, match="in use by another evaluation"):
            ResultsStore.open(path, SETTINGS)
    with pytest.raises(InputError, match=r"^--results: .* other settings \(seed is 0 there, 1 here\)"):
        ResultsStore.open(path, {**SETTINGS, "seed": 1})
    with pytest.raises(InputError, match="must end in .jsonl"):
        ResultsStore.open(tmp_path / "r.json", SETTINGS)


def test_batches_keep_order_and_never_mix_keys() -> None:
    batches = make_batches([("a", range(5)), ("b", range(3))], 2)
    assert batches == [("a", [0, 1]), ("a", [2, 3]), ("a", [4]), ("b", [0, 1]), ("b", [2])]
    assert auto_batch_size(6000, 2) == 64 and auto_batch_size(12, 2) == 2 and auto_batch_size(0, 4) == 1


def _item(shared, cache, key, item):
    if item == 3:
        raise ValueError("three is bad")
    cache["calls"] = cache.get("calls", 0) + 1
    return shared["k"] * item


def _die(shared, cache, key, item):
    if item == 1:
        os._exit(9)  # a worker process dying mid-batch
    return item


def test_a_failing_item_costs_only_itself() -> None:
    res = run_batch(_item, {"k": 10}, "tok", "x", [1, 3, 5])
    assert [(r.item, r.ok, r.value) for r in res] == [(1, True, 10), (3, False, None), (5, True, 50)]
    assert res[1].error == "ValueError: three is bad"


@pytest.mark.parametrize("workers", [1, 2])
def test_local_engine_runs_every_batch(workers: int) -> None:
    batches = make_batches([("k", list(range(8)))], 3)
    got = {r.item: r.value for b in LocalExecutor(workers).run(_item, Shared({"k": 2}), batches) for r in b.results
           if r.ok}
    assert got == {i: 2 * i for i in range(8) if i != 3}


def test_a_dead_local_worker_fails_its_items_instead_of_hanging() -> None:
    batches = make_batches([("k", [0, 1, 2, 3])], 1)
    results = [r for b in LocalExecutor(2).run(_die, Shared({}), batches) for r in b.results]
    assert {r.item for r in results} == {0, 1, 2, 3}
    assert any(not r.ok and "worker process lost" in r.error for r in results if r.item == 1)
