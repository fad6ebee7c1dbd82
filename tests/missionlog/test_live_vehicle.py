"""Live flights against a vehicle side the project does not write: pymavlink's own MAVLink handling
driven by a small kinematic model (missionlog.live.vehicle.kinematic), over UDP on 127.0.0.1 with
ephemeral ports. Each test flies in seconds (fast vehicle, short timeouts)."""

from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pybase64
import pytest
from _mission_helpers import by_topic, when
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from missionlog.area.scenario import load_scenario
from missionlog.cli import main
from missionlog.core.signals import StopFlag
from missionlog.live.detections import Calibration
from missionlog.live.flight import LiveOptions, fly_live, live_overrides
from missionlog.live.vehicle import FlightSettings, Terrain, parse_vehicle
from missionlog.live.vehicle.kinematic import COPTER_LOITER, PX4_POSCTL, KinematicVehicle
from missionlog.log import iter_mission, topics
from missionlog.log.schemas import (
    LocationFix,
    MavlinkFrame,
    MissionOutcome,
    UasObservation,
    UasState,
)
from missionlog.mission.spec import make_spec
from missionlog.readback.replan import replan
from missionlog.readback.replay import replay

SC = load_scenario("walker-ranch")
TER = Terrain.of(SC)
START = SC.start("north")
CELLS = Path(__file__).resolve().parents[2] / "missionlog" / "scenarios" / "walker-ranch" / "cells.csv"


def _ground_from_csv() -> dict[tuple[int, int], tuple[float, float, float]]:
    """(lat, lon, elevation) per cell, read straight from cells.csv (an independent reader)."""
    out = {}
    with CELLS.open() as fh:
        header = fh.readline().strip().split(",")
        i_r, i_c, i_lon, i_lat, i_el = (header.index(k) for k in ("row", "col", "lon", "lat", "elevation_m"))
        for line in fh:
            f = line.strip().split(",")
            out[(int(f[i_r]), int(f[i_c]))] = (float(f[i_lat]), float(f[i_lon]), float(f[i_el]))
    return out


GROUND = _ground_from_csv()


def vehicle(autopilot: str = "ardupilot", *, airborne: bool = False, **kw) -> KinematicVehicle:
    lat, lon, elev = GROUND[START]
    args = dict(speed_mps=2000.0, climb_mps=2000.0, rate_hz=50.0)
    args.update(kw)
    return KinematicVehicle(lat=lat, lon=lon, ground_amsl_m=elev, autopilot=autopilot,
                            airborne_agl_m=60.0 if airborne else None, **args)


def spec(steps: int = 30, planner: str = "lawnmower", seed: int = 3, sensor: str = "sim"):
    return make_spec(SC, planner=planner, start="north", overrides=live_overrides({"max_steps": steps}, sensor),
                     seed=seed, mode="live",
                     step_seconds=1.0, start_ns=1_700_000_000_000_000_000)


def opts(v: KinematicVehicle, **kw) -> LiveOptions:
    flight = kw.pop("flight", FlightSettings(takeoff=True, link_timeout_s=5.0, leg_timeout_s=5.0, link_lost_s=1.5))
    base = dict(vehicle=parse_vehicle(f"mavlink:udpout:127.0.0.1:{v.port}"), flight=flight, sensor="sim",
                inputs="udp:127.0.0.1:0")
    base.update(kw)
    return LiveOptions(**base)




