"""Fleet missions recorded and replayed (issue 29): simulate --fleet / --aircraft, the typed fleet topics read
back with the ``mcap`` library's own reader, sorties against the track, replay --strict, tampering, info --json."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import pytest
from _mission_helpers import rewrite, spec, walker
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from missionlog.cli import main
from missionlog.log import topics
from missionlog.log.schemas import FleetAircraftStep, LocationFix

FLEET = [
    {"name": "alpha", "start": "north", "endurance_min": 4, "speed_m_s": 5, "swap_min": 1},
    {"name": "bravo", "start": "west", "endurance_min": 3, "speed_m_s": 4, "swap_min": 0.5},
]
STEPS = 70


@pytest.fixture(scope="module")
def fleet_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("fleet") / "fleet.json"
    p.write_text(json.dumps(FLEET))
    return p


@pytest.fixture(scope="module")
def recording(fleet_file: Path) -> Path:
    out = fleet_file.parent / "f.mcap"
    assert main(["simulate", "--rescuer", "1", "--seed", "4", "--fleet", str(fleet_file), "--planner", "fleet_greedy",
                 "--set", f"max_steps={STEPS}", "-o", str(out), "--json"]) == 0
    return out


def _second_reader(path: Path) -> dict[str, list[tuple[str, int, dict]]]:
    """topic -> [(schema name, log time, decoded JSON)] by the mcap library's reader."""
    out: dict[str, list[tuple[str, int, dict]]] = defaultdict(list)
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            assert channel.message_encoding == "json"
            out[channel.topic].append((schema.name, message.log_time, json.loads(message.data)))
    return out


def test_per_aircraft_topics_by_a_second_reader(recording: Path) -> None:
    got = _second_reader(recording)
    start = got[topics.MISSION_START][0][2]
    sc = walker()
    # the clock runs at the slowest aircraft's speed (4 m/s): one ground cell a step
    assert start["step_seconds"] == pytest.approx(sc.ground_cell_size_m / 4.0)
    assert topics.PLANNER_STEP not in got and topics.UAS_LOCATION not in got
    steps = got[topics.FLEET_AIRCRAFT]
    assert {s[0] for s in steps} == {"missionlog.FleetAircraftStep"}
    for name in ("alpha", "bravo"):
        mine = [m for _, _, m in steps if m["aircraft"] == name]
        fixes = got[f"/uas/{name}/location"]
        assert mine and len(fixes) == len(mine)  # one LocationFix per flown step
        assert {f[0] for f in fixes} == {"foxglove.LocationFix"}
        for (_, log_time, fix), m in zip(fixes, mine, strict=True):
            r, c = m["robot_row"], m["robot_col"]
            assert fix["latitude"] == pytest.approx(float(sc.lat_deg[r, c]), abs=1e-12)
            assert fix["longitude"] == pytest.approx(float(sc.lon_deg[r, c]), abs=1e-12)
            step_ns = start["start_ns"] + round(m["step"] * start["step_seconds"] * 1e9)
            assert step_ns <= log_time < step_ns + 1000  # the step's mission clock (bumped by ns within it)
            assert fix["timestamp"]["sec"] * 10**9 + fix["timestamp"]["nsec"] == step_ns
    # the order of the observations is the recorded one: /fleet/step's order lists those that flew
    by_step = defaultdict(list)
    for _, _, m in steps:
        by_step[m["step"]].append(m["aircraft"])
    for _, _, s in got[topics.FLEET_STEP]:
        assert s["order"] == by_step.get(s["step"], [])


