"""Deterministic replay: rebuild a recorded mission from its log and compare it with what was logged.

Every map revision is fused again from the logged operator inputs (each accept/reject decision is
re-taken too), and every planner step is planned again from the replayed state and belief, the
belief being updated with the *logged* observations. ``/sim/truth`` is never read: a real
mission replays the same way. Logged floats are compared as they were logged: float32 grids
against the float32 of the replayed value, JSON floats exactly. The first step that differs
ends the replay and is reported field by field (:class:`Divergence`).

:func:`load_recording`, :func:`replay_maps` and :func:`settings_of` are shared with ``replan``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from missionlog import topics
from missionlog.errors import RecordingError, one_line
from missionlog.inputs_file import parse_input_object
from missionlog.log import iter_mission
from missionlog.log.writer import step_time_ns
from missionlog.mission import (
    LATE_REASON,
    UNPARSED_KEY,
    MapBook,
    MapRevision,
    action_to,
    advance,
    belief_message,
    build_policy,
    decide,
    fusion_map_message,
    judge_logged_input,
    observation_message,
    planner_step_message,
    revision_views,
    step_views,
)
from missionlog.scenario import Scenario
from missionlog.scenario_archive import recording_scenario
from missionlog.schemas import (
    FoxgloveGrid,
    FusionMap,
    GeoJSON,
    Grid2D,
    LocationFix,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    UasObservation,
)
from missionlog.schemas.base import LogModel
from missionlog.timeline import view_of_start
from planner import make_updater
from planner.belief import BeliefImpossibleError
from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.model import AgentState, SearchProblem
from planner.policy import Policy

COUNTERFACTUAL = "counterfactual"  # MissionStart.settings["replan"] of a replan without truth

# Topics replay reads. Never /sim/truth; /timing and the Foxglove views are derived or wall-clock.
REPLAY_TOPICS: tuple[str, ...] = (
    topics.MISSION_START,
    topics.OPERATOR_INPUT,
    topics.FUSION_MAP,
    topics.PLANNER_STEP,
    topics.UAS_OBSERVATION,
    topics.PLANNER_BELIEF,
    topics.MISSION_OUTCOME,
    topics.UAS_LOCATION,
    topics.PLANNER_BELIEF_GRID,
    topics.FUSION_REWARD_GRID,
    topics.OPERATOR_GEOJSON,
)


@dataclass
class LoggedMission:
    """The messages of a recording that replay needs, grouped (never /sim/truth)."""

    path: Path
    start: MissionStart
    inputs: list[OperatorInputMsg] = field(default_factory=list)  # by input_index
    maps: list[FusionMap] = field(default_factory=list)  # by revision
    steps: dict[int, PlannerStep] = field(default_factory=dict)
    observations: dict[int, UasObservation] = field(default_factory=dict)
    beliefs: dict[int, PlannerBelief] = field(default_factory=dict)
    outcome: MissionOutcome | None = None
    # Foxglove views, in logging order: one location and belief grid a step, one reward grid and
    # GeoJSON a revision (absent from recordings that were written without them).
    locations: list[LocationFix] = field(default_factory=list)
    belief_grids: list[FoxgloveGrid] = field(default_factory=list)
    reward_grids: list[FoxgloveGrid] = field(default_factory=list)
    geojsons: list[GeoJSON] = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        """Planner steps logged (with their observation: a step cut by a crash does not count)."""
        n = 0
        while n in self.steps and n in self.observations:
            n += 1
        return n


def load_recording(path: str | Path, *, allow_incomplete: bool = False) -> LoggedMission:
    """Read a recording's replay topics (RecordingError when it is not a missionlog recording)."""
    p = Path(path)
    start: MissionStart | None = None
    rec: LoggedMission | None = None
    for env in iter_mission(p, topics=REPLAY_TOPICS, allow_incomplete=allow_incomplete):
        msg = env.message
        if isinstance(msg, MissionStart):
            if start is None:
                start = msg
                rec = LoggedMission(path=p, start=msg)
            continue
        if rec is None:
            raise RecordingError(f"{p}: first message is {env.topic}, not {topics.MISSION_START}")
        if isinstance(msg, OperatorInputMsg):
            rec.inputs.append(msg)
        elif isinstance(msg, FusionMap):
            rec.maps.append(msg)
        elif isinstance(msg, PlannerStep):
            rec.steps[msg.step] = msg
        elif isinstance(msg, UasObservation):
            rec.observations[msg.step] = msg
        elif isinstance(msg, PlannerBelief):
            rec.beliefs[msg.step] = msg
        elif isinstance(msg, MissionOutcome):
            rec.outcome = msg
        elif isinstance(msg, LocationFix):
            rec.locations.append(msg)
        elif isinstance(msg, GeoJSON):
            rec.geojsons.append(msg)
        elif isinstance(msg, FoxgloveGrid):
            (rec.belief_grids if env.topic == topics.PLANNER_BELIEF_GRID else rec.reward_grids).append(msg)
    if rec is None:
        raise RecordingError(f"{p}: no {topics.MISSION_START} message")
    rec.inputs.sort(key=lambda m: m.input_index)
    rec.maps.sort(key=lambda m: m.revision)
    return rec


