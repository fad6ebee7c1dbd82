"""A live mission inside the console: the mission loop in a worker thread, watched and fed by the page.

The console is one more listener of the mission engine and one more source of its inputs:
- :class:`PageSink` is a sink of the mission's recorder (``MissionParts.sinks``), teed with the
  file: every message the recording logs is also handed to the console (same topic, the same
  bytes, encoded once), which updates its view and streams it to the pages on ``/ws``;
- :class:`ConsoleInputs` is the mission's input source: the loop paces each step to
  ``step_seconds`` of wall time, then takes the inputs posted during the step; each is validated
  by the inputs-file parser, logged on ``/operator/input`` and fused by the mission itself, and the
  poster's answer (accepted with its revision, or the reason) comes back from what was logged.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future, InvalidStateError
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from missionlog.area.clock import view_of_spec
from missionlog.console.bus import Bus, frame_from_json, frame_text
from missionlog.console.live_fleet import FlownFleet, OpenedFleet
from missionlog.console.planning import InputAnswer
from missionlog.console.view import MissionView, loads
from missionlog.core.errors import InputError, one_line
from missionlog.core.outputs import check_recording_output
from missionlog.core.signals import StopFlag
from missionlog.live.flight import LiveOptions
from missionlog.live.pacing import StepPacer
from missionlog.live.parts import BeliefTracker
from missionlog.live.recorder import live_recorder
from missionlog.live.sensors import SensorContext, SensorRun, build_part
from missionlog.log import topics
from missionlog.log.schemas.base import LogModel
from missionlog.mission.fleet import MissionFleet, record_fleet_mission
from missionlog.mission.inputs_file import TimedInput, parse_line
from missionlog.mission.recorder import Recorder
from missionlog.mission.reviews import is_review
from missionlog.mission.run import (
    MissionParts,
    MissionSpec,
    record_mission,
)

ENDED_REASON = "mission: the live mission has ended; start a new one to add inputs"


Answer = Callable[[InputAnswer], None]
Publish = Callable[[str, "int | None", bytes], None]  # (topic, step, the message's JSON)


class ConsoleInputs:
    """The mission's input source: inputs posted by the console, each applied from the step after it arrived.

    It also tells each poster what became of its input (``answer``), from what the mission logged:
    :meth:`on_input` (the mission's input observer) for a rejection, :meth:`on_message` (a listener
    of the logged messages) for the ``/fusion/map`` revision an accepted input made.
    """

    source = "live"

    def __init__(self, pacer: StepPacer) -> None:
        self.pacer = pacer
        self._queue: queue.SimpleQueue[tuple[int, str]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._line = 0
        self._answers: dict[int, Answer] = {}  # line -> poster, until the mission logged the input
        self._pending: dict[int, Answer] = {}  # input_index -> poster, until the revision is logged

    def submit(self, text: str, answer: Answer) -> None:
        """Queue one input (JSON text); ``answer`` is called once the mission has logged (and fused) it."""
        with self._lock:
            self._line += 1
            self._answers[self._line] = answer
            self._queue.put((self._line, text))

    def _drain(self, step: int) -> list[TimedInput]:
        out = []
        while True:
            try:
                line, text = self._queue.get_nowait()
            except queue.Empty:
                return out
            item = parse_line(text, line=line, at_step=step) or parse_line("null", line=line, at_step=step)
            assert item is not None
            out.append(item)

    def arrivals(self, step: int) -> list[TimedInput]:
        """Wait for the end of ``step``, then the inputs posted during it."""
        self.pacer.wait_end_of_step(step)
        return self._drain(step)

    def leftovers(self, step: int) -> list[TimedInput]:
        """Inputs posted after the last step (the mission logs them as rejected: too late)."""
        return self._drain(step)

    def on_input(self, *, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None:
        """The mission's input observer: a rejection is answered now, an acceptance with its revision."""
        with self._lock:
            answer = self._answers.pop(item.line, None)
            review = is_review(item.payload)  # a review makes no map revision: answered once logged
            if answer is not None and accepted and not review:
                self._pending[index] = answer
        if answer is not None and not accepted:
            answer(InputAnswer(False, error=reason, index=index))
        elif answer is not None and review:
            answer(InputAnswer(True, index=index))

    def on_message(self, topic: str, obj: dict[str, Any]) -> None:
        """A logged message: a ``/fusion/map`` answers the poster of the newest input it includes."""
        if topic != topics.FUSION_MAP or not obj["input_indices"]:
            return
        index = max(obj["input_indices"])
        with self._lock:
            answer = self._pending.pop(index, None)
        if answer is not None:
            answer(InputAnswer(True, revision=int(obj["revision"]), index=index))

    def fail_all(self, reason: str) -> None:
        """Answer every input still waiting (the mission has ended)."""
        with self._lock:
            waiting = list(self._answers.values()) + list(self._pending.values())
            self._answers.clear()
            self._pending.clear()
        for answer in waiting:
            answer(InputAnswer(False, error=reason))