def test_sorties_agree_with_the_track(recording: Path) -> None:
    got = _second_reader(recording)
    sc = walker()
    launch = {"alpha": sc.starts["north"], "bravo": sc.starts["west"]}
    # hand-worked: 4 min at 5 m/s over 76.6 m cells = 15 cells, a 1-min swap at 19.15 s a step = 4 steps;
    # 3 min at 4 m/s = 9 cells, 30 s = 2 steps
    cells_m = sc.ground_cell_size_m
    endurance = {"alpha": math.floor(240 * 5 / cells_m), "bravo": math.floor(180 * 4 / cells_m)}
    swap = {"alpha": math.ceil(60 / (cells_m / 4)), "bravo": math.ceil(30 / (cells_m / 4))}
    assert endurance == {"alpha": 15, "bravo": 9} and swap == {"alpha": 4, "bravo": 2}
    flown = defaultdict(dict)
    for _, _, m in got[topics.FLEET_AIRCRAFT]:
        flown[m["aircraft"]][m["step"]] = m
    events = defaultdict(list)
    for _, _, e in got[topics.FLEET_SORTIE]:
        events[e["aircraft"]].append(e)
    cells_at = defaultdict(list)
    for per in flown.values():
        for t, m in per.items():
            cells_at[t].append((m["robot_row"], m["robot_col"]))
    assert all(len(set(v)) == len(v) for v in cells_at.values())  # never two aircraft in one cell
    for name in ("alpha", "bravo"):
        evs, per = events[name], flown[name]
        launches = [e for e in evs if e["kind"] == "launched"]
        landings = [e for e in evs if e["kind"] == "landed"]
        assert len(launches) >= 2 and len(landings) >= 1, "short batteries: several sorties in 70 steps"
        for k, e in enumerate(launches):
            first = per[e["step"]]
            assert first["role"] == "launch" and first["sortie"] == k + 1
            assert (first["from_row"], first["from_col"]) == launch[name]
            assert first["battery_before"] == endurance[name] == e["battery"]
            end = next((x["step"] for x in landings if x["sortie"] == k + 1), None)
            sortie_steps = [t for t in per if t >= e["step"] and (end is None or t <= end)]
            assert sortie_steps == list(range(e["step"], e["step"] + len(sortie_steps)))  # flown without a gap
            assert len(sortie_steps) <= endurance[name]  # within its battery
            for t in sortie_steps:
                assert per[t]["battery"] == per[t]["battery_before"] - 1 >= 0
            if end is not None:
                assert (per[end]["robot_row"], per[end]["robot_col"]) == launch[name]  # landed at its launch
                if k + 1 < len(launches):  # on the ground for the swap, then ready and relaunched
                    nxt = launches[k + 1]["step"]
                    assert nxt >= end + swap[name] + 1
                    assert not any(end < t < nxt for t in per)
                    ready = [x for x in evs if x["kind"] == "ready" and x["sortie"] == k + 2]
                    assert [x["step"] for x in ready] == [end + swap[name] + 1]


