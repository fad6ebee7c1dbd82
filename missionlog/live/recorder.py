"""What a live flight adds to its recording: the vehicle's own messages, and what the world reported.

Two pieces plug into the mission's :class:`~missionlog.mission.recorder.Recorder` (no subclass):

- :class:`VehicleRecorder`, an engine listener (the recorder's companion, so that its messages
  land in each step's chunk): ``/uas/state`` (battery, mode, armed, the leg: target, distance,
  arrival or timeout) and the raw frames that crossed the link during the step on
  ``/mavlink/in`` and ``/mavlink/out``. The mission's last ``/uas/state`` says what its end
  commanded (``end_action``, ``end_cause``, ``end_commanded``, ``end_result``: the ``finish``
  hook, told the engine's result, sends it).
- :class:`FlightFacts`, the step's facts: with a MAVLink vehicle ``/uas/location`` is the
  vehicle's reported fix at the end of the leg (real latitude, longitude and altitude above mean
  sea level) instead of the cell's centre; with live reports ``/uas/observation`` carries them
  (raw form, source, what each was taken as).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import pybase64

from missionlog.live.vehicle.flight import EndReport, Leg, MavlinkFlight
from missionlog.live.vehicle.link import Frame
from missionlog.log import topics
from missionlog.log.schemas import LocationFix, MavlinkFrame, UasState
from missionlog.log.schemas.foxglove import location_fix
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.recorder import Recorder
from planner.engine import EngineResult, Listener, StartRecord, StepRecord

# how the engine's end reasons read in a flown mission's outcome
LIVE_OUTCOME_REASONS: Mapping[str, str] = {"vehicle": "interrupted"}  # the pilot, battery, link or operator


class FlightFacts:
    """The recorder's facts of a live flight: the legs flown (``legs``) and the reports taken (``reports``)."""

    def __init__(self, legs: dict[int, Leg] | None, reports: dict[int, list[DetectionRecord]] | None,
                 sensor_label: str) -> None:
        self.legs = legs if legs is not None else {}
        self.reports = reports
        self.sensor_label = sensor_label

    def location_fix(self, step: int, time_ns: int) -> LocationFix | None:
        leg = self.legs.get(step)
        return _fix(leg, time_ns) if leg is not None else None

    def observation_reports(self, step: int) -> tuple[str, list[DetectionRecord]] | None:
        return None if self.reports is None else (self.sensor_label, self.reports.get(step, []))


