"""A live fleet's detections (issue 29): one UDP feed on 127.0.0.1 whose reports name their aircraft. A
detection for uas2 ends the mission found at that step, by uas2; reports naming no aircraft of the fleet are
rejected and logged and the mission goes on; replay re-judges each aircraft's reports and a tampered one
fails; --record-timing writes each step's /timing with each aircraft's look."""

from __future__ import annotations

import io
import json
import socket
from pathlib import Path

import pytest
from _mission_helpers import kinematic_at, rewrite, walker
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.core.errors import InputError
from missionlog.live.detections import Calibration, ReportLine
from missionlog.live.fleet import fly_live_fleet
from missionlog.live.fleet_detections import route_report
from missionlog.live.flight import LiveOptions, live_overrides
from missionlog.log import iter_mission, topics
from missionlog.log.schemas import Timing, UasObservation
from missionlog.mission.fleet import identical_aircraft
from missionlog.readback.fleet import replay_fleet

FOUND_STEP = 4
STRAY_STEP = 2


def _spec(record_timing: bool):
    from missionlog.mission.spec import make_spec

    return make_spec(walker(), planner="fleet_greedy", start="north", rescuer=1, seed=2, mode="live",
                     overrides=live_overrides({"max_steps": 40}, "detections"), step_seconds=0.02,
                     start_ns=1_700_000_000_000_000_000, ground_speed_m_s=5.0, fleet=True,
                     record_timing=record_timing)


def _fly(tmp_path: Path, record_timing: bool = True):
    """Fly two aircraft; after uas2's look of the step before, the reports of a step are sent (stray ones, then
    uas2's detection): they wait in the feed for the step's looks."""
    spec = _spec(record_timing)
    mf = identical_aircraft(spec, 2)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    where: dict[str, tuple[str, int]] = {}
    seen: list[tuple[str, int, object]] = []
    sent: set[int] = set()

    def on_ready(urls: dict[str, str]) -> None:
        host, port = urls["detections"].removeprefix("udp:").rsplit(":", 1)
        where["to"] = (host, int(port))

    def send(obj: dict) -> None:
        sock.sendto((json.dumps(obj) + "\n").encode(), where["to"])

    def on_report(name: str, step: int, record) -> None:
        seen.append((name, step, record))
        if name != "uas2" or step in sent:
            return
        sent.add(step)
        if step + 1 == STRAY_STEP:  # for no aircraft of the fleet, and for none at all: rejected, the mission goes on
            send({"aircraft": "uas9", "kind": "detection", "confidence": 0.95})
            send({"kind": "detection", "confidence": 0.95})
        if step + 1 == FOUND_STEP:  # uas2's look of the next step takes it
            send({"aircraft": "uas2", "kind": "detection", "confidence": 0.9, "label": "person"})

    opts = LiveOptions(sensor="detections", detections="udp:127.0.0.1:0", clear_after_s=1.0)
    try:
        result, _, why = fly_live_fleet(spec, mf, tmp_path / "f.mcap", opts, stdin=io.StringIO(""), on_ready=on_ready,
                                        on_report=on_report)
    finally:
        sock.close()
    return result, why, seen


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("fleetdet")
    return folder, *_fly(folder)


def test_a_detection_for_uas2_ends_the_mission_found_by_uas2_at_its_step(flown) -> None:
    folder, result, why, seen = flown
    assert why is None
    assert result.found and result.found_by == "uas2" and result.steps == FOUND_STEP + 1
    got: dict[str, list[UasObservation]] = {"uas1": [], "uas2": []}
    for env in iter_mission(folder / "f.mcap"):
        for name in got:
            if env.topic == topics.aircraft_topic(name, "observation"):
                got[name].append(env.message)
    assert [m.step for m in got["uas1"]] == list(range(FOUND_STEP + 1))
    assert [m.step for m in got["uas2"]] == list(range(1, FOUND_STEP + 1))  # held on the shared pad at step 0
    assert [m.observation for m in got["uas2"]] == [0] * (FOUND_STEP - 1) + [1]
    assert all(m.observation == 0 and m.source == "detections" for m in got["uas1"])
    taken = [r for r in got["uas2"][-1].reports if r.accepted]
    assert len(taken) == 1 and taken[0].raw == {"aircraft": "uas2", "kind": "detection", "confidence": 0.9,
                                                "label": "person"}
    assert taken[0].confidence_bin == "high" and taken[0].observation == 1
    # every look without a report for its aircraft is "clear" after --clear-after
    assert all(any(r.source == "clear-after" for r in m.reports) for m in got["uas1"])


