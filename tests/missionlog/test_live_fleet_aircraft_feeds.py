"""A fleet's per-aircraft detection feeds (``--detections NAME=SPEC``): each aircraft's detector sends to its
own feed, lines need no ``aircraft``; a line naming another aircraft is rejected and logged with the feed's
aircraft; FILE feeds are read one line at their own aircraft's look; bad uses exit 2 with one line."""

from __future__ import annotations

import io
import json
import socket
from pathlib import Path

import pytest
from _mission_helpers import walker

from missionlog.cli import main
from missionlog.live.fleet import fly_live_fleet
from missionlog.live.flight import LiveOptions, live_overrides
from missionlog.live.sensors.detections import DetectionsSettings, split_feeds
from missionlog.log import iter_mission, topics
from missionlog.log.schemas import UasObservation
from missionlog.mission.fleet import identical_aircraft
from missionlog.readback.fleet import replay_fleet

FOUND_STEP = 3


def _observations(path: Path) -> dict[str, list[UasObservation]]:
    got: dict[str, list[UasObservation]] = {"uas1": [], "uas2": []}
    for env in iter_mission(path):
        for name in got:
            if env.topic == topics.aircraft_topic(name, "observation"):
                got[name].append(env.message)
    return got


def test_split_feeds() -> None:
    assert split_feeds(None) == ("stdin", {})
    assert split_feeds(["udp:9000"]) == ("udp:9000", {})
    assert split_feeds(["uas1=udp:127.0.0.1:9001", "uas2=./a=b.jsonl"]) == (None, {"uas1": "udp:127.0.0.1:9001",
                                                                                   "uas2": "./a=b.jsonl"})
    assert split_feeds(["udp:9000", "uas2=udp:9002"]) == ("udp:9000", {"uas2": "udp:9002"})


def test_each_aircraft_on_its_own_udp_feed(tmp_path: Path) -> None:
    """uas2's detection on uas2's feed (no "aircraft" in the line) ends the mission found by uas2; a line on
    uas1's feed naming uas2 is rejected and logged in uas1's look; replay re-judges both."""
    from missionlog.mission.spec import make_spec

    spec = make_spec(walker(), planner="fleet_greedy", start="north", rescuer=1, seed=2, mode="live",
                     overrides=live_overrides({"max_steps": 30}, "detections"), step_seconds=0.02,
                     start_ns=1_700_000_000_000_000_000, ground_speed_m_s=5.0, fleet=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to: dict[str, tuple[str, int]] = {}
    sent: set[int] = set()

    def on_ready(urls: dict[str, str]) -> None:
        for name in ("uas1", "uas2"):
            host, port = urls[f"detections {name}"].removeprefix("udp:").rsplit(":", 1)
            to[name] = (host, int(port))

    def on_report(name: str, step: int, record) -> None:
        if name != "uas2" or step in sent:
            return
        sent.add(step)
        if step == 1:  # on uas1's feed, for uas2: refused there
            sock.sendto(json.dumps({"aircraft": "uas2", "kind": "detection", "confidence": 0.95}).encode(), to["uas1"])
        if step + 1 == FOUND_STEP:
            sock.sendto(json.dumps({"kind": "detection", "confidence": 0.9}).encode(), to["uas2"])

    section = DetectionsSettings(detections=None, clear_after_s=0.5,
                                 aircraft_feeds={"uas1": "udp:127.0.0.1:0", "uas2": "udp:127.0.0.1:0"})
    out = tmp_path / "feeds.mcap"
    try:
        result, _, why = fly_live_fleet(spec, identical_aircraft(spec, 2), out,
                                        LiveOptions(sensor="detections", sensor_settings=section),
                                        stdin=io.StringIO(""), on_ready=on_ready, on_report=on_report)
    finally:
        sock.close()
    assert why is None and result.found and result.found_by == "uas2" and result.steps == FOUND_STEP + 1
    got = _observations(out)
    taken = [r for r in got["uas2"][-1].reports if r.accepted]
    assert len(taken) == 1 and taken[0].raw == {"aircraft": "uas2", "kind": "detection", "confidence": 0.9}
    refused = [r for m in got["uas1"] for r in m.reports if not r.accepted]
    assert len(refused) == 1 and refused[0].rejection_reason.startswith("aircraft: 'uas2' on the feed of uas1")
    live = next(env.message for env in iter_mission(out) if env.topic == topics.MISSION_START).settings["live"]
    assert live["aircraft_feeds"] == {"uas1": "udp:127.0.0.1:0", "uas2": "udp:127.0.0.1:0"}
    assert live["detections"] is None
    assert replay_fleet(out).integrity


def test_file_feeds_are_read_one_line_at_their_aircrafts_look(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """uas1 looks at steps 0, 1, 2, uas2 (held on the shared pad at step 0) at 1, 2: each file's lines are
    its own aircraft's looks in order, whatever the other aircraft does."""
    one, two = tmp_path / "uas1.jsonl", tmp_path / "uas2.jsonl"
    one.write_text("".join(json.dumps({"kind": "clear"}) + "\n" for _ in range(3)))
    two.write_text(json.dumps({"kind": "clear"}) + "\n" + json.dumps({"kind": "detection", "confidence": 0.9}) + "\n")
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    out = tmp_path / "files.mcap"
    assert main(["live", "--rescuer", "1", "--start", "north", "--seed", "2", "--aircraft", "2", "--planner",
                 "fleet_greedy", "--step-seconds", "0.02", "--sensor", "detections", "--detections", f"uas1={one}",
                 "--detections", f"uas2={two}", "--set", "max_steps=20", "--json", "-o", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["found"], summary["found_by"], summary["steps"]) == (True, "uas2", 3)
    assert (summary["reports"], summary["reports_rejected"]) == (5, 0)
    got = _observations(out)
    assert [m.step for m in got["uas1"]] == [0, 1, 2] and [m.step for m in got["uas2"]] == [1, 2]
    assert [[r.line for r in m.reports] for m in got["uas1"]] == [[1], [2], [3]]
    assert [[r.line for r in m.reports] for m in got["uas2"]] == [[1], [2]]
    assert main(["replay", str(out), "--strict"]) == 0


@pytest.mark.parametrize(("flags", "needle"), [
    (["--detections", "uas1=udp:0"], "--detections: NAME=SPEC is an aircraft's own feed, only with a fleet"),
    (["--aircraft", "2", "--detections", "uas3=udp:127.0.0.1:0"], "--detections: 'uas3' is no aircraft of the fleet"),
    (["--aircraft", "2", "--detections", "udp:9000", "--detections", "udp:9001"],
     "--detections: one shared feed at most"),
    (["--aircraft", "2", "--detections", "uas1=udp:0", "--detections", "uas1=udp:1"],
     "--detections: aircraft 'uas1' has two feeds"),
    (["--aircraft", "2", "--detections", "uas1=udp:127.0.0.1:0", "--detections", "uas2=FILE"],
     "--detections: a FILE is read one line a look"),
])
def test_bad_aircraft_feeds_exit_2_with_one_line(tmp_path: Path, flags: list[str], needle: str,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    feed = tmp_path / "f.jsonl"
    feed.write_text(json.dumps({"kind": "clear"}) + "\n")
    flags = [f.replace("FILE", str(feed)) for f in flags]
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    out = tmp_path / "bad.mcap"
    assert main(["live", "--rescuer", "1", "--start", "north", "--sensor", "detections", "--step-seconds", "0.02",
                 "--inputs", "udp:127.0.0.1:0", *flags, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and not out.exists()