def has_truth(path: str | Path, *, allow_incomplete: bool = False) -> bool:
    """Whether the recording holds ``/sim/truth`` (reads only that topic)."""
    for _ in iter_mission(path, topics=[topics.SIM_TRUTH], allow_incomplete=allow_incomplete):
        return True
    return False


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes (a replan records its source by it)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def settings_of(start: MissionStart) -> PlannerSettings:
    """The planner settings a recording was made with (its full logged config)."""
    try:
        return PlannerSettings.model_validate(start.planner_config)
    except ValidationError as exc:
        raise RecordingError(f"planner_config: not valid planner settings ({one_line(exc)})") from None


def settings_of_source(start: MissionStart) -> PlannerSettings:
    """The source mission's settings recorded by a counterfactual replan."""
    try:
        return PlannerSettings.model_validate(start.settings["source_planner_config"])
    except (KeyError, ValidationError) as exc:
        raise RecordingError(f"settings.source_planner_config: missing or invalid ({exc})") from None


def scenario_of(start: MissionStart, scenario: str | Path | None = None, path: str | Path | None = None) -> Scenario:
    """The recording's scenario: given, installed or attached to the recording at ``path``, checked
    by content hash (missionlog.scenario_archive.recording_scenario); RecordingError otherwise."""
    return recording_scenario(start, path, scenario)


# --------------------------------------------------------------------------------------------
# Comparison
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Divergence:
    """One field where the replay differs from the log."""

    step: int | None  # planner step, None for mission-level fields
    topic: str
    field: str
    logged: Any
    replayed: Any

    def to_json(self) -> dict[str, Any]:
        return {"step": self.step, "topic": self.topic, "field": self.field, "logged": self.logged,
                "replayed": self.replayed}

    def line(self) -> str:
        """One line: where, which field, logged vs replayed."""
        where = f"step {self.step}" if self.step is not None else "mission"
        return f"{where}: {self.topic} {self.field}: logged {self.logged!r}, replayed {self.replayed!r}"


def _grid_diff(logged: Grid2D, replayed: Grid2D) -> tuple[str, str] | None:
    """None when identical, else short descriptions (first differing cell, max |difference|)."""
    if logged == replayed:
        return None
    a, b = logged.to_numpy(), replayed.to_numpy()
    if a.shape != b.shape:
        return f"shape {list(a.shape)}", f"shape {list(b.shape)}"
    bad = np.argwhere(a != b)
    r, c = (int(bad[0][0]), int(bad[0][1])) if len(bad) else (0, 0)
    diff = float(np.max(np.abs(a.astype(np.float64) - b.astype(np.float64))))
    return (f"{float(a[r, c])!r} at cell ({r}, {c})",
            f"{float(b[r, c])!r} ({len(bad)} cells differ, max |diff| {diff:.3g})")


def compare_messages(logged: LogModel, replayed: LogModel, *, step: int | None, topic: str,
                     skip: tuple[str, ...] = ()) -> list[Divergence]:
    """Field-by-field differences of two messages of the same model (grids as float32)."""
    out = []
    for name in type(replayed).model_fields:
        if name in skip:
            continue
        a, b = getattr(logged, name), getattr(replayed, name)
        if isinstance(a, Grid2D) and isinstance(b, Grid2D):
            d = _grid_diff(a, b)
            if d is not None:
                out.append(Divergence(step, topic, name, d[0], d[1]))
        elif isinstance(a, LogModel) or isinstance(b, LogModel):
            if a != b:
                out.append(Divergence(step, topic, name, _plain(a), _plain(b)))
        elif a != b:
            out.append(Divergence(step, topic, name, _plain(a), _plain(b)))
    return out


def _plain(v: Any) -> Any:
    """A JSON-ready, short form of a field value for a divergence report."""
    if isinstance(v, LogModel):
        return v.model_dump(mode="json")
    if isinstance(v, str) and len(v) > 120:
        return f"{v[:60]}... ({len(v)} characters)"
    return v


# --------------------------------------------------------------------------------------------
# Replay
# --------------------------------------------------------------------------------------------


