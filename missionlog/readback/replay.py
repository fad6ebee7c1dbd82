"""Deterministic replay: two questions about a recording, integrity and reproducibility.

*Integrity*: every map revision is fused again from the logged operator inputs (each
accept/reject decision re-taken), and the mission is run again through the engine following the
log: the logged decisions are the moves (a counterfactual's: the logged path), the belief is
updated with the *logged* observations, and every state, belief, view and the outcome must come
out as logged. This holds for a recording of any earlier version. *Reproducibility*: at every
step this version's planner is asked again in the replayed state and belief; its decisions are
compared with the logged ones, which is meaningful only when the planner versions
(:func:`planner_version`) are equal. ``/sim/truth`` is never read: a real mission replays the
same way. Logged floats are compared as they were logged (float32 grids against the float32 of
the replayed value, JSON floats exactly). Replay stops at the first step whose integrity fails,
and reports it field by field (:class:`Divergence`), with the first step the planner differs.

Reading the recording is :mod:`missionlog.readback.recording`, comparing is :mod:`missionlog.readback.compare`;
this module replays. :func:`replay_maps` and :class:`LoggedArrivals` are shared with ``replan``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from missionlog import __version__
from missionlog.area.clock import view_of_start
from missionlog.area.scenario import Scenario
from missionlog.core.errors import InputError, IntegrityError, RecordingError, one_line
from missionlog.log import topics
from missionlog.log.integrity import check_metadata_copy
from missionlog.log.reader import read_metadata_checked
from missionlog.log.schemas import MissionOutcome, MissionStart, OperatorInputMsg
from missionlog.log.writer import step_time_ns
from missionlog.mission.arrivals import LATE_REASON, LoggedInput
from missionlog.mission.inputs_file import parse_input_object
from missionlog.mission.messages import (
    belief_message,
    fusion_map_message,
    observation_message,
    planner_step_message,
    revision_views,
    step_views,
)
from missionlog.mission.opening import SHIPPED_SOURCE, ShippedInput, open_mission
from missionlog.mission.pos import PosLog
from missionlog.mission.reviews import ReviewInput, ReviewJudge, is_review
from missionlog.mission.revisions import UNPARSED_KEY, MapBook, MapRevision, judge_logged_input
from missionlog.mission.run import policy_for_revision
from missionlog.mission.sensing import combine
from missionlog.readback.compare import (
    ENTROPY_REL_TOL,
    PLANNER_FIELDS,
    Divergence,
    ReplayReport,
    Tolerance,
    compare_messages,
    planner_version,
)
from missionlog.readback.recording import (
    COUNTERFACTUAL,
    REPLAY_TOPICS,
    LoggedMission,
    file_sha256,
    has_truth,
    load_recording,
    scenario_of,
    settings_of,
    settings_of_source,
)
from planner import make_updater
from planner.belief import Belief, BeliefImpossibleError
from planner.config import PlannerSettings
from planner.engine import (
    Arrival,
    Decision,
    Engine,
    EngineResult,
    Evidence,
    GridVehicle,
    Listener,
    LoggedObservations,
    LoggedPath,
    StartRecord,
    StepRecord,
    decide,
)
from planner.errors import PlannerConfigError
from planner.model import AgentState, SearchProblem
from planner.policy import Policy

# Importable from here as before the split (prefer the modules named for the job).
__all__ = ["COUNTERFACTUAL", "PLANNER_FIELDS", "REPLAY_TOPICS", "Divergence", "LoggedArrivals", "LoggedMission",
           "ReplayReport", "compare_messages", "file_sha256", "has_truth", "load_recording", "planner_version",
           "replay", "replay_maps", "scenario_of", "settings_of", "settings_of_source"]


def replay_maps(rec: LoggedMission, scenario: Scenario, report: ReplayReport | None = None) -> MapBook:
    """Re-take every input decision and re-fuse every revision, comparing with the log when ``report``."""
    start = rec.start
    book = MapBook(scenario, start.fusion_features)
    shipped = []
    rest: list[OperatorInputMsg] = []
    for m in rec.inputs:
        (shipped if m.source == SHIPPED_SOURCE else rest).append(m)
    models = []
    for m in shipped:  # the shipped inputs are fused together into revision 0
        parsed, error = parse_input_object(dict(m.raw_input)) if m.accepted else (None, "logged as rejected")
        if parsed is None:  # it was fused when the mission flew: the log does not follow from itself
            raise IntegrityError(f"{rec.path}: integrity: {topics.OPERATOR_INPUT} step {m.at_step}: "
                                 f"raw_input: shipped input {m.input_index} does not parse ({error})")
        models.append(ShippedInput(logged_input(m), parsed))
    try:
        open_mission(None, book, models)
    except InputError as exc:
        raise IntegrityError(f"{rec.path}: integrity: {topics.OPERATOR_INPUT} step 0: raw_input: {one_line(exc)}") from None
    for m in rest:
        if not m.accepted and (m.rejection_reason or "").startswith(LATE_REASON):
            continue  # arrived after the last step: never judged
        if is_review(m.raw_input):
            continue  # a detection's review: judged against the replayed belief (LoggedArrivals), no revision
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
        _compare_maps(rec, book, scenario, report)
    return book


def _compare_maps(rec: LoggedMission, book: MapBook, scenario: Scenario, report: ReplayReport) -> None:
    """Every revision's /fusion/map against the log (its floats within the tolerance) and its views.

    The views (reward grid, GeoJSON) are checked against the *logged* map: they show it, and the
    map itself was just checked against the recomputed one.
    """
    start = rec.start
    tol = Tolerance()
    report.inputs = len(rec.inputs)
    report.map_revisions = len(book.revisions)
    if len(book.revisions) != len(rec.maps):
        report.divergences.append(Divergence(None, topics.FUSION_MAP, "revisions", len(rec.maps), len(book.revisions)))
    for logged, rev in zip(rec.maps, book.revisions, strict=False):
        var = np.asarray(rev.result.reward_var, dtype=np.float64) if rev.result is not None else None
        floats = {"weights_mean": None, "weights_cov": None, "reward_mean": rev.reward, "reward_var": var}
        report.divergences.extend(compare_messages(logged, fusion_map_message(rev), step=rev.applies_from_step,
                                                   topic=f"{topics.FUSION_MAP}[{rev.revision}]", tol=tol,
                                                   tolerant=floats))
        if rev.revision < min(len(rec.reward_grids), len(rec.geojsons)):
            at = step_time_ns(start.start_ns, start.step_seconds, max(rev.applies_from_step - 1, 0))
            shown = replace(rev, reward=np.asarray(logged.reward_mean.to_numpy(), dtype=np.float64))
            grid, geo = revision_views(scenario, shown, at, view_of_start(start, scenario))
            report.divergences.extend(compare_messages(rec.reward_grids[rev.revision], grid, step=rev.applies_from_step,
                                                       topic=f"{topics.FUSION_REWARD_GRID}[{rev.revision}]"))
            report.divergences.extend(compare_messages(rec.geojsons[rev.revision], geo, step=rev.applies_from_step,
                                                       topic=f"{topics.OPERATOR_GEOJSON}[{rev.revision}]"))
    report.fusion_max_rel_deviation = tol.max_seen


def _natural_reason(found: bool, terminal: bool, steps: int, max_steps: int) -> str | None:
    if found:
        return "found"
    if terminal:
        return "battery"
    if steps >= max_steps:
        return "max_steps"
    return None  # the mission could have gone on: it was interrupted


def _logged_evidence(m: OperatorInputMsg) -> Evidence | None:
    """The belief evidence of a logged, accepted review (None for any other input)."""
    if not (m.accepted and is_review(m.raw_input)):
        return None
    parsed, _ = parse_input_object(dict(m.raw_input))
    return parsed.evidence() if isinstance(parsed, ReviewInput) else None


def logged_input(m: OperatorInputMsg) -> LoggedInput:
    """A recorded ``/operator/input`` as the recorder takes it, to be logged again as it was."""
    return LoggedInput(m.input_index, m.at_step, m.source, m.accepted, m.rejection_reason, dict(m.raw_input))


class LoggedArrivals:
    """What arrived during a logged mission: its inputs (re-logged as they were) and the replayed revisions."""

    def __init__(self, rec: LoggedMission, book: MapBook, *, log_inputs: bool, judge: ReviewJudge | None = None) -> None:
        self.rec = rec
        self.book = book
        self.n = rec.n_steps
        self.pending = {m.input_index: m for m in rec.inputs} if log_inputs else {}
        self.judge = judge  # re-judges each logged review against the replayed belief (replay's integrity)
        self.reviews = [m for m in rec.inputs if is_review(m.raw_input) and m.source != SHIPPED_SOURCE]
        self.divergences: list[Divergence] = []

    def _pop(self, m: OperatorInputMsg) -> Arrival:
        self.pending.pop(m.input_index, None)
        return Arrival(logged_input(m), evidence=_logged_evidence(m))

    def _reviews(self, step: int) -> list[Arrival]:
        """The reviews logged during ``step``, re-judged (with ``judge``); the accepted ones' evidence."""
        out = []
        for m in self.reviews:
            if m.at_step != step:
                continue
            if self.judge is not None:
                parsed, error = parse_input_object(dict(m.raw_input))
                reason = error if parsed is None else self.judge.judge(parsed)  # type: ignore[arg-type]
                if (reason is None) != m.accepted or (reason is not None and reason != m.rejection_reason):
                    self.divergences.append(Divergence(step, topics.OPERATOR_INPUT, f"[{m.input_index}].accepted",
                                                       m.rejection_reason or m.accepted, reason or True))
            ev = _logged_evidence(m)
            if ev is not None:
                out.append(Arrival(None, evidence=ev))
        return out

    def shipped(self) -> list[ShippedInput]:
        """The inputs fused into revision 0 (the rescuer file's), as they were logged."""
        out = [m for m in self.rec.inputs if m.source == SHIPPED_SOURCE and m.input_index in self.pending]
        return [ShippedInput(self._pop(m).payload, None) for m in out]

    def arrivals(self, step: int) -> list[Arrival]:
        if step == self.n - 1:
            return []  # after the last step: what arrived then is logged with the leftovers
        out = [self._pop(m) for m in list(self.pending.values()) if m.at_step == step]
        out += [Arrival(None, r) for r in self.book.revisions[1:] if r.applies_from_step == step + 1]
        if not self.pending and self.judge is not None:
            out += self._reviews(step)
        return out

    def leftovers(self, step: int) -> list[Arrival]:
        return [self._pop(m) for m in sorted(self.pending.values(), key=lambda m: m.input_index)]


