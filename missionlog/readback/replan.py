"""Re-planning past incidents: what another planner (or other settings) would have done.

With ``/sim/truth`` in the source, the mission is simulated again through the same loop
(:func:`missionlog.mission.run.run_mission`) with the same target, launch cell, seed, shipped inputs
and timed operator inputs (each arriving at the step it arrived at before); only the planner
changes. Without it (a real mission) the UAS's flight cannot be changed, so the new planner is
asked at every logged step, in the logged state and belief (the belief rebuilt from the logged
observations), what it would have chosen: a *counterfactual* recording whose planner steps are
the new planner's while the UAS follows the logged path. Either way the output records its
source (the sha256 of the source file) and the comparison summary is returned.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from missionlog.area.scenario import Scenario
from missionlog.area.terrain import DEFAULT_AGL_M
from missionlog.core.errors import InputError, RecordingError
from missionlog.log import MissionWriter
from missionlog.log.schemas import MissionStart, SimTruth
from missionlog.mission.arrivals import TimedInputs
from missionlog.mission.inputs_file import TimedInput, parse_input_object
from missionlog.mission.messages import mission_start_message
from missionlog.mission.opening import open_mission
from missionlog.mission.recorder import Recorder
from missionlog.mission.revisions import UNPARSED_KEY, MapRevision
from missionlog.mission.run import MissionResult, policy_for_revision, pos_recorder, record_mission
from missionlog.mission.sinks import FileSink
from missionlog.mission.spec import MissionSpec, flat_overrides, resolve_settings
from missionlog.readback.reader import Recording
from missionlog.readback.recording import (
    COUNTERFACTUAL,
    LoggedMission,
    file_sha256,
    load_recording,
    scenario_of,
    settings_of,
)
from missionlog.readback.replay import LoggedArrivals, replay_maps
from planner import POLICY_NAMES, make_updater
from planner.engine import (
    Engine,
    Executed,
    Listener,
    LoggedObservations,
    LoggedPath,
    PolicyMoves,
    StepRecord,
    action_to,
)
from planner.model import AgentState, SearchProblem
from planner.policy import Policy
from planner.search_theory import POA_PRIORS


@dataclass
class ReplanReport:
    """Source and replanned missions side by side."""

    source: Path
    source_hash: str
    output: Path
    mode: str  # "resimulated" (same target) or "counterfactual" (no truth: logged path)
    source_summary: dict[str, Any]
    replanned_summary: dict[str, Any]
    agreement: dict[str, Any] = field(default_factory=dict)  # counterfactual: how often the planners agree

    def to_json(self) -> dict[str, Any]:
        return {"source": str(self.source), "source_hash": self.source_hash, "output": str(self.output),
                "mode": self.mode, "source_mission": self.source_summary, "replanned_mission": self.replanned_summary,
                "agreement": self.agreement}


def _summary(planner: str, preset: str, found: bool | None, steps: int, discounted: float | None,
             undiscounted: float | None) -> dict[str, Any]:
    per = (discounted / steps) if (discounted is not None and steps) else (0.0 if discounted is not None else None)
    return {"planner": planner, "preset": preset, "found": found, "steps": steps, "discounted_reward": discounted,
            "undiscounted_reward": undiscounted, "reward_per_step": per}


def _source_summary(rec: LoggedMission) -> dict[str, Any]:
    oc = rec.outcome
    s = rec.start
    if oc is None:
        return _summary(s.planner, s.preset, None, rec.n_steps, None, None)
    return _summary(s.planner, s.preset, oc.found, oc.steps, oc.discounted_reward, oc.undiscounted_reward)


def _read_truth(path: Path) -> SimTruth | None:
    return Recording(path).truth()


def new_settings_overrides(rec: LoggedMission, preset: str | None, overrides: dict[str, Any] | None
                           ) -> tuple[str, dict[str, Any]]:
    """(preset label, overrides): the source's full settings changed by ``overrides``, or ``preset`` + overrides."""
    user = dict(overrides or {})
    if preset is None:
        merged = flat_overrides(settings_of(rec.start))
        merged.update(user)
        label = rec.start.preset
    else:
        merged, label = user, preset
    resolve_settings(label if preset is not None else "default", merged)  # validate: bad key -> exit 2
    return label, merged