@dataclass
class ReplayReport:
    """What replay checked and where it first differed."""

    path: Path
    steps: int = 0  # planner steps replayed and matched (or up to the divergence)
    map_revisions: int = 0
    inputs: int = 0
    divergences: list[Divergence] = field(default_factory=list)
    outcome_checked: bool = False
    truncated: bool = False  # no outcome (a recovered recording, or an interrupted write)

    @property
    def identical(self) -> bool:
        return not self.divergences

    def to_json(self) -> dict[str, Any]:
        return {
            "recording": str(self.path),
            "identical": self.identical,
            "steps": self.steps,
            "map_revisions": self.map_revisions,
            "inputs": self.inputs,
            "outcome_checked": self.outcome_checked,
            "truncated": self.truncated,
            "divergences": [d.to_json() for d in self.divergences],
        }


def replay_maps(rec: LoggedMission, scenario: Scenario, report: ReplayReport | None = None) -> MapBook:
    """Re-take every input decision and re-fuse every revision, comparing with the log when ``report``."""
    start = rec.start
    book = MapBook(scenario, start.fusion_features)
    shipped = []
    rest: list[OperatorInputMsg] = []
    for m in rec.inputs:
        (shipped if m.source == "rescuer-file" else rest).append(m)
    models = []
    for m in shipped:  # the shipped inputs are fused together into revision 0
        parsed, error = parse_input_object(dict(m.raw_input))
        if parsed is None:
            raise RecordingError(f"{topics.OPERATOR_INPUT} {m.input_index}: shipped input does not parse ({error})")
        models.append((m.input_index, parsed))
    book.initial(models)
    for m in rest:
        if not m.accepted and (m.rejection_reason or "").startswith(LATE_REASON):
            continue  # arrived after the last step: never judged
        result, reason = judge_logged_input(book, m.input_index, m.raw_input)
        accepted = reason is None
        if report is not None:
            if accepted != m.accepted:
                report.divergences.append(Divergence(m.at_step, topics.OPERATOR_INPUT, f"[{m.input_index}].accepted",
                                                     m.accepted, accepted))
            elif not accepted and set(m.raw_input) != {UNPARSED_KEY} and reason != m.rejection_reason:
                report.divergences.append(Divergence(m.at_step, topics.OPERATOR_INPUT,
                                                     f"[{m.input_index}].rejection_reason", m.rejection_reason, reason))
        if accepted and result is not None:
            book.add_revision(result, m.at_step + 1)
    if report is not None:
        report.inputs = len(rec.inputs)
        report.map_revisions = len(book.revisions)
        if len(book.revisions) != len(rec.maps):
            report.divergences.append(Divergence(None, topics.FUSION_MAP, "revisions", len(rec.maps), len(book.revisions)))
        for logged, rev in zip(rec.maps, book.revisions, strict=False):
            report.divergences.extend(compare_messages(logged, fusion_map_message(rev), step=rev.applies_from_step,
                                                       topic=f"{topics.FUSION_MAP}[{rev.revision}]"))
            if rev.revision < min(len(rec.reward_grids), len(rec.geojsons)):
                at = step_time_ns(start.start_ns, start.step_seconds, max(rev.applies_from_step - 1, 0))
                grid, geo = revision_views(scenario, rev, at, view_of_start(start, scenario))
                report.divergences.extend(compare_messages(rec.reward_grids[rev.revision], grid, step=rev.applies_from_step,
                                                           topic=f"{topics.FUSION_REWARD_GRID}[{rev.revision}]"))
                report.divergences.extend(compare_messages(rec.geojsons[rev.revision], geo, step=rev.applies_from_step,
                                                           topic=f"{topics.OPERATOR_GEOJSON}[{rev.revision}]"))
    return book


def _natural_reason(found: bool, terminal: bool, steps: int, max_steps: int) -> str | None:
    if found:
        return "found"
    if terminal:
        return "battery"
    if steps >= max_steps:
        return "max_steps"
    return None  # the mission could have gone on: it was interrupted


