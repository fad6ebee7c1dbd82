"""The mission loop: operator inputs -> fusion -> plan -> observe -> log, one planner step at a time.

One loop (:func:`run_mission`) serves ``simulate``, ``live`` and ``replan``. Before step 0 the
rescuer's shipped inputs are fused into map revision 0. Each step ``t`` the policy plans from
the newest revision whose ``applies_from_step <= t``, the UAS moves and observes (the simulated
sensor of paper section III-B), the belief is updated, and the step is logged and flushed; then
the operator inputs that arrived during step ``t`` (an :class:`InputSource`: a timed inputs
file, stdin, or the inputs of a past recording) are validated, logged (rejected ones too, with
the reason), and each accepted one is fused into a new revision that applies from ``t + 1``
(human-on-the-loop). The policy is rebuilt (``make_policy``) on each new revision; the belief
over the target carries over, since the sensor model does not depend on the reward map.

All randomness comes from ``planner.seeding.step_seed(seed, step, stream)`` with the streams
"plan", "observe", "belief" and "target" (step 0), so a mission is a function of its command
and seed. :func:`decide` and :func:`advance` are the pure halves of a step that replay and
replan reuse; the ``*_message`` builders make the logged messages for the loop and for replay.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from fusion import FusionResult, fuse, load_rescuer_inputs
from fusion.errors import FusionInputError
from fusion.inputs import OperatorInput
from missionlog import __version__, topics
from missionlog.errors import InputError, one_line
from missionlog.inputs_file import TimedInput, parse_input_object
from missionlog.log import MissionWriter
from missionlog.scenario import Scenario
from missionlog.schemas import (
    FusionMap,
    GeoJSON,
    Grid2D,
    GridInfo,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SimTruth,
    Timing,
    UasObservation,
)
from missionlog.schemas.foxglove import (
    FoxgloveGrid,
    LocationFix,
    geojson,
    grid_message,
    location_fix,
    operator_geojson,
    sketch_feature,
    uas_transform,
    waypoint_feature,
)
from missionlog.step_json import StepEncoder
from missionlog.terrain import DEFAULT_AGL_M, ViewFrame
from missionlog.timeline import default_view, iso_utc, mission_clock, terrain_label, view_of_spec
from planner import POLICY_NAMES, make_policy, make_updater
from planner.belief import Belief, Updater
from planner.config import PlannerSettings
from planner.model import AgentState, Obs, SearchProblem
from planner.policy import Policy
from planner.presets import settings_for
from planner.seeding import rng_for, step_seed

Mode = Literal["simulate", "live", "replan"]
Features = Literal["all", "geographic"]
EndReason = Literal["found", "battery", "max_steps", "interrupted"]
LATE_REASON = "at_step: arrived after the mission ended"  # rejection of inputs due after the last step
UNPARSED_KEY = "unparsed_line"  # raw_input of a line that is not a finite JSON object: {UNPARSED_KEY: text}


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------


def flat_overrides(settings: PlannerSettings) -> dict[str, Any]:
    """Every field of ``settings`` as dotted overrides (``"pomcp.c": 20.0``) that rebuild it exactly."""
    out: dict[str, Any] = {}
    for section, values in settings.model_dump().items():
        for key, value in values.items():
            out[f"{section}.{key}"] = value
    return out


def resolve_settings(preset: str, overrides: Mapping[str, Any] | None) -> PlannerSettings:
    """The preset's settings with ``--set`` overrides (PlannerConfigError naming the key when bad)."""
    return settings_for(preset, dict(overrides or {}))


