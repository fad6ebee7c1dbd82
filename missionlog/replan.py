"""Re-planning past incidents: what another planner (or other settings) would have done.

With ``/sim/truth`` in the source, the mission is simulated again through the same loop
(:func:`missionlog.mission.run_mission`) with the same target, launch cell, seed, shipped inputs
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

import numpy as np

from missionlog import topics
from missionlog.errors import InputError, RecordingError
from missionlog.inputs_file import TimedInput, parse_input_object
from missionlog.log import MissionWriter, iter_mission
from missionlog.mission import (
    UNPARSED_KEY,
    MissionResult,
    MissionSpec,
    Recorder,
    TimedInputs,
    action_to,
    advance,
    build_policy,
    decide,
    flat_overrides,
    mission_start_message,
    record_mission,
    resolve_settings,
)
from missionlog.replay import (
    COUNTERFACTUAL,
    LoggedMission,
    file_sha256,
    load_recording,
    replay_maps,
    scenario_of,
    settings_of,
)
from missionlog.scenario import Scenario
from missionlog.schemas import MissionOutcome, SimTruth
from missionlog.terrain import DEFAULT_AGL_M
from planner import POLICY_NAMES, make_updater
from planner.model import SearchProblem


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
    for env in iter_mission(path, topics=[topics.SIM_TRUTH]):
        assert isinstance(env.message, SimTruth)
        return env.message
    return None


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
    sc = scenario_of(rec.start, scenario, src)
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
    )
    if truth is not None:
        spec = replace(spec, target=(truth.target_row, truth.target_col),
                       target_drawn_from=f"source:{truth.drawn_from}", target_seed=truth.target_seed)
        items, kind = timed_inputs_of(rec)
        result = record_mission(spec, out, inputs=TimedInputs(items, kind))  # type: ignore[arg-type]
        return ReplanReport(source=src, source_hash=digest, output=out, mode="resimulated",
                            source_summary=_source_summary(rec), replanned_summary=_result_summary(name, label, result))
    return _counterfactual(rec, sc, spec, out, digest)


def _result_summary(planner: str, preset: str, r: MissionResult) -> dict[str, Any]:
    return _summary(planner, preset, r.found, r.steps, r.discounted_reward, r.undiscounted_reward)


def _counterfactual(rec: LoggedMission, sc: Scenario, spec: MissionSpec, out: Path, digest: str) -> ReplanReport:
    """Ask the new planner at every logged step, in the logged state and belief; record its choices."""
    start = rec.start
    source_settings = settings_of(start)
    new_settings = spec.settings
    book = replay_maps(rec, sc)
    cell = (start.start_row, start.start_col)
    rev = book.current(0)
    src_problem = SearchProblem(rev.reward, cell, source_settings.search)
    _, policy = build_policy(spec.planner, rev, cell, new_settings)
    policy_rev = rev.revision
    updater = make_updater(settings=source_settings)  # the belief is the source's, rebuilt from its log
    belief = updater.initial(src_problem)
    prior = np.asarray(belief.probabilities(), dtype=np.float64).copy()
    state = src_problem.initial_state()
    n = rec.n_steps
    agree = 0
    first_disagreement: int | None = None
    counts = [0] * 5
    disc, discounted, undiscounted, found = 1.0, 0.0, 0.0, False
    start_msg = mission_start_message(spec)
    start_msg = start_msg.model_copy(update={"settings": {
        **start_msg.settings, "replan": COUNTERFACTUAL, "source_planner": start.planner,
        "source_planner_config": source_settings.model_dump(mode="json")}})
    with MissionWriter(out) as writer:
        recorder = Recorder(writer, sc, record_timing=False)
        recorder.start(start_msg)
        pending = {m.input_index: m for m in rec.inputs}

        def log_inputs(step: int, which: list) -> None:
            for m in which:
                recorder.operator_input(m.input_index, m.at_step, m.source, m.accepted, m.rejection_reason,
                                        dict(m.raw_input), step)
                pending.pop(m.input_index, None)

        log_inputs(0, [m for m in rec.inputs if m.source == "rescuer-file"])
        recorder.revision(book.revisions[0], 0, None)
        recorder.flush()
        for t in range(n):
            rev = book.current(t)
            if rev.revision != policy_rev:
                src_problem = SearchProblem(rev.reward, cell, source_settings.search)
                _, policy = build_policy(spec.planner, rev, cell, new_settings)
                policy_rev = rev.revision
            decision = decide(policy, state, belief, mission_seed=start.seed, step=t, map_revision=rev.revision)
            logged = rec.steps[t]
            counts[decision.action] += 1
            if decision.action == logged.action:
                agree += 1
            elif first_disagreement is None:
                first_disagreement = t
            obs = rec.observations[t]
            moved = action_to(src_problem, state.robot, (obs.robot_row, obs.robot_col))
            if moved is None:
                raise RecordingError(f"{rec.path}: step {t}: logged move from {state.robot} to "
                                     f"({obs.robot_row}, {obs.robot_col}) is not one grid step")
            adv = advance(src_problem, updater, state, belief, moved, obs.observation, mission_seed=start.seed, step=t)
            recorder.step(state, decision, adv, prior, None)
            recorder.flush()
            state, belief = adv.state, adv.belief
            undiscounted += adv.reward
            discounted += disc * adv.reward
            disc *= source_settings.search.discount
            found = adv.found
            if t == n - 1:
                break  # inputs logged after the last step are the source's leftovers, written below
            arrived = [m for m in pending.values() if m.at_step == t]
            if arrived:
                log_inputs(t, arrived)
                for r in book.revisions[1:]:
                    if r.applies_from_step == t + 1:
                        recorder.revision(r, t, None)
                recorder.flush()
        log_inputs(max(n - 1, 0), sorted(pending.values(), key=lambda m: m.input_index))
        # The outcome is the logged flight's, scored on the rebuilt maps (what replay recomputes).
        recorder.outcome(MissionOutcome(
            found=found, steps=n, reason=COUNTERFACTUAL, discounted_reward=float(discounted),
            undiscounted_reward=float(undiscounted), final_row=state.robot[0], final_col=state.robot[1],
            battery=state.battery), n)
    agreement = {"steps": n, "same_action": agree, "share": agree / n if n else 1.0,
                 "first_disagreement_step": first_disagreement, "replanned_action_counts": counts}
    replanned = _summary(spec.planner, spec.preset, None, n, None, None)
    return ReplanReport(source=rec.path, source_hash=digest, output=out, mode=COUNTERFACTUAL,
                        source_summary=_source_summary(rec), replanned_summary=replanned, agreement=agreement)
