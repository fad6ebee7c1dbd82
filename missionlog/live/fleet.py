"""A live fleet (issue 29): K simulated aircraft on one belief in real time, watched live, recorded.

``missionlog live --aircraft K`` / ``--fleet FILE.json`` with the simulated vehicle: every step is
paced to ``--step-seconds`` of wall time (:class:`~missionlog.live.pacing.StepPacer`), operator
inputs arrive from ``--inputs`` and Foxglove's Publish panel as in a single live mission, and the
fleet's messages (docs/fleet.md: ``/fleet/*``, ``/uas/<name>/location``, the belief) go to the
recording and, through a :class:`~missionlog.mission.sinks.ViewerSink`, to the live viewers (each
aircraft's ``LocationFix`` appears on Foxglove's map as it flies). The mission itself is
:func:`missionlog.mission.fleet.run_fleet_mission`; ``/mission/start`` records ``settings.live``.
With ``--vehicle NAME=mavlink:URL`` once per aircraft the fleet is flown
(:mod:`missionlog.live.fleet_vehicles`: one link, failsafes and pilot override per aircraft; one
aircraft out leaves the others flying); its steps are then paced by the legs, not ``--step-seconds``.
With ``--sensor detections`` each aircraft's observations come from one ``--detections`` feed whose
reports name their aircraft (:mod:`missionlog.live.fleet_detections`, recorded on
``/uas/<name>/observation``); ``--record-timing`` writes each step's ``/timing``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import IO, Any

from missionlog.core.errors import InputError
from missionlog.core.signals import StopFlag, stop_on_signals
from missionlog.live.fleet_detections import (
    FleetBeliefs,
    FleetLiveDetections,
    FleetObservationRecorder,
)
from missionlog.live.fleet_vehicles import (
    DEFAULT_SEPARATION_M,
    AircraftEnd,
    FlownFleetRecorder,
    aircraft_settings,
    fleet_for_vehicles,
    fleet_topics,
    fleet_vehicles,
    live_settings,
    open_flights,
)
from missionlog.live.flight import LiveOptions, open_session
from missionlog.live.pacing import StepPacer, WithTimed
from missionlog.live.parts import FeedInputs, LiveDetections
from missionlog.live.sensors.registry import OpenedSensor, SensorRun
from missionlog.live.vehicle import VehicleSpec
from missionlog.live.vehicle.flight import EndReport
from missionlog.log import MissionWriter, topics
from missionlog.log.schemas import UasObservation
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.arrivals import InputObserver
from missionlog.mission.fleet import FleetMissionResult, MissionFleet, run_fleet_mission
from missionlog.mission.inputs_file import TimedInput
from missionlog.mission.sinks import ViewerSink
from missionlog.mission.spec import MissionSpec


def check_fleet_options(opts: LiveOptions) -> None:
    """InputError for what a live fleet cannot do: one nameless MAVLink vehicle, a sensor other than sim or
    detections."""
    if opts.vehicle.kind != "sim":
        raise InputError("--vehicle: a live fleet flies one link per aircraft: give --vehicle NAME=mavlink:URL "
                         "once per aircraft (NAME as the fleet names it: uas1..uasK with --aircraft K)")
    if opts.sensor_kind not in ("sim", "detections"):
        raise InputError(f"--sensor: a live fleet observes with sim or detections, not {opts.sensor_kind!r}")


def fly_live_fleet(spec: MissionSpec, mfleet: MissionFleet, output: str | Path, opts: LiveOptions, *,
                   stdin: IO[str] | None = None, stop: StopFlag | None = None,
                   on_input: InputObserver | None = None, on_ready: Callable[[dict[str, str]], None] | None = None,
                   timed: Sequence[TimedInput] = (), vehicles: Mapping[str, VehicleSpec] | None = None,
                   on_end: Callable[[EndReport], None] | None = None, ends: list[AircraftEnd] | None = None,
                   separation_m: float = DEFAULT_SEPARATION_M,
                   on_report: Callable[[str, int, DetectionRecord], None] | None = None,
                   ) -> tuple[FleetMissionResult, dict[str, str], str | None]:
    """Fly the fleet live (module docstring): (the mission's result, the viewers' addresses, why it was stopped).

    ``vehicles``: each aircraft's ``--vehicle`` (None: all simulated); ``on_end`` is told an end action carried
    out after an error; ``ends``, when given, receives each flown aircraft's :class:`AircraftEnd`;
    ``separation_m``: aircraft i flies ``--agl`` + i x it; ``on_report(aircraft, step, record)`` is told of each
    live report taken (``--sensor detections``)."""
    check_fleet_options(opts)
    per_aircraft = {}
    if vehicles:
        mfleet = fleet_for_vehicles(spec, mfleet, vehicles)
        per_aircraft = aircraft_settings(opts.flight, mfleet, separation_m)
    out = Path(output)
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    if not out.parent.exists():
        raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
    if not (math.isfinite(spec.step_seconds) and spec.step_seconds > 0):
        raise InputError(f"--step-seconds: must be a finite number > 0, got {spec.step_seconds!r}")
    flag = stop if stop is not None else StopFlag()
    names = [a.name for a in mfleet.aircraft]
    for name in getattr(opts.sensor_section(), "aircraft_feeds", {}) if opts.sensor_kind != "sim" else ():
        if name not in names:  # before any feed is opened
            raise InputError(f"--detections: {name!r} is no aircraft of the fleet ({', '.join(names)})")
    with ExitStack() as stack, stop_on_signals(flag):
        ahead = fleet_topics(mfleet, vehicles)
        if opts.sensor_kind == "detections":
            ahead.update({topics.aircraft_topic(a.name, "observation"): UasObservation for a in mfleet.aircraft})
        session = open_session(spec, opts, flag, stack, stdin=stdin if stdin is not None else sys.stdin,
                               on_ready=on_ready, advertise=ahead)
        beliefs = FleetBeliefs()
        sensor = fleet_sensor(session.sensor, mfleet, beliefs, flag, on_report) if opts.sensor_kind != "sim" else None
        flights = open_flights(spec, mfleet, vehicles, per_aircraft, flag, stack, on_end) if vehicles else {}
        live: Any = FeedInputs(session.inputs, None if flights else StepPacer(spec.step_seconds, flag))
        inputs = WithTimed(live, timed) if timed else live
        viewers = [ViewerSink(session.listeners)] if session.listeners else []
        settings = opts.settings_json(None)
        crafts, recorders = None, []
        if flights:
            assert vehicles is not None
            settings = live_settings(settings, vehicles, flights, opts.flight)
            crafts = fleet_vehicles(mfleet, flights, flag)

        def companions(rec: Any) -> list[Any]:
            more: list[Any] = [beliefs]
            if sensor is not None:
                more.append(FleetObservationRecorder(rec, sensor, opts.sensor_kind))
            if flights:
                recorders.append(FlownFleetRecorder(rec, crafts or [], flag))
            return more + recorders[-1:]

        with MissionWriter(out) as writer:
            result = run_fleet_mission(spec, mfleet, writer=writer, inputs=inputs, stop=flag, on_input=on_input,
                                       sinks=viewers, start_settings={"live": settings}, vehicles=crafts,
                                       companions=companions, sensor=sensor,
                                       on_belief=beliefs.told if sensor is not None else None,
                                       vehicle_failure="out" if flights else "end", no_follow=bool(flights))
        if ends is not None and recorders:
            ends.extend(recorders[0].ends())
        why = f"operator: {flag.reason}" if result.reason == "interrupted" else None
        return result, dict(session.viewers), why
    raise AssertionError("unreachable")  # pragma: no cover


def fleet_sensor(opened: OpenedSensor, mfleet: MissionFleet, beliefs: FleetBeliefs, flag: StopFlag,
                 on_report: Callable[[str, int, DetectionRecord], None] | None) -> FleetLiveDetections:
    """The fleet's live detections over the feed the ``detections`` source opened (its Foxglove publishes too)."""
    single = opened.build(SensorRun(beliefs, flag, None))
    if not isinstance(single, LiveDetections):  # pragma: no cover - check_fleet_options admits detections only
        raise InputError("--sensor: a live fleet's detections need the detections source")
    return FleetLiveDetections(single.feed, single.calibration, single.clear_after_s,
                               [a.name for a in mfleet.aircraft], beliefs, flag, on_report)
