"""The parts a live flight plugs into the mission engine: a flown vehicle, a live sensor, live inputs.

- :class:`FlownVehicle` is the engine's :class:`~planner.engine.Vehicle` for a MAVLink vehicle:
  it flies the commanded cell (:class:`~missionlog.live.vehicle.MavlinkFlight`) and reports the cell
  it got to (a leg that timed out reports where the vehicle is, as one grid move at most); when
  the flight is interrupted (link, pilot, battery, operator) it reports no cell and the mission
  ends ``interrupted``.
- :class:`LiveDetections` is the engine's :class:`~planner.engine.ObservationSource` for a
  detector or an operator: the step's reports (:mod:`missionlog.live.detections`), or ``clear`` after
  ``clear_after_s`` seconds without one. A report the belief rules out (a detection in a cell
  already searched: the planner's sensor model has no false negatives there) is logged as
  rejected instead of breaking the belief.
- :class:`FeedInputs` is the mission's operator-input source over a :class:`~missionlog.live.feeds.Feed`.
- :class:`BeliefTracker` keeps the engine's current belief for the sensor's check.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from missionlog.live.detections import Calibration, ReportLine, combine, judge_report
from missionlog.live.feeds import Feed
from missionlog.live.vehicle.flight import Leg, MavlinkFlight
from missionlog.live.vehicle.terrain import ground_distance_m
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.inputs_file import TimedInput, parse_line
from planner.belief import Belief
from planner.engine import Executed, Listener, StartRecord, StepRecord
from planner.model import N_ACTIONS, AgentState, SearchProblem

CLEAR_AFTER_SOURCE = "clear-after"
FALLBACK_SOURCE = "belief"  # the likeliest observation, when even "none" is ruled out


class BeliefTracker(Listener):
    """The belief the engine holds now (before the next step's update)."""

    def __init__(self) -> None:
        self.belief: Belief | None = None

    def on_start(self, start: StartRecord) -> None:
        self.belief = start.belief

    def on_step(self, record: StepRecord) -> None:
        self.belief = record.advance.belief


@dataclass
class FlownVehicle:
    """The engine's vehicle for a MAVLink flight (see the module docstring)."""

    flight: MavlinkFlight
    stop: Any  # live.StopFlag: the operator's stop (SIGINT/SIGTERM)
    legs: dict[int, Leg] = field(default_factory=dict)
    interruption: str | None = None

    def execute(self, step: int, state: AgentState, action: int, problem: SearchProblem) -> Executed:
        target = problem.move(state.robot, action)
        leg = self.flight.fly(target)
        self.legs[step] = leg
        why = leg.interruption
        if why is None and self.stop.is_set() and not leg.arrived:
            why = f"operator: {self.stop.reason or 'stop'}"
            self.flight.halt(why)
        if why is not None:
            self.interruption = why
            return Executed(None, why)
        return Executed(self.cell_of(state.robot, leg, problem))

    def cell_of(self, origin: tuple[int, int], leg: Leg, problem: SearchProblem) -> tuple[int, int]:
        """The cell the vehicle got to, as one grid move from ``origin`` (the nearest such cell)."""
        options = {problem.move(origin, a) for a in range(N_ACTIONS)}
        if leg.reached in options:
            return leg.reached
        terrain = self.flight.terrain
        return min(sorted(options), key=lambda c: ground_distance_m(leg.lat_deg, leg.lon_deg, *terrain.centre(c)))


def collect_reports(take: Callable[[], list[DetectionRecord]], feed: Feed, deadline: float, clear_after_s: float,
                    stop: Any = None) -> list[DetectionRecord]:
    """A step's reports: ``take()`` until one is accepted, the feed is paced (a file: one line a step),
    ``deadline`` (monotonic) passes or ``stop`` is set; without an accepted one, a ``clear`` after the wait."""
    out: list[DetectionRecord] = []
    while True:
        out += take()
        if any(r.accepted for r in out) or feed.paced:
            return out
        left = deadline - time.monotonic()
        if left <= 0 or (stop is not None and stop.is_set()):
            break
        feed.wait(min(left, 0.05))
    out.append(DetectionRecord(source=CLEAR_AFTER_SOURCE, wall_time_ns=time.time_ns(),
                               raw={"kind": "clear", "after_s": clear_after_s}, accepted=True, observation=0))
    return out


@dataclass
class LiveDetections:
    """The engine's observation source for live reports (see the module docstring)."""

    feed: Feed
    calibration: Calibration
    clear_after_s: float
    beliefs: BeliefTracker
    stop: Any = None  # live.StopFlag
    records: dict[int, list[DetectionRecord]] = field(default_factory=dict)
    on_report: Any = None  # callable(step, record) told of each report (the CLI prints rejections)

    def _collect(self, step: int) -> list[DetectionRecord]:
        return collect_reports(lambda: [judge_report(item, self.calibration) for item in self.feed.drain()],
                               self.feed, time.monotonic() + self.clear_after_s, self.clear_after_s, self.stop)

    def _possible(self, problem: SearchProblem, robot: tuple[int, int], code: int) -> bool:
        belief = self.beliefs.belief
        if belief is None:
            return True
        lik = problem.observation_likelihood(robot, code)
        return float((lik * np.asarray(belief.probabilities(), dtype=np.float64)).sum()) > 0.0

    def observe(self, step: int, state: AgentState, problem: SearchProblem) -> int:
        records = self._collect(step)
        while True:
            code = combine(records)
            if self._possible(problem, state.robot, code):
                break
            name = ("none", "found", "west", "east", "south", "north")[code]
            why = (f"observation: {name!r} is impossible under the belief at cell {state.robot} "
                   "(the planner's sensor rules it out)")
            if code == 0:  # every cell the belief allows lies in the sensed footprint: take the likeliest
                code = self._likeliest(problem, state.robot)
                records.append(DetectionRecord(source=FALLBACK_SOURCE, wall_time_ns=time.time_ns(),
                                               raw={"kind": "fallback", "why": why}, accepted=True,
                                               observation=code))
                break
            records = [r.model_copy(update={"accepted": False, "rejection_reason": why, "observation": None})
                       if r.accepted and r.observation == code else r for r in records]
        self.records[step] = records
        if self.on_report is not None:
            for r in records:
                self.on_report(step, r)
        return code

    def _likeliest(self, problem: SearchProblem, robot: tuple[int, int]) -> int:
        probs = np.asarray(self.beliefs.belief.probabilities(), dtype=np.float64)  # type: ignore[union-attr]
        scores = [float((problem.observation_likelihood(robot, o) * probs).sum()) for o in range(6)]
        return int(np.argmax(scores))


class FeedInputs:
    """Operator inputs from a feed, paced to ``step_seconds`` when the vehicle is simulated."""

    source = "live"

    def __init__(self, feed: Feed, pacer: Any = None) -> None:
        self.feed = feed
        self.pacer = pacer

    def arrivals(self, step: int) -> list[TimedInput]:
        if self.pacer is not None:
            self.pacer.wait_end_of_step(step)
        return self._parse(self.feed.drain(), step)

    def leftovers(self, step: int) -> list[TimedInput]:
        return self._parse(self.feed.drain(), step)

    @staticmethod
    def _parse(lines: list[ReportLine], step: int) -> list[TimedInput]:
        out = []
        for item in lines:
            parsed = parse_line(item.text, line=item.line, at_step=step)
            if parsed is not None:
                out.append(parsed)
        return out


def finite(value: float | None, default: float = 0.0) -> float:
    """``value`` when it is a finite number, else ``default``."""
    return float(value) if value is not None and math.isfinite(value) else default
