"""A fleet recording read back (issue 29): its fleet, its aircraft's sorties, and its replay.

:func:`load_fleet` groups the fleet topics (``/fleet/step``, ``/fleet/aircraft``, ``/fleet/sortie``,
``/uas/<name>/location``, the belief once a step, the outcome); :func:`fleet_summary` is what
``info`` shows (``fleet``: per aircraft ``name``, ``start``, ``sorties``, ``steps``, ``out_step``: the
step a flown aircraft left the search, or null);
:func:`replay_fleet` answers replay's two questions for a fleet. *Integrity*: the maps are fused
again (:func:`missionlog.readback.replay.replay_maps`), then the fleet engine flies again following
the log (the logged decisions, the logged observations of each aircraft, the logged arrivals), and
every message of every step (the step and its decisions' states, each aircraft's move and
observation, its ``LocationFix``, the sortie boundaries, the belief and its grid) and the outcome
must come out as logged; with live detections (``/uas/<name>/observation``) each aircraft's logged reports
must make its logged observation (:func:`missionlog.mission.sensing.combine`, as for one aircraft) and
the message must match the replayed look. *Reproducibility*: at every step this version's fleet planner is asked
again and its decisions compared with the logged ones. ``/sim/truth`` is never read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from missionlog.area.clock import view_of_start
from missionlog.core.errors import RecordingError, one_line
from missionlog.log import topics
from missionlog.log.schemas import (
    FleetAircraftStep,
    FleetSortie,
    FleetStep,
    FoxgloveGrid,
    LocationFix,
    MissionOutcome,
    MissionStart,
    PlannerBelief,
    SearchPos,
    UasObservation,
)
from missionlog.mission.fleet import (
    FleetPosRecorder,
    FleetRecorder,
    KeptDecisions,
    MissionFleet,
    decision_message,
    fleet_of_json,
    fleet_policy_for_revision,
    outcome_message,
)
from missionlog.mission.messages import observation_message
from missionlog.mission.pos import PosLog
from missionlog.mission.recorder import Recorder
from missionlog.mission.revisions import MapRevision
from missionlog.mission.sensing import combine
from missionlog.readback.compare import (
    PLANNER_FIELDS,
    Divergence,
    ReplayReport,
    compare_messages,
)
from missionlog.readback.reader import Recording
from missionlog.readback.recording import load_recording
from missionlog.readback.replay import LoggedArrivals, open_report, replay_maps
from planner import make_updater
from planner.belief import Belief, BeliefImpossibleError
from planner.engine import Decision, Executed, GridVehicle
from planner.errors import PlannerConfigError
from planner.fleet.engine import FleetEngine, FleetListener, FleetPolicy, FleetStepRecord, stream
from planner.model import AgentState
from planner.seeding import step_seed


def is_fleet(start: MissionStart) -> bool:
    """Whether a recording is a fleet mission's (its ``/mission/start`` settings hold a fleet)."""
    return isinstance(start.settings.get("fleet"), dict)