@dataclass(frozen=True)
class MissionSpec:
    """Everything that determines a mission (with its inputs): what MissionStart records."""

    scenario: Scenario
    planner: str  # "pomcp" | "lawnmower" | "greedy"
    start: tuple[int, int]  # launch cell (row, col)
    start_name: str | None = None
    rescuer: int | None = None  # shipped rescuer-K.json fused before step 0
    preset: str = "default"
    overrides: Mapping[str, Any] = field(default_factory=dict)  # --set, as given
    seed: int = 0
    features: Features = "all"
    mode: Mode = "simulate"
    step_seconds: float = 1.0  # mission-clock seconds a step (live: wall seconds)
    start_ns: int = 0  # mission-clock time of step 0
    clock: str = "default-epoch"  # where start_ns came from (MissionStart.clock)
    ground_speed_m_s: float | None = None  # step_seconds = ground cell / this (None: step_seconds as given)
    agl_m: float = DEFAULT_AGL_M  # flying height above the terrain (the UAS altitude in the views)
    record_timing: bool = False  # wall-clock figures on /timing (makes the file non-reproducible)
    target: tuple[int, int] | None = None  # a fixed target (replan); None: drawn from the truth model
    target_drawn_from: str | None = None  # how a fixed target was chosen ("source:truth-model")
    target_seed: int | None = None  # the seed a fixed target was once drawn with, when known
    source_recording_hash: str | None = None  # replan: sha256 of the source recording
    initial_inputs: tuple[dict[str, Any], ...] | None = None  # replan: the source's rescuer inputs

    @property
    def settings(self) -> PlannerSettings:
        """The resolved planner settings."""
        return resolve_settings(self.preset, self.overrides)


def make_spec(
    scenario: Scenario,
    *,
    planner: str,
    start: str | tuple[int, int],
    rescuer: int | None = None,
    preset: str = "default",
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    features: str = "all",
    **kwargs: Any,
) -> MissionSpec:
    """A validated MissionSpec; InputError / PlannerConfigError naming the field otherwise."""
    if planner not in POLICY_NAMES:
        raise InputError(f"planner: unknown planner {planner!r}; use one of {', '.join(POLICY_NAMES)}")
    if features not in ("all", "geographic"):
        raise InputError(f"features: must be 'all' or 'geographic', got {features!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: must be an integer >= 0, got {seed!r}")
    if isinstance(start, str):
        cell, name = scenario.start(start), start
    else:
        cell, name = (int(start[0]), int(start[1])), None
        if not (0 <= cell[0] < scenario.grid.rows and 0 <= cell[1] < scenario.grid.cols):
            raise InputError(f"start: cell {cell} is outside the grid")
    if rescuer is not None:
        scenario.rescuer_file(rescuer)  # InputError when absent
    resolve_settings(preset, overrides)  # validate now: unknown key or bad value -> exit 2
    kwargs.update(mission_clock(scenario, kwargs))
    return MissionSpec(
        scenario=scenario, planner=planner, start=cell, start_name=name, rescuer=rescuer, preset=preset,
        overrides=dict(overrides or {}), seed=seed, features=features, **kwargs,  # type: ignore[arg-type]
    )


# --------------------------------------------------------------------------------------------
# Map revisions (event-sourced fusion state)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapRevision:
    """One fused reward map and the inputs it includes; the planner uses it from ``applies_from_step``."""

    revision: int
    applies_from_step: int
    input_indices: tuple[int, ...]
    result: FusionResult | None  # None for the empty map of a mission without inputs
    reward: np.ndarray  # (rows, cols) float64 reward mean the planner flies on
    visit_cells: np.ndarray  # (K, 2) int row/col of visit waypoints (for the lawnmower)
    sketch_polygons: tuple[np.ndarray, ...]  # every sketch's (M, 2) row/col vertices (for the lawnmower)


