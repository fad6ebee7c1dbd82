"""A mission: the spec, the shipped inputs fused into revision 0, then the engine, recorded.

A thin adapter over :class:`planner.engine.Engine` (where the rules of a step live). Before
step 0 the rescuer's shipped inputs are fused into map revision 0. Each step ``t`` the policy
plans from the newest revision whose ``applies_from_step <= t``, the simulated UAS moves and
observes (the simulated sensor of paper section III-B against the hidden target), the belief
is updated, and the :class:`~missionlog.mission.recorder.Recorder` logs and flushes the step; then the
operator inputs that arrived during step ``t`` (an :class:`~missionlog.mission.arrivals.InputSource`:
a timed inputs file, stdin, or the inputs of a past recording) are validated, logged (rejected
ones too, with the reason), and each accepted one is fused into a new revision that applies from
``t + 1`` (human-on-the-loop). The policy is rebuilt (:func:`policy_for_revision`, the one place a
policy is built from a revision) on each new revision; the belief carries over.

All randomness comes from ``planner.seeding.step_seed(seed, step, stream)`` with the streams
"plan", "observe", "belief" and "target" (step 0), so a mission is a function of its command
and seed. ``simulate``, ``live`` and ``replan`` (with truth) run through :func:`run_mission`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fusion import load_rescuer_inputs
from fusion.inputs import OperatorInput
from missionlog.area.clock import view_of_spec
from missionlog.area.scenario import Scenario
from missionlog.core.errors import InputError
from missionlog.log import MissionWriter
from missionlog.mission.arrivals import InputObserver, InputSource, OperatorArrivals, TimedInputs
from missionlog.mission.inputs_file import parse_input_object
from missionlog.mission.messages import mission_start_message
from missionlog.mission.opening import Truth, open_mission, shipped_input
from missionlog.mission.pos import PosRecorder
from missionlog.mission.recorder import Recorder
from missionlog.mission.reviews import ReviewJudge
from missionlog.mission.revisions import MapBook, MapRevision
from missionlog.mission.sinks import MessageSink, sink_for
from missionlog.mission.spec import MissionSpec
from planner import make_policy, make_updater
from planner.config import PlannerSettings
from planner.engine import (
    EndReason,
    Engine,
    GridVehicle,
    Listener,
    ObservationSource,
    PolicyMoves,
    SimulatedSensor,
    StopCheck,
    Vehicle,
)
from planner.model import SearchProblem
from planner.policy import Policy
from planner.seeding import step_seed

# Kept importable from here for code written before the split (prefer the modules named for the job).
from missionlog.mission.spec import make_spec, resolve_settings  # noqa: E402,F401  isort: skip

__all__ = ["InputObserver", "InputSource", "MissionParts", "MissionResult", "MissionSpec", "StopCheck", "TimedInputs",
           "policy_for_revision", "draw_target", "make_spec",
           "record_mission", "resolve_settings", "run_mission"]


def policy_for_revision(planner: str, revision: MapRevision, start: tuple[int, int], settings: PlannerSettings
                 ) -> tuple[SearchProblem, Policy]:
    """The problem on ``revision``'s reward and a fresh policy for it.

    The policy gets the fusion's standard deviation for ``settings.optimism``; the empty map of a
    mission without inputs has no posterior, so it has none and is planned on as it is.
    """
    problem = SearchProblem(revision.reward, start, settings.search)
    # the fusion's sd is the rescuers' map's: it holds for the reward only when no prior reshaped it
    sd = None if revision.result is None or revision.prior_poa is not None else revision.result.reward_sd
    policy = make_policy(planner, problem, settings=settings, visit_cells=revision.visit_cells,
                         sketch_polygons=list(revision.sketch_polygons), reward_sd=sd,
                         feature_distances=revision.feature_distances, datum_cell=revision.ipp_cell)
    return problem, policy


def draw_target(scenario: Scenario, mission_seed: int) -> tuple[tuple[int, int], str, int]:
    """The hidden target drawn from the truth model (uniform without one): (cell, drawn_from, seed)."""
    seed = step_seed(mission_seed, 0, "target")
    rng = np.random.default_rng(seed)
    rows, cols = scenario.grid.shape
    if scenario.truth is not None:
        p = np.asarray(scenario.truth, dtype=np.float64).ravel()
        idx = int(rng.choice(p.size, p=p / p.sum()))
        how = "truth-model"
    else:
        idx = int(rng.integers(rows * cols))
        how = "uniform"
    return divmod(idx, cols), how, seed  # type: ignore[return-value]



@dataclass(frozen=True)
class MissionResult:
    """How a mission ended, and what it did."""

    found: bool
    steps: int
    reason: EndReason
    discounted_reward: float
    undiscounted_reward: float
    path: np.ndarray  # (steps + 1, 2) int64 robot cells, launch cell first
    battery: int
    target: tuple[int, int] | None
    map_revisions: int
    inputs_accepted: int
    inputs_rejected: int
    output: Path | None = None

    @property
    def reward_per_step(self) -> float:
        """Discounted return / steps (the paper's Reward/Timestep)."""
        return self.discounted_reward / self.steps if self.steps else 0.0

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (found, steps, reason, rewards, path length, inputs, output)."""
        return {
            "found": self.found,
            "steps": self.steps,
            "reason": self.reason,
            "discounted_reward": self.discounted_reward,
            "undiscounted_reward": self.undiscounted_reward,
            "reward_per_step": self.reward_per_step,
            "path_cells": int(len(self.path)),
            "distinct_cells": int(len({(int(r), int(c)) for r, c in self.path})),
            "final_cell": [int(self.path[-1][0]), int(self.path[-1][1])],
            "battery": self.battery,
            "target": list(self.target) if self.target is not None else None,
            "map_revisions": self.map_revisions,
            "inputs_accepted": self.inputs_accepted,
            "inputs_rejected": self.inputs_rejected,
            "output": str(self.output) if self.output is not None else None,
        }


def initial_inputs(spec: MissionSpec) -> list[OperatorInput]:
    """The inputs fused before step 0: the source recording's (replan) or the rescuer file's."""
    if spec.initial_inputs is not None:
        out = []
        for i, obj in enumerate(spec.initial_inputs):
            parsed, error = parse_input_object(dict(obj))
            if parsed is None:
                raise InputError(f"initial_inputs[{i}]: {error}")
            out.append(parsed)
        return out
    out = [] if spec.rescuer is None else list(load_rescuer_inputs(spec.scenario.load_rescuer(spec.rescuer)))
    if spec.ipp is not None:  # the incident's IPP (missionlog.mission.ipp): fused into revision 0 with them
        parsed, error = parse_input_object(dict(spec.ipp))
        if parsed is None:
            raise InputError(f"ipp: {error}")
        out.append(parsed)
    return out


def _input_json(model: OperatorInput) -> dict[str, Any]:
    return model.model_dump(mode="json", exclude_none=True)



@dataclass(frozen=True)
class MissionParts:
    """What a mission may plug into the engine instead of the simulated parts (a live vehicle, a detector, viewers)."""

    vehicle: Vehicle | None = None  # None: the simulated grid (GridVehicle)
    sensor: ObservationSource | None = None  # None: the simulated sensor against the hidden target
    # (a real sensor has no hidden target: no /sim/truth is drawn or logged when one is given)
    listeners: Sequence[Listener] = ()  # told after the recorder (a belief tracker, a test's probe)
    sinks: Sequence[MessageSink] = ()  # where the recorded messages also go (live viewers, the console's page)
    recorder: Callable[[MessageSink | None], Recorder] | None = None  # builds the recorder (None: Recorder)
    start_settings: Mapping[str, Any] = field(default_factory=dict)  # added to /mission/start ``settings``


def _target(spec: MissionSpec) -> tuple[tuple[int, int], str, int | None]:
    """The hidden target (simulation ground truth, never shown to the planner): fixed, or drawn."""
    if spec.target is not None:
        return (int(spec.target[0]), int(spec.target[1])), spec.target_drawn_from or "fixed", spec.target_seed
    return draw_target(spec.scenario, spec.seed)


def run_mission(
    spec: MissionSpec,
    *,
    writer: MissionWriter | None = None,
    inputs: InputSource | None = None,
    stop: StopCheck | None = None,
    on_input: InputObserver | None = None,
    parts: MissionParts | None = None,
) -> MissionResult:
    """Fly one mission of ``spec``, logging to ``writer`` (None: no recording); see the module docstring.

    ``inputs`` yields the operator inputs arriving during each step; ``stop.is_set()`` ends the
    mission after the step in flight (outcome "interrupted"); ``on_input(...)`` is told of
    every input as it is logged (the CLI prints rejections); ``parts`` plugs in a vehicle, a
    sensor and more listeners (default: the simulated grid and sensor). Returns how the mission ended.
    """
    settings = spec.settings
    parts = parts if parts is not None else MissionParts()
    sink = sink_for(writer, parts.sinks)
    rec = (parts.recorder(sink) if parts.recorder is not None
           else Recorder(sink, spec.scenario, record_timing=spec.record_timing, view=view_of_spec(spec)))
    start = mission_start_message(spec)
    if parts.start_settings:
        start = start.model_copy(update={"settings": {**start.settings, **parts.start_settings}})
    target, truth = None, None
    if parts.sensor is None:
        target, drawn_from, target_seed = _target(spec)
        truth = Truth(target, drawn_from, target_seed)
    book = MapBook(spec.scenario, spec.features)
    shipped = [shipped_input(i, model, _input_json(model)) for i, model in enumerate(initial_inputs(spec))]
    rev = open_mission(rec, book, shipped, start=start, truth=truth)
    n_shipped = len(shipped)
    judge = ReviewJudge()  # detection reviews are judged against the steps flown and the belief now
    feed = OperatorArrivals(inputs if inputs is not None else TimedInputs(), book, n_shipped, on_input, reviews=judge)
    # /search/pos before the recorder, which flushes the step: both land in the step's chunk
    pos = [pos_recorder(sink, spec, settings, lpb=rev.prior_poa)] if sink is not None else []
    engine = Engine(
        build=lambda r: policy_for_revision(spec.planner, r, spec.start, settings), updater=make_updater(settings=settings),
        moves=PolicyMoves(spec.seed), vehicle=parts.vehicle if parts.vehicle is not None else GridVehicle(),
        sensor=parts.sensor if parts.sensor is not None else SimulatedSensor(target, spec.seed),  # type: ignore[arg-type]
        mission_seed=spec.seed, arrivals=feed, listeners=[*pos, rec, judge, *parts.listeners],
        stop=stop,
    )
    res = engine.run(rev, settings.search.max_steps)
    out_path = writer.finish() if writer is not None else None
    reason: EndReason = res.reason
    return MissionResult(
        found=res.found, steps=res.steps, reason=reason, discounted_reward=res.discounted_reward,  # type: ignore[arg-type]
        undiscounted_reward=res.undiscounted_reward, path=res.path, battery=res.state.battery, target=target,
        map_revisions=len(book.revisions), inputs_accepted=feed.next_index - feed.rejected,
        inputs_rejected=feed.rejected, output=out_path,
    )


def pos_recorder(sink: MessageSink | None, spec: MissionSpec, settings: PlannerSettings, *,
                 lpb: np.ndarray | None = None) -> PosRecorder:
    """The ``/search/pos`` listener of a mission (POA prior ``spec.poa_prior``, the mission's sensor);
    ``lpb``: revision 0's lost-person prior, the POA of ``--poa-prior lpb``."""
    truth = spec.scenario.truth if spec.poa_prior == "truth" else None
    return PosRecorder(sink, settings.search, spec.poa_prior, spec.scenario.grid.shape, truth=truth,
                       lpb=lpb if spec.poa_prior == "lpb" else None)


def recording_path(output: str | Path) -> Path:
    """``output`` as a recording's path: InputError (flag ``-o``) unless it ends in .mcap in a folder that exists."""
    out = Path(output)
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    if not out.parent.exists():
        raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
    return out


def record_mission(spec: MissionSpec, output: str | Path, *, inputs: InputSource | None = None,
                   stop: StopCheck | None = None, on_input: InputObserver | None = None,
                   parts: MissionParts | None = None) -> MissionResult:
    """Run ``spec`` recording to ``output`` (written as ``output.part``, renamed on a clean finish)."""
    with MissionWriter(recording_path(output)) as writer:
        return run_mission(spec, writer=writer, inputs=inputs, stop=stop, on_input=on_input, parts=parts)

