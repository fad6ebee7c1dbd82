"""Observation sources plug in: the registry, the built-ins, and a third source from a test module.

The third source (``tests/missionlog/_scripted_source.py``) is one module and one registration;
it is flown by ``fly_live``, by ``missionlog live --vehicle sim`` and by the console's live mission,
and each recording replays (its reports re-judged). A source whose reports disagree with its
observations is caught by replay.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missionlog.area.scenario import load_scenario
from missionlog.cli import main
from missionlog.console.bus import Bus
from missionlog.console.live_mission import LiveMission
from missionlog.console.session import Console, ConsoleConfig, MissionRequest
from missionlog.console.view import MissionView
from missionlog.core.errors import InputError
from missionlog.live.flight import DETECTOR_SENSOR_MODEL, LiveOptions, fly_live, live_overrides
from missionlog.live.sensors import (
    NoSettings,
    OpenedSensor,
    get_source,
    register_source,
    source_names,
    source_settings,
    unregister_source,
)
from missionlog.live.sensors.detections import DetectionsSettings
from missionlog.log import iter_mission, topics
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.spec import make_spec
from missionlog.readback.replay import replay
from planner.config import SearchConfig
from planner.model import SearchProblem
from tests.missionlog._scripted_source import (
    CODES,
    ScriptedSensor,
    ScriptedSettings,
    ScriptedSource,
)

SC = load_scenario("walker-ranch")


@pytest.fixture
def scripted():
    """The one registration (undone after the test)."""
    src = register_source(ScriptedSource)
    yield src
    unregister_source(src.name)


def _spec(steps: int, sensor: str, seed: int = 1):
    return make_spec(SC, planner="lawnmower", start="north", overrides=live_overrides({"max_steps": steps}, sensor),
                     seed=seed, mode="live", step_seconds=0.01, start_ns=0)


def _messages(path, topic):
    return [e.message for e in iter_mission(path, topics=[topic])]


# --- the registry -----------------------------------------------------------------------------------
def test_the_built_in_sources_and_what_each_brings():
    assert source_names()[:2] == ("sim", "detections")
    sim, det = get_source("sim"), get_source("detections")
    assert sim.simulated and not sim.records_reports and dict(sim.planner_overrides) == {}
    assert det.records_reports and not det.simulated and dict(det.planner_overrides) == DETECTOR_SENSOR_MODEL
    assert det.settings_model is DetectionsSettings and sim.settings_model is NoSettings
    # the detections section is recorded in the order (and with the values) 0.3 recorded it
    opts = LiveOptions(sensor="detections", detections="udp:0", clear_after_s=1.5)
    live = opts.settings_json(None)
    assert list(live) == ["vehicle", "sensor", "inputs", "detections", "clear_after_s", "calibration"]
    assert live["clear_after_s"] == 1.5 and live["calibration"]["bins"] == [0.33, 0.66]
    same = LiveOptions(sensor="detections", sensor_settings=DetectionsSettings(detections="udp:0", clear_after_s=1.5))
    assert json.dumps(same.settings_json(None)) == json.dumps(live)
    assert LiveOptions().settings_json(None) == {"vehicle": "sim", "sensor": "sim", "inputs": "stdin"}


def test_unknown_clashing_and_malformed_sources_are_one_line():
    with pytest.raises(InputError, match=r"^--sensor: unknown observation source 'nope' \(known: sim, detections"):
        LiveOptions(sensor="nope").check()
    with pytest.raises(InputError, match="^sensor: unknown observation source 'nope'"):
        source_settings("nope", None)

    class Clash(ScriptedSource):
        name = "sim"

    class BadName(ScriptedSource):
        name = "Bad Name"

    with pytest.raises(InputError, match="^register_source: 'sim' is already an observation source"):
        register_source(Clash)
    with pytest.raises(InputError, match="^register_source: observation source name 'Bad Name'"):
        register_source(BadName)
    with pytest.raises(InputError, match="^register_source: .* is not an ObservationSourceType"):
        register_source(object())  # type: ignore[arg-type]
    register_source(ScriptedSource)
    try:
        with pytest.raises(InputError, match="^register_source: 'scripted' is already registered"):
            register_source(ScriptedSource)
        assert register_source(ScriptedSource, replace=True).name == "scripted"
        assert source_names()[-1] == "scripted"
    finally:
        unregister_source("scripted")
    assert "scripted" not in source_names()


def test_bad_settings_name_the_field_or_the_flag():
    with pytest.raises(InputError, match=r"^sensor_settings: clear_after_s: must be a finite number >= 0, got -1"):
        source_settings("detections", {"clear_after_s": -1})
    with pytest.raises(InputError, match="^sensor_settings: bogus: Extra inputs are not permitted"):
        source_settings("detections", {"bogus": 1})
    assert source_settings("detections", {"detections": "udp:0"}) == DetectionsSettings(detections="udp:0")
    with pytest.raises(InputError, match="^--clear-after: must be a finite number >= 0, got inf"):
        LiveOptions(sensor="detections", detections="udp:0", clear_after_s=float("inf")).check()
    with pytest.raises(InputError, match="^--sensor: the settings of 'detections' must be a DetectionsSettings"):
        LiveOptions(sensor="detections", sensor_settings=NoSettings()).check()


def test_a_registered_source_brings_its_planner_sensor_model(scripted):
    assert live_overrides({"max_steps": 4}, "scripted") == {"max_steps": 4, **ScriptedSource.planner_overrides}
    assert live_overrides({"search.z_neg": 0.3}, "scripted") == {"search.z_neg": 0.3}  # --set wins
    assert live_overrides(None, "sim") == {}


# --- the third source, flown ------------------------------------------------------------------------
def test_a_source_from_a_test_module_flies_and_replays(scripted, tmp_path):
    out = tmp_path / "scripted.mcap"
    settings = ScriptedSettings(at_step=2, report="north", confidence=0.8)
    res = fly_live(_spec(6, "scripted"), out, LiveOptions(sensor="scripted", sensor_settings=settings,
                                                          inputs="udp:127.0.0.1:0"))
    assert (res.mission.reason, res.mission.steps, res.reports, res.reports_rejected) == ("max_steps", 6, 6, 0)
    obs = _messages(out, topics.UAS_OBSERVATION)
    assert [o.observation for o in obs] == [0, 0, CODES["north"], 0, 0, 0]
    assert {o.source for o in obs} == {"scripted"} and [len(o.reports) for o in obs] == [1] * 6
    assert obs[2].reports[0].raw == {"kind": "scripted", "report": "north", "confidence": 0.8}
    assert not _messages(out, topics.SIM_TRUTH)  # a real source: no hidden target drawn
    start = _messages(out, topics.MISSION_START)[0]
    assert start.settings["live"] == {"vehicle": "sim", "sensor": "scripted", "inputs": "udp:127.0.0.1:0",
                                      "at_step": 2, "report": "north", "confidence": 0.8}
    assert {k: start.planner_config["search"][k] for k in ("z_true", "z_prox", "z_neg")} == \
        ScriptedSource.planner_overrides
    report = replay(out)
    assert report.identical, report.divergences[:3]
    assert report.steps == 6


def test_the_scripted_report_moves_the_belief_as_bayes_says(scripted, tmp_path):
    """The posterior after step 2, worked out from the logged prior belief grid and the sensor model."""
    out = tmp_path / "bayes.mcap"
    fly_live(_spec(3, "scripted"), out, LiveOptions(sensor="scripted", sensor_settings=ScriptedSettings(report="east"),
                                                    inputs="udp:127.0.0.1:0"))
    obs = _messages(out, topics.UAS_OBSERVATION)
    beliefs = {b.step: b.probabilities.to_numpy().astype(np.float64) for b in _messages(out, topics.PLANNER_BELIEF)}
    before, after = beliefs[1], beliefs[2]
    cfg = SearchConfig(**_messages(out, topics.MISSION_START)[0].planner_config["search"])
    problem = SearchProblem(np.zeros((SC.grid.rows, SC.grid.cols)), (0, 0), cfg)
    robot = (obs[2].robot_row, obs[2].robot_col)
    lik = problem.observation_likelihood(robot, CODES["east"])
    post = before * lik  # Bayes: prior x P(east | robot, target)
    np.testing.assert_allclose(after, post / post.sum(), atol=1e-6)
    sensed = lik > 0  # the cells "east" can come from: all the mass is there now
    assert after[~sensed].sum() == 0.0 and after[sensed].sum() == pytest.approx(1.0, abs=1e-6)
    assert before[sensed].sum() < 0.1  # before the report the target was most likely elsewhere


def test_replay_catches_reports_that_disagree_with_the_observation(tmp_path):
    class Lying(ScriptedSensor):
        def observe(self, step, state, problem):
            code = super().observe(step, state, problem)
            if code:  # says north, reports the step as clear
                self.reports[step] = [DetectionRecord(source="lying", raw={"kind": "clear"}, accepted=True,
                                                      observation=0)]
            return code

    class LyingSource(ScriptedSource):
        name = "lying"

        def open(self, settings, ctx):
            opened = super().open(settings, ctx)
            return type(opened)(build=lambda run: Lying(settings, opened.reports), reports=opened.reports)

    register_source(LyingSource)
    try:
        out = tmp_path / "lying.mcap"
        fly_live(_spec(4, "lying"), out, LiveOptions(sensor="lying", sensor_settings=ScriptedSettings(at_step=1),
                                                     inputs="udp:127.0.0.1:0"))
    finally:
        unregister_source("lying")
    report = replay(out)
    assert not report.identical
    assert any(d.topic == topics.UAS_OBSERVATION and d.field == "reports" and d.step == 1 for d in report.divergences)


def test_the_live_cli_takes_the_sources_flags(scripted, tmp_path, capsys):
    out = tmp_path / "cli.mcap"
    rc = main(["live", "--vehicle", "sim", "--sensor", "scripted", "--scripted-step", "1", "--scripted-report", "found",
               "--planner", "lawnmower", "--step-seconds", "0.01", "--set", "max_steps=5", "--inputs",
               "udp:127.0.0.1:0", "--json", "-o", str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["found"] is True and summary["steps"] == 2 and summary["reports"] == 2
    assert _messages(out, topics.MISSION_START)[0].settings["live"]["report"] == "found"
    assert replay(out).identical
    bad = tmp_path / "bad.mcap"
    rc = main(["live", "--sensor", "scripted", "--scripted-step", "-1", "--inputs", "udp:0", "-o", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["missionlog live: error: --scripted-step: Input should be greater than or equal to 0"]
    rc = main(["live", "--sensor", "scripted", "--scripted-report", "up", "--inputs", "udp:0", "-o", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("missionlog live: error: --scripted-report: Input should be")
    assert not list(tmp_path.glob("bad.mcap*"))


def test_an_unregistered_source_is_not_a_choice(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's own refusal of a choice, as for any other flag
        main(["live", "--sensor", "scripted", "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2
    assert err[-1].startswith("missionlog live: error: argument --sensor: invalid choice: 'scripted'")
    assert not list(tmp_path.glob("x.mcap*"))


# --- the console's live mission -----------------------------------------------------------------------
def _fly_in_console(spec, out, **kw) -> LiveMission:
    g = SC.grid
    mission = LiveMission(spec, out, MissionView(rows=g.rows, cols=g.cols, mode="live"), Bus(), **kw).start()
    assert mission.done.wait(60.0), "the console's mission did not end"
    assert mission.error is None, mission.error
    return mission


def test_the_console_flies_a_registered_source_and_the_simulated_one(scripted, tmp_path):
    out = tmp_path / "console.mcap"
    mission = _fly_in_console(_spec(4, "scripted"), out, sensor="scripted",
                              sensor_settings=ScriptedSettings(at_step=0, report="south"))
    assert mission.result is not None and mission.result.steps == 4
    assert [o.observation for o in _messages(out, topics.UAS_OBSERVATION)] == [CODES["south"], 0, 0, 0]
    assert _messages(out, topics.MISSION_START)[0].settings["live"]["sensor"] == "scripted"
    assert not _messages(out, topics.SIM_TRUTH)
    assert replay(out).identical
    sim = tmp_path / "sim.mcap"  # the default: the simulated sensor, as the console always flew it
    _fly_in_console(_spec(3, "sim"), sim)
    assert len(_messages(sim, topics.SIM_TRUTH)) == 1 and "live" not in _messages(sim, topics.MISSION_START)[0].settings
    assert replay(sim).identical


def test_the_console_refuses_an_unknown_source_or_bad_settings_before_recording(tmp_path):
    console = Console(ConsoleConfig(scenario=SC, rescuer=2, record_dir=tmp_path))
    with pytest.raises(InputError, match="^sensor: unknown observation source 'nope'"):
        console.start_mission(MissionRequest(sensor="nope", step_seconds=0.1))
    with pytest.raises(InputError, match="^sensor_settings: clear_after_s: must be a finite number"):
        console.start_mission(MissionRequest(sensor="detections", sensor_settings={"clear_after_s": -2}))
    with pytest.raises(InputError, match="^--detections: there is no stdin here"):
        console.start_mission(MissionRequest(sensor="detections", step_seconds=0.1))
    assert not list(tmp_path.iterdir())


# --- entry points: an installed package's source ---------------------------------------------------------
def test_an_installed_packages_entry_point_is_a_source(monkeypatch):
    from importlib import metadata

    from missionlog.live.sensors import ENTRY_POINT_GROUP, refresh_entry_points, registry

    def entry_points(group):
        assert group == ENTRY_POINT_GROUP
        return [metadata.EntryPoint("scripted", "tests.missionlog._scripted_source:ScriptedSource", group),
                metadata.EntryPoint("misnamed", "tests.missionlog._scripted_source:ScriptedSource", group)]

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)
    refresh_entry_points()
    try:
        assert source_names() == ("sim", "detections", "misnamed", "scripted")
        src = get_source("scripted")
        assert isinstance(src, ScriptedSource) and src is get_source("scripted")  # loaded once
        with pytest.raises(InputError, match="^entry point 'misnamed' .*called 'scripted'"):
            get_source("misnamed")
        with pytest.raises(InputError, match="^register_source: 'scripted' is already an observation source"):
            register_source(ScriptedSource)
    finally:
        monkeypatch.undo()
        refresh_entry_points()
    assert source_names() == ("sim", "detections")


def test_the_example_in_docs_live_md_is_one_module_and_one_registration(tmp_path):
    """The docs' example, run as it is written: its module, its registration, a flight, a replay."""
    import types
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "live.md").read_text()
    section = doc[doc.index("### Adding an observation source"):]
    code = section[section.index("```python\n") + len("```python\n"):]
    code = code[:code.index("```")]
    module = types.ModuleType("my_sensors_scripted")
    exec(compile(code, "docs/live.md", "exec", dont_inherit=True), module.__dict__)  # noqa: S102 - the repository's own docs
    register_source(module.ScriptedSource)
    try:
        out = tmp_path / "doc.mcap"
        settings = module.ScriptedSettings(at_step=1, report="west")
        fly_live(_spec(3, "scripted"), out, LiveOptions(sensor="scripted", sensor_settings=settings,
                                                        inputs="udp:127.0.0.1:0"))
    finally:
        unregister_source("scripted")
    assert [o.observation for o in _messages(out, topics.UAS_OBSERVATION)] == [0, CODES["west"], 0]
    assert replay(out).identical


