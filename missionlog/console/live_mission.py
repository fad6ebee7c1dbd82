"""A live mission inside the console: the mission loop in a worker thread, watched and fed by the page.

The console is one more listener of the mission and one more source of its inputs:
- :class:`TeeWriter` is the mission's recording writer; every message it writes to the MCAP log
  is also handed to the console (same topic, same JSON bytes), which updates its view and
  streams it to the pages on ``/ws``;
- :class:`ConsoleInputs` is the mission's input source: the loop paces each step to
  ``step_seconds`` of wall time, then takes the inputs posted during the step; each is validated
  by the inputs-file parser, logged on ``/operator/input`` and fused by the mission itself, and the
  poster's answer (accepted with its revision, or the reason) comes back from what was logged.
"""

from __future__ import annotations

import math
import queue
import threading
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from missionlog import topics
from missionlog.console.bus import Bus, frame_from_json, frame_text
from missionlog.console.planning import InputAnswer
from missionlog.console.view import MissionView, loads
from missionlog.errors import InputError, one_line
from missionlog.inputs_file import TimedInput, parse_line
from missionlog.live import StepPacer, StopFlag
from missionlog.log import MissionWriter
from missionlog.mission import MissionResult, MissionSpec, run_mission
from missionlog.schemas.base import LogModel

ENDED_REASON = "mission: the live mission has ended; start a new one to add inputs"


class ConsoleInputs:
    """The mission's input source: inputs posted by the console, each applied from the step after it arrived."""

    source = "live"

    def __init__(self, pacer: StepPacer) -> None:
        self.pacer = pacer
        self._queue: queue.SimpleQueue[tuple[int, str]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._line = 0
        self.futures: dict[int, Future[InputAnswer]] = {}

    def submit(self, text: str) -> Future[InputAnswer]:
        """Queue one input (JSON text); the future resolves once the mission has logged (and fused) it."""
        fut: Future[InputAnswer] = Future()
        with self._lock:
            self._line += 1
            self.futures[self._line] = fut
            self._queue.put((self._line, text))
        return fut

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


class TeeWriter(MissionWriter):
    """A MissionWriter that also hands every message it writes to ``listener(topic, step, json_bytes)``."""

    def __init__(self, path: str | Path, listener: Any, **kwargs: Any) -> None:
        super().__init__(path, **kwargs)
        self._listener = listener

    def start(self, mission_start: Any) -> Any:
        env = super().start(mission_start)
        self._listener(topics.MISSION_START, 0, mission_start.model_dump_json().encode())
        return env

    def write(self, topic: str, message: LogModel, *, step: int | None = None, log_time_ns: int | None = None) -> Any:
        env = super().write(topic, message, step=step, log_time_ns=log_time_ns)
        self._listener(topic, step, message.__pydantic_serializer__.to_json(message))
        return env

    def write_json(self, topic: str, model: type[LogModel], data: bytes, *, step: int) -> None:
        super().write_json(topic, model, data, step=step)
        self._listener(topic, step, data)


_SHOWN_TOPICS = frozenset({topics.MISSION_START, topics.OPERATOR_INPUT, topics.FUSION_MAP, topics.OPERATOR_GEOJSON,
                           topics.PLANNER_STEP, topics.UAS_OBSERVATION, topics.PLANNER_BELIEF, topics.MISSION_OUTCOME})


class LiveMission:
    """One simulated live mission recorded to ``output``, flown in a thread, shown and fed by the console."""

    def __init__(self, spec: MissionSpec, output: str | Path, view: MissionView, bus: Bus) -> None:
        if not (math.isfinite(spec.step_seconds) and spec.step_seconds > 0):
            raise InputError(f"--step-seconds: must be a finite number > 0, got {spec.step_seconds!r}")
        out = Path(output)
        if out.suffix != ".mcap":
            raise InputError(f"-o: {str(out)!r} must end in .mcap")
        if not out.parent.is_dir():
            raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
        if out.exists():
            raise InputError(f"-o: {str(out)!r} exists already (a recording is never overwritten)")
        self.spec, self.output, self.view, self.bus = spec, out, view, bus
        self.stop_flag = StopFlag()
        self.inputs = ConsoleInputs(StepPacer(spec.step_seconds, self.stop_flag))
        self._pending: dict[int, Future[InputAnswer]] = {}  # input_index -> poster's future, until fused
        self.result: MissionResult | None = None
        self.error: str | None = None
        self.done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="missionlog-console-mission", daemon=True)

    def start(self) -> LiveMission:
        """Fly the mission in its thread."""
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            with TeeWriter(self.output, self._on_message) as writer:
                self.result = run_mission(self.spec, writer=writer, inputs=self.inputs, stop=self.stop_flag,
                                          on_input=self._on_input)
        except Exception as exc:  # the mission must not take the console down; the page is told why
            self.error = one_line(exc)
            self.bus.publish(frame_text("/console/error", None, {"error": f"mission: {self.error}"}))
        finally:
            self.done.set()
            self._fail_pending(ENDED_REASON if self.error is None else f"mission: {self.error}")

    def _on_message(self, topic: str, step: int | None, data: bytes) -> None:
        if topic not in _SHOWN_TOPICS:
            return
        obj = loads(data)
        with self.bus.lock:
            self.view.ingest(topic, step, obj)
            self.bus.publish_locked(frame_from_json(topic, step, data))
        if topic == topics.FUSION_MAP and obj["input_indices"]:
            fut = self._pending.pop(max(obj["input_indices"]), None)
            if fut is not None:
                fut.set_result(InputAnswer(True, revision=int(obj["revision"]), index=max(obj["input_indices"])))

    def _on_input(self, *, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None:
        fut = self.inputs.futures.pop(item.line, None)
        if fut is None:
            return
        if accepted:
            self._pending[index] = fut
        else:
            fut.set_result(InputAnswer(False, error=reason, index=index))

    def _fail_pending(self, reason: str) -> None:
        for fut in list(self.inputs.futures.values()) + list(self._pending.values()):
            if not fut.done():
                fut.set_result(InputAnswer(False, error=reason))
        self.inputs.futures.clear()
        self._pending.clear()

    def submit(self, text: str) -> Future[InputAnswer]:
        """Post one input to the mission (answered when the mission has logged it)."""
        if self.done.is_set():
            fut: Future[InputAnswer] = Future()
            fut.set_result(InputAnswer(False, error=ENDED_REASON))
            return fut
        return self.inputs.submit(text)

    def stop(self, timeout_s: float = 30.0) -> None:
        """End the mission after the step in flight (outcome "interrupted") and wait for its recording."""
        self.stop_flag.set("console stopped")
        self._thread.join(timeout=timeout_s)
