"""The console and a fleet (issue 29), in process (Starlette's TestClient): a fleet recording's replay frames show
every aircraft (name, colour, sortie, battery, cell, paths) as logged; POST /api/mission flies a simulated fleet
(``"aircraft": K`` or a ``"fleet"`` object), shown live and recorded as a replayable fleet recording."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from _mission_helpers import SORTIE_FLEET, fleet_recording
from starlette.testclient import TestClient

from missionlog.area.scenario import load_scenario
from missionlog.console.app import build_app
from missionlog.console.fleet_view import FLEET_TOPIC
from missionlog.console.session import Console, ConsoleConfig
from missionlog.readback.fleet import load_fleet, replay_fleet
from missionlog.views.fleet_colours import fleet_colour_hex

FLEET = SORTIE_FLEET


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("walker-ranch")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fleet_recording(tmp_path_factory.mktemp("fleet"))


def _client(console: Console) -> TestClient:
    return TestClient(build_app(console), base_url="http://127.0.0.1")


def _wait(cond, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def _fleet_frame(frames: list[dict]) -> dict:
    got = [f["data"] for f in frames if f["topic"] == FLEET_TOPIC]
    assert len(got) == 1
    return got[0]


def test_replay_frames_show_every_aircraft_as_logged(scenario, recording: Path) -> None:
    lf = load_fleet(recording)
    with _client(Console(ConsoleConfig(scenario=scenario, recordings=[recording]))) as client:
        summary = client.get("/api/scenario").json()["recordings"][0]
        assert summary["aircraft"] == ["alpha", "bravo"] and summary["steps"] == lf.n_steps
        for k in (0, 17, lf.n_steps - 1):
            frames = client.get(f"/api/recordings/0/frames?step={k}").json()
            assert [f["data"]["cells"] for f in frames if f["topic"] == "/console/path"] == [[]]  # no single path
            shown = _fleet_frame(frames)["aircraft"]
            assert [a["name"] for a in shown] == ["alpha", "bravo"]
            for i, (a, plan) in enumerate(zip(shown, lf.fleet.aircraft, strict=True)):
                assert a["colour"] == fleet_colour_hex(i) and a["index"] == i
                mine = [m for t in sorted(lf.aircraft) if t <= k for m in lf.aircraft[t] if m.aircraft == plan.name]
                last = mine[-1]
                assert (a["step"], a["cell"], a["sortie"]) == (last.step, [last.robot_row, last.robot_col], last.sortie)
                events = [e for t in sorted(lf.sorties) if t <= k for e in lf.sorties[t] if e.aircraft == plan.name]
                battery = events[-1].battery if events and events[-1].step == k and last.step <= k else last.battery
                assert a["battery"] == battery
                assert len(a["paths"]) == last.sortie
                for s, path in enumerate(a["paths"], start=1):
                    assert path[0] == [plan.start[0], plan.start[1]]  # every sortie from its launch cell
                    assert path[1:] == [[m.robot_row, m.robot_col] for m in mine if m.sortie == s]
        assert colour_distinct(shown)


def colour_distinct(shown: list[dict]) -> bool:
    return len({a["colour"] for a in shown}) == len(shown)


def test_the_page_flies_a_simulated_fleet(scenario, tmp_path: Path) -> None:
    console = Console(ConsoleConfig(scenario=scenario, rescuer=1, record_dir=tmp_path))
    with _client(console) as client:
        bad = client.post("/api/mission", json={"aircraft": 0})
        assert bad.status_code == 422 and bad.json()["error"].startswith("aircraft:")
        bad = client.post("/api/mission", json={"fleet": [{"name": "a", "endurance_min": 4, "speed_m_s": 0}]})
        assert bad.status_code == 422 and bad.json()["error"].startswith("fleet[0].speed_m_s: must be > 0"), bad.json()
        bad = client.post("/api/mission", json={"swap_min": 1})
        assert bad.status_code == 422 and bad.json()["error"].startswith("endurance_min: only with aircraft")
        bad = client.post("/api/mission", json={"aircraft": 2, "endurance_min": 2, "takeoff_landing_min": 2})
        assert bad.status_code == 422 and bad.json()["error"].startswith("takeoff_landing_min: 2 min leaves no flight")
        started = client.post("/api/mission", json={"aircraft": 2, "endurance_min": 2.5, "swap_min": 0.5,
                                                     "takeoff_landing_min": 0.5, "planner": "fleet_greedy",
                                                     "step_seconds": 0.05, "seed": 3})
        assert started.status_code == 200, started.json()
        assert started.json()["aircraft"] == ["uas1", "uas2"] and started.json()["planner"] == "fleet_greedy"
        _wait(lambda: (client.get("/api/state").json()["step"] or 0) >= 12)
        state = client.get("/api/state").json()
        assert [a["name"] for a in state["fleet"]] == ["uas1", "uas2"]
        assert all(a["step"] is not None and a["sortie"] >= 1 for a in state["fleet"])
        with client.websocket_connect("ws://127.0.0.1/ws") as ws:
            frames = []
            while not frames or frames[-1]["topic"] != "/console/synced":
                frames.append(json.loads(ws.receive_text()))
        snap = _fleet_frame(frames)["aircraft"]
        assert [a["colour"] for a in snap] == [fleet_colour_hex(0), fleet_colour_hex(1)]
        assert all(a["paths"] and a["paths"][-1][-1] == a["cell"] for a in snap)
        console.close()
    out = tmp_path / started.json()["output"]
    lf = load_fleet(out)
    assert lf.start.settings["live"]["inputs"] == "console" and lf.n_steps >= 12
    assert [a.name for a in lf.fleet.aircraft] == ["uas1", "uas2"]
    # flight time at 5 m/s, not the page's 0.05 s pacing (which made a 2-minute battery 2,400 cells)
    assert [a.speed_m_s for a in lf.fleet.aircraft] == [5.0, 5.0]
    assert [a.takeoff_landing_min for a in lf.fleet.aircraft] == [0.5, 0.5]  # 2 minutes of cells a battery
    assert lf.fleet.aircraft[0].endurance_steps == int(2 * 60 * 5 / scenario.ground_cell_size_m)
    assert any(len(p) > 1 for a in snap for p in a["paths"])
    report = replay_fleet(out)
    assert report.integrity