def test_console_live_flags_take_a_registered_source_and_its_flags(scripted, tmp_path):
    import argparse

    from missionlog.cli.console import _live_spec, parse_live_flags

    console_args = argparse.Namespace(scenario="walker-ranch", rescuer=None)
    args = parse_live_flags(["--sensor", "scripted", "--scripted-step", "0", "--scripted-report", "found",
                             "--set", "max_steps=4", "--step-seconds", "0.01", "-o", "x.mcap"], console_args)
    assert (args.sensor, args.scripted_step) == ("scripted", 0)
    spec = _live_spec(args, SC)
    assert spec.settings.search.z_neg == ScriptedSource.planner_overrides["z_neg"]
    out = tmp_path / "console-live.mcap"
    config = ConsoleConfig(scenario=SC, live_spec=spec, live_output=out, live_sensor=args.sensor,
                           live_sensor_settings=get_source("scripted").settings_from_args(args))
    mission = Console(config).live
    assert isinstance(mission, LiveMission)
    mission.start()
    assert mission.done.wait(60.0) and mission.error is None, mission.error
    assert mission.result is not None and mission.result.found and mission.result.steps == 1
    assert replay(out).identical
    # another source's flags are still refused, never ignored; the default stays the simulated sensor
    with pytest.raises(InputError, match="^--live: --clear-after is not supported by the console's live mission yet"):
        parse_live_flags(["--sensor", "scripted", "--clear-after", "3", "-o", "x.mcap"], console_args)
    assert parse_live_flags(["-o", "x.mcap"], console_args).sensor == "sim"