@dataclass
class LoggedFleet:
    """The fleet topics of a recording, grouped by step (and by aircraft)."""

    path: Path
    start: MissionStart
    fleet: MissionFleet
    steps: dict[int, FleetStep] = field(default_factory=dict)
    aircraft: dict[int, list[FleetAircraftStep]] = field(default_factory=dict)  # step -> in the logged order
    sorties: dict[int, list[FleetSortie]] = field(default_factory=dict)
    locations: dict[str, list[LocationFix]] = field(default_factory=dict)  # aircraft -> one per step it flew
    beliefs: dict[int, PlannerBelief] = field(default_factory=dict)
    search_pos: dict[int, SearchPos] = field(default_factory=dict)
    belief_grids: list[FoxgloveGrid] = field(default_factory=list)
    outcome: MissionOutcome | None = None
    observations: dict[tuple[str, int], UasObservation] = field(default_factory=dict)  # live reports, per look
    stray_topics: list[str] = field(default_factory=list)  # /uas/<name>/location of no aircraft of the fleet
    _fix_of: dict[tuple[str, int], LocationFix] | None = field(default=None, repr=False)

    @property
    def n_steps(self) -> int:
        """Steps logged (each with its /fleet/step and belief: a step cut by a crash does not count)."""
        n = 0
        while n in self.steps and n in self.beliefs:
            n += 1
        return n

    def flown_steps(self, name: str) -> list[int]:
        """The steps aircraft ``name`` flew, as ``/fleet/aircraft`` logs them."""
        return [t for t in sorted(self.aircraft) for a in self.aircraft[t] if a.aircraft == name]

    def location(self, name: str, step: int) -> LocationFix | None:
        """Aircraft ``name``'s fix of ``step`` (its k-th fix is its k-th flown step)."""
        if self._fix_of is None:
            self._fix_of = {}
            for a in self.fleet.aircraft:
                fixes = self.locations.get(a.name, [])
                for k, t in enumerate(self.flown_steps(a.name)[:len(fixes)]):
                    self._fix_of[(a.name, t)] = fixes[k]
        return self._fix_of.get((name, step))


def load_fleet(path: str | Path, *, allow_incomplete: bool = False) -> LoggedFleet:
    """Read a fleet recording's fleet topics (RecordingError when it is not a fleet recording)."""
    p = Path(path)
    out: LoggedFleet | None = None
    for env in Recording(p, allow_incomplete=allow_incomplete).messages(None):
        msg = env.message
        if isinstance(msg, MissionStart):
            if not is_fleet(msg):
                raise RecordingError(f"{p}: not a fleet recording (no settings.fleet in {topics.MISSION_START})")
            try:
                out = LoggedFleet(p, msg, fleet_of_json(msg.settings["fleet"]))
            except ValueError as exc:
                raise RecordingError(f"{p}: {one_line(exc)}") from None
            continue
        if out is None:
            raise RecordingError(f"{p}: first message is {env.topic}, not {topics.MISSION_START}")
        _add(out, env.topic, msg)
    if out is None:
        raise RecordingError(f"{p}: no {topics.MISSION_START} message")
    return out


def _add(out: LoggedFleet, topic: str, msg: Any) -> None:
    if isinstance(msg, FleetStep):
        out.steps[msg.step] = msg
    elif isinstance(msg, FleetAircraftStep):
        out.aircraft.setdefault(msg.step, []).append(msg)
    elif isinstance(msg, FleetSortie):
        out.sorties.setdefault(msg.step, []).append(msg)
    elif isinstance(msg, PlannerBelief):
        out.beliefs[msg.step] = msg
    elif isinstance(msg, SearchPos):
        out.search_pos[msg.step] = msg
    elif isinstance(msg, FoxgloveGrid) and topic == topics.PLANNER_BELIEF_GRID:
        out.belief_grids.append(msg)
    elif isinstance(msg, MissionOutcome):
        out.outcome = msg
    elif isinstance(msg, UasObservation) and (who := topics.aircraft_of_topic(topic)) is not None:
        if who[0] in {a.name for a in out.fleet.aircraft}:
            out.observations[(who[0], msg.step)] = msg
        else:
            out.stray_topics.append(topic)
    elif isinstance(msg, LocationFix):
        name = topics.aircraft_of_location(topic)
        if name is not None and name in {a.name for a in out.fleet.aircraft}:
            out.locations.setdefault(name, []).append(msg)
        elif name is not None:
            out.stray_topics.append(topic)