def test_reports_for_no_aircraft_of_the_fleet_are_rejected_and_logged(flown) -> None:
    folder, result, _, seen = flown
    rejected = [(n, s, r) for n, s, r in seen if not r.accepted]
    reasons = sorted(r.rejection_reason for _, _, r in rejected)
    assert reasons == ["aircraft: 'uas9' is no aircraft of the fleet (uas1, uas2)",
                       "aircraft: missing (a fleet's report names its aircraft: one of uas1, uas2)"]
    assert {s for _, s, _ in rejected} == {STRAY_STEP}  # logged at the step they arrived, the mission went on
    logged = [r for env in iter_mission(folder / "f.mcap") if isinstance(env.message, UasObservation)
              for r in env.message.reports or [] if not r.accepted]
    assert sorted(r.rejection_reason for r in logged) == reasons
    assert {json.dumps(r.raw, sort_keys=True) for r in logged} == {
        json.dumps({"aircraft": "uas9", "kind": "detection", "confidence": 0.95}, sort_keys=True),
        json.dumps({"kind": "detection", "confidence": 0.95}, sort_keys=True)}


def test_the_fleet_records_timing_each_step_with_each_aircrafts_look(flown) -> None:
    folder, result, _, _ = flown
    timing = [env.message for env in iter_mission(folder / "f.mcap") if env.topic == topics.TIMING]
    assert all(isinstance(t, Timing) for t in timing)
    assert [t.step for t in timing] == list(range(result.steps))
    for t in timing[1:]:
        assert t.plan_ms is not None and t.update_ms is not None and t.step_ms >= t.plan_ms
        assert set(t.other_ms) == {"observe_ms.uas1", "observe_ms.uas2"}
    # a look with no report for its aircraft waits out the step's one deadline (--clear-after 1 s), shared
    assert set(timing[0].other_ms) == {"observe_ms.uas1"}  # uas2 held on the pad: no look
    assert 900 <= timing[1].other_ms["observe_ms.uas1"] + timing[1].other_ms["observe_ms.uas2"] < 1500


def test_replay_rejudges_each_aircrafts_reports_and_a_tampered_one_fails(flown, tmp_path: Path) -> None:
    folder, *_ = flown
    report = replay_fleet(folder / "f.mcap")
    assert report.integrity and report.outcome_checked and report.planner_reproduced is True

    def untake(env):
        m = env.message
        if env.topic == topics.aircraft_topic("uas2", "observation") and m.step == FOUND_STEP:
            reports = [r.model_copy(update={"accepted": False, "rejection_reason": "x", "observation": None})
                       for r in m.reports]
            return type(env)(env.topic, env.log_time_ns, env.sequence, m.model_copy(update={"reports": reports}))
        return env

    bad = replay_fleet(rewrite(folder / "f.mcap", tmp_path / "bad.mcap", untake))
    assert not bad.integrity
    assert any(d.topic == "/uas/uas2/observation" and d.step == FOUND_STEP for d in bad.divergences)

    def drop(env):
        return None if env.topic == topics.aircraft_topic("uas1", "observation") and env.message.step == 2 else env

    gone = replay_fleet(rewrite(folder / "f.mcap", tmp_path / "gone.mcap", drop))
    assert not gone.integrity and gone.divergences[0].step == 2

    from missionlog.log import MissionWriter

    envs = list(iter_mission(folder / "f.mcap"))
    look = next(e.message for e in envs if e.topic == topics.aircraft_topic("uas2", "observation"))
    shift = 0
    with MissionWriter(tmp_path / "extra.mcap") as w:  # a look logged for uas2 at step 0, held on the pad then
        w.start(envs[0].message)
        for env in envs[1:]:
            w.write(env.topic, env.message, log_time_ns=env.log_time_ns + shift)
            if env.topic == topics.aircraft_topic("uas1", "observation") and env.message.step == 0:
                shift = 1
                w.write(topics.aircraft_topic("uas2", "observation"), look.model_copy(update={"step": 0}),
                        log_time_ns=env.log_time_ns + shift)
    extra = replay_fleet(tmp_path / "extra.mcap")
    assert not extra.integrity
    assert (extra.divergences[0].step, extra.divergences[0].topic) == (0, "/uas/uas2/observation")


