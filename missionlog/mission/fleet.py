"""A fleet mission (issue 29): K aircraft with sorties on one belief, flown by the fleet engine and recorded.

The mission's fleet comes from ``--aircraft K`` (K identical aircraft at the ``--start`` launch
point) or ``--fleet FILE.json`` (per aircraft ``name``, ``start``, ``endurance_min``,
``speed_m_s``, ``swap_min``), with ``--endurance-min`` / ``--swap-min`` for identical ones. Minutes
become steps here (the engine counts steps): a battery is the whole cells an aircraft crosses in
its endurance at its own speed (``planner.fleet.spec.steps_of_minutes``), a swap the steps of the
mission clock it spans, rounded up. Every aircraft moves one cell a step of the one clock
(docs/fleet.md: speed differences between aircraft are not modelled beyond their batteries).

:func:`run_fleet_mission` opens the mission exactly as :func:`missionlog.mission.run.run_mission`
does (``open_mission``: ``/mission/start`` with the fleet in its ``settings``, ``/sim/truth``, the
shipped inputs, revision 0) and flies :class:`planner.fleet.engine.FleetEngine`; the
:class:`FleetRecorder` writes through the mission's :class:`~missionlog.mission.recorder.Recorder`
and its sink (``/fleet/step``, ``/fleet/aircraft``, ``/fleet/sortie``, ``/uas/<name>/location``,
``/planner/belief`` and its grid once a step, the inputs and revisions, ``/mission/outcome``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from missionlog.area.clock import view_of_spec
from missionlog.area.scenario import Scenario
from missionlog.core.errors import InputError
from missionlog.log import MissionWriter, topics
from missionlog.log.schemas import (
    FleetAircraftStep,
    FleetDecision,
    FleetSortie,
    FleetStep,
    MissionOutcome,
    MissionStart,
)
from missionlog.log.schemas.foxglove import grid_message, location_fix
from missionlog.log.schemas.uas import OBSERVATION_NAMES
from missionlog.mission.arrivals import InputObserver, InputSource, OperatorArrivals, TimedInputs
from missionlog.mission.fleet_timing import FleetTimingRecorder
from missionlog.mission.messages import belief_message, mission_start_message
from missionlog.mission.opening import Truth, open_mission, shipped_input
from missionlog.mission.pos import PosLog
from missionlog.mission.recorder import Recorder
from missionlog.mission.reviews import ReviewJudge
from missionlog.mission.revisions import MapBook, MapRevision
from missionlog.mission.run import _input_json, _target, initial_inputs, recording_path
from missionlog.mission.sinks import MessageSink, sink_for
from missionlog.mission.spec import MissionSpec
from planner import make_updater
from planner.config import PlannerSettings
from planner.engine import Decision, GridVehicle, StopCheck, Vehicle, revision_in_force
from planner.errors import PlannerConfigError
from planner.fleet.engine import (
    FleetEngine,
    FleetListener,
    FleetMoveSource,
    FleetObservationSource,
    FleetPolicy,
    FleetPolicyMoves,
    FleetResult,
    FleetStart,
    FleetStepRecord,
    SimulatedFleetSensor,
    VehicleFailure,
)
from planner.fleet.episode import fleet_problems
from planner.fleet.registry import build_fleet_policy
from planner.fleet.spec import Fleet, fleet_from, minutes_of_steps, steps_of_minutes
from planner.model import SearchProblem
from planner.registry import PlannerContext

FLEET_KEYS = ("name", "start", "endurance_min", "speed_m_s", "swap_min")  # a --fleet file's per-aircraft keys
_OPTIONAL = ("sorties", "takeoff_landing_min")


@dataclass(frozen=True)
class AircraftPlan:
    """One aircraft of a mission: as given (minutes, m/s) and as the engine flies it (steps)."""

    name: str
    start: tuple[int, int]
    start_name: str | None
    endurance_min: float
    speed_m_s: float
    swap_min: float
    endurance_steps: int
    swap_steps: int
    sorties: int | None
    takeoff_landing_min: float = 0.0  # minutes of each battery kept for take-off, climb, descent, landing

    def to_json(self) -> dict[str, Any]:
        """As ``/mission/start`` ``settings.fleet.aircraft[i]`` records it (the allowance only when given)."""
        return {"name": self.name, "start": [self.start[0], self.start[1]], "start_name": self.start_name,
                "endurance_min": self.endurance_min, "speed_m_s": self.speed_m_s, "swap_min": self.swap_min,
                "endurance_steps": self.endurance_steps, "swap_steps": self.swap_steps, "sorties": self.sorties,
                **({"takeoff_landing_min": self.takeoff_landing_min} if self.takeoff_landing_min else {})}


@dataclass(frozen=True)
class MissionFleet:
    """The fleet of a mission: its aircraft (minutes and steps) and the engine's :class:`Fleet`."""

    aircraft: tuple[AircraftPlan, ...]
    source: str  # "--aircraft" or "--fleet"
    return_reserve: int | None = None

    @property
    def fleet(self) -> Fleet:
        """The engine's fleet (launch cells, batteries and swaps in steps)."""
        return fleet_from({"aircraft": [{"name": a.name, "launch": a.start, "endurance_steps": a.endurance_steps,
                                         "swap_steps": a.swap_steps, "sorties": a.sorties} for a in self.aircraft],
                           "return_reserve": self.return_reserve})

    def to_json(self) -> dict[str, Any]:
        """``/mission/start`` ``settings.fleet``: everything a replay rebuilds the fleet from."""
        return {"source": self.source, "return_reserve": self.return_reserve,
                "aircraft": [a.to_json() for a in self.aircraft]}