def fleet_summary(lf: LoggedFleet) -> list[dict[str, Any]]:
    """``info``'s ``fleet``: per aircraft its name, launch cell, sorties flown and steps flown (and minutes)."""
    st = lf.start
    cell, speed = st.grid.ground_cell_size_m, st.ground_speed_m_s
    step_min = (cell / speed if cell and speed else st.step_seconds) / 60.0  # flight minutes (live paces steps)
    out = []
    for a in lf.fleet.aircraft:
        launched = sum(1 for evs in lf.sorties.values() for e in evs if e.aircraft == a.name and e.kind == "launched")
        outs = [e.step for evs in lf.sorties.values() for e in evs if e.aircraft == a.name and e.kind == "out"]
        steps = len(lf.flown_steps(a.name))
        out.append({"name": a.name, "start": [a.start[0], a.start[1]], "sorties": launched, "steps": steps,
                    "minutes_flown": steps * step_min, "endurance_min": a.endurance_min, "speed_m_s": a.speed_m_s,
                    "swap_min": a.swap_min, "endurance_steps": a.endurance_steps, "swap_steps": a.swap_steps,
                    "takeoff_landing_min": a.takeoff_landing_min, "out_step": outs[0] if outs else None})
    return out


# --------------------------------------------------------------------------------------------
# Replay
# --------------------------------------------------------------------------------------------


class LoggedFleetObservations:
    """Each aircraft's logged observation of each step (0 where none was logged: the step check fails then)."""

    def __init__(self, lf: LoggedFleet) -> None:
        self.obs = {(t, a.index): a.observation for t, steps in lf.aircraft.items() for a in steps}

    def observe(self, step: int, index: int, state: AgentState, problem: Any) -> int:
        return self.obs.get((step, index), 0)


def flown_aircraft(start: MissionStart) -> set[str]:
    """The aircraft of a fleet flown live on MAVLink (``settings.live.vehicles``: name -> its link)."""
    live = start.settings.get("live")
    vehicles = live.get("vehicles") if isinstance(live, dict) else None
    if not isinstance(vehicles, dict):
        return set()
    return {str(n) for n, v in vehicles.items() if isinstance(v, dict) and str(v.get("link", "")).startswith("mavlink:")}


class LoggedFleetVehicle(GridVehicle):
    """One aircraft as the log says it flew: out of the search at its logged ``out`` event; a flown aircraft
    at the cell logged (where its vehicle got to), hovering over its launch cell while not in the grid."""

    def __init__(self, lf: LoggedFleet, name: str, flown: bool) -> None:
        self.out = {e.step for evs in lf.sorties.values() for e in evs if e.aircraft == name and e.kind == "out"}
        self.cells = {t: (a.robot_row, a.robot_col) for t, steps in lf.aircraft.items() for a in steps
                      if a.aircraft == name} if flown else {}
        self.occupies_pad = flown

    def execute(self, step: int, state: AgentState, action: int, problem: Any) -> Executed:
        if step in self.out:
            return Executed(None, "out of the search (logged)")
        if step in self.cells:
            return Executed(self.cells[step])
        return super().execute(step, state, action, problem)


