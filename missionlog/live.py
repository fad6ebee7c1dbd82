"""Live missions: operator inputs as JSON lines on stdin while the simulated UAS flies in real time.

A daemon thread reads the input stream line by line into a queue (:class:`LineFeed`); the
mission loop paces each planner step to ``step_seconds`` of wall time (:class:`StepPacer`) and,
at the end of every step, drains the queue: each line is validated, logged and fused, and
applies from the next step on (human-on-the-loop, paper section II). SIGINT and SIGTERM set a
stop flag (:func:`stop_on_signals`); the loop ends after the step in flight, logs the outcome
``interrupted`` and closes the recording properly.
"""

from __future__ import annotations

import math
import queue
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from missionlog.errors import InputError
from missionlog.input_sources import InputObserver, TimedInputs
from missionlog.inputs_file import TimedInput, parse_line
from missionlog.mission import MissionParts, MissionResult, record_mission
from missionlog.mission_spec import MissionSpec


class LineFeed:
    """Reads a text stream in a daemon thread; :meth:`drain` returns the lines received so far."""

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream
        self._queue: queue.SimpleQueue[tuple[int, str] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._read, name="missionlog-stdin", daemon=True)
        self._eof = threading.Event()
        self._lineno = 0

    def start(self) -> LineFeed:
        """Start the reader thread (once)."""
        self._thread.start()
        return self

    def _read(self) -> None:
        lineno = 0
        try:
            for text in self._stream:
                lineno += 1
                self._queue.put((lineno, text))
        except (OSError, ValueError, UnicodeDecodeError):
            pass  # a closed or undecodable stream ends the feed; lines read so far are kept
        finally:
            self._queue.put(None)

    @property
    def at_eof(self) -> bool:
        """True once the stream has ended and every line was drained."""
        return self._eof.is_set()

    def drain(self) -> list[tuple[int, str]]:
        """Every (line number, text) received since the last call, in order; never blocks."""
        out = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return out
            if item is None:
                self._eof.set()
            else:
                out.append(item)


@dataclass
class StopFlag:
    """Set when the mission must end (a signal, or the caller); waits return early when set."""

    event: threading.Event = field(default_factory=threading.Event)
    reason: str = ""

    def set(self, reason: str) -> None:
        """Ask the mission to stop after the step in flight."""
        if not self.event.is_set():
            self.reason = reason
            self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s`` seconds; True when stopped meanwhile."""
        return self.event.wait(timeout=max(0.0, timeout_s))


@contextmanager
def stop_on_signals(flag: StopFlag, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[StopFlag]:
    """Route SIGINT/SIGTERM to ``flag`` while inside the block (main thread only), then restore the handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield flag  # handlers can only be installed from the main thread; the caller stops the flag itself
        return
    previous: dict[int, Any] = {}

    def handler(signum: int, _frame: Any) -> None:
        if flag.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now (the CLI exits 130, the .part is kept)
        flag.set(signal.Signals(signum).name)

    for sig in signals:
        previous[sig] = signal.signal(sig, handler)
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class StepPacer:
    """Paces planner steps to ``step_seconds`` of wall time, measured from the mission's start (no drift)."""

    def __init__(self, step_seconds: float, stop: StopFlag) -> None:
        if not (math.isfinite(step_seconds) and step_seconds >= 0):
            raise InputError(f"--step-seconds: must be a finite number >= 0, got {step_seconds!r}")
        self.step_seconds = float(step_seconds)
        self.stop = stop
        self._t0 = time.monotonic()

    def wait_end_of_step(self, step: int) -> bool:
        """Sleep until step ``step`` has used its time; True when the mission was stopped meanwhile."""
        deadline = self._t0 + (step + 1) * self.step_seconds
        return self.stop.wait(deadline - time.monotonic()) or self.stop.is_set()


class LiveInputs:
    """The arrival hook of a live mission: paces the step, then turns the lines received into inputs."""

    source = "live"

    def __init__(self, feed: LineFeed, pacer: StepPacer) -> None:
        self.feed = feed
        self.pacer = pacer

    def arrivals(self, step: int) -> list[TimedInput]:
        """Wait for the end of step ``step``, then the lines received during it (they apply from step + 1)."""
        self.pacer.wait_end_of_step(step)
        return self._parse(self.feed.drain(), step)

    def leftovers(self, step: int) -> list[TimedInput]:
        """Lines received after the last step (logged as rejected by the mission: too late to apply)."""
        return self._parse(self.feed.drain(), step)

    @staticmethod
    def _parse(lines: list[tuple[int, str]], step: int) -> list[TimedInput]:
        out = []
        for lineno, text in lines:
            item = parse_line(text, line=lineno, at_step=step)
            if item is not None:
                out.append(item)
        return out


class _WithTimed:
    """Live inputs plus the timed inputs of an inputs file (each arriving during its ``at_step``)."""

    def __init__(self, live: LiveInputs, timed: Sequence[TimedInput]) -> None:
        self.source = live.source
        self._live = live
        self._timed = TimedInputs(timed, "inputs-file")

    def arrivals(self, step: int) -> list[TimedInput]:
        return self._timed.arrivals(step) + self._live.arrivals(step)

    def leftovers(self, step: int) -> list[TimedInput]:
        return self._timed.leftovers(step) + self._live.leftovers(step)


def run_live(spec: MissionSpec, output: str | Path, *, stream: IO[str] | None = None,
             on_input: InputObserver | None = None, stop: StopFlag | None = None,
             parts: MissionParts | None = None, timed: Sequence[TimedInput] = ()) -> MissionResult:
    """Fly ``spec`` in real time (``spec.step_seconds`` a step), reading inputs from ``stream`` (stdin).

    SIGINT/SIGTERM (or ``stop``) end the mission after the step in flight with the outcome
    "interrupted"; the recording is finished properly either way. ``parts`` plugs a vehicle, a
    detector or viewers into the engine (default: the simulated UAS and sensor).
    """
    if not (math.isfinite(spec.step_seconds) and spec.step_seconds > 0):
        raise InputError(f"--step-seconds: must be a finite number > 0, got {spec.step_seconds!r}")
    flag = stop if stop is not None else StopFlag()
    feed = LineFeed(stream if stream is not None else sys.stdin).start()
    with stop_on_signals(flag):
        source = LiveInputs(feed, StepPacer(spec.step_seconds, flag))
        inputs = _WithTimed(source, timed) if timed else source
        return record_mission(spec, output, inputs=inputs, stop=flag, on_input=on_input, parts=parts)