class MapBook:
    """The accepted operator inputs and the map revisions fused from them, in arrival order."""

    def __init__(self, scenario: Scenario, features: Features) -> None:
        self.scenario = scenario
        self.features: Features = features
        self.accepted: list[tuple[int, OperatorInput]] = []
        self.revisions: list[MapRevision] = []

    def _fuse(self, models: Sequence[OperatorInput]) -> FusionResult:
        return fuse(list(models), self.scenario.grid, self.scenario.layer_distances_m, features=self.features)

    def _add(self, result: FusionResult | None, applies_from_step: int) -> MapRevision:
        shape = self.scenario.grid.shape
        if result is None:
            reward = np.zeros(shape)
            visit = np.zeros((0, 2), dtype=np.int64)
            sketches: tuple[np.ndarray, ...] = ()
        else:
            reward = np.asarray(result.reward_mean, dtype=np.float64)
            visit = np.asarray(result.visit_cells, dtype=np.int64).reshape(-1, 2)
            sketches = tuple(np.asarray(v, dtype=float) for v in result.sketches.values())
        rev = MapRevision(
            revision=len(self.revisions), applies_from_step=applies_from_step,
            input_indices=tuple(i for i, _ in self.accepted), result=result, reward=reward,
            visit_cells=visit, sketch_polygons=sketches,
        )
        self.revisions.append(rev)
        return rev

    def initial(self, inputs: Sequence[tuple[int, OperatorInput]]) -> MapRevision:
        """Revision 0 from the shipped inputs (all fused at once); InputError if they do not fuse."""
        if self.revisions:
            raise InputError("inputs: the initial map revision exists already")
        self.accepted = list(inputs)
        if not self.accepted:
            return self._add(None, 0)
        try:
            result = self._fuse([m for _, m in self.accepted])
        except FusionInputError as exc:
            raise InputError(f"rescuer: the shipped inputs do not fuse ({one_line(exc)})") from None
        return self._add(result, 0)

    def judge(self, index: int, parsed: OperatorInput) -> tuple[FusionResult | None, str | None]:
        """Try one parsed input on top of the accepted ones: (result, None) accepts it, (None, reason) rejects."""
        try:
            result = self._fuse([m for _, m in self.accepted] + [parsed])
        except FusionInputError as exc:
            return None, one_line(exc)
        self.accepted.append((index, parsed))
        return result, None

    def add_revision(self, result: FusionResult, applies_from_step: int) -> MapRevision:
        """Record the map fused by the last accepted :meth:`judge`."""
        return self._add(result, applies_from_step)

    def current(self, step: int) -> MapRevision:
        """The newest revision that applies at ``step``."""
        for rev in reversed(self.revisions):
            if rev.applies_from_step <= step:
                return rev
        raise InputError(f"step: no map revision applies at step {step}")


def raw_input_of(item: TimedInput) -> dict[str, Any]:
    """What ``/operator/input`` records as ``raw_input``: the object, or the raw line when it is not one."""
    return dict(item.payload) if item.payload is not None else {UNPARSED_KEY: item.raw}


def judge_logged_input(book: MapBook, index: int, raw_input: Mapping[str, Any]) -> tuple[FusionResult | None, str | None]:
    """Re-judge a logged input (replay): parse its raw object, then try it on the book."""
    if set(raw_input) == {UNPARSED_KEY}:
        return None, "line: not a valid input object"
    parsed, error = parse_input_object(dict(raw_input))
    if error is not None or parsed is None:
        return None, error
    return book.judge(index, parsed)


# --------------------------------------------------------------------------------------------
# The two pure halves of a step
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Decision:
    """What the policy chose at one step, and with what."""

    step: int
    action: int
    info: dict[str, Any]
    plan_seed: int
    map_revision: int


def decide(policy: Policy, state: AgentState, belief: Belief, *, mission_seed: int, step: int,
           map_revision: int) -> Decision:
    """Ask ``policy`` for the action at ``step`` with the step's "plan" seed."""
    seed = step_seed(mission_seed, step, "plan")
    action, info = policy.plan(state, belief, seed=seed)
    return Decision(step=step, action=int(action), info=dict(info), plan_seed=seed, map_revision=map_revision)


@dataclass(frozen=True)
class Advance:
    """The outcome of one step given the action and the observation made after the move."""

    state: AgentState  # after the move
    belief: Belief  # after the update
    obs: int
    reward: float
    found: bool
    terminal: bool


def advance(problem: SearchProblem, updater: Updater, state: AgentState, belief: Belief, action: int,
            obs: int, *, mission_seed: int, step: int) -> Advance:
    """Move, update the belief with ``obs`` (the step's "belief" seed) and score the step.

    The reward needs no target: the sensor says "found" exactly when the robot is on it.
    """
    nxt = problem.transition(state, action)
    new_belief = updater.update(belief, nxt, int(action), int(obs), seed=step_seed(mission_seed, step, "belief"))
    found = int(obs) == int(Obs.FOUND)
    cfg = problem.config
    reward = cfg.r_time + (cfg.r_target if found else 0.0)
    if not state.visited[nxt.robot]:
        reward += float(problem.op_reward[nxt.robot])
    return Advance(state=nxt, belief=new_belief, obs=int(obs), reward=float(reward), found=found,
                   terminal=found or problem.battery_terminal(nxt))