@pytest.mark.parametrize(("line", "name", "accepted"), [
    ('{"aircraft": "uas2", "kind": "direction", "dir": "N", "confidence": 0.7}', "uas2", True),
    ('{"aircraft": "uas1", "kind": "clear"}', "uas1", True),
    ('{"aircraft": "uas1", "kind": "detection", "confidence": 1.5}', "uas1", False),
    ('{"aircraft": 2, "kind": "clear"}', None, False),
    ('not json', None, False),
])
def test_a_report_line_is_routed_to_the_aircraft_it_names(line: str, name: str | None, accepted: bool) -> None:
    got, record = route_report(ReportLine("udp", 1, 0, line), Calibration(), ("uas1", "uas2"))
    assert got == name and record.accepted is accepted
    if name is not None:
        assert record.raw["aircraft"] == name
    if name == "uas2":
        assert record.observation == 5  # north, medium confidence


def test_a_live_fleet_refuses_another_source(tmp_path: Path) -> None:
    from missionlog.live.sensors import (
        ObservationSourceType,
        OpenedSensor,
        register_source,
        unregister_source,
    )

    class Other(ObservationSourceType):
        name = "fleetdet-other"

        def open(self, settings, ctx):
            return OpenedSensor(build=lambda run: None)

    register_source(Other, replace=True)
    try:
        spec = _spec(False)
        with pytest.raises(InputError, match="^--sensor: a live fleet observes with sim or detections"):
            fly_live_fleet(spec, identical_aircraft(spec, 2), tmp_path / "x.mcap", LiveOptions(sensor="fleetdet-other"))
    finally:
        unregister_source("fleetdet-other")
    assert not (tmp_path / "x.mcap").exists()