def fleet_of_json(data: Mapping[str, Any], where: str = "settings.fleet") -> MissionFleet:
    """The fleet a recording's ``/mission/start`` holds (InputError naming the field when malformed)."""
    try:
        crafts = tuple(AircraftPlan(
            name=str(a["name"]), start=(int(a["start"][0]), int(a["start"][1])), start_name=a.get("start_name"),
            endurance_min=float(a["endurance_min"]), speed_m_s=float(a["speed_m_s"]), swap_min=float(a["swap_min"]),
            endurance_steps=int(a["endurance_steps"]), swap_steps=int(a["swap_steps"]),
            sorties=None if a.get("sorties") is None else int(a["sorties"]),
            takeoff_landing_min=float(a.get("takeoff_landing_min", 0.0))) for a in data["aircraft"])
        out = MissionFleet(crafts, str(data.get("source", "--fleet")), data.get("return_reserve"))
        out.fleet  # noqa: B018 - validates names, cells and steps
    except (KeyError, TypeError, ValueError, IndexError, PlannerConfigError) as exc:
        raise InputError(f"{where}: not a valid fleet ({exc})") from None
    return out


def _number(v: Any, where: str, *, positive: bool) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{where}: must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise InputError(f"{where}: must be > 0, got {v!r}")
    if not positive and v < 0:
        raise InputError(f"{where}: must be >= 0, got {v!r}")
    return float(v)


def _start_of(scenario: Scenario, v: Any, where: str) -> tuple[tuple[int, int], str | None]:
    """A launch point: a scenario's named start, or [row, col] inside the grid."""
    if isinstance(v, str):
        if v not in scenario.starts:
            raise InputError(f"{where}: unknown launch point {v!r}; the scenario has {', '.join(scenario.starts) or 'none'}")
        r, c = scenario.starts[v]
        return (int(r), int(c)), v
    if (isinstance(v, list | tuple) and len(v) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in v)):
        rows, cols = scenario.grid.shape
        if not (0 <= v[0] < rows and 0 <= v[1] < cols):
            raise InputError(f"{where}: cell ({v[0]}, {v[1]}) is outside the {rows} x {cols} grid")
        return (int(v[0]), int(v[1])), None
    raise InputError(f"{where}: must be a launch point's name or [row, col], got {v!r}")


def flight_step_seconds(spec: MissionSpec) -> float:
    """Seconds of flight a step: one ground cell at the mission's ground speed (a live simulated
    mission paces its steps faster or slower, ``step_seconds``, but flies at that speed)."""
    if spec.ground_speed_m_s:
        return float(spec.scenario.ground_cell_size_m) / float(spec.ground_speed_m_s)
    return float(spec.step_seconds)


def swap_steps_of(swap_min: float, step_seconds: float) -> int:
    """Whole steps of the mission clock on the ground for a swap of ``swap_min`` minutes (rounded up)."""
    return int(math.ceil(60.0 * swap_min / step_seconds - 1e-9)) if swap_min > 0 else 0