def action_to(problem: SearchProblem, robot: tuple[int, int], cell: tuple[int, int]) -> int | None:
    """The first action that moves ``robot`` onto ``cell`` (None when no single move does)."""
    for a in range(5):
        if problem.move(robot, a) == (int(cell[0]), int(cell[1])):
            return a
    return None


def sense(problem: SearchProblem, state: AgentState, action: int, target: tuple[int, int], *,
          mission_seed: int, step: int) -> int:
    """The simulated sensor's observation after ``action`` (the step's "observe" seed)."""
    robot = problem.move(state.robot, action)
    return problem.sample_observation(robot, target, rng_for(mission_seed, step, "observe"))


def build_policy(planner: str, revision: MapRevision, start: tuple[int, int], settings: PlannerSettings
                 ) -> tuple[SearchProblem, Policy]:
    """The problem on ``revision``'s reward and a fresh policy for it."""
    problem = SearchProblem(revision.reward, start, settings.search)
    policy = make_policy(planner, problem, preset="default", overrides=flat_overrides(settings),
                         visit_cells=revision.visit_cells, sketch_polygons=list(revision.sketch_polygons))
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


# --------------------------------------------------------------------------------------------
# Message builders (shared with replay)
# --------------------------------------------------------------------------------------------


def mission_start_message(spec: MissionSpec) -> MissionStart:
    """The ``/mission/start`` message of ``spec``."""
    g = spec.scenario.grid
    sc = spec.scenario
    settings = spec.settings
    extra: dict[str, Any] = {"overrides": _jsonable(dict(spec.overrides))}
    if spec.initial_inputs is not None:
        extra["initial_inputs"] = "source-recording"
    return MissionStart(
        scenario_name=spec.scenario.name,
        scenario_hash=spec.scenario.content_hash,
        grid=GridInfo(rows=g.rows, cols=g.cols, cell_size_m=g.cell_size_m, origin_east_m=g.origin_east_m,
                      origin_north_m=g.origin_north_m, crs=g.crs, row_0_is=g.row_0_is,
                      ground_cell_size_m=sc.ground_cell_size_m),
        start_name=spec.start_name,
        start_row=spec.start[0],
        start_col=spec.start[1],
        rescuer=spec.rescuer,
        planner=spec.planner,
        preset=spec.preset,
        planner_config=settings.model_dump(mode="json"),
        seed=spec.seed,
        seeds={"target": step_seed(spec.seed, 0, "target")},
        fusion_features=spec.features,
        software_version=__version__,
        step_seconds=spec.step_seconds,
        start_ns=spec.start_ns,
        mode=spec.mode,
        source_recording_hash=spec.source_recording_hash,
        settings=extra,
        start_time=iso_utc(spec.start_ns),
        clock=spec.clock,  # type: ignore[arg-type]
        ground_speed_m_s=spec.ground_speed_m_s,
        agl_m=spec.agl_m,
        terrain=terrain_label(sc),
    )


def _jsonable(obj: Any) -> Any:
    """``obj`` round-tripped through JSON (so it fits a JsonObject field)."""
    return json.loads(json.dumps(obj, allow_nan=False, default=str))


def fusion_map_message(rev: MapRevision) -> FusionMap:
    """The ``/fusion/map`` message of one revision (grids as float32)."""
    res = rev.result
    if res is None:
        names: list[str] = []
        mean: list[float] = []
        cov: list[list[float]] = []
        var = np.zeros_like(rev.reward)
    else:
        names = list(res.feature_names)
        mean = [float(v) for v in res.weights_mean]
        cov = [[float(v) for v in row] for row in res.weights_cov]
        var = np.asarray(res.reward_var)
    return FusionMap(
        revision=rev.revision, applies_from_step=rev.applies_from_step, input_indices=list(rev.input_indices),
        feature_names=names, weights_mean=mean, weights_cov=cov,
        reward_mean=Grid2D.from_numpy(rev.reward), reward_var=Grid2D.from_numpy(var),
    )