def test_the_cli_flies_a_fleet_on_a_file_of_reports_and_records_timing(tmp_path: Path, monkeypatch,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A FILE feed is read one line a look: uas1 alone at step 0 (uas2 held on the shared pad), then both."""
    from missionlog.cli import main

    lines = [{"aircraft": "uas9", "kind": "clear"},  # step 0, uas1's look: rejected, logged, the mission goes on
             {"aircraft": "uas1", "kind": "clear"}, {"aircraft": "uas2", "kind": "clear"},  # step 1
             {"aircraft": "uas1", "kind": "clear"},
             {"aircraft": "uas2", "kind": "detection", "confidence": 0.9}]  # step 2, uas2's look: found
    feed = tmp_path / "reports.jsonl"
    feed.write_text("".join(json.dumps(x) + "\n" for x in lines))
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    out = tmp_path / "cli.mcap"
    assert main(["live", "--rescuer", "1", "--start", "north", "--seed", "2", "--aircraft", "2", "--planner",
                 "fleet_greedy", "--step-seconds", "0.02", "--sensor", "detections", "--detections", str(feed),
                 "--record-timing", "--set", "max_steps=20", "--json", "-o", str(out)]) == 0
    got = capsys.readouterr()
    summary = json.loads(got.out)
    assert summary["found"] is True and summary["found_by"] == "uas2" and summary["steps"] == 3
    assert (summary["reports"], summary["reports_rejected"]) == (5, 1)  # every line a look, one for no aircraft
    assert "at step 0 for uas1's look rejected: aircraft: 'uas9' is no aircraft of the fleet (uas1, uas2)" in got.err
    timing = [env.message.step for env in iter_mission(out) if env.topic == topics.TIMING]
    assert timing == [0, 1, 2]
    assert main(["replay", str(out)]) == 0


def test_a_flown_fleet_takes_its_detections_per_aircraft_and_replays(tmp_path: Path) -> None:
    """Two kinematic copters behind pymavlink on 127.0.0.1, a FILE of reports one line a look: uas2's
    detection at step 1 ends the search found by uas2; both get their end action; replay passes."""
    from missionlog.area.scenario import load_scenario
    from missionlog.live.fleet_vehicles import parse_vehicles
    from missionlog.live.vehicle import FlightSettings
    from missionlog.mission.fleet import fleet_of_file
    from missionlog.mission.spec import make_spec

    sc = load_scenario("walker-ranch")

    def copter(start: str):
        return kinematic_at(start, speed_mps=150.0)

    s = make_spec(sc, planner="fleet_greedy", start="north", seed=3, mode="live", step_seconds=1.0,
                  overrides=live_overrides({"max_steps": 10}, "detections"), start_ns=1_700_000_000_000_000_000,
                  ground_speed_m_s=5.0, fleet=True, record_timing=True)
    mf = fleet_of_file(s, [{"name": "uas1", "start": "north", "endurance_min": 30.0, "sorties": 1},
                           {"name": "uas2", "start": "west", "endurance_min": 30.0, "sorties": 1}])
    feed = tmp_path / "reports.jsonl"
    feed.write_text("".join(json.dumps(x) + "\n" for x in [
        {"aircraft": "uas1", "kind": "clear"}, {"aircraft": "uas2", "kind": "clear"},
        {"aircraft": "uas1", "kind": "clear"}, {"aircraft": "uas2", "kind": "detection", "confidence": 0.8}]))
    flight = FlightSettings(takeoff=True, link_timeout_s=5.0, leg_timeout_s=5.0, link_lost_s=1.5)
    opts = LiveOptions(flight=flight, sensor="detections", detections=str(feed), inputs="udp:127.0.0.1:0")
    out = tmp_path / "flown.mcap"
    with copter("north") as v1, copter("west") as v2:
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}",
                                   f"uas2=mavlink:udpout:127.0.0.1:{v2.port}"])
        ends: list = []
        result, _, why = fly_live_fleet(s, mf, out, opts, vehicles=named, ends=ends, stdin=None)
    assert (result.found, result.found_by, result.steps, why) == (True, "uas2", 2, None)
    assert sorted(e.name for e in ends if e.end is not None) == ["uas1", "uas2"]
    obs = {(env.topic, env.message.step): env.message.observation for env in iter_mission(out)
           if isinstance(env.message, UasObservation)}
    assert obs == {("/uas/uas1/observation", 0): 0, ("/uas/uas2/observation", 0): 0,
                   ("/uas/uas1/observation", 1): 0, ("/uas/uas2/observation", 1): 1}
    assert [env.message.step for env in iter_mission(out) if env.topic == topics.TIMING] == [0, 1]
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(["uas1", "uas2", "uas3", "", "UAS1"]),
       report=st.fixed_dictionaries({"kind": st.sampled_from(["detection", "direction", "clear", "other"]),
                                     "confidence": st.one_of(st.floats(-0.5, 1.5), st.booleans(), st.text(max_size=3)),
                                     "dir": st.sampled_from(["N", "E", "S", "W", "X"])}))
def test_routing_judges_a_fleets_line_as_the_single_aircraft_line_without_its_aircraft(name: str, report: dict) -> None:
    from missionlog.live.detections import judge_report

    names = ("uas1", "uas2")
    line = json.dumps({"aircraft": name, **report})
    got, record = route_report(ReportLine("udp", 7, 5, line), Calibration(), names)
    if name not in names:
        assert got is None and not record.accepted and record.rejection_reason.startswith("aircraft: ")
        return
    alone = judge_report(ReportLine("udp", 7, 5, json.dumps(report)), Calibration())
    assert got == name
    assert (record.accepted, record.observation, record.confidence_bin, record.rejection_reason) == (
        alone.accepted, alone.observation, alone.confidence_bin, alone.rejection_reason)
    assert record.raw == {"aircraft": name, **alone.raw}


def test_record_timing_with_a_simulated_sensor_fleet_and_without_the_flag(tmp_path: Path) -> None:
    for timed in (True, False):
        spec = _spec(timed)
        out = tmp_path / f"sim-{timed}.mcap"
        result, _, _ = fly_live_fleet(spec, identical_aircraft(spec, 2), out, LiveOptions(sensor="sim"),
                                      stdin=io.StringIO(""))
        timing = [env.message for env in iter_mission(out) if env.topic == topics.TIMING]
        assert [t.step for t in timing] == (list(range(result.steps)) if timed else [])
        assert all(t.other_ms == {} and t.step_ms >= t.plan_ms for t in timing)
        assert not any(env.topic.endswith("/observation") for env in iter_mission(out))
        assert replay_fleet(out).integrity