class VehicleRecorder(Listener):
    """The flown vehicle's messages, written through the mission's recorder (its companion)."""

    def __init__(self, recorder: Recorder, flight: MavlinkFlight, legs: dict[int, Leg] | None, *,
                 finish: Callable[[EngineResult], EndReport | None] | None = None, aircraft: str | None = None) -> None:
        self.recorder = recorder
        self.flight = flight
        self.legs = legs if legs is not None else {}
        self.finish = finish
        self.link_label = flight.link.spec.label
        # a flown fleet's aircraft writes on its own topics: /uas/<name>/state, /uas/<name>/mavlink/in|out
        self.topics = {} if aircraft is None else {
            topics.UAS_STATE: topics.aircraft_topic(aircraft, "state"),
            topics.MAVLINK_IN: topics.aircraft_topic(aircraft, "mavlink/in"),
            topics.MAVLINK_OUT: topics.aircraft_topic(aircraft, "mavlink/out")}

    def _w(self, topic: str, msg: Any, step: int) -> None:
        self.recorder.write_message(self.topics.get(topic, topic), msg, step)

    def vehicle_messages(self, step: int, *, leg: Leg | None = None, event: str | None = None,
                         end: EndReport | None = None) -> None:
        """The frames since the last call, the events noted and the vehicle's state, at step ``max(step, 0)``."""
        if not self.recorder.active:
            return
        at = max(step, 0)
        frames, dropped = self.flight.link.drain_frames()
        for i, f in enumerate(frames):
            self._w(topics.MAVLINK_IN if f.direction == "in" else topics.MAVLINK_OUT,
                    _frame_message(f, step, dropped if i == 0 else 0), at)
        events = self.flight.take_events() + ([event] if event else [])
        for text in events[:-1]:
            self._w(topics.UAS_STATE, self._state(step, None, text), at)
        self._w(topics.UAS_STATE, self._state(step, leg, events[-1] if events else None, end), at)

    def _state(self, step: int, leg: Leg | None, event: str | None, end: EndReport | None = None) -> UasState:
        assert self.flight is not None
        st = self.flight.link.state
        ground = None
        if st.has_position:
            cell, _ = self.flight.terrain.nearest_cell(st.lat_deg, st.lon_deg)  # type: ignore[arg-type]
            ground = self.flight.terrain.ground(cell)
        guidance = self.flight.guidance
        leg_fields: dict[str, Any] = {}
        if leg is not None:
            leg_fields = dict(target_row=leg.target[0], target_col=leg.target[1],
                              target_alt_amsl_m=leg.target_alt_amsl_m,
                              distance_m=leg.distance_m if leg.distance_m != float("inf") else None,
                              arrived=leg.arrived, timed_out=leg.timed_out, leg_s=leg.elapsed_s)
        return UasState(step=step, wall_time_ns=time.time_ns(), link=self.link_label,
                        autopilot=guidance.name if guidance is not None else None, lat_deg=st.lat_deg,
                        lon_deg=st.lon_deg, alt_amsl_m=st.alt_amsl_m, relative_alt_m=st.relative_alt_m,
                        ground_m=ground, battery_pct=st.battery_pct, voltage_v=st.voltage_v, mode=st.mode,
                        armed=st.armed, frames_in=st.frames_in, frames_bad=st.frames_bad,
                        frames_out=st.frames_out, event=event, **leg_fields, **_end_fields(end))

    # --- the engine's hooks (called by the recorder, before it ends the step) --------------------
    def on_start(self, start: StartRecord) -> None:
        self.vehicle_messages(-1)  # connecting, the take-off, the launch cell: before step 0

    def on_step(self, record: StepRecord) -> None:
        self.vehicle_messages(record.step, leg=self.legs.get(record.step))

    def on_end(self, result: EngineResult) -> None:
        reason = self.recorder.outcome_reason or self.recorder.outcome_reasons.get(result.reason, result.reason)
        last = max(result.steps - 1, 0)
        leg = self.legs.get(result.steps)  # the leg in flight when the flight stopped, if any
        why = result.vehicle_error
        end = self.finish(result) if self.finish is not None else None  # sent before the last state is written
        self.vehicle_messages(result.steps if leg is not None else last, leg=leg,
                              event=f"mission ended: {reason}" + (f" ({why})" if why else ""), end=end)


def live_recorder(sink: Any, scenario: Any, *, record_timing: bool, flight: MavlinkFlight | None,
                  legs: dict[int, Leg] | None, reports: dict[int, list[DetectionRecord]] | None,
                  sensor_label: str, view: Any = None,
                  finish: Callable[[EngineResult], EndReport | None] | None = None) -> Recorder:
    """The recorder of a live flight: the mission's, with the flight's facts and the vehicle's companion."""
    rec = Recorder(sink, scenario, record_timing=record_timing, view=view,
                   facts=FlightFacts(legs if flight is not None else None, reports, sensor_label),
                   outcome_reasons=LIVE_OUTCOME_REASONS)
    if flight is not None:
        rec.companions.append(VehicleRecorder(rec, flight, legs, finish=finish))
    elif finish is not None:
        rec.companions.append(_Finish(finish))
    return rec


class _Finish(Listener):
    """The end hook of a flight without a MAVLink vehicle (nothing to record of it)."""

    def __init__(self, finish: Callable[[EngineResult], EndReport | None]) -> None:
        self.finish = finish

    def on_end(self, result: EngineResult) -> None:
        self.finish(result)


def _end_fields(end: EndReport | None) -> dict[str, Any]:
    """The ``end_*`` fields of ``/uas/state`` for an end report (none without one)."""
    if end is None:
        return {}
    return dict(end_action=end.action, end_cause=end.cause, end_commanded=end.commanded, end_result=end.result)


def _fix(leg: Leg, time_ns: int) -> LocationFix:
    return location_fix(log_time_ns=time_ns, lat_deg=leg.lat_deg, lon_deg=leg.lon_deg, altitude_m=leg.alt_amsl_m)


def _frame_message(f: Frame, step: int, dropped: int) -> MavlinkFrame:
    return MavlinkFrame(wall_time_ns=f.wall_time_ns, step=step, msg_id=f.msg_id, msg_name=f.msg_name, sysid=f.sysid,
                        compid=f.compid, data_b64=pybase64.b64encode_as_string(f.data), dropped_before=dropped)