def planner_step_message(decision: Decision, state: AgentState) -> PlannerStep:
    """The ``/planner/step`` message of a decision made in ``state`` (before the move)."""
    info = decision.info
    visits = info.get("action_visits")
    values = info.get("action_values")
    return PlannerStep(
        step=decision.step, map_revision=decision.map_revision, robot_row=state.robot[0],
        robot_col=state.robot[1], battery=state.battery, action=decision.action,
        action_visits=[int(v) for v in visits] if visits is not None else None,
        action_values=[float(v) for v in values] if values is not None else None,
        queries=int(info["queries"]) if info.get("queries") is not None else None,
        depth=int(info["depth"]) if info.get("depth") is not None else None,
        plan_seed=decision.plan_seed,
    )


def observation_message(scenario: Scenario, step: int, adv: Advance) -> UasObservation:
    """The ``/uas/observation`` message: the cell after the move, its lon/lat, the observation."""
    r, c = adv.state.robot
    return UasObservation.make(step=step, robot_row=r, robot_col=c, lon_deg=float(scenario.lon_deg[r, c]),
                               lat_deg=float(scenario.lat_deg[r, c]), observation=adv.obs,
                               battery=adv.state.battery)


def belief_message(step: int, belief: Belief, prior: np.ndarray, visited: np.ndarray) -> PlannerBelief:
    """The ``/planner/belief`` message: the posterior, its entropy, the prior mass already searched."""
    p = np.asarray(belief.probabilities(), dtype=np.float64)
    nz = p[p > 0]
    entropy = float(max(0.0, -(nz * np.log(nz)).sum()))
    searched = float(min(1.0, max(0.0, prior[visited].sum())))
    return PlannerBelief(step=step, probabilities=Grid2D.from_numpy(p), entropy_nats=entropy, searched_mass=searched)


def geojson_message(scenario: Scenario, rev: MapRevision, view: ViewFrame | None = None) -> GeoJSON:
    """The operator's sketches and waypoints of a revision as a GeoJSON FeatureCollection (lon/lat);
    with names and styles, the search area and the launch points (missionlog.schemas.foxglove),
    except for a legacy recording's view, rebuilt as it was logged."""
    if view is None or not view.legacy:
        return operator_geojson(scenario, rev.result, revision=rev.revision)
    feats = []
    res = rev.result
    if res is not None:
        g = scenario.grid
        for name, verts in res.sketches.items():
            v = np.asarray(verts, dtype=float).reshape(-1, 2)
            lon, lat = g.cell_to_lonlat(v[:, 0], v[:, 1])
            feats.append(sketch_feature(name, list(zip(np.atleast_1d(lon).tolist(), np.atleast_1d(lat).tolist(), strict=True)),
                                        revision=rev.revision))
        for cells, visit in ((res.visit_cells, True), (res.avoid_cells, False)):
            for r, c in np.asarray(cells, dtype=np.int64).reshape(-1, 2):
                feats.append(waypoint_feature(float(scenario.lon_deg[r, c]), float(scenario.lat_deg[r, c]),
                                              visit=visit, row=int(r), col=int(c)))
    return geojson(feats)


def step_views(scenario: Scenario, obs: UasObservation, belief: PlannerBelief, time_ns: int,
               view: ViewFrame | None = None) -> tuple[LocationFix, FoxgloveGrid]:
    """The Foxglove views of a step: the UAS position (altitude AMSL when the terrain is known) and
    the belief as a grid of ground-metre cells, stamped ``time_ns``."""
    g = scenario.grid
    view = view or default_view(scenario)
    fix = location_fix(log_time_ns=time_ns, lat_deg=obs.lat_deg, lon_deg=obs.lon_deg,
                       altitude_m=view.altitude_at(obs.robot_row, obs.robot_col))
    grid = grid_message(belief.probabilities.to_numpy(), log_time_ns=time_ns, cell_size_m=view.cell_size_m,
                        row_0_is=g.row_0_is)
    return fix, grid