def battery_steps(endurance_min: float, takeoff_landing_min: float, cell_m: float, speed: float, *,
                  endurance_field: str, allowance_field: str) -> int:
    """The cells a battery crosses at ``speed`` once the take-off/landing allowance is kept (InputError naming
    the field: no flight left, or fewer than 2 cells)."""
    if takeoff_landing_min >= endurance_min:
        raise InputError(f"{allowance_field}: {takeoff_landing_min:g} min leaves no flight of the "
                         f"{endurance_min:g}-minute battery")
    flight = endurance_min - takeoff_landing_min
    steps = steps_of_minutes(flight, cell_m, speed, where=endurance_field)
    if steps < 2:
        kept = f" ({takeoff_landing_min:g} min kept for take-off and landing)" if takeoff_landing_min else ""
        raise InputError(f"{endurance_field}: {flight:g} min is {steps} cells at {speed:g} m/s{kept}; need >= 2")
    return steps


def _plan(scenario: Scenario, spec: MissionSpec, name: str, start: tuple[int, int], start_name: str | None,
          endurance_min: float | None, speed: float, swap_min: float, battery_max: int, where: str,
          takeoff_landing_min: float = 0.0) -> AircraftPlan:
    """One aircraft in steps: the cells its battery crosses at its speed once the take-off/landing allowance is kept."""
    def field(key: str) -> str:  # a flag (--endurance-min) or a file's field (fleet[0].endurance_min)
        return f"--{key.replace('_', '-')}" if where == "--" else f"{where}{key}"

    cell_m = float(scenario.ground_cell_size_m)
    if endurance_min is None:  # one sortie of the preset's battery
        if takeoff_landing_min:
            raise InputError(f"{field('takeoff_landing_min')}: only with a battery in minutes (endurance_min)")
        steps, sorties = battery_max, 1
        endurance_min = minutes_of_steps(steps, cell_m, speed)
    else:
        steps = battery_steps(endurance_min, takeoff_landing_min, cell_m, speed,
                              endurance_field=field("endurance_min"), allowance_field=field("takeoff_landing_min"))
        sorties = None
    return AircraftPlan(name, start, start_name, float(endurance_min), float(speed), float(swap_min), int(steps),
                        swap_steps_of(swap_min, flight_step_seconds(spec)), sorties, float(takeoff_landing_min))


def identical_aircraft(spec: MissionSpec, k: int, *, endurance_min: float | None = None,
                       swap_min: float | None = None, takeoff_landing_min: float | None = None) -> MissionFleet:
    """``--aircraft K``: K identical aircraft ``uas1..uasK`` at the mission's launch point."""
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= 16:
        raise InputError(f"--aircraft: must be an integer in 1..16, got {k!r}")
    if endurance_min is not None:
        _number(endurance_min, "--endurance-min", positive=True)
    swap = 0.0 if swap_min is None else _number(swap_min, "--swap-min", positive=False)
    if swap_min is not None and endurance_min is None:
        raise InputError("--swap-min: only with --endurance-min (without it each aircraft flies one sortie)")
    allowance = 0.0 if takeoff_landing_min is None else _number(takeoff_landing_min, "--takeoff-landing-min",
                                                                 positive=False)
    speed = float(spec.scenario.ground_cell_size_m / flight_step_seconds(spec))
    battery = int(spec.settings.search.battery_max)
    crafts = tuple(_plan(spec.scenario, spec, f"uas{i + 1}", spec.start, spec.start_name, endurance_min, speed, swap,
                         battery, "--", allowance) for i in range(k))
    return MissionFleet(crafts, "--aircraft")


