"""``--record-timing`` in a fleet mission: one ``/timing`` a step, wall-clock, which replay ignores.

Every fleet mission (``simulate``, ``live``, the console's) records the fleet engine's phases of
the step (``plan_ms``: every aircraft's decision, ``update_ms``: their observations' updates,
``step_ms``: the whole step); with live detections ``other_ms`` holds each aircraft's look,
``observe_ms.<name>``, the wait for its reports included. As for one aircraft, the timings make
the recording differ from run to run; without the flag it is byte for byte the same.
"""

from __future__ import annotations

from typing import Any

from missionlog.log import topics
from missionlog.log.schemas import Timing
from missionlog.mission.recorder import Recorder
from planner.fleet.engine import FleetListener, FleetStepRecord


class FleetTimingRecorder(FleetListener):
    """Each step's ``/timing`` of a fleet mission: the engine's phases, and each aircraft's look (when live)."""

    def __init__(self, recorder: Recorder, sensor: Any = None) -> None:
        """``sensor``: the fleet's observation source; one with ``observe_ms`` (step -> aircraft -> ms)
        has its looks timed (live detections)."""
        self.rec = recorder
        self.looks: dict[int, dict[str, float]] | None = getattr(sensor, "observe_ms", None)

    def on_step(self, record: FleetStepRecord) -> None:
        if not self.rec.active:
            return
        t = record.timing
        looks = self.looks.pop(record.step, {}) if self.looks is not None else {}
        msg = Timing(step=record.step, plan_ms=max(0.0, t["plan_ms"]), update_ms=max(0.0, t["update_ms"]),
                     step_ms=max(0.0, t["step_ms"]),
                     other_ms={f"observe_ms.{n}": max(0.0, ms) for n, ms in looks.items()})
        self.rec.write_message(topics.TIMING, msg, record.step)
