"""A live fleet (issue 29): K simulated aircraft in real time. A Foxglove WebSocket client written here from
the protocol (subprotocol ``foxglove.sdk.v1``) sees every aircraft's ``/uas/<name>/location`` as it flies and
publishes an operator input that every aircraft then plans on; the recording replays with integrity."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

import pytest
import websockets
from _mission_helpers import walker

from missionlog.cli import main
from missionlog.core.signals import StopFlag
from missionlog.live.fleet import fly_live_fleet
from missionlog.live.flight import LiveOptions
from missionlog.live.vehicle import VehicleSpec
from missionlog.log import iter_mission, topics
from missionlog.log.schemas import FleetStep, FusionMap, MissionStart
from missionlog.mission.fleet import identical_aircraft
from missionlog.readback.fleet import replay_fleet

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01
GOOD = {"kind": "waypoint", "row": 20, "col": 30, "visit": True}


def _spec():
    from missionlog.mission.spec import make_spec

    return make_spec(walker(), planner="fleet_greedy", start="north", rescuer=1, overrides={"max_steps": 400}, seed=2,
                     mode="live", step_seconds=0.03, start_ns=1_700_000_000_000_000_000, ground_speed_m_s=5.0,
                     fleet=True)


async def _client(url: str, seen: dict) -> None:
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        json.loads(await ws.recv())  # serverInfo
        subs: dict[int, str] = {}
        await ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": "/operator/input", "encoding": "json", "schemaName": "missionlog.OperatorInput"}]}))
        published = False
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "advertise":  # the fleet's channels appear with their first message
                    new = [{"id": 100 + ch["id"], "channelId": ch["id"]} for ch in m["channels"]]
                    for ch in m["channels"]:
                        subs[100 + ch["id"]] = ch["topic"]
                        seen.setdefault("schemas", {})[ch["topic"]] = ch["schemaName"]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            assert msg[0] == OP_MESSAGE_DATA
            sub_id, _ = struct.unpack_from("<IQ", msg, 1)
            topic = subs[sub_id]
            got = seen.setdefault("messages", {}).setdefault(topic, [])
            got.append(json.loads(msg[13:]))
            fixes = [len(seen["messages"].get(f"/uas/uas{i}/location", [])) for i in (1, 2)]
            if not published and min(fixes) >= 3:
                await ws.send(bytes([OP_MESSAGE_DATA]) + struct.pack("<I", 1) + json.dumps(GOOD).encode())
                published = True
            if topic == topics.OPERATOR_INPUT and got[-1]["source"] == "live":
                seen["input_step"] = got[-1]["at_step"]  # the input came back logged during this step
            after = seen.get("input_step")
            if (topic == topics.FLEET_STEP and after is not None and got[-1]["step"] > after
                    and got[-1]["decisions"]):
                return  # someone planned on the new map


def test_a_foxglove_client_watches_a_live_fleet_and_steers_it(tmp_path) -> None:
    s = _spec()
    opts = LiveOptions(foxglove=("127.0.0.1", 0), inputs="udp:127.0.0.1:0")
    urls: dict[str, str] = {}
    ready, stop, box = threading.Event(), StopFlag(), {}

    def on_ready(u: dict[str, str]) -> None:
        urls.update(u)
        ready.set()

    def run() -> None:
        try:
            box["result"] = fly_live_fleet(s, identical_aircraft(s, 2, endurance_min=4, swap_min=1), tmp_path / "f.mcap",
                                           opts, stop=stop, on_ready=on_ready)
        except BaseException as exc:  # noqa: BLE001 - surfaced by the test
            box["error"] = exc
            ready.set()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    assert ready.wait(30) and "error" not in box, box.get("error")
    seen: dict = {}
    try:
        asyncio.run(_client(urls["foxglove"], seen))
    finally:
        stop.set("test")
        th.join(30)
    assert "error" not in box, box.get("error")
    assert seen["schemas"]["/uas/uas1/location"] == seen["schemas"]["/uas/uas2/location"] == "foxglove.LocationFix"
    for name in ("uas1", "uas2"):
        fix = seen["messages"][f"/uas/{name}/location"][-1]
        assert -106 < fix["longitude"] < -105 and 39 < fix["latitude"] < 40 and fix["frame_id"] == name
    result, _, why = box["result"]
    assert result.reason == "interrupted" and why == "operator: test"
    msgs = [e.message for e in iter_mission(tmp_path / "f.mcap")]
    start = msgs[0]
    assert isinstance(start, MissionStart) and start.mode == "live" and start.settings["live"]["vehicle"] == "sim"
    maps = [m for m in msgs if isinstance(m, FusionMap)]
    assert len(maps) == 2  # the published waypoint made revision 1, which every aircraft then planned on
    later = [m for m in msgs if isinstance(m, FleetStep) and m.step >= maps[1].applies_from_step and m.decisions]
    assert later and all(d.map_revision == 1 for m in later for d in m.decisions)
    report = replay_fleet(tmp_path / "f.mcap")
    assert report.integrity and report.planner_reproduced is True


def test_a_live_fleet_refuses_what_it_cannot_fly(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _spec()
    mf = identical_aircraft(s, 2)
    from missionlog.core.errors import InputError

    with pytest.raises(InputError, match="--vehicle: a live fleet flies one link per aircraft: give --vehicle NAME="):
        fly_live_fleet(s, mf, tmp_path / "x.mcap", LiveOptions(vehicle=VehicleSpec(kind="mavlink",
                                                                                       device="udpin:127.0.0.1:14550",
                                                                                       scheme="udpin")))
    assert main(["live", "--rescuer", "1", "--aircraft", "2", "--vehicle", "mavlink:udpin:127.0.0.1:14550", "--sensor", "sim",
                 "-o", str(tmp_path / "y.mcap")]) == 2
    assert "--vehicle: a live fleet flies one link per aircraft" in capsys.readouterr().err
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "y.mcap").exists()