def fleet_of_file(spec: MissionSpec, data: Any) -> MissionFleet:
    """``--fleet FILE.json``: a list of aircraft (or ``{"aircraft": [...]}``), each with the five keys."""
    items = data.get("aircraft") if isinstance(data, dict) else data
    if isinstance(data, dict) and set(data) - {"aircraft"}:
        raise InputError(f"fleet: unknown key {sorted(set(data) - {'aircraft'})[0]!r}; use 'aircraft'")
    if not isinstance(items, list) or not 1 <= len(items) <= 16:
        raise InputError("fleet: must be a list of 1 to 16 aircraft (or an object with 'aircraft')")
    crafts, names = [], set()
    for i, a in enumerate(items):
        w = f"fleet[{i}]"
        if not isinstance(a, dict):
            raise InputError(f"{w}: must be an object with {', '.join(FLEET_KEYS)}")
        for key in a:
            if key not in FLEET_KEYS + _OPTIONAL:
                raise InputError(f"{w}.{key}: unknown key; use {', '.join(FLEET_KEYS + _OPTIONAL)}")
        name = a.get("name")
        if not isinstance(name, str) or not _valid_name(name):
            raise InputError(f"{w}.name: must be a letter then up to 31 letters, digits, '_' or '-', got {name!r}")
        if name in names:
            raise InputError(f"{w}.name: {name!r} is the name of an earlier aircraft")
        names.add(name)
        start, start_name = _start_of(spec.scenario, a.get("start", spec.start_name or list(spec.start)), f"{w}.start")
        if "endurance_min" not in a:
            raise InputError(f"{w}.endurance_min: missing (minutes of flight a battery)")
        endurance = _number(a["endurance_min"], f"{w}.endurance_min", positive=True)
        speed = _number(a.get("speed_m_s", spec.ground_speed_m_s), f"{w}.speed_m_s", positive=True)
        if speed > 100:
            raise InputError(f"{w}.speed_m_s: must be <= 100, got {speed:g}")
        swap = _number(a.get("swap_min", 0.0), f"{w}.swap_min", positive=False)
        allowance = _number(a.get("takeoff_landing_min", 0.0), f"{w}.takeoff_landing_min", positive=False)
        plan = _plan(spec.scenario, spec, name, start, start_name, endurance, speed, swap, 0, f"{w}.", allowance)
        sorties = a.get("sorties")
        if sorties is not None and (isinstance(sorties, bool) or not isinstance(sorties, int) or sorties < 1):
            raise InputError(f"{w}.sorties: must be an integer >= 1, got {sorties!r}")
        crafts.append(AircraftPlan(**{**plan.__dict__, "sorties": sorties}))
    return MissionFleet(tuple(crafts), "--fleet")


def _valid_name(name: str) -> bool:
    """An aircraft name as :class:`planner.fleet.spec.Aircraft` takes it (a topic part: /uas/<name>/...)."""
    return re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]{0,31}", name) is not None


# --------------------------------------------------------------------------------------------
# Building the fleet's problems and policy from a revision
# --------------------------------------------------------------------------------------------


def fleet_policy_for_revision(planner: str, revision: MapRevision, fleet: Fleet, settings: PlannerSettings
                              ) -> tuple[list[SearchProblem], FleetPolicy]:
    """One problem per aircraft on ``revision``'s reward and the fleet policy for them (as ``policy_for_revision``)."""
    problems = fleet_problems(revision.reward, fleet, settings.search)
    sd = None if revision.result is None or revision.prior_poa is not None else revision.result.reward_sd
    contexts = [PlannerContext.of(p, visit_cells=revision.visit_cells, sketch_polygons=list(revision.sketch_polygons),
                                  reward_sd=sd, feature_distances=revision.feature_distances,
                                  datum_cell=revision.ipp_cell) for p in problems]
    return problems, build_fleet_policy(planner, problems, settings, contexts)


# --------------------------------------------------------------------------------------------
# The recorder
# --------------------------------------------------------------------------------------------


class KeptDecisions:
    """A move source that keeps the step's decisions (the waiting aircraft's too) for the recorder."""

    def __init__(self, inner: FleetMoveSource) -> None:
        self.inner = inner
        self.last: list[Decision | None] = []
        self.states: list[Any] = []

    def decide(self, step: int, states: Sequence[Any], belief: Any, policy: FleetPolicy, revision: Any
               ) -> list[Decision | None]:
        self.last = list(self.inner.decide(step, states, belief, policy, revision))
        self.states = list(states)
        return self.last


def decision_message(decision: Decision, state: Any, index: int, name: str) -> FleetDecision:
    """One aircraft's decision of a step as ``/fleet/step`` logs it."""
    info = decision.info
    visits, values = info.get("action_visits"), info.get("action_values")
    return FleetDecision(
        aircraft=name, index=index, map_revision=decision.map_revision, robot_row=state.robot[0],
        robot_col=state.robot[1], battery=int(state.battery), action=int(decision.action),
        action_visits=[int(v) for v in visits] if visits is not None else None,
        action_values=[float(v) for v in values] if values is not None else None,
        queries=int(info["queries"]) if info.get("queries") is not None else None,
        depth=int(info["depth"]) if info.get("depth") is not None else None, plan_seed=int(decision.plan_seed))


