"""A live mission, wired: the one engine with a vehicle, a sensor, live inputs and viewers plugged in.

:func:`fly_live` checks and opens everything that can fail before the recording exists (flags,
feeds, viewers' ports, the vehicle's HEARTBEAT and position, the take-off), so bad input ends
with one line and exit 2 and no file. Then it records the mission like any other, through
:func:`missionlog.mission.run.run_mission` (the spec's ``/mission/start`` with the live settings under
``settings.live``, the shipped inputs and map revision 0, then :class:`planner.engine.Engine`),
with these :class:`~missionlog.mission.run.MissionParts` plugged in:

- the vehicle: the simulated grid (``--vehicle sim``, paced to ``step_seconds``) or
  :class:`~missionlog.live.parts.FlownVehicle` (``--vehicle mavlink:URL``),
- the sensor: the observation source ``--sensor`` names, found in the registry
  (:mod:`missionlog.live.sensors`: each source brings its settings section, flags and planner sensor
  model, opens itself before the recording and builds the engine's part): ``sim``, the simulated one
  against a target drawn as ``simulate`` draws it (logged on ``/sim/truth``; with a MAVLink vehicle
  it is applied at the cell the vehicle reached), ``detections``
  (:class:`~missionlog.live.parts.LiveDetections`), or a registered one,
- the operator inputs of ``--inputs`` and of the Foxglove Publish panel,
- listeners: the mission's recorder with the flight's facts and the vehicle's messages
  (:func:`~missionlog.live.recorder.live_recorder`), writing to the file and, through a
  :class:`~missionlog.mission.sinks.ViewerSink`, to the live viewers (every message encoded once).

A stop (SIGINT/SIGTERM, the pilot, the battery, the position, the link) ends the mission
``interrupted`` with the recording finished properly. Every end of a flown mission then has its
end action (``--on-end hold|rtl|land|none``, :meth:`MavlinkFlight.finish`): the end of the
search, a stop, a battery or position fault and an error get ``--on-end`` (hold by default); a
pilot takeover gets nothing (the pilot has it), a lost link the autopilot's own failsafe. The
last ``/uas/state`` records what was commanded; after an error that ends the recording early
(or before it exists) ``on_end`` is told instead.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

from pydantic import BaseModel

from missionlog.area.clock import view_of_spec
from missionlog.core.errors import InputError, one_line
from missionlog.core.signals import StopFlag, stop_on_signals
from missionlog.live.detections import Calibration
from missionlog.live.feeds import Feed, MergedFeed, PushFeed, open_feed
from missionlog.live.pacing import StepPacer, WithTimed
from missionlog.live.parts import BeliefTracker, FeedInputs, FlownVehicle
from missionlog.live.recorder import live_recorder
from missionlog.live.sensors.detections import DETECTOR_SENSOR_MODEL
from missionlog.live.sensors.registry import (
    ObservationSourceType,
    OpenedSensor,
    SensorContext,
    SensorRun,
    build_part,
    get_source,
)
from missionlog.live.vehicle import FlightSettings, MavlinkFlight, MavlinkLink, Terrain, VehicleSpec
from missionlog.live.vehicle.flight import EndReport
from missionlog.log import MissionWriter
from missionlog.log.schemas.base import LogModel
from missionlog.mission.arrivals import InputObserver
from missionlog.mission.inputs_file import TimedInput
from missionlog.mission.recorder import Recorder
from missionlog.mission.run import MissionParts, MissionResult, run_mission
from missionlog.mission.sinks import ViewerSink
from missionlog.mission.spec import MissionSpec
from planner.engine import Listener

Sensor = str  # an observation source's name (missionlog.live.sensors: "sim", "detections", or a registered one)
__all__ = ["DETECTOR_SENSOR_MODEL", "LiveOptions", "LiveResult", "end_cause", "fly_live", "live_overrides",
           "open_session"]


def live_overrides(overrides: dict[str, Any] | None, sensor: Sensor) -> dict[str, Any]:
    """``overrides`` with the source's sensor model (``planner_overrides``: for live detections
    :data:`DETECTOR_SENSOR_MODEL`) added when none of its keys is set."""
    out = dict(overrides or {})
    model = get_source(sensor).planner_overrides
    if model and not any(k.rsplit(".", 1)[-1] in model for k in out):
        out.update(model)
    return out


@dataclass(frozen=True)
class LiveOptions:
    """What makes a live mission live (the ``missionlog live`` flags beyond the mission's own)."""

    vehicle: VehicleSpec = field(default_factory=lambda: VehicleSpec(kind="sim"))
    flight: FlightSettings = field(default_factory=FlightSettings)
    sensor: Sensor | None = None  # None: "sim" for the simulated vehicle, "detections" for a MAVLink one
    # the ``detections`` source's settings when ``sensor_settings`` is None (the 0.3 fields)
    detections: str = "stdin"  # stdin | FILE | FIFO | udp:[HOST:]PORT
    calibration: Calibration = field(default_factory=Calibration)
    clear_after_s: float = 2.0
    sensor_settings: BaseModel | None = None  # the source's settings section (None: from the fields above)
    inputs: str = "stdin"  # stdin | FIFO | udp:[HOST:]PORT
    foxglove: tuple[str, int] | None = None
    rerun: tuple[str, int] | None = None
    rerun_memory: str = "512MiB"

    @property
    def sensor_kind(self) -> Sensor:
        if self.sensor is not None:
            return self.sensor
        return "sim" if self.vehicle.kind == "sim" else "detections"

    @property
    def sensor_source(self) -> ObservationSourceType:
        """The registered observation source of ``sensor_kind`` (InputError naming ``--sensor`` when unknown)."""
        return get_source(self.sensor_kind)

    def sensor_section(self) -> BaseModel:
        """The source's settings: ``sensor_settings``, else the source's own from these options."""
        source = self.sensor_source
        settings = self.sensor_settings if self.sensor_settings is not None else source.settings_from_options(self)
        if not isinstance(settings, source.settings_model):
            raise InputError(f"--sensor: the settings of {source.name!r} must be a {source.settings_model.__name__}, "
                             f"got a {type(settings).__name__}")
        return settings

    def check(self) -> None:
        """InputError naming the flag of the first bad or conflicting value."""
        self.flight.check()
        self.sensor_source.check(self.sensor_section(), self)

    def settings_json(self, flight: MavlinkFlight | None) -> dict[str, Any]:
        """What ``/mission/start`` records of these options (under ``settings.live``)."""
        f = self.flight
        out: dict[str, Any] = {"vehicle": self.vehicle.label, "sensor": self.sensor_kind, "inputs": self.inputs}
        out.update(self.sensor_source.settings_json(self.sensor_section()))
        if flight is not None:
            out.update(autopilot=flight.guidance.name if flight.guidance else None, **flight_settings_json(f))
        return out


def flight_settings_json(f: FlightSettings) -> dict[str, Any]:
    """A MAVLink flight's settings as ``/mission/start`` records them (``settings.live``)."""
    return dict(agl_m=f.agl_m, takeoff=f.takeoff, tolerance_m=f.tolerance_m, leg_timeout_s=f.leg_timeout_s,
                link_lost_s=f.link_lost_s, min_battery_pct=f.min_battery_pct, speed_mps=f.speed_mps,
                battery_grace_s=f.battery_grace_s, on_end=f.on_end,
                altitude_reference="scenario terrain (cells.csv elevation_m) + agl_m, AMSL")


@dataclass
class LiveResult:
    """How a live mission ended: the mission's result, and what the flight and the sensor did."""

    mission: MissionResult
    interruption: str | None = None
    legs: int = 0
    timeouts: int = 0
    reports: int = 0
    reports_rejected: int = 0
    viewers: dict[str, str] = field(default_factory=dict)
    end: EndReport | None = None  # what the end commanded (a flown vehicle only)

    def summary(self) -> dict[str, Any]:
        out = self.mission.summary()
        out.update(interruption=self.interruption, legs=self.legs, leg_timeouts=self.timeouts,
                   reports=self.reports, reports_rejected=self.reports_rejected, viewers=self.viewers)
        if self.end is not None:
            out["end_action"] = {"action": self.end.action, "cause": self.end.cause,
                                 "commanded": self.end.commanded, "result": self.end.result}
        return out


@dataclass
class _Session:
    """Everything opened for one live mission (closed in reverse order by the ExitStack)."""

    inputs: Feed
    sensor: OpenedSensor
    flight: MavlinkFlight | None
    listeners: list[Any]
    viewers: dict[str, str]


def _open_feeds(opts: LiveOptions, stdin: IO[str] | None, stack: ExitStack) -> tuple[Feed, OpenedSensor, PushFeed]:
    pushed_inputs = PushFeed("foxglove")
    inputs = open_feed(opts.inputs, "--inputs", stdin=stdin)
    stack.callback(inputs.close)
    sensor = opts.sensor_source.open(opts.sensor_section(), SensorContext(stack, stdin, opts.foxglove is not None))
    return inputs, sensor, pushed_inputs


def _open_viewers(opts: LiveOptions, pushed_inputs: PushFeed, sensor: OpenedSensor, stack: ExitStack,
                  ahead: Mapping[str, type[LogModel]] | None = None) -> tuple[list[Any], dict[str, str]]:
    listeners: list[Any] = []
    urls: dict[str, str] = {}
    if opts.foxglove is not None:
        from missionlog.live.viewers.foxglove_live import FoxgloveLive

        fox = FoxgloveLive(*opts.foxglove, on_input=pushed_inputs.push, on_detection=sensor.push)
        stack.callback(fox.close)
        for topic, model in (ahead or {}).items():  # a fleet's per-aircraft topics, before any client can connect
            fox.advertise(topic, model)
        listeners.append(fox)
        urls["foxglove"] = f"ws://{fox.host}:{fox.port}"
    if opts.rerun is not None:
        from missionlog.live.viewers.rerun_live import RerunLive

        rr_live = RerunLive(*opts.rerun, memory_limit=opts.rerun_memory)
        stack.callback(rr_live.close)
        listeners.append(rr_live)
        urls["rerun"] = rr_live.url
    return listeners, urls


def _end_on_error(flight: MavlinkFlight, told: Callable[[EndReport], None] | None) -> Callable[..., bool]:
    """An exit callback: after an error (or a second Ctrl-C) the end action is still carried out, once.

    A bad-input error (a refused arm, a mode not entered) says what was then commanded in its one line.
    """
    def on_exit(exc_type: Any, exc: BaseException | None, tb: Any) -> bool:
        if exc_type is None or exc is None or flight.end is not None:
            return False
        cause = ("operator: stopped" if issubclass(exc_type, KeyboardInterrupt) else f"error: {one_line(exc)}")
        try:
            report = flight.finish(cause)
        except Exception:  # noqa: BLE001 - the first error is the one to report
            return False
        if isinstance(exc, InputError):
            if report.commanded is not None:  # still one line: the error, then what the vehicle was told
                raise InputError(f"{one_line(exc)}; then --on-end {report.action}: {report.commanded}, "
                                 f"{report.result}") from None
            return False
        if told is not None:
            told(report)
        return False

    return on_exit


def _open_flight(spec: MissionSpec, opts: LiveOptions, stop: StopFlag, stack: ExitStack,
                 told: Callable[[EndReport], None] | None = None) -> MavlinkFlight | None:
    if opts.vehicle.kind != "mavlink":
        return None
    terrain = Terrain.of(spec.scenario)
    link = MavlinkLink(opts.vehicle).open()
    flight = MavlinkFlight(link, terrain, opts.flight, stop=stop.is_set)
    stack.callback(flight.close)
    stack.push(_end_on_error(flight, told))  # runs before the close
    flight.connect()
    flight.prepare(spec.start)
    return flight


def open_session(spec: MissionSpec, opts: LiveOptions, stop: StopFlag, stack: ExitStack, *,
                 stdin: IO[str] | None = None, on_ready: Callable[[dict[str, str]], None] | None = None,
                 on_end: Callable[[EndReport], None] | None = None,
                 advertise: Mapping[str, type[LogModel]] | None = None) -> _Session:
    """Open feeds, viewers and the vehicle (all before the recording); InputError when any fails.

    ``advertise``: topics beyond the standard ones that the live viewers announce from the start."""
    opts.check()
    inputs, sensor, pushed_inputs = _open_feeds(opts, stdin, stack)
    listeners, urls = _open_viewers(opts, pushed_inputs, sensor, stack, advertise)
    address = getattr(inputs, "address", None)
    if address is not None:
        urls["inputs"] = address
    urls.update(sensor.urls)
    flight = _open_flight(spec, opts, stop, stack, on_end)
    if on_ready is not None:  # told once everything is open (bad input stays one line)
        on_ready(urls)
    merged_inputs = MergedFeed(inputs, pushed_inputs) if opts.foxglove else inputs
    return _Session(merged_inputs, sensor, flight, listeners, urls)


def fly_live(spec: MissionSpec, output: str | Path, opts: LiveOptions, *, stdin: IO[str] | None = None,
             stop: StopFlag | None = None, on_input: InputObserver | None = None,
             on_report: Callable[[int, Any], None] | None = None,
             on_ready: Callable[[dict[str, str]], None] | None = None,
             listeners: Sequence[Listener] = (), timed: Sequence[TimedInput] = (),
             on_end: Callable[[EndReport], None] | None = None) -> LiveResult:
    """Fly ``spec`` live (see the module docstring); ``on_ready(urls)`` is told the viewers' addresses,
    ``listeners`` are more engine listeners (after the recorder), ``timed`` the inputs of an inputs
    file (each arriving during its ``at_step``, beside the live ones), ``on_end`` the end action
    carried out after an error (the recording cannot hold it then)."""
    out = Path(output)
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    if not out.parent.exists():
        raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
    if opts.vehicle.kind == "sim" and not (math.isfinite(spec.step_seconds) and spec.step_seconds > 0):
        raise InputError(f"--step-seconds: must be a finite number > 0, got {spec.step_seconds!r}")
    flag = stop if stop is not None else StopFlag()
    with ExitStack() as stack, stop_on_signals(flag):
        session = open_session(spec, opts, flag, stack, stdin=stdin if stdin is not None else sys.stdin,
                               on_ready=on_ready, on_end=on_end)
        beliefs = BeliefTracker()  # the sensor's part is built (and checked) before the recording exists
        sensor = build_part(opts.sensor_source, session.sensor, SensorRun(beliefs, flag, on_report))
        with MissionWriter(out) as writer:
            return _record(spec, opts, session, writer, flag, on_input, (beliefs, sensor), list(listeners), timed)
    raise AssertionError("unreachable")  # pragma: no cover


def _record(spec: MissionSpec, opts: LiveOptions, session: _Session, writer: Any, flag: StopFlag,
            on_input: InputObserver | None, sensing: tuple[BeliefTracker, Any],
            extra: list[Listener], timed: Sequence[TimedInput] = ()) -> LiveResult:
    """Record the mission on ``writer`` through :func:`run_mission`, the session's parts plugged in
    (``sensing``: the belief tracker and the observation source's engine part, None: the simulated one)."""
    flight = session.flight
    beliefs, sensor = sensing
    vehicle = FlownVehicle(flight, flag) if flight is not None else None
    reports = session.sensor.reports

    def finish(result: Any) -> EndReport | None:
        if flight is None:
            return None
        return flight.finish(end_cause(result, vehicle.interruption if vehicle is not None else None, flag))

    def recorder(sink: Any) -> Recorder:
        return live_recorder(sink, spec.scenario, record_timing=spec.record_timing, flight=flight,
                             legs=vehicle.legs if vehicle is not None else None,
                             reports=reports, sensor_label=opts.sensor_kind,
                             view=view_of_spec(spec), finish=finish)

    viewers = [ViewerSink(session.listeners)] if session.listeners else []
    parts = MissionParts(vehicle=vehicle, sensor=sensor, listeners=[beliefs, *extra], recorder=recorder, sinks=viewers,
                         start_settings={"live": opts.settings_json(flight)})
    pacer = StepPacer(spec.step_seconds, flag) if flight is None else None
    live_inputs = FeedInputs(session.inputs, pacer)
    inputs = WithTimed(live_inputs, timed) if timed else live_inputs  # type: ignore[arg-type]
    mission = run_mission(spec, writer=writer, inputs=inputs, stop=flag, on_input=on_input, parts=parts)
    why = None
    if mission.reason == "vehicle":  # the pilot, the battery, the link or the operator stopped the flight
        mission = replace(mission, reason="interrupted")
        why = vehicle.interruption if vehicle is not None else None
    elif mission.reason == "interrupted":
        why = f"operator: {flag.reason}"
    records = [r for rs in (reports.values() if reports is not None else ()) for r in rs]
    legs = list(vehicle.legs.values()) if vehicle is not None else []
    return LiveResult(mission=mission, interruption=why, legs=len(legs), timeouts=sum(1 for leg in legs if leg.timed_out),
                      reports=len(records), reports_rejected=sum(1 for r in records if not r.accepted),
                      viewers=dict(session.viewers), end=flight.end if flight is not None else None)


def end_cause(result: Any, interruption: str | None, flag: StopFlag) -> str:
    """Why the commanding ended, from the engine's result: the vehicle's interruption, a stop, or the search's end."""
    if result.reason == "vehicle":
        return interruption or result.vehicle_error or "vehicle: could not carry out the move"
    if result.reason == "interrupted":
        return f"operator: {flag.reason or 'stop'}"
    return f"search ended: {result.reason}"
