"""The console's own live mission flies a MAVLink fleet (issue 29): ``console --live --fleet F --vehicle
NAME=mavlink:URL`` once per aircraft, two kinematic vehicles behind pymavlink's own MAVLink handling, each on its
own UDP port on 127.0.0.1. One pilot override (LOITER on uas2) takes uas2 alone out; uas1 flies to the end; the
page's ``/api/state`` shows both aircraft (uas2 out); the recording replays. The page cannot name a link."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pytest
from _mission_helpers import by_topic, kinematic_at, when
from starlette.testclient import TestClient

from missionlog.area.scenario import load_scenario
from missionlog.cli import main
from missionlog.cli.console import _live_fleet, _live_spec, parse_live_flags
from missionlog.console.app import build_app
from missionlog.console.session import Console, ConsoleConfig
from missionlog.core.errors import InputError
from missionlog.live.vehicle.kinematic import COPTER_LOITER, KinematicVehicle
from missionlog.log import topics
from missionlog.readback.fleet import replay_fleet
from missionlog.views.fleet_colours import fleet_colour_hex

SC = load_scenario("walker-ranch")
STARTS = {"uas1": "north", "uas2": "west"}


def kinematic(start: str, **kw) -> KinematicVehicle:
    """A kinematic copter on the ground at launch point ``start`` (its own UDP port on 127.0.0.1)."""
    return kinematic_at(start, **{"speed_mps": 150.0, **kw})


def fleet_file(tmp_path: Path) -> Path:
    path = tmp_path / "fleet.json"
    path.write_text(json.dumps([{"name": n, "start": s, "endurance_min": 30.0, "sorties": 1}
                                for n, s in STARTS.items()]))
    return path


def live_flags(tmp_path: Path, ports: dict[str, int], steps: int) -> list[str]:
    return ["--planner", "fleet_greedy", "--seed", "5", "--fleet", str(fleet_file(tmp_path)), "--ground-speed", "5",
            "--set", f"max_steps={steps}", "--takeoff", "--link-timeout", "5", "--leg-timeout", "5",
            "--link-lost", "1.5", *[a for n, p in ports.items() for a in ("--vehicle", f"{n}=mavlink:udpout:127.0.0.1:{p}")],
            "-o", str(tmp_path / "console-fleet.mcap")]


def console_of(flags: list[str]) -> Console:
    """The console ``missionlog console --live FLAGS`` builds (cli/console.py's own steps)."""
    live = parse_live_flags(flags, argparse.Namespace(scenario="walker-ranch", rescuer=None))
    spec = _live_spec(live, SC)
    mfleet, flown = _live_fleet(live, spec)
    return Console(ConsoleConfig(scenario=SC, live_spec=spec, live_output=Path(live.output), live_fleet=mfleet,
                                 live_flown=flown))


def _wait(cond, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def test_the_console_flies_two_vehicles_and_one_pilot_override_leaves_the_other_flying(tmp_path: Path) -> None:
    steps = 12
    with kinematic("north") as v1, kinematic("west") as v2:
        ports = {"uas1": v1.port, "uas2": v2.port}
        console = console_of(live_flags(tmp_path, ports, steps))
        when(lambda: v2.setpoints >= 8, lambda: v2.pilot_mode(COPTER_LOITER))  # launch cell + 7 legs
        with TestClient(build_app(console), base_url="http://127.0.0.1") as client:
            _wait(lambda: console.live.done.is_set())
            state = client.get("/api/state").json()
            with client.websocket_connect("ws://127.0.0.1/ws") as ws:
                frames = []
                while not frames or frames[-1]["topic"] != "/console/synced":
                    frames.append(json.loads(ws.receive_text()))
        v1_points, v1_modes = v1.setpoints, list(v1.modes_commanded)
        time.sleep(0.3)
        assert v2.snapshot().custom_mode == COPTER_LOITER  # the pilot's, left alone
    assert console.live.error is None and console.live.result.reason == "max_steps"
    assert v1_points == 1 + steps and v1_modes[-1] == COPTER_LOITER  # uas1 flew to the end, then held
    shown = {a["name"]: a for a in state["fleet"]}
    assert list(shown) == ["uas1", "uas2"] and shown["uas2"]["status"] == "out"
    assert shown["uas1"]["step"] == steps - 1 and shown["uas2"]["step"] < steps - 1
    assert [shown[n]["colour"] for n in STARTS] == [fleet_colour_hex(0), fleet_colour_hex(1)]
    snap = [f["data"] for f in frames if f["topic"] == "/console/fleet"][-1]["aircraft"]
    assert [a["name"] for a in snap] == ["uas1", "uas2"] and all(a["sortie"] == 1 and a["paths"] for a in snap)
    out = tmp_path / "console-fleet.mcap"
    got = by_topic(out)
    outs = [e for e in got[topics.FLEET_SORTIE] if e.kind == "out"]
    assert [e.aircraft for e in outs] == ["uas2"] and outs[0].step == shown["uas2"]["step"] + 1
    st2 = got[topics.aircraft_topic("uas2", "state")]
    assert any("pilot: mode changed to LOITER" in (m.event or "") for m in st2)
    assert [m.end_result for m in st2 if m.end_result] == ["nothing sent: the pilot has control"]
    live = got[topics.MISSION_START][0].settings["live"]
    assert live["inputs"] == "console" and live["vehicle"] == "fleet"
    assert {n: v["link"] for n, v in live["vehicles"].items()} == {
        n: f"mavlink:udpout:127.0.0.1:{p}" for n, p in ports.items()}
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked
    assert main(["replay", str(out), "--strict"]) == 0


def test_a_link_that_does_not_answer_is_refused_before_anything_is_recorded(tmp_path: Path) -> None:
    with kinematic("north") as v1:
        flags = live_flags(tmp_path, {"uas1": v1.port, "uas2": 9}, 5)  # nobody on udp port 9
        flags[flags.index("--link-timeout") + 1] = "1"
        with pytest.raises(InputError, match="uas2"):
            console_of(flags)
    assert not (tmp_path / "console-fleet.mcap").exists() and not (tmp_path / "console-fleet.mcap.part").exists()


@pytest.mark.parametrize(("extra", "words"), [
    (["--vehicle", "mavlink:udpout:127.0.0.1:14561"], "--vehicle: the console flies MAVLink aircraft as a fleet"),
    (["--aircraft", "2", "--takeoff"], "--takeoff is only for aircraft flown on MAVLink"),
    (["--aircraft", "2", "--vehicle", "uas1=mavlink:udpout:127.0.0.1:14561"], "'uas2' of the fleet has no --vehicle"),
    (["--aircraft", "2", "--vehicle", "uas1=mavlink:udpout:127.0.0.1:14561", "--vehicle",
      "uas2=mavlink:udpout:127.0.0.1:14561"], "on one link"),
    (["--aircraft", "2", "--vehicle", "uas1=mavlink:udpout:127.0.0.1:14561", "--vehicle",
      "uas2=mavlink:udpout:127.0.0.1:14562"], "both hover over launch cell"),
])
def test_bad_fleet_flags_are_one_line_and_exit_2(tmp_path: Path, capsys, extra: list[str], words: str) -> None:
    out = tmp_path / "x.mcap"
    code = main(["console", "--port", "0", "--live", "--start", "north", *extra, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and words in err and "\n" not in err and "Traceback" not in err, err
    assert not out.exists() and not Path(str(out) + ".part").exists()


def test_the_page_cannot_point_the_console_at_a_link(tmp_path: Path) -> None:
    console = Console(ConsoleConfig(scenario=SC, rescuer=1, record_dir=tmp_path))
    with TestClient(build_app(console), base_url="http://127.0.0.1") as client:
        for body in ({"aircraft": 2, "vehicles": {"uas1": "mavlink:udpout:127.0.0.1:14561"}},
                     {"aircraft": 2, "vehicle": "uas1=mavlink:udpout:127.0.0.1:14561"}):
            bad = client.post("/api/mission", json=body)
            assert bad.status_code == 422, bad.json()
        assert client.get("/api/state").json().get("mission_running") in (None, False)
    assert not list(tmp_path.glob("*.mcap*"))


class _Http:
    """A plain HTTP client for a console served on a real port (status, JSON body)."""

    def __init__(self, url: str) -> None:
        import http.client

        host, port = url.removeprefix("http://").rsplit(":", 1)
        self._conn = http.client.HTTPConnection(host, int(port), timeout=30)

    def get(self, path: str) -> dict:
        self._conn.request("GET", path)
        return json.loads(self._conn.getresponse().read())


def _attached(tmp_path: Path, flags: list[str], watch) -> tuple[int, dict, list[dict]]:
    """``missionlog live FLAGS --console URL`` against a planning console on a real port: (exit code, the
    --json summary, the console's ``/api/state`` while the fleet flew)."""
    import contextlib
    import io
    import threading

    from missionlog.console.server import serve_in_thread

    server = serve_in_thread(build_app(Console(ConsoleConfig(scenario=SC, rescuer=2))))
    box: dict = {}
    buf = io.StringIO()

    def fly() -> None:
        with contextlib.redirect_stdout(buf):
            box["code"] = main(["live", "--scenario", "walker-ranch", "--start", "north", *flags,
                                "--console", server.url, "--json"])

    states: list[dict] = []
    th = threading.Thread(target=fly, daemon=True)
    try:
        http = _Http(server.url)
        th.start()
        watch()
        deadline = time.monotonic() + 90
        while th.is_alive() and time.monotonic() < deadline:
            states.append(http.get("/api/state"))
            time.sleep(0.05)
        th.join(5)
        assert not th.is_alive(), "the attached fleet did not end"
    finally:
        server.stop()
    return box["code"], json.loads(buf.getvalue()), states


def test_a_simulated_fleet_attaches_to_a_running_console(tmp_path: Path) -> None:
    out = tmp_path / "attached.mcap"
    code, summary, states = _attached(tmp_path, ["--aircraft", "2", "--planner", "fleet_greedy", "--seed", "2",
                                                 "--step-seconds", "0.05", "--set", "max_steps=20", "--record-timing",
                                                 "-o", str(out)],
                                      lambda: None)
    assert code == 0 and (summary["reason"], summary["steps"]) == ("max_steps", 20)
    live = [s for s in states if s["mode"] == "live" and s["fleet"]]
    assert live and [a["name"] for a in live[-1]["fleet"]] == ["uas1", "uas2"]
    assert all(a["sortie"] == 1 for a in live[-1]["fleet"])
    assert replay_fleet(out).integrity
    assert by_topic(out)[topics.MISSION_START][0].settings["live"]["inputs"] == "console"
    assert [t.step for t in by_topic(out)[topics.TIMING]] == list(range(20))  # --record-timing, attached


def test_a_flown_fleet_attaches_and_one_pilot_override_leaves_the_other_flying(tmp_path: Path) -> None:
    out = tmp_path / "attached-flown.mcap"
    with kinematic("north") as v1, kinematic("west") as v2:
        ports = {"uas1": v1.port, "uas2": v2.port}
        flags = live_flags(tmp_path, ports, 12)
        flags[flags.index("-o") + 1] = str(out)
        code, summary, states = _attached(tmp_path, flags, lambda: when(
            lambda: v2.setpoints >= 8, lambda: v2.pilot_mode(COPTER_LOITER)))
        v1_points = v1.setpoints
    assert code == 0 and (summary["reason"], summary["steps"]) == ("max_steps", 12)
    flown = {e["aircraft"]: e for e in summary["flown"]}
    assert flown["uas1"]["out_step"] is None and flown["uas2"]["out_step"] is not None
    assert flown["uas2"]["end_action"]["result"] == "nothing sent: the pilot has control"
    assert v1_points == 1 + 12
    shown = [{a["name"]: a["status"] for a in s["fleet"]} for s in states if s["mode"] == "live" and s["fleet"]]
    assert any(s == {"uas1": "searching", "uas2": "out"} for s in shown), shown[-3:]
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked


def test_stopping_the_console_ends_a_flown_fleet_interrupted_and_both_hold(tmp_path: Path) -> None:
    with kinematic("north") as v1, kinematic("west") as v2:
        console = console_of(live_flags(tmp_path, {"uas1": v1.port, "uas2": v2.port}, 60))
        with TestClient(build_app(console), base_url="http://127.0.0.1"):
            _wait(lambda: v1.setpoints >= 4)
            console.close()  # what Ctrl-C does: the step in flight, then the recording is finished
        modes = (list(v1.modes_commanded), list(v2.modes_commanded))
    result = console.live.result
    assert result.reason == "interrupted" and result.steps < 60
    assert modes[0][-1] == COPTER_LOITER and modes[1][-1] == COPTER_LOITER  # --on-end hold, each aircraft
    out = tmp_path / "console-fleet.mcap"
    got = by_topic(out)
    assert not [e for e in got.get(topics.FLEET_SORTIE, []) if e.kind == "out"]  # a stop takes nobody out
    ended = [m.end_cause for n in STARTS for m in got[topics.aircraft_topic(n, "state")] if m.end_cause]
    assert ended == ["operator: console stopped"] * 2
    assert replay_fleet(out).integrity


def test_console_live_flies_a_simulated_fleet(tmp_path: Path) -> None:
    out = tmp_path / "sim-fleet.mcap"
    console = console_of(["--aircraft", "2", "--planner", "fleet_greedy", "--seed", "4", "--step-seconds", "0.05",
                          "--set", "max_steps=8", "-o", str(out)])
    with TestClient(build_app(console), base_url="http://127.0.0.1") as client:
        _wait(lambda: console.live.done.is_set())
        state = client.get("/api/state").json()
    assert console.live.result.reason == "max_steps" and console.live.result.steps == 8
    assert [a["name"] for a in state["fleet"]] == ["uas1", "uas2"] and all(a["step"] == 7 for a in state["fleet"])
    assert by_topic(out)[topics.MISSION_START][0].settings["live"] == {"vehicle": "sim", "sensor": "sim",
                                                                       "inputs": "console"}
    assert replay_fleet(out).integrity