def decode(frames: list[MavlinkFrame]) -> list:
    """The frames' bytes parsed again by pymavlink's own parser (a second reader)."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    out = []
    for f in frames:
        out += mav.parse_buffer(pybase64.b64decode(f.data_b64)) or []
    return out


# --- a full flight -----------------------------------------------------------------------------------
def test_takeoff_and_a_30_step_flight_at_the_mission_height_above_the_ground(tmp_path):
    out = tmp_path / "fly.mcap"
    with vehicle() as v:
        res = fly_live(spec(30), out, opts(v))
        received = Counter(v.received)
    assert (res.mission.reason, res.mission.steps, res.interruption) == ("max_steps", 30, None)
    assert res.legs == 30 and res.timeouts == 0
    assert not Path(str(out) + ".part").exists()
    got = by_topic(out)
    assert len(got[topics.PLANNER_STEP]) == 30 and isinstance(got[topics.MISSION_OUTCOME][0], MissionOutcome)
    # The vehicle took the documented ArduPilot sequence: mode, arm, take-off, then position targets.
    assert received["COMMAND_LONG"] >= 3 and received["SET_POSITION_TARGET_GLOBAL_INT"] == 31  # launch cell + 30
    # Each fix on /uas/location is where the vehicle reported itself: at the cell's centre, 60 m above
    # the cell's ground (cells.csv elevation_m), not above the launch point.
    obs = got[topics.UAS_OBSERVATION]
    fixes = got[topics.UAS_LOCATION]
    assert len(fixes) == 30 and all(isinstance(f, LocationFix) for f in fixes)
    for o, f in zip(obs, fixes, strict=True):
        lat, lon, elev = GROUND[(o.robot_row, o.robot_col)]
        assert f.altitude == pytest.approx(elev + 60.0, abs=5.0)
        assert math.hypot((f.latitude - lat) * 111_320, (f.longitude - lon) * 85_300) < 20.0
    spread = max(f.altitude for f in fixes) - min(f.altitude for f in fixes)
    assert spread > 10.0  # the terrain varies along the path: the altitude follows it
    # What we sent, re-read from /mavlink/out by pymavlink: the targets in the AMSL frame.
    sent = [m for m in decode(got[topics.MAVLINK_OUT]) if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"]
    assert len(sent) == 31 and all(m.coordinate_frame == 5 for m in sent)
    for m, o in zip(sent[1:], obs, strict=True):
        lat, lon, elev = GROUND[(o.robot_row, o.robot_col)]
        assert (m.lat_int, m.lon_int) == (round(lat * 1e7), round(lon * 1e7))
        assert m.alt == pytest.approx(elev + 60.0, abs=0.01)
    heard = Counter(m.get_type() for m in decode(got[topics.MAVLINK_IN]))
    assert heard["HEARTBEAT"] > 0 and heard["GLOBAL_POSITION_INT"] > 30 and heard["COMMAND_ACK"] >= 3
    states = got[topics.UAS_STATE]
    assert all(isinstance(s, UasState) for s in states)
    legs = [s for s in states if s.target_row is not None and s.step >= 0]
    assert len(legs) == 30 and all(s.arrived and not s.timed_out for s in legs)
    assert all(s.mode == "GUIDED" and s.armed and s.battery_pct > 25 for s in legs)
    assert any("takeoff" in (s.event or "") for s in states)
    start = got[topics.MISSION_START][0]
    assert start.settings["live"]["vehicle"].startswith("mavlink:udpout:127.0.0.1:")
    assert start.settings["live"]["autopilot"] == "ardupilot-copter" and start.settings["live"]["agl_m"] == 60.0
    # Replay with no vehicle attached rebuilds every map, step and belief from the log.
    report = replay(out)
    assert report.identical and report.steps == 30 and report.outcome_checked


def test_a_leg_that_times_out_is_logged_and_the_flight_goes_on_from_where_the_vehicle_is(tmp_path):
    out = tmp_path / "slow.mcap"
    flight = FlightSettings(takeoff=True, link_timeout_s=5.0, leg_timeout_s=0.4, link_lost_s=1.5)
    with vehicle(speed_mps=60.0) as v:  # 77 m cells: a leg takes about 1.3 s, more than the 0.4 s allowed
        res = fly_live(spec(4), out, opts(v, flight=flight))
    assert res.mission.reason == "max_steps" and res.mission.steps == 4 and res.timeouts >= 3
    got = by_topic(out)
    legs = [s for s in got[topics.UAS_STATE] if s.target_row is not None and s.step >= 0]
    assert all(s.timed_out and not s.arrived and s.distance_m > 10 for s in legs[:3])
    assert any("timeout after" in (s.event or "") for s in got[topics.UAS_STATE])
    # Each step's cell is where the vehicle was (one grid move at most), not where it was sent.
    steps, obs = got[topics.PLANNER_STEP], got[topics.UAS_OBSERVATION]
    cells = [(steps[0].robot_row, steps[0].robot_col)] + [(o.robot_row, o.robot_col) for o in obs]
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(cells, cells[1:], strict=False))
    assert replay(out).identical


def test_a_tcp_link_flies_too(tmp_path):
    """SITL's usual link: the vehicle listens on TCP, missionlog connects (tcp:HOST:PORT)."""
    with vehicle(device="tcpin:127.0.0.1:0") as v:
        o = opts(v, vehicle=parse_vehicle(f"mavlink:tcp:127.0.0.1:{v.port}"))
        res = fly_live(spec(3), tmp_path / "tcp.mcap", o)
    assert (res.mission.reason, res.legs, res.interruption) == ("max_steps", 3, None)
    assert topics.SIM_TRUTH in by_topic(tmp_path / "tcp.mcap")  # --sensor sim: a simulated target