class FleetRecorder(FleetListener):
    """Writes a fleet mission's steps through ``recorder`` (its sink, clock and message builders)."""

    def __init__(self, recorder: Recorder, fleet: Fleet, decisions: KeptDecisions) -> None:
        self.rec = recorder
        self.fleet = fleet
        self.decisions = decisions
        self.prior = np.zeros(recorder.scenario.grid.shape)
        self.visited = np.zeros(recorder.scenario.grid.shape, dtype=bool)

    def on_start(self, start: FleetStart) -> None:
        self.prior = np.asarray(start.belief.probabilities(), dtype=np.float64).copy()
        for a in self.fleet.aircraft:  # the engine counts every launch cell as visited
            self.visited[a.launch] = True

    def step_messages(self, record: FleetStepRecord) -> list[tuple[str, Any]]:
        """The messages of one step, in the order they are written."""
        sc, view, t = self.rec.scenario, self.rec.view, record.step
        time_ns = self.rec.step_time_ns(t)
        decided = [decision_message(d, self.decisions.states[i], i, self.fleet.aircraft[i].name)
                   for i, d in enumerate(self.decisions.last) if d is not None]
        out: list[tuple[str, Any]] = [(topics.FLEET_STEP, FleetStep(
            step=t, decisions=decided, order=list(record.order), waiting=list(record.waiting),
            reward=float(record.reward), found_by=record.found_by))]
        for a in record.aircraft:
            nxt = a.advance.state
            r, c = nxt.robot
            lon, lat = float(sc.lon_deg[r, c]), float(sc.lat_deg[r, c])
            out.append((topics.FLEET_AIRCRAFT, FleetAircraftStep(
                step=t, aircraft=a.name, index=a.index, role=a.role, sortie=a.sortie, from_row=a.state.robot[0],  # type: ignore[arg-type]
                from_col=a.state.robot[1], battery_before=int(a.state.battery), requested=a.requested,
                commanded=a.commanded, moved=a.moved, robot_row=r, robot_col=c, lon_deg=lon, lat_deg=lat,
                battery=int(nxt.battery), observation=int(a.advance.obs),
                observation_name=OBSERVATION_NAMES[int(a.advance.obs)], reward=float(a.advance.reward),
                found=bool(a.advance.found), held=bool(a.held), displaced=bool(a.displaced))))
            out.append((topics.aircraft_location(a.name), location_fix(
                log_time_ns=time_ns, lat_deg=lat, lon_deg=lon, altitude_m=view.altitude_at(r, c), frame_id=a.name)))
            self.visited = nxt.visited
        for e in record.events:
            out.append((topics.FLEET_SORTIE, FleetSortie(step=e.step, aircraft=e.aircraft, kind=e.kind,
                                                         sortie=e.sortie, battery=int(e.battery))))
        bel = belief_message(t, record.belief, self.prior, self.visited)
        out.append((topics.PLANNER_BELIEF, bel))
        out.append((topics.PLANNER_BELIEF_GRID, grid_message(bel.probabilities.to_numpy(), log_time_ns=time_ns,
                                                              cell_size_m=view.cell_size_m, row_0_is=sc.grid.row_0_is)))
        return out

    def on_step(self, record: FleetStepRecord) -> None:
        if not self.rec.active:
            return
        for topic, msg in self.step_messages(record):
            self.rec.write_message(topic, msg, record.step)
        self.rec.flush()

    def on_arrivals(self, step: int, arrivals: Sequence[Any]) -> None:
        self.rec.on_arrivals(step, arrivals)

    def on_end(self, result: FleetResult) -> None:
        self.rec.arrived(max(result.steps - 1, 0), result.leftovers)
        self.rec.outcome(outcome_message(result, self.rec.outcome_reason), result.steps)