def timed_inputs_of(rec: LoggedMission) -> tuple[list[TimedInput], str]:
    """The source's operator inputs after the shipped ones, as timed inputs arriving at their logged steps."""
    items = []
    source = "inputs-file"
    for m in rec.inputs:
        if m.source == "rescuer-file":
            continue
        source = m.source
        raw = dict(m.raw_input)
        if set(raw) == {UNPARSED_KEY}:
            items.append(TimedInput(line=m.input_index, at_step=m.at_step, raw=str(raw[UNPARSED_KEY]), payload=None,
                                    parsed=None, error=m.rejection_reason or "line: not a valid input object"))
            continue
        parsed, error = parse_input_object(raw)
        items.append(TimedInput(line=m.input_index, at_step=m.at_step, raw=json.dumps(raw, sort_keys=True),
                                payload=raw, parsed=parsed, error=error))
    return items, source


def _check_planner(planner: str | None, rec: LoggedMission) -> str:
    name = planner or rec.start.planner
    if name not in POLICY_NAMES:
        raise InputError(f"--planner: unknown planner {name!r}; use one of {', '.join(POLICY_NAMES)}")
    return name


def replan(source: str | Path, output: str | Path, *, planner: str | None = None, preset: str | None = None,
           overrides: dict[str, Any] | None = None, scenario: str | Path | None = None) -> ReplanReport:
    """Re-plan the mission of ``source`` with another planner/settings, recording to ``output``."""
    src = Path(source)
    out = Path(output)
    if out.resolve() == src.resolve():
        raise InputError("-o: the output must not be the source recording")
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    rec = load_recording(src)
    sc = scenario_of(rec.start, scenario, recording=src)
    name = _check_planner(planner, rec)
    label, merged = new_settings_overrides(rec, preset, overrides)
    digest = file_sha256(src)
    truth = _read_truth(src)
    st = rec.start
    spec = MissionSpec(
        scenario=sc, planner=name, start=(st.start_row, st.start_col), start_name=st.start_name, rescuer=st.rescuer,
        preset=label, overrides=merged, seed=st.seed, features=st.fusion_features, mode="replan",
        step_seconds=st.step_seconds, start_ns=st.start_ns, source_recording_hash=digest,
        clock=st.clock if st.clock != "legacy" else "given", ground_speed_m_s=st.ground_speed_m_s,
        agl_m=st.agl_m or DEFAULT_AGL_M,
        initial_inputs=tuple(dict(m.raw_input) for m in rec.inputs if m.source == "rescuer-file"),
        poa_prior=_poa_prior_of(st, sc),
    )
    if truth is not None:
        spec = replace(spec, target=(truth.target_row, truth.target_col),
                       target_drawn_from=f"source:{truth.drawn_from}", target_seed=truth.target_seed)
        items, kind = timed_inputs_of(rec)
        result = record_mission(spec, out, inputs=TimedInputs(items, kind))  # type: ignore[arg-type]
        return ReplanReport(source=src, source_hash=digest, output=out, mode="resimulated",
                            source_summary=_source_summary(rec), replanned_summary=_result_summary(name, label, result))
    return _counterfactual(rec, sc, spec, out, digest)


def _poa_prior_of(start: MissionStart, scenario: Scenario) -> str:
    """The source's /search/pos prior (map for recordings made before it existed, or without a truth model)."""
    prior = start.settings.get("poa_prior", "map") if isinstance(start.settings, dict) else "map"
    if prior not in POA_PRIORS or (prior == "truth" and scenario.truth is None):
        return "map"
    return str(prior)