def test_replay_strict_and_info(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(recording), "--strict"]) == 0
    assert "integrity holds" in capsys.readouterr().out
    assert main(["info", str(recording), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    got = _second_reader(recording)
    fleet = {a["name"]: a for a in info["fleet"]}
    assert list(fleet) == ["alpha", "bravo"]
    sc = walker()
    for name, start in (("alpha", "north"), ("bravo", "west")):
        a = fleet[name]
        assert {"name", "start", "sorties", "steps"} <= set(a)
        assert tuple(a["start"]) == sc.starts[start]
        assert a["steps"] == len(got[f"/uas/{name}/location"])
        assert a["sorties"] == sum(1 for *_, e in got[topics.FLEET_SORTIE] if e["aircraft"] == name
                                   and e["kind"] == "launched")
    assert (fleet["alpha"]["endurance_steps"], fleet["alpha"]["swap_steps"]) == (15, 4)
    assert main(["info", str(recording)]) == 0
    assert "fleet: 2 aircraft" in capsys.readouterr().out


def test_tampered_fleet_recording_fails_replay(recording: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    seen = {"n": 0}

    def move_fix(env):
        if env.topic == "/uas/bravo/location":
            seen["n"] += 1
            if seen["n"] == 5:
                m = env.message
                return type(env)(env.topic, env.log_time_ns, env.sequence,
                                 m.model_copy(update={"latitude": m.latitude + 1e-4}))
        return env

    bad = rewrite(recording, tmp_path / "bad.mcap", move_fix)
    assert main(["replay", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "integrity FAILS" in out and "/uas/bravo/location" in out

    def flip_observation(env):
        m = env.message
        if isinstance(m, FleetAircraftStep) and m.aircraft == "alpha" and m.step == 3:
            return type(env)(env.topic, env.log_time_ns, env.sequence, m.model_copy(update={"held": not m.held}))
        return env

    bad2 = rewrite(recording, tmp_path / "bad2.mcap", flip_observation)
    assert main(["replay", str(bad2), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["integrity"] is False

    def drop_sortie(env):
        return None if env.topic == topics.FLEET_SORTIE and env.message.kind == "landed" else env

    bad3 = rewrite(recording, tmp_path / "bad3.mcap", drop_sortie)
    assert main(["replay", str(bad3)]) == 1
    assert "integrity FAILS" in capsys.readouterr().out


def test_one_aircraft_with_sorties_and_determinism(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "--rescuer", "2", "--seed", "9", "--aircraft", "1", "--endurance-min", "3", "--swap-min", "1",
            "--planner", "greedy", "--set", "max_steps=50", "--json"]
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    assert main([*args, "-o", str(a)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert main([*args, "-o", str(b)]) == 0
    capsys.readouterr()
    assert a.read_bytes() == b.read_bytes()  # a function of the command and seed
    assert [x["name"] for x in summary["fleet"]] == ["uas1"]
    assert summary["fleet"][0]["sorties"] >= 2
    assert summary["minutes"] == pytest.approx(summary["steps"] * walker().ground_cell_size_m / 5.0 / 60)
    assert main(["replay", str(a), "--strict"]) == 0


def test_single_aircraft_mission_has_no_fleet_topics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.mcap"
    assert main(["simulate", "--rescuer", "1", "--planner", "greedy", "--set", "max_steps=5", "-o", str(out)]) == 0
    capsys.readouterr()
    got = _second_reader(out)
    assert not [t for t in got if t.startswith("/fleet/")] and len(got[topics.UAS_LOCATION]) == 5
    assert main(["info", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fleet"] is None


@pytest.mark.parametrize(("entry", "message"), [
    ({"speed_m_s": 0}, "fleet[1].speed_m_s: must be > 0"),
    ({"speed_m_s": -3}, "fleet[1].speed_m_s: must be > 0"),
    ({"endurance_min": "long"}, "fleet[1].endurance_min: must be a finite number"),
    ({"swap_min": -1}, "fleet[1].swap_min: must be >= 0"),
    ({"start": [0, 999]}, "fleet[1].start: cell (0, 999) is outside"),
    ({"start": "nowhere"}, "fleet[1].start: unknown launch point 'nowhere'"),
    ({"name": "alpha"}, "fleet[1].name: 'alpha' is the name of an earlier aircraft"),
    ({"name": "1x"}, "fleet[1].name: must be a letter"),
    ({"colour": "red"}, "fleet[1].colour: unknown key"),
    ({"endurance_min": 0.1}, "fleet[1].endurance_min: 0.1 min is 0 cells"),
    ({"takeoff_landing_min": -1}, "fleet[1].takeoff_landing_min: must be >= 0"),
    ({"endurance_min": 3, "takeoff_landing_min": 3.5}, "fleet[1].takeoff_landing_min: 3.5 min leaves no flight"),
])
def test_bad_fleet_files_exit_2_naming_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 entry: dict, message: str) -> None:
    f = tmp_path / "fleet.json"
    f.write_text(json.dumps([FLEET[0], {**FLEET[1], **entry}]))
    out = tmp_path / "x.mcap"
    assert main(["simulate", "--rescuer", "1", "--fleet", str(f), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists() and not Path(f"{out}.part").exists()


@pytest.mark.parametrize(("flags", "message"), [
    (["--aircraft", "0"], "--aircraft: must be an integer in 1..16"),
    (["--aircraft", "17"], "--aircraft: must be an integer in 1..16"),
    (["--aircraft", "2", "--endurance-min", "-1"], "--endurance-min: must be > 0"),
    (["--aircraft", "2", "--swap-min", "2"], "--swap-min: only with --endurance-min"),
    (["--aircraft", "2", "--planner", "nope"], "planner: unknown planner 'nope'"),
])
def test_bad_fleet_flags_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str],
                                message: str) -> None:
    out = tmp_path / "x.mcap"
    assert main(["simulate", "--rescuer", "1", *flags, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_location_topic_must_carry_a_location_fix(tmp_path: Path) -> None:
    from _mission_helpers import messages

    from missionlog.core.errors import InputError
    from missionlog.log import MissionWriter
    from missionlog.log.schemas import Timing
    from missionlog.log.schemas.foxglove import location_fix

    start = messages(Path(__file__).parent / "fixtures" / "mission-v1.mcap")[0].message
    with MissionWriter(tmp_path / "w.mcap") as w:
        w.start(start)
        assert isinstance(location_fix(log_time_ns=start.start_ns + 1, lat_deg=1, lon_deg=2), LocationFix)
        w.write("/uas/alpha/location", location_fix(log_time_ns=start.start_ns + 1, lat_deg=1, lon_deg=2), step=0)
        with pytest.raises(InputError, match="/uas/bravo/location must carry LocationFix"):
            w.write("/uas/bravo/location", Timing(step=0), step=0)


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("single") / "s.mcap"
    assert main(["simulate", "--rescuer", "1", "--seed", "2", "--planner", "greedy", "--set", "max_steps=120",
                 "-o", str(out)]) == 0
    return out


def test_replan_a_single_aircraft_incident_with_two(single: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    out = tmp_path / "two.mcap"
    assert main(["replan", str(single), "--aircraft", "2", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mode"] == "resimulated"
    got, src = _second_reader(out), _second_reader(single)
    t_got, t_src = got[topics.SIM_TRUTH][0][2], src[topics.SIM_TRUTH][0][2]
    assert (t_got["target_row"], t_got["target_col"]) == (t_src["target_row"], t_src["target_col"])  # same target
    assert t_got["drawn_from"] == f"source:{t_src['drawn_from']}"
    start = got[topics.MISSION_START][0][2]
    assert start["mode"] == "replan" and start["planner"] == "fleet_greedy"  # greedy's fleet planner
    assert start["source_recording_hash"] == report["source_hash"]
    assert [a["name"] for a in start["settings"]["fleet"]["aircraft"]] == ["uas1", "uas2"]
    assert {a["name"] for a in report["replanned_mission"]["fleet"]} == {"uas1", "uas2"}
    assert report["replanned_mission"]["steps"] == len(got[topics.FLEET_STEP])
    assert len(got["/uas/uas2/location"]) > 0
    assert main(["replay", str(out), "--strict"]) == 0


def test_replan_with_one_aircraft_is_the_source_mission(single: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A fleet of one, one sortie, the same planner: the source's flight cell by cell and its rewards."""
    capsys.readouterr()
    out = tmp_path / "one.mcap"
    assert main(["replan", str(single), "--aircraft", "1", "--planner", "greedy", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    a, b = report["source_mission"], report["replanned_mission"]
    assert (a["found"], a["steps"]) == (b["found"], b["steps"])
    assert a["discounted_reward"] == pytest.approx(b["discounted_reward"], rel=1e-12)
    src, got = _second_reader(single), _second_reader(out)
    logged = [(m["robot_row"], m["robot_col"], m["observation"]) for *_, m in src[topics.UAS_OBSERVATION]]
    flown = [(m["robot_row"], m["robot_col"], m["observation"]) for *_, m in got[topics.FLEET_AIRCRAFT]]
    assert flown == logged


def test_replan_aircraft_needs_a_truth_and_a_single_source(recording: Path, single: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    no_truth = rewrite(single, tmp_path / "real.mcap", lambda e: None if e.topic == topics.SIM_TRUTH else e)
    assert main(["replan", str(no_truth), "--aircraft", "2", "-o", str(tmp_path / "x.mcap")]) == 2
    assert "--aircraft: the source holds no simulated truth" in capsys.readouterr().err
    assert main(["replan", str(recording), "--aircraft", "2", "-o", str(tmp_path / "y.mcap")]) == 2
    assert "fleet recording already" in capsys.readouterr().err
    assert main(["replan", str(single), "--endurance-min", "5", "-o", str(tmp_path / "z.mcap")]) == 2
    assert "--endurance-min: only with --aircraft K" in capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in ("x.mcap", "y.mcap", "z.mcap"))


@pytest.fixture(scope="module")
def shared_launch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shared") / "k2.mcap"
    assert main(["simulate", "--rescuer", "1", "--seed", "0", "--aircraft", "2", "--endurance-min", "4",
                 "--swap-min", "1", "--planner", "fleet_greedy", "--set", "max_steps=60", "-o", str(out)]) == 0
    return out


def _geodesic_m(lon1: float, lat1: float, lon2: float, lat2: float) -> float:
    from pyproj import Geod

    return float(Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)[2])


def test_flightplans_one_per_aircraft_and_sortie(shared_launch: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    got = _second_reader(shared_launch)
    fleet = {a["name"]: a for a in got[topics.MISSION_START][0][2]["settings"]["fleet"]["aircraft"]}
    sorties = defaultdict(int)
    for *_, e in got[topics.FLEET_SORTIE]:
        sorties[e["aircraft"]] += e["kind"] == "launched"
    sc = walker()
    plans = tmp_path / "plans"
    assert main(["flightplan", str(shared_launch), "-o", str(plans), "--format", "plan", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    expected = {f"{n}-sortie{k}.plan" for n, m in sorties.items() for k in range(1, m + 1)}
    assert {p.name for p in plans.iterdir()} == expected and len(expected) >= 4
    assert len(report["plans"]) == len(expected)
    for index, name in enumerate(("uas1", "uas2")):
        a = fleet[name]
        r, c = a["start"]
        for k in range(1, sorties[name] + 1):
            doc = json.loads((plans / f"{name}-sortie{k}.plan").read_text())
            items = doc["mission"]["items"]
            assert items[0]["command"] == 22 and items[-1]["command"] == 20  # take-off, ..., return to launch
            wps = [it for it in items if it["command"] == 16]
            lat0, lon0 = float(sc.lat_deg[r, c]), float(sc.lon_deg[r, c])
            assert items[0]["params"][4:6] == pytest.approx([lat0, lon0], abs=1e-7)  # starts at its launch
            assert wps[-1]["params"][4:6] == pytest.approx([lat0, lon0], abs=1e-7)  # and ends there
            legs = sum(_geodesic_m(p["params"][5], p["params"][4], q["params"][5], q["params"][4])
                       for p, q in zip(wps[:-1], wps[1:], strict=True))
            assert legs / a["speed_m_s"] <= a["endurance_min"] * 60  # within its endurance at its speed
            assert min(w["Altitude"] for w in wps) == pytest.approx(60 + 20 * index)  # separated by 20 m
            assert doc["mission"]["cruiseSpeed"] == a["speed_m_s"]


def test_flightplans_kml_separated_and_one_by_name(shared_launch: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    import xml.etree.ElementTree as ET

    capsys.readouterr()
    kml = tmp_path / "kml"
    assert main(["flightplan", str(shared_launch), "-o", str(kml), "--format", "kml", "--separation-m", "35"]) == 0
    capsys.readouterr()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    lowest: dict[str, dict[tuple[float, float], float]] = {"uas1": {}, "uas2": {}}
    for f in kml.iterdir():
        name = f.name.split("-")[0]
        root = ET.parse(f).getroot()
        line = next(ls for ls in root.iter("{http://www.opengis.net/kml/2.2}LineString"))
        assert line.find("k:altitudeMode", ns).text == "absolute"
        for triple in line.find("k:coordinates", ns).text.split():
            lon, lat, alt = (float(v) for v in triple.split(","))
            key = (round(lon, 9), round(lat, 9))
            lowest[name][key] = min(lowest[name].get(key, math.inf), alt)
    shared = set(lowest["uas1"]) & set(lowest["uas2"])
    assert shared  # at least their common launch point
    for key in shared:
        assert lowest["uas2"][key] - lowest["uas1"][key] == pytest.approx(35.0)
    one = tmp_path / "one.kml"
    assert main(["flightplan", str(shared_launch), "--aircraft", "uas2", "--sortie", "2", "-o", str(one),
                 "--separation-m", "35"]) == 0
    capsys.readouterr()
    assert one.read_text() == (kml / "uas2-sortie2.kml").read_text()


def test_flightplan_fleet_flags_bad_input(shared_launch: Path, single: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    for flags, message in ((["--aircraft", "nope", "--sortie", "1"], "--aircraft: 'nope' is not an aircraft"),
                           (["--aircraft", "uas1", "--sortie", "99"], "--sortie: uas1 flew no sortie 99"),
                           (["--sortie", "1"], "--sortie: give --aircraft NAME"),
                           (["--separation-m", "-5"], "--separation-m: must be a finite number >= 0")):
        out = tmp_path / "p.plan"
        assert main(["flightplan", str(shared_launch), "-o", str(out), *flags]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]
        assert not out.exists()
    assert main(["flightplan", str(single), "-o", str(tmp_path / "s.plan"), "--aircraft", "uas1"]) == 2
    assert "--aircraft: only for a fleet recording" in capsys.readouterr().err


@settings(max_examples=150, deadline=None)
@given(endurance=st.floats(0.05, 120, allow_nan=False), speed=st.floats(0.5, 100, allow_nan=False),
       swap=st.floats(0, 30, allow_nan=False), clock=st.floats(0.5, 100, allow_nan=False))
def test_minutes_become_cells_and_steps_that_fit(endurance: float, speed: float, swap: float, clock: float) -> None:
    """A battery is the whole cells flown in the endurance at the aircraft's speed; a swap the clock's steps, rounded up."""
    from missionlog.core.errors import InputError
    from missionlog.mission.fleet import fleet_of_file

    s = spec("greedy", ground_speed_m_s=clock)
    cell = walker().ground_cell_size_m
    entry = {"name": "a", "start": "north", "endurance_min": endurance, "speed_m_s": speed, "swap_min": swap}
    cells = 60 * endurance * speed / cell
    if math.floor(cells + 1e-9) < 2:
        with pytest.raises(InputError, match=r"fleet\[0\]\.endurance_min"):
            fleet_of_file(s, [entry])
        return
    a = fleet_of_file(s, [entry]).aircraft[0]
    flown_s = a.endurance_steps * cell / speed
    assert flown_s <= 60 * endurance * (1 + 1e-12) + 1e-9  # the legs fit the endurance at its speed
    assert (a.endurance_steps + 1) * cell / speed > 60 * endurance * (1 - 1e-9)  # and no whole cell more does
    assert s.step_seconds == pytest.approx(cell / clock)
    # the ground time covers the swap (to within the 1e-9 step the rounding forgives float noise)
    assert a.swap_steps * s.step_seconds >= 60 * swap - 1e-9 * s.step_seconds
    assert a.swap_steps == 0 or (a.swap_steps - 1) * s.step_seconds < 60 * swap  # by whole steps, rounded up
    assert a.sorties is None and (a.start, a.start_name) == (walker().starts["north"], "north")


def test_timed_inputs_reach_the_fleet_and_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Inputs arriving during the flight are fused into revisions every aircraft plans on from the next step."""
    inputs = Path(__file__).resolve().parents[1] / "fixtures" / "recordings-0.1.0" / "inputs.jsonl"
    out = tmp_path / "in.mcap"
    assert main(["simulate", "--rescuer", "1", "--aircraft", "2", "--endurance-min", "4", "--planner", "fleet_greedy",
                 "--set", "max_steps=30", "--inputs-file", str(inputs), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    got = _second_reader(out)
    maps = [(m["revision"], m["applies_from_step"]) for *_, m in got[topics.FUSION_MAP]]
    assert summary["map_revisions"] == len(maps) > 1
    decided = [s for *_, s in got[topics.FLEET_STEP] if s["decisions"]]  # steps with someone searching
    assert len(decided) > 20
    for s in decided:
        in_force = max(r for r, applies in maps if applies <= s["step"])
        assert {d["map_revision"] for d in s["decisions"]} == {in_force}
    assert max(d["map_revision"] for s in decided for d in s["decisions"]) == maps[-1][0]
    assert summary["inputs_rejected"] == sum(1 for *_, m in got[topics.OPERATOR_INPUT] if not m["accepted"]) > 0
    assert main(["replay", str(out), "--strict"]) == 0


def test_a_cut_fleet_recording_recovers_and_replays(recording: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """One chunk a step: a fleet recording cut mid-flight loses at most the step in flight."""
    from mcap.reader import SeekingReader

    data = recording.read_bytes()
    with recording.open("rb") as fh:
        chunks = SeekingReader(fh).get_summary().chunk_indexes
    keep = 2 + 20  # the opening's chunks (start; inputs and revision 0), then 20 steps
    cut = chunks[keep - 1]
    part = tmp_path / "cut.mcap.part"
    part.write_bytes(data[: cut.chunk_start_offset + cut.chunk_length + 7])
    capsys.readouterr()
    assert main(["replay", str(part), "--allow-incomplete", "--strict", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["integrity"] is True and report["truncated"] is True and report["steps"] == 20
    out = tmp_path / "rec.mcap"
    assert main(["recover", str(part), "-o", str(out)]) == 0
    assert main(["replay", str(out), "--strict"]) == 0
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    fleet = json.loads(capsys.readouterr().out)["fleet"]
    flown = sum(1 for *_, m in _second_reader(recording)[topics.FLEET_AIRCRAFT] if m["step"] < 20)
    assert sum(a["steps"] for a in fleet) == flown


def test_search_pos_of_a_fleet_counts_every_look(recording: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """/search/pos once a step, every aircraft's look in the recorded order; checked by replay and recomputed here."""
    import base64

    import numpy as np

    from missionlog.log.schemas import SearchPos
    from planner.presets import settings_for
    from planner.search_theory import SearchTracker, map_poa

    got = _second_reader(recording)
    pos = [m for *_, m in got[topics.SEARCH_POS]]
    assert [m["step"] for m in pos] == list(range(STEPS))
    fmap = got[topics.FUSION_MAP][0][2]["reward_mean"]
    assert fmap["dtype"] == "float32"
    reward = np.frombuffer(base64.b64decode(fmap["data_b64"]), dtype="<f4").reshape(fmap["shape"])
    config = settings_for("default", {"max_steps": STEPS}).search
    tracker = SearchTracker(config, map_poa(reward))
    looks = defaultdict(list)
    for *_, m in got[topics.FLEET_AIRCRAFT]:
        looks[m["step"]].append(((m["robot_row"], m["robot_col"]), m["observation"]))
    before = 0.0
    for m in pos:
        for cell, obs in looks.get(m["step"], []):
            tracker.look(cell, obs)
        assert m["pos"] == pytest.approx(tracker.pos, rel=1e-5)  # the map as logged (float32) against float64
        assert m["pos"] >= before and m["pos_increment"] == pytest.approx(m["pos"] - before, abs=1e-9)
        before = m["pos"]
        assert (len(m["look_rows"]) > 0) == bool(looks.get(m["step"]))
    assert before > 0.01
    capsys.readouterr()
    assert main(["info", str(recording), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["search_pos"]["pos"][-1] == pytest.approx(before)

    def bump(env):
        m = env.message
        if isinstance(m, SearchPos) and m.step == 10:
            return type(env)(env.topic, env.log_time_ns, env.sequence, m.model_copy(update={"pos": min(1.0, m.pos + 0.01)}))
        return env

    bad = rewrite(recording, tmp_path / "pos.mcap", bump)
    assert main(["replay", str(bad)]) == 1
    assert "/search/pos" in capsys.readouterr().out


def test_batch_replay_takes_a_fleet_recording(recording: Path, single: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "recs"
    folder.mkdir()
    (folder / "fleet.mcap").write_bytes(recording.read_bytes())
    (folder / "single.mcap").write_bytes(single.read_bytes())
    capsys.readouterr()
    assert main(["batch", "replay", str(folder), "--workers", "1", "--no-progress"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == f"{folder / 'fleet.mcap'}: identical ({STEPS} steps, 1 map revisions)"
    assert lines[1].startswith(f"{folder / 'single.mcap'}: identical (120 steps")


def test_replan_aircraft_text_report(single: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    out = tmp_path / "three.mcap"
    assert main(["replan", str(single), "--aircraft", "3", "--endurance-min", "10", "--swap-min", "2",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "minutes: source 30.7" in text  # 120 steps of 15.3 s
    rows = [line for line in text.splitlines() if line.strip().startswith(("planner", "source ", "replanned"))]
    assert len(rows) == 3
    header, *body = rows
    assert all(line.split()[1].endswith("/default") for line in body)
    # the found column lines up under its header whatever the planner's name (fleet_pomcp/default is 19 wide)
    end = header.index("found") + len("found")
    assert all(line[:end].rstrip().endswith(("yes", "no")) for line in body)
    assert [line.split(":")[0].strip() for line in text.splitlines() if line.strip().startswith("uas")] == \
        ["uas1", "uas2", "uas3"]
    assert main(["info", str(out), "--json"]) == 0
    fleet = json.loads(capsys.readouterr().out)["fleet"]
    assert all(a["sorties"] >= 2 and a["swap_steps"] == math.ceil(120 / walker().ground_cell_size_m * 5) for a in fleet)


@settings(max_examples=8, deadline=None)
@given(k=st.integers(1, 3), endurance=st.floats(2.0, 6.0), swap=st.floats(0.0, 2.0), seed=st.integers(0, 10_000),
       shared=st.booleans())
def test_random_fleets_record_and_replay(tmp_path_factory: pytest.TempPathFactory, k: int, endurance: float,
                                         swap: float, seed: int, shared: bool) -> None:
    """Any small fleet: one fix per flown step, never two aircraft in a cell, sorties from and to the launch,
    and the recording replays with integrity and the same decisions."""
    from missionlog.log import MissionWriter
    from missionlog.mission.fleet import fleet_of_file, run_fleet_mission
    from missionlog.readback.fleet import replay_fleet

    starts = ["north", "south", "west"]
    s = spec("fleet_greedy", steps=40, seed=seed, fleet=True)
    entries = [{"name": f"a{i}", "start": "north" if shared else starts[i], "endurance_min": endurance,
                "speed_m_s": 5, "swap_min": swap} for i in range(k)]
    mfleet = fleet_of_file(s, entries)
    out = tmp_path_factory.mktemp("rand") / "r.mcap"
    with MissionWriter(out) as w:
        res = run_fleet_mission(s, mfleet, writer=w)
    got = _second_reader(out)
    launch = {a.name: a.start for a in mfleet.aircraft}
    cells_at = defaultdict(set)
    for e in entries:
        mine = [m for *_, m in got[topics.FLEET_AIRCRAFT] if m["aircraft"] == e["name"]]
        assert len(mine) == len(got.get(f"/uas/{e['name']}/location", []))
        landed = {ev["step"] for *_, ev in got[topics.FLEET_SORTIE] if ev["aircraft"] == e["name"]
                  and ev["kind"] == "landed"}
        for m in mine:
            if m["step"] not in landed:  # landing puts it on the ground: in no cell at the end of the step
                assert (m["robot_row"], m["robot_col"]) not in cells_at[m["step"]]
                cells_at[m["step"]].add((m["robot_row"], m["robot_col"]))
            if m["role"] == "launch":
                assert (m["from_row"], m["from_col"]) == launch[e["name"]]
        for *_, ev in got[topics.FLEET_SORTIE]:
            if ev["aircraft"] == e["name"] and ev["kind"] == "landed":
                last = next(m for m in mine if m["step"] == ev["step"])
                assert (last["robot_row"], last["robot_col"]) == launch[e["name"]]
    assert res.steps == len(got[topics.FLEET_STEP])
    report = replay_fleet(out)
    assert report.integrity and report.planner_reproduced is True, [d.line() for d in report.divergences]


def test_a_stopped_fleet_mission_ends_interrupted_and_replays(tmp_path: Path) -> None:
    """A stop after the step in flight (Ctrl-C): outcome 'interrupted', the file finished, replay holds."""
    from missionlog.log import MissionWriter
    from missionlog.mission.fleet import identical_aircraft, run_fleet_mission
    from missionlog.readback.fleet import load_fleet, replay_fleet

    class StopAfter:
        def __init__(self, n: int) -> None:
            self.n = n

        def is_set(self) -> bool:
            self.n -= 1
            return self.n < 0

    s = spec("fleet_greedy", steps=200, seed=3, fleet=True)
    out = tmp_path / "stopped.mcap"
    with MissionWriter(out) as w:
        res = run_fleet_mission(s, identical_aircraft(s, 2, endurance_min=4), writer=w, stop=StopAfter(12))
    assert (res.reason, res.steps) == ("interrupted", 13)
    lf = load_fleet(out)
    assert lf.outcome is not None and lf.outcome.reason == "interrupted" and lf.n_steps == 13
    report = replay_fleet(out)
    assert report.integrity and report.outcome_checked and report.planner_reproduced is True


def test_the_issue_command_as_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`simulate --aircraft 2 -o f.mcap` (no inputs named: the first rescuer's) then `replay --strict` exits 0."""
    f = tmp_path / "f.mcap"
    assert main(["simulate", "--aircraft", "2", "--set", "max_steps=12", "-o", str(f)]) == 0
    assert "flying rescuer 1's shipped inputs" in capsys.readouterr().err
    assert main(["replay", str(f), "--strict"]) == 0
    capsys.readouterr()
    assert main(["info", str(f), "--json"]) == 0
    fleet = json.loads(capsys.readouterr().out)["fleet"]
    assert [a["name"] for a in fleet] == ["uas1", "uas2"] and all(a["steps"] >= 1 for a in fleet)


def test_simulate_fleet_record_timing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``simulate --aircraft 2 --record-timing``: one /timing a step, read by a second reader; the rest of the
    recording is the one without the flag, message for message; replay --strict passes."""
    args = ["simulate", "--rescuer", "2", "--seed", "5", "--aircraft", "2", "--endurance-min", "3", "--swap-min", "1",
            "--planner", "fleet_greedy", "--set", "max_steps=40", "--json"]
    timed, plain = tmp_path / "t.mcap", tmp_path / "p.mcap"
    assert main([*args, "--record-timing", "-o", str(timed)]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    assert main([*args, "-o", str(plain)]) == 0
    capsys.readouterr()
    got, ref = _second_reader(timed), _second_reader(plain)
    timing = got.pop(topics.TIMING)
    assert len(timing) == steps and [m["step"] for _, _, m in timing] == list(range(steps))
    assert all(m["step_ms"] >= m["plan_ms"] >= 0 and m["update_ms"] >= 0 for _, _, m in timing)
    assert topics.TIMING not in ref
    # the same messages (log times are nudged a nanosecond a message to keep them unique: /timing shifts them)
    assert {t: [(s, m) for s, _, m in v] for t, v in got.items()} == {t: [(s, m) for s, _, m in v] for t, v in ref.items()}
    assert main(["replay", str(timed), "--strict"]) == 0


def test_takeoff_landing_allowance_shortens_each_battery(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--takeoff-landing-min 1.5`` of a 6-minute battery: 4.5 minutes of cells a sortie (hand-worked:
    floor(4.5 * 60 * 5 / 76.6...) cells), recorded, replayed, in info; and the flight plans' estimate with the
    climbs fits the endurance where the plans without the allowance warn (checked here, not assumed)."""
    cell = walker().ground_cell_size_m
    base = ["simulate", "--rescuer", "2", "--aircraft", "2", "--endurance-min", "6", "--swap-min", "1",
            "--planner", "fleet_greedy", "--set", "max_steps=120", "--json"]
    kept, none = tmp_path / "kept.mcap", tmp_path / "none.mcap"
    assert main([*base, "--takeoff-landing-min", "1.5", "-o", str(kept)]) == 0
    assert main([*base, "-o", str(none)]) == 0
    capsys.readouterr()
    fleet = _second_reader(kept)[topics.MISSION_START][0][2]["settings"]["fleet"]["aircraft"]
    assert [a["endurance_steps"] for a in fleet] == [math.floor(4.5 * 60 * 5 / cell)] * 2
    assert [a["takeoff_landing_min"] for a in fleet] == [1.5, 1.5]
    plain = _second_reader(none)[topics.MISSION_START][0][2]["settings"]["fleet"]["aircraft"]
    assert [a["endurance_steps"] for a in plain] == [math.floor(6 * 60 * 5 / cell)] * 2
    assert "takeoff_landing_min" not in plain[0]  # without the flag the recording is as before
    assert main(["replay", str(kept), "--strict"]) == 0
    capsys.readouterr()
    assert main(["info", str(kept), "--json"]) == 0
    assert [a["takeoff_landing_min"] for a in json.loads(capsys.readouterr().out)["fleet"]] == [1.5, 1.5]
    warned = {}
    for name, rec in (("kept", kept), ("none", none)):
        capsys.readouterr()
        assert main(["flightplan", str(rec), "-o", str(tmp_path / f"plans-{name}") + "/", "--format", "plan"]) == 0
        warned[name] = "exceeds the endurance" in capsys.readouterr().err
    assert warned == {"kept": False, "none": True}


@pytest.mark.parametrize(("flags", "needle"), [
    (["--aircraft", "2", "--endurance-min", "5", "--takeoff-landing-min", "5"],
     "--takeoff-landing-min: 5 min leaves no flight of the 5-minute battery"),
    (["--aircraft", "2", "--takeoff-landing-min", "1"], "--takeoff-landing-min: only with a battery in minutes"),
    (["--aircraft", "2", "--endurance-min", "5", "--takeoff-landing-min", "-1"], "--takeoff-landing-min: must be >= 0"),
    (["--aircraft", "2", "--endurance-min", "1", "--takeoff-landing-min", "0.9"], "--endurance-min: 0.1 min is 0 cells"),
])
def test_bad_takeoff_landing_allowance_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str],
                                               needle: str) -> None:
    out = tmp_path / "x.mcap"
    assert main(["simulate", "--rescuer", "1", *flags, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and not out.exists()


def test_a_fleet_wedges_mission_records_and_replays(tmp_path: Path) -> None:
    """fleet_wedges (each aircraft on its own arc of the belief) is recorded like any fleet planner and
    its decisions are made again the same on replay."""
    from missionlog.log import MissionWriter
    from missionlog.mission.fleet import fleet_of_file, run_fleet_mission
    from missionlog.readback.fleet import load_fleet, replay_fleet

    s = spec("fleet_wedges", steps=30, seed=5, fleet=True)
    entries = [{"name": n, "start": "north", "endurance_min": 6, "speed_m_s": 5, "swap_min": 1} for n in ("a", "b")]
    out = tmp_path / "w.mcap"
    with MissionWriter(out) as w:
        run_fleet_mission(s, fleet_of_file(s, entries), writer=w)
    lf = load_fleet(out)
    assert lf.start.planner == "fleet_wedges" and len(lf.steps) == 30
    report = replay_fleet(out)
    assert report.integrity and report.planner_reproduced is True, [d.line() for d in report.divergences]