class _FleetChecker(FleetListener):
    """The replay's move source (logged decisions, the planner asked too) and its per-step integrity check."""

    def __init__(self, lf: LoggedFleet, builder: FleetRecorder, report: ReplayReport,
                 pos: FleetPosRecorder | None = None) -> None:
        self.lf, self.builder, self.report, self.pos = lf, builder, report, pos
        self.stopped = False
        self.next_step = 0
        self.looked: set[tuple[str, int]] = set()  # (aircraft, step) of every replayed look

    def is_set(self) -> bool:
        return self.stopped

    def _fail(self, divs: list[Divergence]) -> None:
        if divs:
            self.report.divergences.extend(replace(d, kind="integrity") for d in divs)
            self.stopped = True

    def decide(self, step: int, states: Sequence[AgentState | None], belief: Belief, policy: FleetPolicy,
               revision: Any) -> list[Decision | None]:
        self.next_step = step
        logged = {d.index: d for d in self.lf.steps[step].decisions}
        seeds = [step_seed(self.lf.start.seed, step, stream("plan", i)) for i in range(len(states))]
        asked = [i for i, s in enumerate(states) if s is not None]
        if sorted(logged) != asked:
            self._fail([Divergence(step, topics.FLEET_STEP, "decisions", sorted(logged), asked)])
            return [None if s is None else Decision(step, 4, {}, seeds[i], revision.revision)
                    for i, s in enumerate(states)]
        planned = policy.plan_fleet(states, belief, seeds=seeds)
        out: list[Decision | None] = []
        differs = False
        for i, st in enumerate(states):
            if st is None:
                out.append(None)
                continue
            got = planned[i]
            mine = decision_message(Decision(step, int(got[0]), dict(got[1]), seeds[i], revision.revision), st, i,
                                    self.lf.fleet.aircraft[i].name) if got is not None else None
            m = logged[i]
            if mine is None:
                differs = True
            else:
                where = f"{topics.FLEET_STEP}.decisions[{m.aircraft}]"
                state_fields = tuple(f for f in type(m).model_fields if f in PLANNER_FIELDS)
                self._fail(compare_messages(m, mine, step=step, topic=where, skip=state_fields))
                planner = compare_messages(m, mine, step=step, topic=where,
                                           skip=tuple(f for f in type(m).model_fields if f not in PLANNER_FIELDS))
                if planner:
                    differs = True
                    if self.report.first_planner_difference_step is None:
                        self.report.first_planner_difference_step = step
                        self.report.divergences.extend(replace(d, kind="planner") for d in planner)
            out.append(Decision(step, m.action, {"action_visits": m.action_visits, "action_values": m.action_values,
                                                 "queries": m.queries, "depth": m.depth}, m.plan_seed, m.map_revision))
        self.report.planner_steps_compared += 1
        self.report.planner_steps_differing += int(differs)
        return out

    def on_step(self, record: FleetStepRecord) -> None:
        t, lf = record.step, self.lf
        mine = self.builder.step_messages(record)
        logged: list[tuple[str, Any]] = [(topics.FLEET_STEP, lf.steps[t])]
        for a in lf.aircraft.get(t, []):
            logged.append((topics.FLEET_AIRCRAFT, a))
            logged.append((topics.aircraft_location(a.aircraft), lf.location(a.aircraft, t)))
        logged += [(topics.FLEET_SORTIE, e) for e in lf.sorties.get(t, [])]
        logged.append((topics.PLANNER_BELIEF, lf.beliefs.get(t)))
        logged.append((topics.PLANNER_BELIEF_GRID, lf.belief_grids[t] if t < len(lf.belief_grids) else None))
        if self.pos is not None:  # /search/pos, rebuilt from the replayed looks (written before the step)
            logged.insert(0, (topics.SEARCH_POS, lf.search_pos.get(t)))
            mine = [(topics.SEARCH_POS, self.pos.last), *mine]
        divs: list[Divergence] = []
        if [topic for topic, _ in logged] != [topic for topic, _ in mine]:
            divs.append(Divergence(t, topics.FLEET_AIRCRAFT, "messages", [topic for topic, _ in logged],
                                   [topic for topic, _ in mine]))
        else:
            for (topic, a), (_, b) in zip(logged, mine, strict=True):
                if a is None:
                    divs.append(Divergence(t, topic, "message", "missing", "replayed"))
                else:
                    divs += compare_messages(a, b, step=t, topic=topic)
        self._fail(divs + self._looks(record))
        if not self.stopped:
            self.report.steps = t + 1

    def _looks(self, record: FleetStepRecord) -> list[Divergence]:
        """Each aircraft's ``/uas/<name>/observation`` of the step (live detections): its reports make its
        observation, and it is the replayed look's message."""
        live = self.lf.start.settings.get("live")
        if not self.lf.observations and not (isinstance(live, dict) and live.get("sensor") == "detections"):
            return []
        divs: list[Divergence] = []
        for a in record.aircraft:
            self.looked.add((a.name, record.step))
            where = topics.aircraft_topic(a.name, "observation")
            logged = self.lf.observations.get((a.name, record.step))
            if logged is None:
                divs.append(Divergence(record.step, where, "message", "missing", "replayed"))
                continue
            mine = observation_message(self.builder.rec.scenario, record.step, a.advance).model_copy(
                update={"source": logged.source, "reports": logged.reports})
            divs += compare_messages(logged, mine, step=record.step, topic=where)
            made = combine(logged.reports or [])
            if made != logged.observation:
                divs.append(Divergence(record.step, where, "reports", logged.observation,
                                       f"the logged reports make observation {made}"))
        return divs