def replay(path: str | Path, *, scenario: str | Path | None = None, allow_incomplete: bool = False) -> ReplayReport:
    """Replay a recording; the report lists the divergences of the first step (or map) that differs."""
    rec = load_recording(path, allow_incomplete=allow_incomplete)
    report = ReplayReport(path=Path(path))
    start = rec.start
    try:
        sc = scenario_of(start, scenario, path)
    except RecordingError as exc:
        report.divergences.append(Divergence(None, topics.MISSION_START, "scenario_hash", start.scenario_hash, str(exc)))
        return report
    settings = settings_of(start)
    # A counterfactual replan scores and tracks the belief with the source's settings (the UAS
    # flew the source's mission); its policy is the new one.
    follow_log = start.mode == "replan" and start.settings.get("replan") == COUNTERFACTUAL
    score_settings = settings_of_source(start) if follow_log else settings
    book = replay_maps(rec, sc, report)
    if report.divergences:
        return report
    cell = (start.start_row, start.start_col)
    rev = book.current(0)

    def rebuild(rev: MapRevision) -> tuple[SearchProblem, Policy]:
        try:
            problem, policy = build_policy(start.planner, rev, cell, settings)
        except PlannerConfigError as exc:
            raise RecordingError(f"planner: cannot rebuild {start.planner!r} ({one_line(exc)})") from None
        if follow_log:
            problem = SearchProblem(rev.reward, cell, score_settings.search)
        return problem, policy

    problem, policy = rebuild(rev)
    policy_rev = rev.revision
    updater = make_updater(settings=score_settings)
    belief = updater.initial(problem)
    prior = np.asarray(belief.probabilities(), dtype=np.float64).copy()
    state: AgentState = problem.initial_state()
    n = rec.n_steps
    extra = sorted(set(rec.steps) - set(range(n)))
    gamma = score_settings.search.discount
    disc, discounted, undiscounted = 1.0, 0.0, 0.0
    found = terminal = False
    for t in range(n):
        rev = book.current(t)
        if rev.revision != policy_rev:
            problem, policy = rebuild(rev)
            policy_rev = rev.revision
        logged = rec.steps[t]
        decision = decide(policy, state, belief, mission_seed=start.seed, step=t, map_revision=rev.revision)
        divs = compare_messages(logged, planner_step_message(decision, state), step=t, topic=topics.PLANNER_STEP)
        if divs:
            report.divergences.extend(divs)
            report.steps = t
            return report
        obs_msg = rec.observations[t]
        moved = decision.action
        if follow_log:  # a counterfactual replan: the UAS flew the source's path, not these decisions
            moved = action_to(problem, state.robot, (obs_msg.robot_row, obs_msg.robot_col))
            if moved is None:
                report.divergences.append(Divergence(t, topics.UAS_OBSERVATION, "robot_cell",
                                                     [obs_msg.robot_row, obs_msg.robot_col], "not one move away"))
                report.steps = t
                return report
        try:
            adv = advance(problem, updater, state, belief, moved, obs_msg.observation,
                          mission_seed=start.seed, step=t)
        except BeliefImpossibleError as exc:  # an observation the replayed belief rules out
            report.divergences.append(Divergence(t, topics.UAS_OBSERVATION, "observation", obs_msg.observation,
                                                 f"impossible under the replayed belief ({one_line(exc)})"))
            report.steps = t
            return report
        divs = compare_messages(obs_msg, observation_message(sc, t, adv), step=t, topic=topics.UAS_OBSERVATION)
        bel = rec.beliefs.get(t)
        replayed_bel = belief_message(t, adv.belief, prior, adv.state.visited)
        if bel is not None:
            divs += compare_messages(bel, replayed_bel, step=t, topic=topics.PLANNER_BELIEF)
        if t < min(len(rec.locations), len(rec.belief_grids)):
            fix, grid = step_views(sc, observation_message(sc, t, adv), replayed_bel,
                                   step_time_ns(start.start_ns, start.step_seconds, t), view_of_start(start, sc))
            divs += compare_messages(rec.locations[t], fix, step=t, topic=topics.UAS_LOCATION)
            divs += compare_messages(rec.belief_grids[t], grid, step=t, topic=topics.PLANNER_BELIEF_GRID)
        if divs:
            report.divergences.extend(divs)
            report.steps = t
            return report
        undiscounted += adv.reward
        discounted += disc * adv.reward
        disc *= gamma
        state, belief = adv.state, adv.belief
        found, terminal = adv.found, adv.terminal
        report.steps = t + 1
        if adv.terminal and t + 1 < n and not follow_log:
            report.divergences.append(Divergence(t, topics.PLANNER_STEP, "steps",
                                                 f"{n} steps logged", f"mission ends after step {t}"))
            return report
    if extra:
        report.divergences.append(Divergence(extra[0], topics.PLANNER_STEP, "step", "logged", "missing before it"))
        return report
    oc = rec.outcome
    if oc is None:
        report.truncated = True
        return report
    report.outcome_checked = True
    natural = _natural_reason(found, terminal, n, settings.search.max_steps)
    reason = natural if natural is not None else "interrupted"
    if follow_log:
        reason = COUNTERFACTUAL
    replayed = MissionOutcome(found=found, steps=n, reason=reason, discounted_reward=float(discounted),
                              undiscounted_reward=float(undiscounted), final_row=state.robot[0],
                              final_col=state.robot[1], battery=state.battery)
    report.divergences.extend(compare_messages(oc, replayed, step=n, topic=topics.MISSION_OUTCOME))
    return report