def test_the_operator_stop_ends_a_flight_interrupted(tmp_path):
    out = tmp_path / "stop.mcap"
    flag = StopFlag()
    with vehicle(speed_mps=300.0) as v:
        when(lambda: v.setpoints >= 5, lambda: flag.set("SIGINT"))
        res = fly_live(spec(30), out, opts(v), stop=flag)
    assert res.mission.reason == "interrupted" and res.mission.steps < 30
    assert by_topic(out)[topics.MISSION_OUTCOME][0].reason == "interrupted"


def test_px4_offboard_streams_setpoints_and_flies(tmp_path):
    out = tmp_path / "px4.mcap"
    with vehicle("px4") as v:
        res = fly_live(spec(6), out, opts(v))
        sp = v.setpoints
        mode = v.snapshot().custom_mode
    assert res.mission.reason == "max_steps" and res.mission.steps == 6 and res.interruption is None
    assert sp > 7  # re-sent at 5 Hz on top of one per leg (PX4 leaves OFFBOARD without a stream)
    assert mode == (4 << 16) | (3 << 24)  # the end of the search: --on-end hold, PX4's HOLD (AUTO.LOITER)
    states = [s for s in by_topic(out)[topics.UAS_STATE] if s.target_row is not None and s.step >= 0]
    assert len(states) == 6 and all(s.mode == "OFFBOARD" for s in states)


# --- the pilot, the battery, the link ----------------------------------------------------------------
def _interrupted(out: Path, res, words: str) -> None:
    assert res.mission.reason == "interrupted" and words in (res.interruption or "")
    assert out.is_file() and not Path(str(out) + ".part").exists()
    got = by_topic(out)
    oc = got[topics.MISSION_OUTCOME][0]
    assert oc.reason == "interrupted" and oc.steps == res.mission.steps
    assert any(words in (s.event or "") for s in got[topics.UAS_STATE])


@pytest.mark.parametrize(("autopilot", "mode", "name"), [("ardupilot", COPTER_LOITER, "LOITER"),
                                                       ("px4", PX4_POSCTL, "POSCTL")])
def test_a_pilot_mode_change_stops_commanding_and_ends_interrupted(tmp_path, autopilot, mode, name):
    out = tmp_path / "pilot.mcap"
    with vehicle(autopilot) as v:
        when(lambda: v.setpoints >= 12, lambda: v.pilot_mode(mode))
        res = fly_live(spec(30), out, opts(v))
        time.sleep(0.3)
        after = v.setpoints
        time.sleep(0.5)
        assert v.setpoints == after  # nothing more was commanded (PX4: the setpoint stream stopped too)
        assert v.snapshot().custom_mode == mode  # and the pilot's mode was left alone
    _interrupted(out, res, f"pilot: mode changed to {name}")
    assert 1 <= res.mission.steps < 30


def test_low_battery_stops_the_mission(tmp_path):
    out = tmp_path / "battery.mcap"
    with vehicle() as v:
        when(lambda: v.setpoints >= 6, lambda: v.set_battery(20.0))
        res = fly_live(spec(30), out, opts(v))
    _interrupted(out, res, "battery: 20% < --min-battery 25%")


def test_link_loss_mid_flight_ends_interrupted_with_the_recording_closed(tmp_path):
    out = tmp_path / "link.mcap"
    with vehicle() as v:
        when(lambda: v.setpoints >= 6, v.silence)
        res = fly_live(spec(30), out, opts(v))
    _interrupted(out, res, "link lost: no HEARTBEAT for 1.5 s")
    assert res.mission.steps < 30