def _result_summary(planner: str, preset: str, r: MissionResult) -> dict[str, Any]:
    return _summary(planner, preset, r.found, r.steps, r.discounted_reward, r.undiscounted_reward)


class _LoggedFlight(LoggedPath):
    """The source's path; a logged cell more than one grid move away is a broken recording."""

    def __init__(self, rec: LoggedMission) -> None:
        super().__init__([(rec.observations[t].robot_row, rec.observations[t].robot_col) for t in range(rec.n_steps)])
        self.path = rec.path

    def execute(self, step: int, state: AgentState, action: int, problem: SearchProblem) -> Executed:
        done = super().execute(step, state, action, problem)
        if done.cell is None or action_to(problem, state.robot, done.cell) is None:
            raise RecordingError(f"{self.path}: step {step}: logged move from {state.robot} to "
                                 f"{done.cell} is not one grid step")
        return done


class _Agreement(Listener):
    """Counts how often the new planner chose what the source's planner chose."""

    def __init__(self, rec: LoggedMission) -> None:
        self.rec = rec
        self.agree = 0
        self.first_disagreement: int | None = None
        self.counts = [0] * 5

    def on_step(self, record: StepRecord) -> None:
        action = record.decision.action
        self.counts[action] += 1
        if action == self.rec.steps[record.step].action:
            self.agree += 1
        elif self.first_disagreement is None:
            self.first_disagreement = record.step


def _counterfactual(rec: LoggedMission, sc: Scenario, spec: MissionSpec, out: Path, digest: str) -> ReplanReport:
    """Ask the new planner at every logged step, in the logged state and belief; record its choices.

    The engine flies the logged path (the source's flight cannot change) with the logged
    observations; the belief and the score are the source's settings', the decisions the new planner's.
    """
    start = rec.start
    source_settings = settings_of(start)
    new_settings = spec.settings
    book = replay_maps(rec, sc)
    cell = (start.start_row, start.start_col)
    n = rec.n_steps

    def build(rev: MapRevision) -> tuple[SearchProblem, Policy]:
        return SearchProblem(rev.reward, cell, source_settings.search), policy_for_revision(spec.planner, rev, cell, new_settings)[1]

    start_msg = mission_start_message(spec)
    start_msg = start_msg.model_copy(update={"settings": {
        **start_msg.settings, "replan": COUNTERFACTUAL, "source_planner": start.planner,
        "source_planner_config": source_settings.model_dump(mode="json")}})
    agreement = _Agreement(rec)
    with MissionWriter(out) as writer:
        sink = FileSink(writer)
        recorder = Recorder(sink, sc, record_timing=False)
        recorder.outcome_reason = COUNTERFACTUAL  # the logged flight's outcome, scored on the rebuilt maps
        arrivals = LoggedArrivals(rec, book, log_inputs=True)
        open_mission(recorder, book, arrivals.shipped(), start=start_msg)
        pos = pos_recorder(sink, spec, source_settings, lpb=book.revisions[0].prior_poa)  # the logged flight's looks
        engine = Engine(build=build, updater=make_updater(settings=source_settings), moves=PolicyMoves(start.seed),
                        vehicle=_LoggedFlight(rec), sensor=LoggedObservations(
                            {t: rec.observations[t].observation for t in range(n)}),
                        mission_seed=start.seed, arrivals=arrivals, listeners=[pos, recorder, agreement])
        engine.run(book.revisions[0], n)
    agree = agreement.agree
    summary = {"steps": n, "same_action": agree, "share": agree / n if n else 1.0,
               "first_disagreement_step": agreement.first_disagreement, "replanned_action_counts": agreement.counts}
    replanned = _summary(spec.planner, spec.preset, None, n, None, None)
    return ReplanReport(source=rec.path, source_hash=digest, output=out, mode=COUNTERFACTUAL,
                        source_summary=_source_summary(rec), replanned_summary=replanned, agreement=summary)
