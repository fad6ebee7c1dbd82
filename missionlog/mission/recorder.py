"""The recorder: an engine listener that encodes a mission's messages once and hands them to a sink.

The opening (``missionlog.mission.opening``) writes ``/mission/start``, ``/sim/truth``, the
shipped inputs and map revision 0 through it; the recorder then logs each step (ended as one
chunk, so that a crash loses at most the step in flight), the inputs that arrived during it with
the revisions they produced, the inputs that came too late and ``/mission/outcome``. Where the
bytes go is the :class:`~missionlog.mission.sinks.MessageSink`'s business (the MCAP file, the
console's page, a tee to live viewers); with ``sink=None`` it drops everything.

Two things plug in without subclassing: *companions*, engine listeners whose own messages belong
in the step's chunk (a flown vehicle's state and frames: ``missionlog.live.recorder``), told by
the recorder after its step messages and before the step ends (and before the outcome at the
end); and *facts*, what the real world reported for a step (the vehicle's fix for
``/uas/location``, the detector's reports for ``/uas/observation``), which replace the simulated
values in those two messages.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from missionlog.area.archive import pack_scenario
from missionlog.area.clock import default_view
from missionlog.area.scenario import Scenario
from missionlog.area.terrain import ViewFrame
from missionlog.log import topics
from missionlog.log.schemas import (
    LocationFix,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    SimTruth,
    Timing,
)
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.log.writer import step_time_ns
from missionlog.mission.arrivals import LoggedInput
from missionlog.mission.messages import fusion_map_message, observation_message, revision_views
from missionlog.mission.revisions import MapRevision
from missionlog.mission.sinks import MessageSink
from missionlog.mission.step_json import StepEncoder
from planner.engine import (
    Advance,
    Arrival,
    Decision,
    EngineResult,
    Listener,
    StartRecord,
    StepRecord,
)
from planner.model import AgentState


class StepFacts(Protocol):
    """What the real world reported for a step, where a live flight has it (None: the simulated value)."""

    def location_fix(self, step: int, time_ns: int) -> LocationFix | None:
        """The vehicle's own fix at the end of the step's leg, for ``/uas/location``."""
        ...

    def observation_reports(self, step: int) -> tuple[str, list[DetectionRecord]] | None:
        """(sensor label, the step's reports as taken) for ``/uas/observation``."""
        ...


class Recorder(Listener):
    """Encodes the loop's messages once and writes them to ``sink`` (None: drops them); see the module docstring."""

    def __init__(self, sink: MessageSink | None, scenario: Scenario, *, record_timing: bool,
                 view: ViewFrame | None = None, facts: StepFacts | None = None,
                 companions: Sequence[Listener] = (), outcome_reasons: Mapping[str, str] | None = None) -> None:
        self.sink = sink
        self.scenario = scenario
        self.view = view or default_view(scenario)
        self.record_timing = record_timing and sink is not None
        self.facts = facts
        self.companions = list(companions)
        self.outcome_reasons = dict(outcome_reasons or {})  # the engine's end reason -> the one recorded
        self.n_inputs = 0
        self._steps = StepEncoder(scenario, self.view) if sink is not None else None
        self.prior = np.zeros(scenario.grid.shape)  # the launch belief (set on_start): the searched mass's base
        self.outcome_reason: str | None = None  # a fixed outcome reason (a counterfactual's), else the engine's
        self._write_ms: float | None = None
        self._clock = (0, 1.0)  # the mission clock (start_ns, step_seconds), from /mission/start
        self._step = 0  # the step being written

    @property
    def active(self) -> bool:
        return self.sink is not None

    def step_time_ns(self, step: int) -> int:
        """The mission clock at ``step`` (the time the recording gives the step's messages)."""
        return step_time_ns(self._clock[0], self._clock[1], step)

    def write_message(self, topic: str, msg: Any, step: int) -> None:
        """Encode ``msg`` once and write it (a companion's messages come through here too)."""
        assert self.sink is not None
        self._step = step
        self.sink.write(topic, type(msg), msg.__pydantic_serializer__.to_json(msg), step)


    def write_json(self, topic: str, model: type[Any], data: bytes, step: int) -> None:
        """Write a message already encoded (a companion's, or the step encoder's)."""
        assert self.sink is not None
        self._step = step
        self.sink.write(topic, model, data, step)

    def start(self, msg: MissionStart) -> None:
        self._clock = (msg.start_ns, msg.step_seconds)
        if self.sink is not None:  # the scenario travels with the recording
            self.sink.open(msg, msg.__pydantic_serializer__.to_json(msg), pack_scenario(self.scenario))

    def truth(self, target: tuple[int, int], drawn_from: str, seed: int | None) -> None:
        if self.sink is None:
            return
        r, c = target
        self.write_message(topics.SIM_TRUTH, SimTruth(target_row=r, target_col=c, lon_deg=float(self.scenario.lon_deg[r, c]),
                                           lat_deg=float(self.scenario.lat_deg[r, c]), drawn_from=drawn_from,
                                           target_seed=seed), 0)

    def operator_input(self, index: int, at_step: int, source: str, accepted: bool, reason: str | None,
                       raw_input: dict[str, Any], step: int) -> None:
        if self.sink is None:
            return
        msg = OperatorInputMsg(input_index=index, at_step=at_step, source=source, accepted=accepted,  # type: ignore[arg-type]
                               rejection_reason=reason, raw_input=raw_input)
        self.write_message(topics.OPERATOR_INPUT, msg, step)

    def revision(self, rev: MapRevision, step: int, fusion_ms: float | None) -> None:
        if self.sink is None:
            return
        msg = fusion_map_message(rev)
        self.write_message(topics.FUSION_MAP, msg, step)
        grid, geo = revision_views(self.scenario, rev, self.step_time_ns(step), self.view)
        self.write_message(topics.FUSION_REWARD_GRID, grid, step)
        self.write_message(topics.OPERATOR_GEOJSON, geo, step)
        if self.record_timing and fusion_ms is not None:
            self.write_message(topics.TIMING, Timing(step=step, fusion_ms=max(0.0, fusion_ms)), step)

    def step(self, state: AgentState, decision: Decision, adv: Advance, prior: np.ndarray,
             timing: dict[str, float] | None) -> None:
        if self.sink is None:
            return
        t = decision.step
        time_ns = self.step_time_ns(t)
        # The same bytes as planner_step_message, observation_message, belief_message and
        # step_views serialized, without building the models (missionlog/mission/step_json.py).
        assert self._steps is not None
        for topic, model, data in self._steps.encode(state, decision, adv, prior, time_ns):
            fact = self._fact(topic, t, adv, time_ns) if self.facts is not None else None
            if fact is not None:
                self.write_message(topic, fact, t)
            else:
                self.write_json(topic, model, data, t)
        self.write_json(*self._steps.transform(adv.state.robot, time_ns), t)  # = uas_transform(...)'s bytes
        if self.record_timing and timing is not None:
            self.write_message(topics.TIMING, Timing(step=t, plan_ms=timing["plan_ms"], update_ms=timing["update_ms"],
                                          write_ms=timing.get("write_ms"), step_ms=timing.get("step_ms")), t)

    def _fact(self, topic: str, step: int, adv: Advance, time_ns: int) -> Any:
        """The real world's message for ``topic`` at ``step``, when the facts have one."""
        assert self.facts is not None
        if topic == topics.UAS_LOCATION:
            return self.facts.location_fix(step, time_ns)
        if topic == topics.UAS_OBSERVATION:
            reports = self.facts.observation_reports(step)
            if reports is not None:
                return observation_message(self.scenario, step, adv).model_copy(
                    update={"source": reports[0], "reports": reports[1]})
        return None

    def outcome(self, msg: MissionOutcome, step: int) -> None:
        if self.sink is not None:
            self.write_message(topics.MISSION_OUTCOME, msg, step)

    def flush(self) -> None:
        """End the step being written (the file closes its chunk)."""
        if self.sink is not None:
            self.sink.end_step(self._step)

    # --- the engine's listener hooks ----------------------------------------------------------
    def on_start(self, start: StartRecord) -> None:
        self.prior = np.asarray(start.belief.probabilities(), dtype=np.float64).copy()
        for c in self.companions:
            c.on_start(start)
        if self.companions:
            self.flush()

    def on_step(self, record: StepRecord) -> None:
        timing = None
        if self.record_timing:
            timing = dict(record.timing)
            if self._write_ms is not None:
                timing["write_ms"] = self._write_ms
        t_w = time.perf_counter()
        self.step(record.state, record.decision, record.advance, self.prior, timing)
        for c in self.companions:
            c.on_step(record)
        self.flush()
        self._write_ms = (time.perf_counter() - t_w) * 1e3

    def on_arrivals(self, step: int, arrivals: Sequence[Arrival]) -> None:
        self.arrived(step, arrivals)
        self.flush()

    def arrived(self, step: int, arrivals: Sequence[Arrival]) -> None:
        """Log each input (and the revision it produced) in arrival order."""
        for item in arrivals:
            m = item.payload
            if isinstance(m, LoggedInput):
                self.operator_input(m.index, m.at_step, m.source, m.accepted, m.reason, m.raw_input, step)
            rev = item.revision
            if isinstance(rev, MapRevision):
                self.revision(rev, step, rev.result.fusion_ms if rev.result is not None else None)

    def on_end(self, result: EngineResult) -> None:
        for c in self.companions:
            c.on_end(result)
        self.arrived(max(result.steps - 1, 0), result.leftovers)
        s = result.state
        reason = self.outcome_reason or self.outcome_reasons.get(result.reason, result.reason)
        self.outcome(MissionOutcome(
            found=result.found, steps=result.steps, reason=reason,
            discounted_reward=float(result.discounted_reward), undiscounted_reward=float(result.undiscounted_reward),
            final_row=s.robot[0], final_col=s.robot[1], battery=s.battery), result.steps)