def test_garbage_bytes_on_the_link_are_counted_and_the_flight_goes_on(tmp_path):
    out = tmp_path / "noise.mcap"
    rng = np.random.default_rng(5)
    with vehicle() as v:
        stop = threading.Event()

        def noise() -> None:  # bursts of noise once the flight is under way, as on a poor radio link
            while not stop.is_set():
                if v.setpoints >= 2:
                    v.send_garbage(24, rng)
                time.sleep(0.04)
        th = threading.Thread(target=noise, daemon=True)
        th.start()
        try:
            res = fly_live(spec(10), out, opts(v))
        finally:
            stop.set()
            th.join()
    assert (res.mission.reason, res.mission.steps, res.interruption) == ("max_steps", 10, None)
    got = by_topic(out)
    assert max(s.frames_bad for s in got[topics.UAS_STATE]) > 0
    assert any(f.msg_name == "BAD_DATA" and f.msg_id is None for f in got[topics.MAVLINK_IN])


# --- live detections ---------------------------------------------------------------------------------
def test_detections_over_udp_end_the_search_and_bad_reports_are_logged_rejected(tmp_path):
    out = tmp_path / "det.mcap"
    urls: dict[str, str] = {}
    bad = ['not json', '{"kind": "direction", "dir": "NE", "confidence": 0.6}',
           '{"kind": "detection", "confidence": 1.5}', '{"kind": "sighting"}']
    with vehicle() as v:
        def send(lines: list[str]) -> None:
            host, port = urls["detections"].removeprefix("udp:").rsplit(":", 1)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto("\n".join(lines).encode(), (host, int(port)))
        when(lambda: v.setpoints >= 4 and "detections" in urls, lambda: send(bad + ['{"kind": "clear"}']))
        when(lambda: v.setpoints >= 9, lambda: send(['{"kind": "detection", "confidence": 0.82, "source": "cam0"}']))
        res = fly_live(spec(30, sensor="detections"), out, opts(v, sensor="detections", detections="udp:127.0.0.1:0", clear_after_s=0.05),
                       on_ready=urls.update)
    assert res.mission.reason == "found" and res.mission.found and 5 <= res.mission.steps < 30
    got = by_topic(out)
    assert topics.SIM_TRUTH not in got  # a real sensor: no simulated target
    observations: list[UasObservation] = got[topics.UAS_OBSERVATION]
    assert observations[-1].observation == 1 and observations[-1].source == "detections"
    reports = [r for o in observations for r in (o.reports or [])]
    rejected = {r.raw.get("unparsed_line", r.raw.get("kind")): r.rejection_reason for r in reports if not r.accepted}
    assert rejected["not json"].startswith("line: not JSON")
    assert rejected["direction"] == "dir: unknown direction 'NE'; the planner senses N, E, S or W"
    assert rejected["detection"] == "confidence: must be in [0, 1], got 1.5"
    assert rejected["sighting"].startswith("kind: 'sighting' is not")
    found = [r for r in observations[-1].reports if r.accepted]
    assert found[0].raw == {"kind": "detection", "confidence": 0.82, "source": "cam0"}
    assert found[0].confidence_bin == "high" and found[0].source.startswith("udp:")
    # Steps without a report count as clear after --clear-after.
    assert all(o.observation == 0 for o in observations[:-1])
    assert any(r.source == "clear-after" for o in observations[:-1] for r in o.reports)
    # Replay and a counterfactual re-plan need no vehicle: the log holds the path and the reports.
    assert replay(out).identical
    rp = replan(out, tmp_path / "greedy.mcap", planner="greedy")
    assert rp.mode == "counterfactual" and rp.agreement["steps"] == res.mission.steps
    assert replay(tmp_path / "greedy.mcap").identical


def test_a_detection_the_belief_rules_out_is_rejected_not_fatal(tmp_path):
    """A "found" in the launch cell (searched, so ruled out) is logged rejected; the step counts as none."""
    det = tmp_path / "reports.jsonl"
    det.write_text("\n".join(['{"kind": "clear"}', '{"kind": "clear"}', '{"kind": "direction", "dir": "S", "confidence": 0.9}',
                              '{"kind": "direction", "dir": "N", "confidence": 0.2}']) + "\n")
    out = tmp_path / "file.mcap"
    s = make_spec(SC, planner="lawnmower", start="north", overrides={"max_steps": 6}, seed=1, mode="live",
                  step_seconds=0.01, start_ns=0)
    res = fly_live(s, out, LiveOptions(sensor="detections", detections=str(det), inputs="udp:127.0.0.1:0"))
    assert res.mission.steps == 6 and res.mission.reason == "max_steps"
    obs = by_topic(out)[topics.UAS_OBSERVATION]
    assert [o.observation for o in obs][:4] == [0, 0, 4, 0]  # S medium-high -> south; N low -> none
    assert obs[3].reports[0].confidence_bin == "low" and obs[3].reports[0].accepted


