"""Live detections for a fleet (issue 29): one feed of reports, each naming its aircraft; each aircraft judged alone.

``missionlog live --aircraft K --sensor detections`` (or ``--fleet``, or flown ``--vehicle NAME=...``)
reads one ``--detections`` feed (stdin, FILE, FIFO, ``udp:[HOST:]PORT``; Foxglove's
``/uas/detection`` joins it) whose report lines carry ``"aircraft": NAME`` beside the single-aircraft
report (:mod:`missionlog.live.detections`), e.g. ``{"aircraft": "uas2", "kind": "detection",
"confidence": 0.9}``. The fleet engine observes its aircraft in the fleet's order; each aircraft's
look takes the reports for it (:class:`AircraftDetections`, the single aircraft's
:class:`~missionlog.live.parts.LiveDetections` rule: the step's accepted reports combined, the
same calibration, ``clear`` after ``--clear-after`` seconds without one, counted from the step's
first look so that the fleet waits once a step, not once an aircraft). A line without
``"aircraft"``, or naming no aircraft of the fleet, is rejected with a one-line reason and
logged among the reports of the aircraft looking when it arrived; the mission goes on. Reports
for an aircraft that arrive after its look of the step wait for its next look.

Each aircraft's reports of a step are recorded on ``/uas/<name>/observation`` (the single
aircraft's ``/uas/observation`` message: its cell, the observation, ``source``, ``reports``),
which replay re-judges per aircraft (:mod:`missionlog.readback.fleet`). With ``--record-timing``
each step's ``/timing`` (:mod:`missionlog.mission.fleet_timing`) also holds, per aircraft, the
milliseconds its look took (``other_ms``: ``observe_ms.<name>``, from :attr:`FleetLiveDetections.observe_ms`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from missionlog.core.errors import printable
from missionlog.core.json_input import parse_json
from missionlog.live.detections import Calibration, ReportLine, judge_report
from missionlog.live.feeds import AircraftFeed, Feed
from missionlog.live.parts import LiveDetections, collect_reports
from missionlog.log import topics
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.messages import observation_message
from missionlog.mission.recorder import Recorder
from planner.fleet.engine import FleetListener, FleetStart, FleetStepRecord
from planner.model import AgentState, SearchProblem

AIRCRAFT_KEY = "aircraft"


class FleetBeliefs(FleetListener):
    """The fleet's belief as the engine holds it now: at launch, after each aircraft's update, after each step."""

    def __init__(self) -> None:
        self.belief: Any = None

    def on_start(self, start: FleetStart) -> None:
        self.belief = start.belief

    def on_step(self, record: FleetStepRecord) -> None:
        self.belief = record.belief

    def told(self, belief: Any) -> None:
        """An aircraft's observation updated the belief (the next aircraft's look is judged against it)."""
        self.belief = belief


def route_report(item: ReportLine, calibration: Calibration, names: Sequence[str]) -> tuple[str | None, DetectionRecord]:
    """(the aircraft a report line is for, or None; the line judged, its raw form keeping ``aircraft``).

    A line on an aircraft's own feed (``item.aircraft``) is that aircraft's: it needs no ``aircraft``,
    and one naming another aircraft is rejected (and logged with the feed's aircraft)."""
    obj, problem = parse_json(item.text.strip())
    if problem is not None or not isinstance(obj, dict):
        return item.aircraft, judge_report(item, calibration)  # not a JSON object: the single-aircraft reason
    name = obj.get(AIRCRAFT_KEY, item.aircraft)
    known = ", ".join(names)
    why = None
    if item.aircraft is not None and name != item.aircraft:
        why = f"aircraft: {name!r} on the feed of {item.aircraft} ({item.source}); a line there is {item.aircraft}'s"
    elif name is None or not isinstance(name, str) or name not in names:
        why = (f"aircraft: missing (a fleet's report names its aircraft: one of {known})" if name is None else
               f"aircraft: {name!r} is no aircraft of the fleet ({known})")
    if why is not None:
        return item.aircraft, DetectionRecord(source=item.source, line=item.line, wall_time_ns=item.wall_time_ns,
                                              raw=obj, accepted=False, rejection_reason=printable(why))
    rest = {k: v for k, v in obj.items() if k != AIRCRAFT_KEY}
    judged = judge_report(ReportLine(item.source, item.line, item.wall_time_ns, json.dumps(rest)), calibration)
    assert isinstance(name, str)
    return name, judged.model_copy(update={"raw": {AIRCRAFT_KEY: name, **judged.raw}})


@dataclass
class ReportRouter:
    """One feed shared by the fleet: its lines sorted by aircraft, and the step's one ``--clear-after`` deadline."""

    feed: Feed
    calibration: Calibration
    clear_after_s: float
    names: tuple[str, ...]
    stop: Any = None
    pending: dict[str, list[DetectionRecord]] = field(default_factory=dict)
    strays: list[DetectionRecord] = field(default_factory=list)
    step: int | None = None
    deadline: float = 0.0

    def _pump(self, looking: str) -> None:
        """Take what arrived; an aircraft's own FILE feed (one line a look) is read only at its own look."""
        for feed in getattr(self.feed, "feeds", [self.feed]):
            if isinstance(feed, AircraftFeed) and feed.paced and feed.aircraft != looking:
                continue
            for item in feed.drain():
                name, record = route_report(item, self.calibration, self.names)
                if name is None:
                    self.strays.append(record)
                else:
                    self.pending.setdefault(name, []).append(record)

    def _take(self, name: str) -> list[DetectionRecord]:
        out = self.strays + self.pending.pop(name, [])
        self.strays = []
        return out

    def collect(self, step: int, name: str) -> list[DetectionRecord]:
        """Aircraft ``name``'s reports of ``step``: until one is accepted or the step's deadline (then ``clear``)."""
        if self.step != step:
            self.step, self.deadline = step, time.monotonic() + self.clear_after_s

        def take() -> list[DetectionRecord]:
            self._pump(name)
            return self._take(name)

        return collect_reports(take, self.feed, self.deadline, self.clear_after_s, self.stop)


class AircraftDetections(LiveDetections):
    """One aircraft's live detections: the single-aircraft part, its reports taken from the fleet's router."""

    def __init__(self, router: ReportRouter, name: str, beliefs: FleetBeliefs, on_report: Any = None) -> None:
        super().__init__(router.feed, router.calibration, router.clear_after_s, beliefs, router.stop,  # type: ignore[arg-type]
                         records={}, on_report=on_report)
        self.router = router
        self.name = name

    def _collect(self, step: int) -> list[DetectionRecord]:
        return self.router.collect(step, self.name)


class FleetLiveDetections:
    """The fleet engine's observation source for live reports: aircraft ``index`` looks through its own part."""

    def __init__(self, feed: Feed, calibration: Calibration, clear_after_s: float, names: Sequence[str],
                 beliefs: FleetBeliefs, stop: Any = None,
                 on_report: Callable[[str, int, DetectionRecord], None] | None = None) -> None:
        self.names = tuple(names)
        self.router = ReportRouter(feed, calibration, clear_after_s, self.names, stop)
        self.parts = [AircraftDetections(self.router, n, beliefs, None if on_report is None else
                                         (lambda step, r, n=n: on_report(n, step, r))) for n in self.names]
        self.observe_ms: dict[int, dict[str, float]] = {}  # step -> aircraft -> its look's milliseconds

    def observe(self, step: int, index: int, state: AgentState, problem: SearchProblem) -> int:
        t0 = time.perf_counter()
        code = self.parts[index].observe(step, state, problem)
        self.observe_ms.setdefault(step, {})[self.names[index]] = (time.perf_counter() - t0) * 1e3
        return code

    def records(self, name: str) -> dict[int, list[DetectionRecord]]:
        """Aircraft ``name``'s reports, step by step (what ``/uas/<name>/observation`` records)."""
        return self.parts[self.names.index(name)].records

    def all_records(self) -> list[DetectionRecord]:
        """Every report taken, all aircraft."""
        return [r for p in self.parts for rs in p.records.values() for r in rs]


class FleetObservationRecorder(FleetListener):
    """Writes each aircraft's ``/uas/<name>/observation`` of the step (before the fleet's recorder ends it)."""

    def __init__(self, recorder: Recorder, sensor: FleetLiveDetections, label: str) -> None:
        self.rec, self.sensor, self.label = recorder, sensor, label

    def on_step(self, record: FleetStepRecord) -> None:
        if not self.rec.active:
            return
        for a in record.aircraft:
            msg = observation_message(self.rec.scenario, record.step, a.advance).model_copy(
                update={"source": self.label, "reports": self.sensor.records(a.name).get(record.step, [])})
            self.rec.write_message(topics.aircraft_topic(a.name, "observation"), msg, record.step)