def revision_views(scenario: Scenario, rev: MapRevision, time_ns: int,
                   view: ViewFrame | None = None) -> tuple[FoxgloveGrid, GeoJSON]:
    """The Foxglove views of a map revision: the reward as a grid, sketches and waypoints as GeoJSON."""
    g = scenario.grid
    view = view or default_view(scenario)
    grid = grid_message(rev.reward, log_time_ns=time_ns, cell_size_m=view.cell_size_m, row_0_is=g.row_0_is)
    return grid, geojson_message(scenario, rev, view)


# --------------------------------------------------------------------------------------------
# Inputs that arrive during the mission
# --------------------------------------------------------------------------------------------


class InputSource(Protocol):
    """Where operator inputs come from during a mission (inputs file, stdin, a past recording)."""

    source: Literal["inputs-file", "live"]

    def arrivals(self, step: int) -> list[TimedInput]:
        """The inputs that arrived during ``step`` (applied from ``step + 1``)."""
        ...

    def leftovers(self, step: int) -> list[TimedInput]:
        """The inputs that never arrived before the mission ended at ``step``."""
        ...


class TimedInputs:
    """An :class:`InputSource` over timed inputs (an inputs file, or the inputs of a recording)."""

    def __init__(self, items: Sequence[TimedInput] = (), source: Literal["inputs-file", "live"] = "inputs-file") -> None:
        self.source = source
        self._by_step: dict[int, list[TimedInput]] = {}
        for it in sorted(items, key=lambda t: (t.at_step, t.line)):
            self._by_step.setdefault(it.at_step, []).append(it)
        self._done: set[int] = set()

    def arrivals(self, step: int) -> list[TimedInput]:
        self._done.add(step)
        return list(self._by_step.get(step, []))

    def leftovers(self, step: int) -> list[TimedInput]:
        return [it for s in sorted(self._by_step) if s not in self._done for it in self._by_step[s]]


class StopCheck(Protocol):
    """Anything that says whether the mission must stop (``live.StopFlag``, ``threading.Event``)."""

    def is_set(self) -> bool: ...