def test_calibration_is_settable_and_bad_calibration_is_exit_2(tmp_path, capsys):
    cal = Calibration.model_validate({"bins": [0.2, 0.5], "detection": {"low": "none", "medium": "found",
                                                                        "high": "found"}})
    from missionlog.live.detections import ReportLine, judge_report
    r = judge_report(ReportLine("stdin", 1, 0, '{"kind": "detection", "confidence": 0.3}'), cal)
    assert r.accepted and r.confidence_bin == "medium" and r.observation == 1
    assert judge_report(ReportLine("stdin", 1, 0, '{"kind": "detection", "confidence": 0.3}'),
                        Calibration()).observation == 0
    bad = tmp_path / "cal.json"
    bad.write_text(json.dumps({"bins": [0.7, 0.4]}))
    rc = main(["live", "--calibration", str(bad), "--sensor", "detections", "--detections", "udp:0",
               "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("missionlog live: error: --calibration: bins:")
    assert not list(tmp_path.glob("x.mcap*"))


# --- bad input before the mission ----------------------------------------------------------------------
@pytest.mark.parametrize(("argv", "start"), [
    (["--vehicle", "mavlink:udp"], "--vehicle: 'udp' is not a connection string"),
    (["--vehicle", "mavlink:tcp:127.0.0.1:99999"], "--vehicle: port 99999"),
    (["--vehicle", "serial"], "--vehicle: 'serial' is neither 'sim' nor 'mavlink:URL'"),
    (["--vehicle", "mavlink:/dev/ttyUSB0,fast"], "--vehicle: baud rate 'fast'"),
    (["--agl", "500"], "--agl: 500 m is above 120 m"),
    (["--agl", "nan"], "--agl: must be a finite number"),
    (["--clear-after", "-1"], "--clear-after: must be a finite number >= 0"),
    (["--sensor", "detections"], "--inputs: stdin carries the detections"),
    (["--detections", "/nonexistent/x", "--sensor", "detections", "--inputs", "udp:0"], "--detections: '/nonexistent/x'"),
    (["--foxglove", "host:port"], "--foxglove: 'host:port' must be [HOST:]PORT"),
    (["--inputs", "udp:70000"], "--inputs: 'udp:70000' needs a UDP port"),
])
def test_bad_flags_are_one_line_and_exit_2_with_no_file(tmp_path, capsys, argv, start):
    rc = main(["live", *argv, "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"missionlog live: error: {start}"), err[0]
    assert not list(tmp_path.glob("x.mcap*"))


def test_a_vehicle_that_never_answers_is_exit_2_after_the_link_timeout(tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as quiet:  # bound, never answers
        quiet.bind(("127.0.0.1", 0))
        port = quiet.getsockname()[1]
        t0 = time.monotonic()
        rc = main(["live", "--vehicle", f"mavlink:udpout:127.0.0.1:{port}", "--link-timeout", "0.5",
                   "--detections", "udp:0", "-o", str(tmp_path / "x.mcap")])
        took = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and 0.4 < took < 10
    assert err[0].startswith(f"missionlog live: error: --vehicle: no HEARTBEAT from mavlink:udpout:127.0.0.1:{port} "
                             "within 0.5 s (--link-timeout)")
    assert not list(tmp_path.glob("x.mcap*"))


def test_a_grounded_vehicle_without_takeoff_is_exit_2(tmp_path, capsys):
    with vehicle() as v:
        rc = main(["live", "--vehicle", f"mavlink:udpout:127.0.0.1:{v.port}", "--link-timeout", "5",
                   "--sensor", "sim", "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "vehicle: not airborne" in err[0] and "--takeoff" in err[0]
    assert not list(tmp_path.glob("x.mcap*"))


def test_the_cli_flies_an_airborne_vehicle_and_prints_json(tmp_path, capsys):
    out = tmp_path / "cli.mcap"
    with vehicle(airborne=True) as v:
        rc = main(["live", "--vehicle", f"mavlink:udpout:127.0.0.1:{v.port}", "--link-timeout", "5",
                   "--sensor", "sim", "--planner", "greedy", "--set", "max_steps=5", "--json", "-o", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    s = json.loads(cap.out)
    assert s["steps"] == 5 and s["legs"] == 5 and s["reason"] == "max_steps" and s["output"] == str(out)


# --- ArduPilot SITL ------------------------------------------------------------------------------------
def test_ardupilot_sitl_flight(tmp_path):
    binary = os.environ.get("ARDUPILOT_SITL")
    if not binary:
        pytest.skip("ARDUPILOT_SITL is not set: no ArduPilot SITL binary to fly (build arducopter from source, "
                    "then ARDUPILOT_SITL=/path/to/arducopter)")
    import subprocess

    lat, lon, elev = GROUND[START]
    home = f"{lat},{lon},{elev},0"
    port = 5760 + 10 * (os.getpid() % 50)
    cmd = [binary, "--model", "+", "--home", home, "--speedup", "5", "-I", str(port // 10 - 576)]
    if os.environ.get("ARDUPILOT_DEFAULTS"):  # e.g. Tools/autotest/default_params/copter.parm
        cmd += ["--defaults", os.environ["ARDUPILOT_DEFAULTS"]]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while True:  # SITL opens its TCP port once it has started
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, "ArduPilot SITL did not start"
                time.sleep(0.5)
        res = fly_live(spec(5, planner="greedy"), tmp_path / "sitl.mcap", LiveOptions(
            vehicle=parse_vehicle(f"mavlink:tcp:127.0.0.1:{port}"), sensor="sim", inputs="udp:127.0.0.1:0",
            flight=FlightSettings(takeoff=True, link_timeout_s=60, leg_timeout_s=120)), stop=StopFlag())
        assert res.mission.steps == 5 and res.interruption is None
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_operator_inputs_over_udp_are_logged_and_fused_while_detections_use_stdin(tmp_path):
    import io

    s = make_spec(SC, planner="lawnmower", start="north", overrides=live_overrides({"max_steps": 400}, "detections"),
                  seed=4, mode="live", step_seconds=0.02, start_ns=0)
    urls: dict[str, str] = {}
    flag = StopFlag()
    box: dict = {}
    stdin = io.StringIO('{"kind": "clear"}\n')  # the detections' stream; the operator's inputs come over UDP

    def run() -> None:
        box["result"] = fly_live(s, tmp_path / "udp.mcap", LiveOptions(
            sensor="detections", detections="stdin", inputs="udp:127.0.0.1:0", clear_after_s=0.0),
            stdin=stdin, stop=flag, on_ready=urls.update)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    deadline = time.monotonic() + 20
    while "inputs" not in urls and time.monotonic() < deadline:
        time.sleep(0.01)
    host, port = urls["inputs"].removeprefix("udp:").rsplit(":", 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(b'{"kind": "priority", "name": "streams"}\n{"kind": "priority", "name": "volcanoes"}\n',
                    (host, int(port)))
    time.sleep(0.5)
    flag.set("test")
    th.join(30)
    inputs = [e.message for e in iter_mission(tmp_path / "udp.mcap", topics=[topics.OPERATOR_INPUT])]
    assert [(m.raw_input["name"], m.accepted) for m in inputs] == [("streams", True), ("volcanoes", False)]
    assert "volcanoes" in inputs[1].rejection_reason
    maps = list(iter_mission(tmp_path / "udp.mcap", topics=[topics.FUSION_MAP]))
    assert len(maps) == 2 and box["result"].mission.reason == "interrupted"


@pytest.mark.parametrize("flag", ["--foxglove", "--rerun"])
def test_a_viewer_port_in_use_is_exit_2_before_the_mission(tmp_path, capsys, flag):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        rc = main(["live", flag, f"127.0.0.1:{port}", "--inputs", "udp:0", "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"missionlog live: error: {flag}: cannot serve on "
                                                           f"127.0.0.1:{port}")
    assert not list(tmp_path.glob("x.mcap*"))