def resolver(fut: Future[InputAnswer]) -> Answer:
    """An answer callback that sets ``fut`` unless the poster gave up on it meanwhile."""

    def answer(value: InputAnswer) -> None:
        with contextlib.suppress(InvalidStateError):
            fut.set_result(value)

    return answer


class PageSink:
    """The console's page as a sink of the mission's recorder: each message it shows goes to ``publish``.

    The page is therefore shown the very bytes the recording holds, encoded once (the hidden target
    excepted: ``/sim/truth`` is never shown, nor anything outside :data:`SHOWN_TOPICS`).
    """

    def __init__(self, publish: Publish) -> None:
        self._publish = publish

    def open(self, start: LogModel, data: bytes, scenario_zip: bytes | None) -> None:
        """The mission's start (the scenario the file attaches is not for the page)."""
        self._publish(topics.MISSION_START, 0, data)

    def write(self, topic: str, model: type[LogModel], data: bytes, step: int) -> None:
        if topic in SHOWN_TOPICS:
            self._publish(topic, step, data)

    def end_step(self, step: int) -> None:
        """Nothing to flush: every message was handed on as it came."""


SHOWN_TOPICS = frozenset({topics.MISSION_START, topics.OPERATOR_INPUT, topics.FUSION_MAP, topics.OPERATOR_GEOJSON,
                           topics.PLANNER_STEP, topics.UAS_OBSERVATION, topics.PLANNER_BELIEF, topics.MISSION_OUTCOME,
                           topics.FLEET_AIRCRAFT, topics.FLEET_SORTIE})  # a fleet's aircraft: console/fleet_view.py