class FleetPosRecorder(FleetListener):
    """Each step's ``/search/pos`` of a fleet: every aircraft's look, in the order of the observations.

    List it before the :class:`FleetRecorder`, which ends the step (the message lands in its chunk).
    """

    def __init__(self, recorder: Recorder, log: PosLog) -> None:
        self.rec = recorder
        self.log = log
        self.applies: list[int] = []  # applies_from_step of each revision, in order
        self.last: Any = None  # the last step's message (replay compares it)

    def on_start(self, start: FleetStart) -> None:
        self.applies = [int(start.revision.applies_from_step)]

    def on_arrivals(self, step: int, arrivals: Sequence[Any]) -> None:
        self.applies += [int(a.revision.applies_from_step) for a in arrivals if a.revision is not None]

    def message(self, record: FleetStepRecord) -> Any:
        """The step's SearchPos (the map revision in force at the step, the problems' reward)."""
        looks = [(a.advance.state.robot, int(a.advance.obs)) for a in record.aircraft]
        return self.log.fleet_step(record.step, looks, revision=revision_in_force(self.applies, record.step),
                                   reward=np.asarray(record.problems[0].reward_map))

    def on_step(self, record: FleetStepRecord) -> None:
        msg = self.last = self.message(record)
        if self.rec.active:
            self.rec.write_message(topics.SEARCH_POS, msg, record.step)


def outcome_message(result: FleetResult, reason: str | None = None) -> MissionOutcome:
    """``/mission/outcome`` of a fleet mission (no single final cell nor battery: those are per aircraft)."""
    return MissionOutcome(found=result.found, steps=result.steps, reason=reason or result.reason,
                          discounted_reward=float(result.discounted_reward),
                          undiscounted_reward=float(result.undiscounted_reward))


# --------------------------------------------------------------------------------------------
# The mission
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FleetMissionResult:
    """How a fleet mission ended, and what every aircraft did (steps and minutes)."""

    found: bool
    found_by: str | None
    steps: int
    reason: str
    discounted_reward: float
    undiscounted_reward: float
    step_seconds: float
    aircraft: list[dict[str, Any]]
    target: tuple[int, int] | None
    map_revisions: int
    inputs_accepted: int
    inputs_rejected: int
    output: Path | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the mission's outcome in steps and minutes, then one entry per aircraft."""
        return {"found": self.found, "found_by": self.found_by, "steps": self.steps,
                "minutes": self.steps * self.step_seconds / 60.0, "reason": self.reason,
                "discounted_reward": self.discounted_reward, "undiscounted_reward": self.undiscounted_reward,
                "reward_per_step": self.discounted_reward / self.steps if self.steps else 0.0,
                "target": list(self.target) if self.target is not None else None, "fleet": self.aircraft,
                "map_revisions": self.map_revisions, "inputs_accepted": self.inputs_accepted,
                "inputs_rejected": self.inputs_rejected, "output": str(self.output) if self.output else None}


def fleet_start_message(spec: MissionSpec, mfleet: MissionFleet) -> MissionStart:
    """``/mission/start`` of a fleet mission: the spec's, with the fleet in ``settings.fleet``."""
    start = mission_start_message(spec)
    return start.model_copy(update={"settings": {**start.settings, "fleet": mfleet.to_json()}})


def track_summaries(result: FleetResult, mfleet: MissionFleet, step_seconds: float) -> list[dict[str, Any]]:
    """Per aircraft: name, start, sorties ([launch, landing] steps), steps flown and their minutes."""
    out = []
    for a, tr in zip(mfleet.aircraft, result.tracks, strict=True):
        out.append({"name": a.name, "start": [a.start[0], a.start[1]], "sorties": len(tr.sorties),
                    "steps": len(tr.steps), "minutes_flown": len(tr.steps) * step_seconds / 60.0,
                    "sortie_steps": [list(s) for s in tr.sorties]})
    return out


def pos_log(spec: MissionSpec, settings: PlannerSettings, *, lpb: np.ndarray | None = None) -> PosLog:
    """The POS log of a fleet mission: the mission's prior (``--poa-prior``) and sensor, as for one aircraft."""
    truth = spec.scenario.truth if spec.poa_prior == "truth" else None
    return PosLog(settings.search, spec.poa_prior, spec.scenario.grid.shape, truth=truth,
                  lpb=lpb if spec.poa_prior == "lpb" else None)