def replay_fleet(path: str | Path, *, scenario: str | Path | None = None,
                 allow_incomplete: bool = False) -> ReplayReport:
    """Replay a fleet recording through the fleet engine, following the log; see the module docstring."""
    rec = load_recording(path, allow_incomplete=allow_incomplete)
    report, sc, settings = open_report(path, rec.start, scenario)
    lf = load_fleet(path, allow_incomplete=allow_incomplete)
    start = lf.start
    if sc is None or settings is None:
        return report
    if lf.stray_topics:
        report.divergences.append(Divergence(None, lf.stray_topics[0], "aircraft", "an aircraft of the fleet",
                                             "no such aircraft"))
        return report
    book = replay_maps(rec, sc, report)
    if report.divergences:
        return report
    fleet = lf.fleet.fleet
    n = lf.n_steps

    def rebuild(rev: MapRevision) -> Any:
        try:
            return fleet_policy_for_revision(start.planner, rev, fleet, settings)
        except PlannerConfigError as exc:
            raise RecordingError(f"planner: cannot rebuild {start.planner!r} ({one_line(exc)})") from None

    recorder = Recorder(None, sc, record_timing=False, view=view_of_start(start, sc))
    recorder.start(start)  # the clock only: nothing is written
    pos = None
    if lf.search_pos:
        prior = lf.search_pos[min(lf.search_pos)].prior
        pos = FleetPosRecorder(recorder, PosLog(settings.search, prior, sc.grid.shape,
                                                truth=sc.truth if prior == "truth" else None,
                                                lpb=book.revisions[0].prior_poa if prior == "lpb" else None))
    checker = _FleetChecker(lf, None, report, pos)  # type: ignore[arg-type]
    moves = KeptDecisions(checker)
    builder = FleetRecorder(recorder, fleet, moves)
    checker.builder = builder
    arrivals = LoggedArrivals(rec, book, log_inputs=False)
    arrivals.n = n
    flown = flown_aircraft(start)
    engine = FleetEngine(build=rebuild, fleet=fleet, updater=make_updater(settings=settings), moves=moves,
                         vehicles=[LoggedFleetVehicle(lf, a.name, a.name in flown) for a in fleet.aircraft],
                         sensor=LoggedFleetObservations(lf), vehicle_failure="out", no_follow=bool(flown),
                         mission_seed=start.seed, arrivals=arrivals,
                         listeners=[*([pos] if pos is not None else []), builder, checker], stop=checker)
    try:
        res = engine.run(book.revisions[0], n)
    except BeliefImpossibleError as exc:
        report.divergences.append(Divergence(checker.next_step, topics.FLEET_AIRCRAFT, "observation", "logged",
                                             f"impossible under the replayed belief ({one_line(exc)})"))
        return report
    if not report.integrity:
        return report
    if res.steps < n:
        report.divergences.append(Divergence(res.steps - 1, topics.FLEET_STEP, "steps", f"{n} steps logged",
                                             f"mission ends after step {res.steps - 1}"))
        return report
    unlooked = sorted((t, name) for name, t in set(lf.observations) - checker.looked)
    if unlooked:
        t, name = unlooked[0]
        report.divergences.append(Divergence(t, topics.aircraft_topic(name, "observation"), "message", "logged",
                                             f"{name} made no look at step {t}"))
        return report
    extra = sorted(set(lf.steps) - set(range(n)))
    if extra:
        report.divergences.append(Divergence(extra[0], topics.FLEET_STEP, "step", "logged", "missing before it"))
        return report
    if lf.outcome is None:
        report.truncated = True
        return report
    report.outcome_checked = True
    reason = res.reason
    if reason == "max_steps" and n < settings.search.max_steps:
        reason = "interrupted"  # cut short by a stop, not by the clock
    report.divergences.extend(compare_messages(lf.outcome, outcome_message(res, reason), step=n,
                                               topic=topics.MISSION_OUTCOME))
    return report