class _Checker(Listener):
    """Integrity of each step: the planner step's state fields, observation, belief and views against the log.

    Also the engine's move source: each step it asks the rebuilt policy (reproducibility, compared
    with the logged decision) and returns the *logged* decision, so that the replay follows the log.
    """

    def __init__(self, rec: LoggedMission, sc: Scenario, report: ReplayReport, *, flown: bool = False,
                 lpb: np.ndarray | None = None) -> None:
        self.rec, self.sc, self.report = rec, sc, report
        self.flown = flown  # a flown vehicle: its /uas/location fixes are its own reports
        # Entropy is a logarithm of the belief (its last bits were the recording machine's libm's
        # before this version; the probabilities stay exact): within ENTROPY_REL_TOL. Floats computed
        # from the map (POA, the outcome's rewards, POMCP's action values) within REL_TOL, but only
        # when the recomputed maps deviated from the logged ones (a recording made before this
        # version, on another machine).
        self.entropy = Tolerance(rel=ENTROPY_REL_TOL)
        self.derived = Tolerance()
        self.from_map: dict[str, None] = dict.fromkeys(("poa", "pos", "pos_increment", "discounted_reward",
                                                        "undiscounted_reward", "action_values")) \
            if report.fusion_max_rel_deviation > 0 else {}
        self.prior = np.zeros(sc.grid.shape)
        self.stopped = False
        self.next_step = 0
        self.pos: PosLog | None = None  # rebuilds /search/pos from the looks, when the recording has it
        if rec.search_pos:
            first = rec.search_pos[min(rec.search_pos)]
            truth = sc.truth if first.prior == "truth" else None
            config = settings_of_source(rec.start).search if _follows_log(rec.start) else settings_of(rec.start).search
            self.pos = PosLog(config, first.prior, sc.grid.shape, truth=truth,
                              lpb=lpb if first.prior == "lpb" else None)

    def is_set(self) -> bool:
        return self.stopped

    def _fail(self, divs: list[Divergence]) -> None:
        if divs:
            self.report.divergences.extend(divs)
            self.stopped = True

    def decide(self, step: int, state: AgentState, belief: Belief, policy: Policy, revision: Any) -> Decision:
        logged = self.rec.steps[step]
        start = self.rec.start
        self.next_step = step
        replayed = decide(policy, state, belief, mission_seed=start.seed, step=step, map_revision=revision.revision)
        mine = planner_step_message(replayed, state)
        divs = compare_messages(logged, mine, step=step, topic=topics.PLANNER_STEP, skip=PLANNER_FIELDS)
        self._fail([replace(d, kind="integrity") for d in divs])
        planner = compare_messages(logged, mine, step=step, topic=topics.PLANNER_STEP,
                                   skip=tuple(f for f in type(logged).model_fields if f not in PLANNER_FIELDS),
                                   tol=self.derived, tolerant=self.from_map)
        self.report.planner_steps_compared += 1
        if planner:
            self.report.planner_steps_differing += 1
            if self.report.first_planner_difference_step is None:
                self.report.first_planner_difference_step = step
                self.report.divergences.extend(replace(d, kind="planner") for d in planner)
        info = {"action_visits": logged.action_visits, "action_values": logged.action_values,
                "queries": logged.queries, "depth": logged.depth}
        return Decision(step=step, action=logged.action, info=info, plan_seed=logged.plan_seed,
                        map_revision=logged.map_revision)

    def on_start(self, start: StartRecord) -> None:
        self.prior = np.asarray(start.belief.probabilities(), dtype=np.float64).copy()

    def on_step(self, record: StepRecord) -> None:
        t, adv, sc, rec = record.step, record.advance, self.sc, self.rec
        s = rec.start
        obs_msg = observation_message(sc, t, adv)
        logged = rec.observations[t]
        mine = obs_msg
        if logged.reports is not None:  # live reports are inputs: the observation must follow from them
            mine = obs_msg.model_copy(update={"source": logged.source, "reports": logged.reports})
        divs = compare_messages(logged, mine, step=t, topic=topics.UAS_OBSERVATION)
        if logged.reports is not None and combine(logged.reports) != logged.observation:
            divs.append(Divergence(t, topics.UAS_OBSERVATION, "reports", logged.observation,
                                   f"the logged reports make observation {combine(logged.reports)}"))
        replayed_bel = belief_message(t, adv.belief, self.prior, adv.state.visited)
        if t in rec.beliefs:
            divs += compare_messages(rec.beliefs[t], replayed_bel, step=t, topic=topics.PLANNER_BELIEF,
                                     tol=self.entropy, tolerant={"entropy_nats": None})
        if t < min(len(rec.locations), len(rec.belief_grids)):
            fix, grid = step_views(sc, obs_msg, replayed_bel, step_time_ns(s.start_ns, s.step_seconds, t),
                                   view_of_start(s, sc))
            if not self.flown:  # a flown vehicle's fix is its own report, not derived from the step
                divs += compare_messages(rec.locations[t], fix, step=t, topic=topics.UAS_LOCATION)
            divs += compare_messages(rec.belief_grids[t], grid, step=t, topic=topics.PLANNER_BELIEF_GRID)
        if self.pos is not None:
            mine_pos = self.pos.step(t, adv.state.robot, adv.obs, revision=record.decision.map_revision,
                                     reward=np.asarray(record.problem.reward_map))
            if t in rec.search_pos:
                divs += compare_messages(rec.search_pos[t], mine_pos, step=t, topic=topics.SEARCH_POS,
                                         tol=self.derived, tolerant=self.from_map)
        self._fail(divs)
        self.report.derived_max_rel_deviation = max(self.derived.max_seen, self.entropy.max_seen)
        if not self.stopped:
            self.report.steps = t + 1