class LiveMission:
    """One live mission (simulated, or a fleet flown on MAVLink) recorded to ``output``, flown in a thread, shown and fed by the console."""

    def __init__(self, spec: MissionSpec, output: str | Path, view: MissionView, bus: Bus, *,
                 force: bool = False, sensor: str = "sim", sensor_settings: BaseModel | None = None,
                 fleet: MissionFleet | None = None, flown: FlownFleet | None = None) -> None:
        if (fleet is not None or flown is not None) and sensor != "sim":
            raise InputError("sensor: a fleet flies with the simulated sensor only so far (sim)")
        if not (math.isfinite(spec.step_seconds) and spec.step_seconds > 0):
            raise InputError(f"--step-seconds: must be a finite number > 0, got {spec.step_seconds!r}")
        out = check_recording_output(output, force=force)  # a crashed mission's .part is kept unless force
        self.spec, self.output, self.view, self.bus = spec, out, view, bus
        self.fleet = fleet  # a simulated fleet (missionlog.mission.fleet), None: one aircraft
        self.stop_flag = StopFlag()
        self._stack = ExitStack()  # the observation source's feeds, closed when the mission ends
        self.flown: OpenedFleet | None = None  # a fleet flown on MAVLink (console/live_fleet.py)
        try:
            self._parts = self._sensor_parts(sensor, sensor_settings)
            if flown is not None:  # every link open and each aircraft over its launch cell, before any recording
                self.flown = OpenedFleet(spec, fleet, flown, self.stop_flag, self._stack)
                self.fleet = self.flown.mfleet
        except BaseException as exc:
            self._stack.__exit__(type(exc), exc, exc.__traceback__)  # an aircraft already prepared is ended
            raise
        # a flown fleet's steps are paced by its legs (as `live --vehicle NAME=...`), not step_seconds
        self.inputs = ConsoleInputs(StepPacer(0.0 if flown else spec.step_seconds, self.stop_flag))
        self.result: Any = None  # MissionResult, or a fleet's FleetMissionResult
        self.error: str | None = None
        self.done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="missionlog-console-mission", daemon=True)

    def _sensor_parts(self, name: str, settings: BaseModel | None) -> MissionParts:
        """The mission's parts: the page's sink and the observation source ``name`` (missionlog.live.sensors),
        opened now (InputError when it cannot be); the simulated sensor records as it always has."""
        opts = LiveOptions(sensor=name, sensor_settings=settings, inputs="console")
        source = opts.sensor_source
        section = opts.sensor_section()
        source.check(section, opts)
        opened = source.open(section, SensorContext(self._stack))
        beliefs = BeliefTracker()
        built = build_part(source, opened, SensorRun(beliefs, self.stop_flag))
        sinks = [PageSink(self._on_message)]
        if built is None and opened.reports is None:
            return MissionParts(sinks=sinks)
        spec = self.spec

        def recorder(sink: Any) -> Recorder:
            return live_recorder(sink, spec.scenario, record_timing=spec.record_timing, flight=None, legs=None,
                                 reports=opened.reports, sensor_label=source.name, view=view_of_spec(spec))

        live = {"vehicle": "sim", "sensor": source.name, "inputs": "console", **source.settings_json(section)}
        return MissionParts(sensor=built, listeners=[beliefs], sinks=sinks, recorder=recorder,
                            start_settings={"live": live})

    def start(self) -> LiveMission:
        """Fly the mission in its thread."""
        self._thread.start()
        return self

    def _fly(self) -> Any:
        """Record the mission: one aircraft's (``record_mission``) or the fleet's (``record_fleet_mission``)."""
        if self.fleet is None:
            return record_mission(self.spec, self.output, inputs=self.inputs, stop=self.stop_flag,
                                  on_input=self.inputs.on_input, parts=self._parts)
        live: dict[str, Any] = {"vehicle": "sim", "sensor": "sim", "inputs": "console"}
        flown = self.flown
        more: dict[str, Any] = {} if flown is None else {
            "vehicles": flown.crafts, "companions": flown.companions, "vehicle_failure": "out", "no_follow": True}
        return record_fleet_mission(self.spec, self.fleet, self.output, inputs=self.inputs, stop=self.stop_flag,
                                    on_input=self.inputs.on_input, sinks=self._parts.sinks,
                                    start_settings={"live": live if flown is None else flown.settings(live)}, **more)

    def _run(self) -> None:
        try:
            self.result = self._fly()
        except Exception as exc:  # the mission must not take the console down; the page is told why
            self.error = one_line(exc)
            with contextlib.suppress(Exception):  # the first error is the one to report
                self._stack.__exit__(type(exc), exc, exc.__traceback__)  # each flown aircraft's end action, once
            self.bus.publish(frame_text("/console/error", None, {"error": f"mission: {self.error}"}))
        finally:
            self._stack.close()
            self.done.set()
            self.inputs.fail_all(ENDED_REASON if self.error is None else f"mission: {self.error}")

    def _on_message(self, topic: str, step: int | None, data: bytes) -> None:
        if topic not in SHOWN_TOPICS:
            return
        obj = loads(data)
        with self.bus.lock:
            extra = self.view.ingest(topic, step, obj)
            self.bus.publish_locked(frame_from_json(topic, step, data))
            for frame in extra:
                self.bus.publish_locked(frame)
        self.inputs.on_message(topic, obj)

    def submit(self, text: str) -> Future[InputAnswer]:
        """Post one input to the mission (answered when the mission has logged it)."""
        fut: Future[InputAnswer] = Future()
        if self.done.is_set():
            fut.set_result(InputAnswer(False, error=ENDED_REASON))
        else:
            self.inputs.submit(text, resolver(fut))
        return fut

    def stop(self, timeout_s: float = 30.0) -> None:
        """End the mission after the step in flight (outcome "interrupted") and wait for its recording."""
        self.stop_flag.set("console stopped")
        self._thread.join(timeout=timeout_s)