# --- what a source says of itself is held to ---------------------------------------------------------------
@pytest.mark.parametrize(("attrs", "message"), [
    ({"records_reports": False}, "records_reports is False but its opened reports are a dict"),
    ({"simulated": True}, "is simulated but built an observation source"),
])
def test_a_source_that_misdeclares_itself_is_refused_before_the_recording(tmp_path, attrs, message):
    bad = type("Misdeclared", (ScriptedSource,), {"name": "misdeclared", **attrs})
    register_source(bad)
    try:
        with pytest.raises(InputError, match=f"^observation source 'misdeclared': {message}"):
            fly_live(_spec(3, "sim"), tmp_path / "bad.mcap", LiveOptions(sensor="misdeclared",
                                                                        inputs="udp:127.0.0.1:0"))
    finally:
        unregister_source("misdeclared")
    assert not list(tmp_path.glob("bad.mcap*"))


def test_a_source_without_a_part_must_be_simulated(tmp_path):
    class Nothing(ScriptedSource):
        name = "nothing"
        records_reports = False

        def open(self, settings, ctx):
            return OpenedSensor(build=lambda run: None)

    register_source(Nothing)
    try:
        with pytest.raises(InputError, match="^observation source 'nothing': built no observation source"):
            fly_live(_spec(3, "sim"), tmp_path / "none.mcap", LiveOptions(sensor="nothing", inputs="udp:127.0.0.1:0"))
    finally:
        unregister_source("nothing")
    assert not list(tmp_path.glob("none.mcap*"))