def _follows_log(start: MissionStart) -> bool:
    """A counterfactual replan: the logged flight, scored with the source's settings."""
    return start.mode == "replan" and start.settings.get("replan") == COUNTERFACTUAL


def open_report(path: str | Path, start: MissionStart, scenario: str | Path | None
                ) -> tuple[ReplayReport, Scenario | None, PlannerSettings | None]:
    """A replay's report begun: the metadata copy of ``/mission/start`` checked (RecordingError), the
    recorded and running planner versions, the scenario and settings (None, None: a divergence says why)."""
    # the copy of /mission/start in the file's metadata (outside every chunk: no CRC) must agree
    metadata, damage = read_metadata_checked(path)
    check_metadata_copy(path, start, metadata, damage=damage)
    report = ReplayReport(path=Path(path))
    report.recorded_planner_version = planner_version(start.software_version, start.planner, start.planner_config)
    try:
        sc = scenario_of(start, scenario, recording=path)
    except RecordingError as exc:
        report.divergences.append(Divergence(None, topics.MISSION_START, "scenario_hash", start.scenario_hash, str(exc)))
        return report, None, None
    settings = settings_of(start)
    report.running_planner_version = planner_version(__version__, start.planner, settings.model_dump(mode="json"))
    return report, sc, settings


def replay(path: str | Path, *, scenario: str | Path | None = None, allow_incomplete: bool = False) -> ReplayReport:
    """Replay a recording through the engine, following the log; see the module docstring."""
    rec = load_recording(path, allow_incomplete=allow_incomplete)
    if isinstance(rec.start.settings.get("fleet"), dict):  # its steps are /fleet/*, replayed by the fleet engine
        raise InputError(f"recording: {path} is a fleet recording; replay it with "
                         "missionlog.readback.fleet.replay_fleet (missionlog replay does)")
    start = rec.start
    report, sc, settings = open_report(path, start, scenario)
    if sc is None or settings is None:
        return report
    # A counterfactual replan scores and tracks the belief with the source's settings (the UAS
    # flew the source's mission); its policy is the new one.
    follow_log = _follows_log(start)
    score_settings = settings_of_source(start) if follow_log else settings
    # A flown vehicle (live, --vehicle mavlink:URL) went where it got, not always where it was sent.
    flown = str(dict(start.settings.get("live") or {}).get("vehicle", "sim")) != "sim"
    book = replay_maps(rec, sc, report)
    if report.divergences:
        return report
    cell = (start.start_row, start.start_col)

    def rebuild(rev: MapRevision) -> tuple[SearchProblem, Policy]:
        try:
            problem, policy = policy_for_revision(start.planner, rev, cell, settings)
        except PlannerConfigError as exc:
            raise RecordingError(f"planner: cannot rebuild {start.planner!r} ({one_line(exc)})") from None
        if follow_log:
            problem = SearchProblem(rev.reward, cell, score_settings.search)
        return problem, policy

    n = rec.n_steps
    checker = _Checker(rec, sc, report, flown=flown, lpb=book.revisions[0].prior_poa)
    judge = ReviewJudge()
    arrivals = LoggedArrivals(rec, book, log_inputs=False, judge=judge)
    cells = [(rec.observations[t].robot_row, rec.observations[t].robot_col) for t in range(n)]
    engine = Engine(build=rebuild, updater=make_updater(settings=score_settings), moves=checker,
                    vehicle=LoggedPath(cells) if follow_log or flown else GridVehicle(),
                    sensor=LoggedObservations({t: rec.observations[t].observation for t in range(n)}),
                    mission_seed=start.seed, arrivals=arrivals,
                    listeners=[checker, judge], stop=checker)
    try:
        res = engine.run(book.revisions[0], n)
    except BeliefImpossibleError as exc:  # an observation the replayed belief rules out
        t = checker.next_step
        report.divergences.append(Divergence(t, topics.UAS_OBSERVATION, "observation", rec.observations[t].observation,
                                             f"impossible under the replayed belief ({one_line(exc)})"))
        return report
    report.divergences.extend(arrivals.divergences)
    if not report.integrity:
        return report
    if res.reason == "vehicle":
        t = res.steps
        report.divergences.append(Divergence(t, topics.UAS_OBSERVATION, "robot_cell",
                                             [cells[t][0], cells[t][1]], "not one move away"))
        return report
    if res.steps < n:
        report.divergences.append(Divergence(res.steps - 1, topics.PLANNER_STEP, "steps",
                                             f"{n} steps logged", f"mission ends after step {res.steps - 1}"))
        return report
    extra = sorted(set(rec.steps) - set(range(n)))
    if extra:
        report.divergences.append(Divergence(extra[0], topics.PLANNER_STEP, "step", "logged", "missing before it"))
        return report
    _check_outcome(rec, report, res, settings.search.max_steps, follow_log, checker)
    return report


def _check_outcome(rec: LoggedMission, report: ReplayReport, res: EngineResult, max_steps: int,
                   follow_log: bool, checker: _Checker) -> None:
    """The logged outcome against the one the replayed steps give."""
    oc = rec.outcome
    if oc is None:
        report.truncated = True
        return
    report.outcome_checked = True
    n = res.steps
    natural = _natural_reason(res.found, res.terminal, n, max_steps)
    # Cut short, not by the rules: stopped by the operator, or the vehicle could not fly the next move.
    reason = natural if natural is not None else ("vehicle" if oc.reason == "vehicle" else "interrupted")
    if follow_log:
        reason = COUNTERFACTUAL
    state = res.state
    replayed = MissionOutcome(found=res.found, steps=n, reason=reason, discounted_reward=float(res.discounted_reward),
                              undiscounted_reward=float(res.undiscounted_reward), final_row=state.robot[0],
                              final_col=state.robot[1], battery=state.battery)
    report.divergences.extend(compare_messages(oc, replayed, step=n, topic=topics.MISSION_OUTCOME,
                                               tol=checker.derived, tolerant=checker.from_map))
    report.derived_max_rel_deviation = max(checker.derived.max_seen, checker.entropy.max_seen)