def run_fleet_mission(spec: MissionSpec, mfleet: MissionFleet, *, writer: MissionWriter | None = None,
                      inputs: InputSource | None = None, stop: StopCheck | None = None,
                      on_input: InputObserver | None = None, vehicles: Sequence[Vehicle] | None = None,
                      sensor: FleetObservationSource | None = None, sinks: Sequence[MessageSink] = (),
                      start_settings: Mapping[str, Any] | None = None,
                      companions: Callable[[Recorder], Sequence[FleetListener]] | None = None,
                      vehicle_failure: VehicleFailure = "end", no_follow: bool = False,
                      on_belief: Callable[[Any], None] | None = None) -> FleetMissionResult:
    """Fly the fleet mission of ``spec`` (recorded to ``writer``, None: not recorded); see the module docstring.

    ``companions(recorder)``: more listeners, told before the recorder ends each step (a flown fleet's
    vehicle messages); ``vehicle_failure``, ``no_follow``: the fleet engine's (``"out"``: a failed vehicle leaves
    alone; the strict deconfliction of flown aircraft); ``on_belief(belief)`` is told the belief after each
    aircraft's observation (a live sensor judges the next aircraft's reports against it)."""
    settings = spec.settings
    fleet = mfleet.fleet.check_grid(spec.scenario.grid.shape)
    sink = sink_for(writer, sinks)
    rec = Recorder(sink, spec.scenario, record_timing=False, view=view_of_spec(spec))
    target, truth = None, None
    if sensor is None:
        target, drawn_from, target_seed = _target(spec)
        truth = Truth(target, drawn_from, target_seed)
    book = MapBook(spec.scenario, spec.features)
    shipped = [shipped_input(i, model, _input_json(model)) for i, model in enumerate(initial_inputs(spec))]
    start = fleet_start_message(spec, mfleet)
    if start_settings:  # a live fleet's settings.live
        start = start.model_copy(update={"settings": {**start.settings, **start_settings}})
    rev = open_mission(rec, book, shipped, start=start, truth=truth)
    judge = ReviewJudge()
    feed = OperatorArrivals(inputs if inputs is not None else TimedInputs(), book, len(shipped), on_input, reviews=judge)
    moves = KeptDecisions(FleetPolicyMoves(spec.seed))
    pos = FleetPosRecorder(rec, pos_log(spec, settings, lpb=rev.prior_poa))
    engine = FleetEngine(
        build=lambda r: fleet_policy_for_revision(spec.planner, r, fleet, settings), fleet=fleet,
        updater=_TellingUpdater(make_updater(settings=settings), on_belief) if on_belief else make_updater(settings=settings),
        moves=moves,
        vehicles=list(vehicles) if vehicles is not None else [GridVehicle() for _ in fleet.aircraft],
        sensor=sensor if sensor is not None else SimulatedFleetSensor(target, spec.seed),  # type: ignore[arg-type]
        mission_seed=spec.seed, arrivals=feed, stop=stop, vehicle_failure=vehicle_failure, no_follow=no_follow,
        listeners=[pos, *(companions(rec) if companions is not None else ()),
                   *([FleetTimingRecorder(rec, sensor)] if spec.record_timing else []), FleetRecorder(rec, fleet, moves)])
    res = engine.run(rev, settings.search.max_steps)
    out_path = writer.finish() if writer is not None else None
    return FleetMissionResult(
        found=res.found, found_by=res.found_by, steps=res.steps, reason=res.reason,
        discounted_reward=float(res.discounted_reward), undiscounted_reward=float(res.undiscounted_reward),
        step_seconds=flight_step_seconds(spec), aircraft=track_summaries(res, mfleet, flight_step_seconds(spec)),
        target=target,
        map_revisions=len(book.revisions), inputs_accepted=feed.next_index - feed.rejected,
        inputs_rejected=feed.rejected, output=out_path)


class _TellingUpdater:
    """An updater that tells ``told`` each belief it makes (everything else is the wrapped updater's)."""

    def __init__(self, inner: Any, told: Callable[[Any], None]) -> None:
        self.inner, self.told = inner, told

    def update(self, *args: Any, **kwargs: Any) -> Any:
        belief = self.inner.update(*args, **kwargs)
        self.told(belief)
        return belief

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def record_fleet_mission(spec: MissionSpec, mfleet: MissionFleet, output: str | Path, **kwargs: Any
                         ) -> FleetMissionResult:
    """Run the fleet mission recording to ``output`` (``output.part`` until a clean finish)."""
    with MissionWriter(recording_path(output)) as writer:
        return run_fleet_mission(spec, mfleet, writer=writer, **kwargs)
