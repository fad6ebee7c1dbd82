"""A fleet flown live on MAVLink (issue 29): two kinematic vehicles behind pymavlink's own MAVLink handling
(missionlog.live.vehicle.kinematic), each on its own UDP port on 127.0.0.1, flown at once. One pilot
override (a mode change to LOITER on the second) takes that aircraft alone out of the search; the first
flies on to the end; the recording replays; bad ``--vehicle`` values are one line and exit 2."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
from _mission_helpers import by_topic, kinematic_at, rewrite, when

from missionlog.area.scenario import load_scenario
from missionlog.cli import main
from missionlog.core.signals import StopFlag
from missionlog.live.fleet import fly_live_fleet
from missionlog.live.fleet_vehicles import parse_vehicles
from missionlog.live.flight import LiveOptions, live_overrides
from missionlog.live.vehicle import FlightSettings, Terrain
from missionlog.live.vehicle.kinematic import COPTER_LOITER, KinematicVehicle
from missionlog.log import topics
from missionlog.log.schemas import FleetAircraftStep, FleetSortie, FleetStep, UasState
from missionlog.mission.fleet import fleet_of_file
from missionlog.mission.spec import make_spec
from missionlog.readback.fleet import replay_fleet

SC = load_scenario("walker-ranch")
TER = Terrain.of(SC)
STARTS = {"uas1": "north", "uas2": "west"}
FLIGHT = FlightSettings(takeoff=True, link_timeout_s=5.0, leg_timeout_s=5.0, link_lost_s=1.5)


def kinematic(start: str, **kw) -> KinematicVehicle:
    """A kinematic copter on the ground at launch point ``start`` (its own UDP port on 127.0.0.1)."""
    return kinematic_at(start, **{"speed_mps": 400.0, **kw})


def spec(steps: int):
    return make_spec(SC, planner="fleet_greedy", start="north", overrides=live_overrides({"max_steps": steps}, "sim"),
                     seed=3, mode="live", step_seconds=1.0, start_ns=1_700_000_000_000_000_000, ground_speed_m_s=5.0,
                     fleet=True)


def fleet_json() -> list[dict]:
    return [{"name": n, "start": s, "endurance_min": 30.0, "sorties": 1} for n, s in STARTS.items()]




def test_two_vehicles_fly_at_once_and_one_pilot_override_leaves_the_other_flying(tmp_path):
    out = tmp_path / "fleet.mcap"
    s = spec(12)
    mf = fleet_of_file(s, fleet_json())
    opts = LiveOptions(flight=FLIGHT, sensor="sim", inputs="udp:127.0.0.1:0")
    with kinematic("north", speed_mps=150.0) as v1, kinematic("west", speed_mps=150.0) as v2:  # a leg: ~0.5 s
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}",
                                   f"uas2=mavlink:udpout:127.0.0.1:{v2.port}"])
        when(lambda: v2.setpoints >= 8, lambda: v2.pilot_mode(COPTER_LOITER))  # launch cell + 7 legs
        ends: list = []
        result, _, why = fly_live_fleet(s, mf, out, opts, vehicles=named, ends=ends, stdin=None)
        time.sleep(0.3)
        after = v2.setpoints
        time.sleep(0.4)
        assert v2.setpoints == after and v2.snapshot().custom_mode == COPTER_LOITER  # the pilot's, left alone
        v1_points, v1_modes = v1.setpoints, list(v1.modes_commanded)
    assert (result.reason, result.steps, why) == ("max_steps", 12, None)
    assert v1_points == 1 + 12  # the launch cell, then one leg a step: uas1 flew to the end
    assert v1_modes[-1] == COPTER_LOITER  # --on-end hold at the end of the search (uas1 only)
    got = by_topic(out)
    outs = [e for e in got[topics.FLEET_SORTIE] if isinstance(e, FleetSortie) and e.kind == "out"]
    assert [e.aircraft for e in outs] == ["uas2"]
    t_out = outs[0].step
    assert 5 <= t_out < 12
    flew = {n: [a.step for a in got[topics.FLEET_AIRCRAFT] if isinstance(a, FleetAircraftStep) and a.aircraft == n]
            for n in STARTS}
    assert flew["uas1"] == list(range(12)) and flew["uas2"] == list(range(t_out))
    steps = [m for m in got[topics.FLEET_STEP] if isinstance(m, FleetStep)]
    assert all({d.aircraft for d in m.decisions} == {"uas1"} for m in steps if m.step > t_out)
    # its last known cell stays occupied: uas1 never enters it after uas2 went out
    last = [a for a in got[topics.FLEET_AIRCRAFT] if a.aircraft == "uas2"][-1]
    blocked = (last.robot_row, last.robot_col)
    assert all((a.robot_row, a.robot_col) != blocked for a in got[topics.FLEET_AIRCRAFT]
               if a.aircraft == "uas1" and a.step >= t_out)
    # each aircraft's link on its own topics; the pilot's takeover and what each end commanded
    st1 = [m for m in got[topics.aircraft_topic("uas1", "state")] if isinstance(m, UasState)]
    st2 = [m for m in got[topics.aircraft_topic("uas2", "state")] if isinstance(m, UasState)]
    assert any("pilot: mode changed to LOITER" in (m.event or "") for m in st2)
    assert [m.end_result for m in st2 if m.end_result] == ["nothing sent: the pilot has control"]
    assert [m.end_result for m in st1 if m.end_result] == ["vehicle in LOITER"]
    assert got[topics.aircraft_topic("uas1", "mavlink/out")] and got[topics.aircraft_topic("uas2", "mavlink/in")]
    assert {e.name: e.out_step for e in ends} == {"uas1": None, "uas2": t_out}
    # aircraft i flies --agl + i x --separation-m (20 m) above each cell's ground
    for states, agl in ((st1, 60.0), (st2, 80.0)):
        legs = [m for m in states if m.target_row is not None and m.step >= 0]
        assert legs and all(m.target_alt_amsl_m == pytest.approx(TER.ground((m.target_row, m.target_col)) + agl)
                            for m in legs)
    start = got[topics.MISSION_START][0]
    assert set(start.settings["live"]["vehicles"]) == {"uas1", "uas2"}
    # the legs of a step were flown at once: from step 1's state to step k's, the wall clock ran for about the
    # longer leg of each step, well under both aircraft's legs one after the other
    k = t_out - 1
    w1 = {m.step: m.wall_time_ns for m in st1 if m.leg_s is not None}
    span = (w1[k] - w1[1]) / 1e9
    both = sum(m.leg_s for m in st1 + st2 if m.leg_s is not None and 2 <= m.step <= k)
    assert span < 0.8 * both, (span, both)
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked and report.planner_reproduced is True
    assert main(["replay", str(out), "--strict"]) == 0
    # without its "out" event the recording no longer holds together: replay flies uas2 on and fails
    bad = rewrite(out, tmp_path / "bad.mcap",
                  lambda env: None if env.topic == topics.FLEET_SORTIE and env.message.kind == "out" else env)
    assert not replay_fleet(bad).integrity


def test_bad_vehicle_values_are_one_line_and_exit_2(tmp_path, capsys):
    fleet = tmp_path / "fleet.json"
    fleet.write_text(json.dumps(fleet_json()))
    swaps = tmp_path / "swaps.json"
    swaps.write_text(json.dumps([{"name": n, "start": s, "endurance_min": 30.0} for n, s in STARTS.items()]))
    a, b = "mavlink:udpout:127.0.0.1:14561", "mavlink:udpout:127.0.0.1:14562"
    cases = [
        (["--aircraft", "2", "--vehicle", f"uas1={a}", "--vehicle", b], "has no NAME="),
        (["--aircraft", "2", "--vehicle", f"uas1={a}", "--vehicle", f"uas1={b}"], "'uas1' is given twice"),
        (["--aircraft", "2", "--vehicle", f"uas1={a}", "--vehicle", f"uas2={a}"], "on one link"),
        (["--aircraft", "2", "--vehicle", f"uas1={a}", "--vehicle", f"uas3={b}"], "'uas3' is no aircraft of the fleet"),
        (["--aircraft", "2", "--vehicle", f"uas1={a}"], "'uas2' of the fleet has no --vehicle"),
        (["--aircraft", "2", "--vehicle", f"uas1={a}", "--vehicle", f"uas2={b}"], "both hover over launch cell"),
        (["--fleet", str(swaps), "--vehicle", f"uas1={a}", "--vehicle", f"uas2={b}"], "give it one sortie"),
        (["--fleet", str(fleet), "--vehicle", "uas1=mavlink:nope:1", "--vehicle", f"uas2={b}"], "--vehicle: uas1:"),
        (["--aircraft", "2", "--vehicle", a, "--sensor", "sim"], "one link per aircraft"),
        (["--fleet", str(fleet), "--vehicle", f"uas1={a}", "--vehicle", f"uas2={b}", "--agl", "100",
          "--separation-m", "30"], "--separation-m: uas2 would fly 130 m above the ground"),
        (["--fleet", str(fleet), "--vehicle", f"uas1={a}", "--vehicle", f"uas2={b}", "--separation-m", "nan"],
         "--separation-m: must be a number in [0, 120]"),
        (["--aircraft", "2", "--separation-m", "10"], "--separation-m: only for a fleet flown live"),
    ]
    for extra, words in cases:
        out = tmp_path / "x.mcap"
        code = main(["live", "--scenario", "walker-ranch", "--start", "north", *extra, "-o", str(out)])
        err = capsys.readouterr().err.strip()
        assert code == 2, (extra, err)
        assert words in err and "\n" not in err and "Traceback" not in err, (extra, err)
        assert not out.exists() and not Path(str(out) + ".part").exists()


def test_the_cli_flies_two_vehicles_and_a_lost_link_takes_one_out(tmp_path, capsys):
    fleet = tmp_path / "fleet.json"
    fleet.write_text(json.dumps(fleet_json()))
    out = tmp_path / "cli.mcap"
    with kinematic("north") as v1, kinematic("west") as v2:
        when(lambda: v1.setpoints >= 4, lambda: v1.silence())  # uas1's link goes quiet mid-flight
        code = main(["live", "--scenario", "walker-ranch", "--planner", "fleet_greedy", "--seed", "5",
                     "--fleet", str(fleet), "--ground-speed", "5", "--set", "max_steps=10", "--takeoff",
                     "--link-timeout", "5", "--leg-timeout", "5", "--link-lost", "1.0", "--inputs", "udp:127.0.0.1:0",
                     "--vehicle", f"uas1=mavlink:udpout:127.0.0.1:{v1.port}",
                     "--vehicle", f"uas2=mavlink:udpout:127.0.0.1:{v2.port}", "-o", str(out), "--json"])
        v2_points = v2.setpoints
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out)
    assert (summary["reason"], summary["steps"]) == ("max_steps", 10)
    flown = {e["aircraft"]: e for e in summary["flown"]}
    assert flown["uas1"]["out_step"] is not None and "link lost" in flown["uas1"]["why"]
    assert flown["uas1"]["end_action"]["result"].startswith("nothing sent: the link is lost")
    assert flown["uas2"]["out_step"] is None and flown["uas2"]["end_action"]["result"] == "vehicle in LOITER"
    assert v2_points == 1 + 10
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked
    assert main(["info", str(out), "--json"]) == 0
    info = {a["name"]: a for a in json.loads(capsys.readouterr().out)["fleet"]}
    assert info["uas2"]["steps"] == 10 and info["uas1"]["steps"] == flown["uas1"]["out_step"]
    assert (info["uas1"]["out_step"], info["uas2"]["out_step"]) == (flown["uas1"]["out_step"], None)
    assert main(["info", str(out)]) == 0
    assert f"out of the search at step {flown['uas1']['out_step']}" in capsys.readouterr().out


def test_a_stop_ends_a_flown_fleet_interrupted_and_it_replays(tmp_path):
    out = tmp_path / "stop.mcap"
    flag = StopFlag()
    s = spec(30)
    mf = fleet_of_file(s, fleet_json())
    with kinematic("north", speed_mps=150.0) as v1, kinematic("west", speed_mps=150.0) as v2:
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}",
                                   f"uas2=mavlink:udpout:127.0.0.1:{v2.port}"])
        when(lambda: v1.setpoints >= 4, lambda: flag.set("SIGINT"))
        result, _, why = fly_live_fleet(s, mf, out, LiveOptions(flight=FLIGHT, sensor="sim", inputs="udp:127.0.0.1:0"),
                                        vehicles=named, stop=flag, stdin=None)
        modes = (list(v1.modes_commanded), list(v2.modes_commanded))
    assert result.reason == "interrupted" and result.steps < 30 and why == "operator: SIGINT"
    assert modes[0][-1] == COPTER_LOITER and modes[1][-1] == COPTER_LOITER  # both held
    got = by_topic(out)
    assert not [e for e in got.get(topics.FLEET_SORTIE, []) if e.kind == "out"]  # a stop takes nobody out
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked


@pytest.mark.parametrize("value", ["uas1=", "=mavlink:udpin:127.0.0.1:0", "1abc=sim"])
def test_a_name_that_is_not_an_aircraft_name_is_refused(value):
    from missionlog.core.errors import InputError

    with pytest.raises(InputError, match="^--vehicle"):
        parse_vehicles([value, "uas2=sim"])


def test_a_flown_aircraft_whose_sortie_ends_over_its_launch_cell_gets_its_end_action_then(tmp_path):
    out = tmp_path / "home.mcap"
    s = spec(20)
    # 1.6 min at 5 m/s over 76.6 m cells: 6 cells of battery, so it turns home after a few steps and lands
    mf = fleet_of_file(s, [{"name": "uas1", "start": "north", "endurance_min": 1.6, "sorties": 1}])
    with kinematic("north") as v1:
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}"])
        ends: list = []
        result, _, _ = fly_live_fleet(s, mf, out, LiveOptions(flight=FLIGHT, sensor="sim", inputs="udp:127.0.0.1:0"),
                                      vehicles=named, ends=ends, stdin=None)
        modes = list(v1.modes_commanded)
    assert result.reason == "battery" and result.steps < 20
    got = by_topic(out)
    kinds = [e.kind for e in got[topics.FLEET_SORTIE]]
    assert kinds == ["launched", "return", "landed"]
    landed = got[topics.FLEET_SORTIE][-1].step
    ended = [m for m in got[topics.aircraft_topic("uas1", "state")] if m.end_cause]
    assert len(ended) == 1 and ended[0].end_cause == "search ended: uas1's sortie ended over its launch cell"
    assert ended[0].step == landed and ended[0].end_result == "vehicle in LOITER" and modes[-1] == COPTER_LOITER
    assert ends[0].out_step is None and ends[0].end.cause == ended[0].end_cause
    assert replay_fleet(out).integrity


async def _watch(url: str, want: set[str], seen: dict) -> None:
    """A Foxglove WebSocket client (subprotocol foxglove.sdk.v1): subscribe to every channel until ``want`` came."""
    import asyncio
    import struct

    import websockets

    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        json.loads(await ws.recv())  # serverInfo
        subs: dict[int, str] = {}
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and not want <= set(seen.get("messages", {})):
            try:
                msg = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:  # the mission ended (the test says what was missing)
                return
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "advertise":
                    for ch in m["channels"]:
                        subs[100 + ch["id"]] = ch["topic"]
                        seen.setdefault("schemas", {})[ch["topic"]] = ch["schemaName"]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": 100 + ch["id"], "channelId": ch["id"]} for ch in m["channels"]]}))
                continue
            sub_id, _ = struct.unpack_from("<IQ", msg, 1)
            seen.setdefault("messages", {}).setdefault(subs[sub_id], []).append(json.loads(msg[13:]))


def test_foxglove_sees_each_flown_aircraft_on_its_own_topics(tmp_path):
    import asyncio

    s = spec(40)
    mf = fleet_of_file(s, fleet_json())
    opts = LiveOptions(flight=FLIGHT, sensor="sim", inputs="udp:127.0.0.1:0", foxglove=("127.0.0.1", 0))
    urls: dict[str, str] = {}
    ready, stop, box = threading.Event(), StopFlag(), {}
    with kinematic("north", speed_mps=150.0) as v1, kinematic("west", speed_mps=150.0) as v2:
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}",
                                   f"uas2=mavlink:udpout:127.0.0.1:{v2.port}"])

        def run() -> None:
            try:
                box["result"] = fly_live_fleet(s, mf, tmp_path / "fox.mcap", opts, vehicles=named, stop=stop,
                                               stdin=None, on_ready=lambda u: (urls.update(u), ready.set()))
            except BaseException as exc:  # noqa: BLE001 - surfaced by the test
                box["error"] = exc
                ready.set()

        th = threading.Thread(target=run, daemon=True)
        th.start()
        assert ready.wait(30) and "error" not in box, box.get("error")
        want = {f"/uas/{n}/{leaf}" for n in STARTS for leaf in ("state", "location")}
        seen: dict = {}
        try:
            asyncio.run(_watch(urls["foxglove"], want, seen))
        finally:
            stop.set("test")
            th.join(30)
    assert "error" not in box, box.get("error")
    assert want <= set(seen["messages"]), (sorted(seen.get("messages", {})), box["result"][0].summary())
    for n in STARTS:
        assert seen["schemas"][f"/uas/{n}/state"] == "missionlog.UasState"
        assert seen["schemas"][f"/uas/{n}/location"] == "foxglove.LocationFix"
        assert all(m["link"].startswith("mavlink:udpout:127.0.0.1:") for m in seen["messages"][f"/uas/{n}/state"])
    assert box["result"][0].reason == "interrupted"
    assert replay_fleet(tmp_path / "fox.mcap").integrity


def test_a_simulated_aircraft_flies_beside_a_flown_one(tmp_path):
    out = tmp_path / "mixed.mcap"
    s = spec(6)
    mf = fleet_of_file(s, fleet_json())
    with kinematic("north") as v1:
        _, named = parse_vehicles([f"uas1=mavlink:udpout:127.0.0.1:{v1.port}", "uas2=sim"])
        result, _, _ = fly_live_fleet(s, mf, out, LiveOptions(flight=FLIGHT, sensor="sim", inputs="udp:127.0.0.1:0"),
                                      vehicles=named, stdin=None)
        points = v1.setpoints
    assert (result.reason, result.steps) == ("max_steps", 6) and points == 1 + 6
    got = by_topic(out)
    assert [a.aircraft for a in got[topics.FLEET_AIRCRAFT]].count("uas2") == 6
    assert topics.aircraft_topic("uas2", "state") not in got and got[topics.aircraft_topic("uas1", "state")]
    vehicles = got[topics.MISSION_START][0].settings["live"]["vehicles"]
    assert vehicles["uas2"] == {"link": "sim", "autopilot": None, "agl_m": None}
    assert vehicles["uas1"]["autopilot"] == "ardupilot-copter"
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked
