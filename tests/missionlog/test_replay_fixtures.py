"""Replay's two questions on recordings made by version 0.1.0: integrity (forever) and planner reproducibility."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _mission_helpers import rewrite

import missionlog.replay as replay_module
from missionlog import topics
from missionlog.cli import main
from missionlog.replay import replay

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "recordings-0.1.0"
RECORDINGS = sorted(FIXTURES.glob("*.mcap"))


def test_the_fixtures_are_there_and_small():
    assert len(RECORDINGS) == 4
    assert sum(p.stat().st_size for p in RECORDINGS) < 800_000


@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.stem)
def test_a_recording_of_0_1_0_replays_with_integrity(path, capsys):
    report = replay(path)
    assert report.integrity, [d.line() for d in report.divergences]
    assert report.outcome_checked and report.steps >= 10
    assert report.recorded_planner_version.startswith("missionlog 0.1.0 ")
    assert main(["replay", str(path), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["integrity"] is True and js["planner_reproduced"] in (True, None)
    assert js["steps"] == report.steps and "identical" in js and "divergences" in js


def _edit_step(step: int, **update):  # noqa: ANN202
    def transform(env):  # noqa: ANN001, ANN202
        if env.topic == topics.PLANNER_STEP and env.message.step == step:
            fields = {k: (v(env.message) if callable(v) else v) for k, v in update.items()}
            return env._replace(message=env.message.model_copy(update=fields))
        return env

    return transform


def test_a_tampered_action_fails_integrity_and_names_the_step(tmp_path, capsys):
    bad = rewrite(FIXTURES / "pomcp-inputs.mcap", tmp_path / "bad.mcap",
                  _edit_step(5, action=lambda m: (m.action + 1) % 4))
    rc = main(["replay", str(bad), "--json"])
    js = json.loads(capsys.readouterr().out)
    assert rc == 1 and js["integrity"] is False and js["planner_reproduced"] is None
    first = next(d for d in js["divergences"] if d["kind"] == "integrity")
    assert first["step"] == 5 and first["topic"] == topics.UAS_OBSERVATION
    assert js["steps"] == 5
    assert main(["replay", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "integrity FAILS at step 5" in out


def test_other_decisions_with_integrity_exit_0_unless_strict(tmp_path, capsys):
    """Changed visit counts: the log still follows from itself, but this planner did not decide that."""
    bad = rewrite(FIXTURES / "pomcp-inputs.mcap", tmp_path / "other.mcap",
                  _edit_step(3, action_visits=lambda m: [v + 1 for v in m.action_visits]))
    assert main(["replay", str(bad), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["integrity"] is True and js["planner_reproduced"] is False
    assert js["first_planner_difference_step"] == 3 and js["planner_steps_differing"] == 1
    assert js["identical"] is False
    assert main(["replay", str(bad), "--strict"]) == 1
    assert "planner NOT reproduced" in capsys.readouterr().out


def test_a_changed_planner_version_is_not_comparable(monkeypatch, capsys):
    path = FIXTURES / "lawnmower-inputs.mcap"
    monkeypatch.setattr(replay_module, "__version__", "99.0.0")
    assert main(["replay", str(path), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["integrity"] is True and js["planner_reproduced"] is None
    assert js["recorded_planner_version"] != js["running_planner_version"]
    assert js["running_planner_version"].startswith("missionlog 99.0.0 lawnmower settings-sha256:")
    assert main(["replay", str(path)]) == 0
    assert "planner changed since the recording" in capsys.readouterr().out
    assert main(["replay", str(path), "--strict"]) == 1


def test_a_fresh_recording_is_reproduced_under_strict(tmp_path, capsys):
    from _mission_helpers import spec

    from missionlog.mission import record_mission

    out = tmp_path / "fresh.mcap"
    record_mission(spec("pomcp", steps=8, seed=2), out)
    assert main(["replay", str(out), "--strict", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["integrity"] is True and js["planner_reproduced"] is True and js["identical"] is True
    assert js["planner_steps_compared"] == 8 and js["recorded_planner_version"] == js["running_planner_version"]