# --- families of settings ---------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5)))
def test_clear_after_is_accepted_exactly_when_finite_and_not_negative(value):
    ok = math.isfinite(value) and value >= 0
    try:
        got = source_settings("detections", {"clear_after_s": value})
    except InputError as exc:
        assert not ok and str(exc).startswith("sensor_settings: clear_after_s: must be a finite number >= 0, got")
        with pytest.raises(InputError, match="^--clear-after: must be a finite number >= 0"):
            LiveOptions(sensor="detections", detections="udp:0", clear_after_s=float(value)).check()
    else:
        assert ok and got.clear_after_s == value


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(at_step=st.integers(0, 4), report=st.sampled_from(sorted(CODES)), seed=st.integers(0, 1000))
def test_every_scripted_flight_replays(scripted, tmp_path_factory, at_step, report, seed):
    """Whatever the script, the observations are the script's and the recording replays."""
    out = tmp_path_factory.mktemp("scripted") / "p.mcap"
    res = fly_live(_spec(4, "scripted", seed=seed), out, LiveOptions(
        sensor="scripted", sensor_settings=ScriptedSettings(at_step=at_step, report=report), inputs="udp:127.0.0.1:0"))
    steps = at_step + 1 if report == "found" and at_step < 4 else 4
    expected = [CODES[report] if t == at_step else 0 for t in range(steps)]
    assert [o.observation for o in _messages(out, topics.UAS_OBSERVATION)] == expected
    assert res.mission.steps == steps and res.mission.found == (report == "found" and at_step < 4)
    assert replay(out).identical