class InputObserver(Protocol):
    """Told of every operator input as it is logged (the CLI prints the rejected ones)."""

    def __call__(self, *, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None: ...


# --------------------------------------------------------------------------------------------
# Recording
# --------------------------------------------------------------------------------------------


class Recorder:
    """Writes the loop's messages to a MissionWriter, or drops them when there is none (``writer=None``)."""

    def __init__(self, writer: MissionWriter | None, scenario: Scenario, *, record_timing: bool,
                 view: ViewFrame | None = None) -> None:
        self.writer = writer
        self.scenario = scenario
        self.view = view or default_view(scenario)
        self.record_timing = record_timing and writer is not None
        self.n_inputs = 0
        self._steps = StepEncoder(scenario, self.view) if writer is not None else None

    @property
    def active(self) -> bool:
        return self.writer is not None

    def _w(self, topic: str, msg: Any, step: int) -> None:
        assert self.writer is not None
        self.writer.write(topic, msg, step=step)

    def start(self, msg: MissionStart) -> None:
        if self.writer is not None:
            self.writer.start(msg, scenario=self.scenario)

    def truth(self, target: tuple[int, int], drawn_from: str, seed: int | None) -> None:
        if self.writer is None:
            return
        r, c = target
        self._w(topics.SIM_TRUTH, SimTruth(target_row=r, target_col=c, lon_deg=float(self.scenario.lon_deg[r, c]),
                                           lat_deg=float(self.scenario.lat_deg[r, c]), drawn_from=drawn_from,
                                           target_seed=seed), 0)

    def operator_input(self, index: int, at_step: int, source: str, accepted: bool, reason: str | None,
                       raw_input: dict[str, Any], step: int) -> None:
        if self.writer is None:
            return
        msg = OperatorInputMsg(input_index=index, at_step=at_step, source=source, accepted=accepted,  # type: ignore[arg-type]
                               rejection_reason=reason, raw_input=raw_input)
        self._w(topics.OPERATOR_INPUT, msg, step)

    def revision(self, rev: MapRevision, step: int, fusion_ms: float | None) -> None:
        if self.writer is None:
            return
        msg = fusion_map_message(rev)
        self._w(topics.FUSION_MAP, msg, step)
        grid, geo = revision_views(self.scenario, rev, self.writer.step_time_ns(step), self.view)
        self._w(topics.FUSION_REWARD_GRID, grid, step)
        self._w(topics.OPERATOR_GEOJSON, geo, step)
        if self.record_timing and fusion_ms is not None:
            self._w(topics.TIMING, Timing(step=step, fusion_ms=max(0.0, fusion_ms)), step)

    def step(self, state: AgentState, decision: Decision, adv: Advance, prior: np.ndarray,
             timing: dict[str, float] | None) -> None:
        if self.writer is None:
            return
        t = decision.step
        # The same bytes as planner_step_message, observation_message, belief_message and
        # step_views serialized, without building the models (missionlog/step_json.py).
        assert self._steps is not None
        for topic, model, data in self._steps.encode(state, decision, adv, prior, self.writer.step_time_ns(t)):
            self.writer.write_json(topic, model, data, step=t)
        self._w(topics.UAS_TRANSFORM, uas_transform(self.scenario, self.view, adv.state.robot,
                                                    self.writer.step_time_ns(t)), t)
        if self.record_timing and timing is not None:
            self._w(topics.TIMING, Timing(step=t, plan_ms=timing["plan_ms"], update_ms=timing["update_ms"],
                                          write_ms=timing.get("write_ms"), step_ms=timing.get("step_ms")), t)

    def outcome(self, msg: MissionOutcome, step: int) -> None:
        if self.writer is not None:
            self._w(topics.MISSION_OUTCOME, msg, step)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush_step()


# --------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------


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
    if spec.rescuer is None:
        return []
    return list(load_rescuer_inputs(spec.scenario.load_rescuer(spec.rescuer)))


def _input_json(model: OperatorInput) -> dict[str, Any]:
    return model.model_dump(mode="json", exclude_none=True)


def run_mission(
    spec: MissionSpec,
    *,
    writer: MissionWriter | None = None,
    inputs: InputSource | None = None,
    stop: StopCheck | None = None,
    on_input: InputObserver | None = None,
) -> MissionResult:
    """Fly one mission of ``spec``, logging to ``writer`` (None: no recording); see the module docstring.

    ``inputs`` yields the operator inputs arriving during each step; ``stop.is_set()`` ends the
    mission after the step in flight (outcome "interrupted"); ``on_input(msg_fields)`` is told of
    every input as it is logged (the CLI prints rejections). Returns how the mission ended.
    """
    scenario = spec.scenario
    settings = spec.settings
    source = inputs if inputs is not None else TimedInputs()
    rec = Recorder(writer, scenario, record_timing=spec.record_timing, view=view_of_spec(spec))
    rec.start(mission_start_message(spec))

    # The hidden target (simulation ground truth, never shown to the planner).
    if spec.target is not None:
        target = (int(spec.target[0]), int(spec.target[1]))
        drawn_from, target_seed = spec.target_drawn_from or "fixed", spec.target_seed
    else:
        target, drawn_from, target_seed = draw_target(scenario, spec.seed)
    rec.truth(target, drawn_from, target_seed)

    # Revision 0: the shipped inputs.
    book = MapBook(scenario, spec.features)
    n_inputs = 0
    n_rejected = 0
    shipped = []
    for model in initial_inputs(spec):
        raw = _input_json(model)
        rec.operator_input(n_inputs, 0, "rescuer-file", True, None, raw, 0)
        shipped.append((n_inputs, model))
        n_inputs += 1
    t0 = time.perf_counter()
    rev = book.initial(shipped)
    rec.revision(rev, 0, (time.perf_counter() - t0) * 1e3)
    rec.flush()

    problem, policy = build_policy(spec.planner, rev, spec.start, settings)
    policy_revision = rev.revision
    updater = make_updater(settings=settings)
    belief = updater.initial(problem)
    prior = np.asarray(belief.probabilities(), dtype=np.float64).copy()
    state = problem.initial_state()
    path = [state.robot]
    gamma = settings.search.discount
    discounted = undiscounted = 0.0
    disc = 1.0
    reason: EndReason = "max_steps"
    found = False
    steps = 0
    limit = settings.search.max_steps
    if problem.battery_terminal(state):
        reason, limit = "battery", 0
    write_ms: float | None = None

    def handle(item: TimedInput, step: int) -> None:
        nonlocal n_inputs, n_rejected
        index = n_inputs
        n_inputs += 1
        result, reason_text = (None, item.error) if item.error is not None else book.judge(index, item.parsed)  # type: ignore[arg-type]
        accepted = reason_text is None
        rec.operator_input(index, item.at_step, source.source, accepted, reason_text, raw_input_of(item), step)
        if on_input is not None:
            on_input(index=index, item=item, accepted=accepted, reason=reason_text)
        if not accepted:
            n_rejected += 1
            return
        assert result is not None
        new = book.add_revision(result, step + 1)
        rec.revision(new, step, result.fusion_ms)

    for t in range(limit):
        t_step = time.perf_counter()
        rev = book.current(t)
        if rev.revision != policy_revision:
            problem, policy = build_policy(spec.planner, rev, spec.start, settings)
            policy_revision = rev.revision
        t_plan = time.perf_counter()
        decision = decide(policy, state, belief, mission_seed=spec.seed, step=t, map_revision=rev.revision)
        t_upd = time.perf_counter()
        obs = sense(problem, state, decision.action, target, mission_seed=spec.seed, step=t)
        adv = advance(problem, updater, state, belief, decision.action, obs, mission_seed=spec.seed, step=t)
        t_end = time.perf_counter()
        timing = None
        if rec.record_timing:
            timing = {"plan_ms": (t_upd - t_plan) * 1e3, "update_ms": (t_end - t_upd) * 1e3,
                      "step_ms": (t_end - t_step) * 1e3}
            if write_ms is not None:
                timing["write_ms"] = write_ms
        t_w = time.perf_counter()
        rec.step(state, decision, adv, prior, timing)
        rec.flush()
        write_ms = (time.perf_counter() - t_w) * 1e3
        steps = t + 1
        undiscounted += adv.reward
        discounted += disc * adv.reward
        disc *= gamma
        state, belief = adv.state, adv.belief
        path.append(state.robot)
        if adv.found:
            found, reason = True, "found"
            break
        if adv.terminal:
            reason = "battery"
            break
        arrived = source.arrivals(t)
        for item in arrived:
            handle(item, t)
        if arrived:
            rec.flush()
        if stop is not None and stop.is_set():
            reason = "interrupted"
            break

    # Inputs that came too late are logged as rejected: nothing is lost.
    end_step = max(steps - 1, 0)
    for item in source.leftovers(end_step):
        index = n_inputs
        n_inputs += 1
        n_rejected += 1
        why = item.error or f"{LATE_REASON} at step {end_step} (input due at step {item.at_step})"
        rec.operator_input(index, item.at_step, source.source, False, why, raw_input_of(item), end_step)
        if on_input is not None:
            on_input(index=index, item=item, accepted=False, reason=why)
    outcome = MissionOutcome(
        found=found, steps=steps, reason=reason, discounted_reward=float(discounted),
        undiscounted_reward=float(undiscounted), final_row=state.robot[0], final_col=state.robot[1],
        battery=state.battery,
    )
    rec.outcome(outcome, steps)
    out_path = None
    if writer is not None:
        out_path = writer.finish()
    return MissionResult(
        found=found, steps=steps, reason=reason, discounted_reward=float(discounted),
        undiscounted_reward=float(undiscounted), path=np.asarray(path, dtype=np.int64).reshape(-1, 2),
        battery=state.battery, target=target, map_revisions=len(book.revisions),
        inputs_accepted=n_inputs - n_rejected, inputs_rejected=n_rejected, output=out_path,
    )


def record_mission(spec: MissionSpec, output: str | Path, *, inputs: InputSource | None = None,
                   stop: StopCheck | None = None, on_input: InputObserver | None = None) -> MissionResult:
    """Run ``spec`` recording to ``output`` (written as ``output.part``, renamed on a clean finish)."""
    out = Path(output)
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    if not out.parent.exists():
        raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
    with MissionWriter(out) as writer:
        return run_mission(spec, writer=writer, inputs=inputs, stop=stop, on_input=on_input)

