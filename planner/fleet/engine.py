"""The fleet layer of the one engine: K aircraft, their sorties, one belief, one clock.

The rules of a step are :mod:`planner.engine`'s (the newest map revision and the policy rebuilt
with it, ``SearchProblem.transition``, ``SearchProblem.step_reward``, the belief update, the
discounted return); this layer adds what K aircraft and their batteries need, without touching
the single-aircraft path (``Engine`` pays nothing for it). A step ``t`` of the mission clock:

1. aircraft on the ground count down their swap; one whose swap is over is ready to launch;
2. every aircraft searching or ready to launch is planned for by the fleet policy (one call,
   the fleet's fixed order, the step's seeds: aircraft 0 the single-aircraft streams, aircraft
   ``i`` the streams ``"plan/i"``, ``"observe/i"``, ``"belief/i"``);
   an aircraft on the way home flies the shortest way to its launch cell (no planner asked);
3. the moves are deconflicted (:mod:`planner.fleet.deconflict`: never two airborne aircraft in
   one cell at one step) and flown by each aircraft's vehicle;
4. in the fleet's fixed order each aircraft's move is booked (the visited cells are the fleet's),
   its sensor observes and its observation updates the one belief; the step's reward is the sum
   of the aircraft's rewards;
5. sorties: a searching aircraft whose battery reached the reserve for the way home (its
   problem's ``battery_terminal``, the margin raised by the fleet's return reserve) turns home;
   an aircraft reaching its launch cell on the way home lands, stays on the ground
   ``swap_steps`` steps and is then ready for its next sortie, planned from the belief as it is.

The mission ends when the target is found (after the step's every observation), when no
aircraft searches nor will search again (reason "battery"), at the step limit, on a stop
request, or when a vehicle cannot carry a move out. A fleet of one aircraft with one sortie and
no reserve flies exactly the single-aircraft mission (same seeds, same steps, same floats).

With ``vehicle_failure="out"`` (a fleet flown live, one link per aircraft) a vehicle that cannot
carry its move out takes only its own aircraft out of the search (a sortie event ``out``; no
more moves are planned for it; its last known cell stays occupied for the deconfliction, the
safe choice: nobody is sent where it was last seen); the others fly on over the one belief, so
the cells it did not search are planned by them. The mission then ends when no aircraft searches
any more (reason ``vehicle`` when every aircraft is out); with ``no_follow`` the deconfliction is
strict (no aircraft enters a cell another was in at the start of the step). Vehicles with ``concurrent = True``
fly a step's moves at once, one thread each (a leg of a real aircraft takes seconds); the moves
are booked in the fleet's order all the same.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np

from planner.belief import Belief, Updater
from planner.engine import (
    Advance,
    ArrivalSource,
    Decision,
    EndReason,
    MapLike,
    NoArrivals,
    StopCheck,
    Vehicle,
    _moved,
    _newest,
)
from planner.errors import PlannerConfigError
from planner.fleet.deconflict import Request, Resolved, home_moves, resolve
from planner.fleet.spec import Fleet
from planner.model import AgentState, Obs, SearchProblem
from planner.seeding import rng_for, step_seed

Phase = Literal["ready", "search", "return", "ground", "done", "out"]
EventKind = Literal["launched", "return", "landed", "ready", "out"]
VehicleFailure = Literal["end", "out"]  # a vehicle that cannot carry its move out: the mission ends, or it is out


def stream(name: str, index: int) -> str:
    """The seed stream of aircraft ``index``: the single-aircraft stream for aircraft 0, ``name/i`` after."""
    return name if index == 0 else f"{name}/{index}"


# --------------------------------------------------------------------------------------------
# The fleet's pluggable parts
# --------------------------------------------------------------------------------------------


class FleetPolicy(Protocol):
    """Plans the next move of every aircraft that asks (``states[i]`` None: aircraft ``i`` is not planned)."""

    def plan_fleet(self, states: Sequence[AgentState | None], belief: Belief, *,
                   seeds: Sequence[int]) -> list[tuple[int, dict[str, Any]] | None]:
        """(action, info) per aircraft, None where ``states[i]`` is None."""
        ...


FleetBuilder = Callable[[Any], tuple[Sequence[SearchProblem], FleetPolicy]]  # revision -> (problems, policy)


class FleetMoveSource(Protocol):
    """What the fleet's planner decides at a step (a fleet policy, or a log)."""

    def decide(self, step: int, states: Sequence[AgentState | None], belief: Belief, policy: FleetPolicy,
               revision: MapLike) -> list[Decision | None]: ...


class FleetObservationSource(Protocol):
    """What aircraft ``index``'s sensor reports after its move of ``step``."""

    def observe(self, step: int, index: int, state: AgentState, problem: SearchProblem) -> int: ...


@dataclass
class FleetPolicyMoves:
    """The fleet policy decides, aircraft ``i`` with the step's ``stream("plan", i)`` seed."""

    mission_seed: int

    def decide(self, step: int, states: Sequence[AgentState | None], belief: Belief, policy: FleetPolicy,
               revision: MapLike) -> list[Decision | None]:
        seeds = [step_seed(self.mission_seed, step, stream("plan", i)) for i in range(len(states))]
        planned = policy.plan_fleet(states, belief, seeds=seeds)
        out: list[Decision | None] = []
        for i, st in enumerate(states):
            if st is None:
                out.append(None)
                continue
            got = planned[i]
            if got is None:
                raise PlannerConfigError(f"fleet policy: no action for aircraft {i}, which asked for one")
            out.append(Decision(step, int(got[0]), dict(got[1]), seeds[i], revision.revision))
        return out


@dataclass
class SimulatedFleetSensor:
    """Each aircraft's simulated sensor against one hidden target (aircraft 0: the single-aircraft draws)."""

    target: tuple[int, int]
    mission_seed: int

    def observe(self, step: int, index: int, state: AgentState, problem: SearchProblem) -> int:
        certain = problem.certain_observation(state.robot, self.target)
        if certain is not None:
            return certain
        rng = rng_for(self.mission_seed, step, stream("observe", index))
        return problem.sample_observation(state.robot, self.target, rng)


# --------------------------------------------------------------------------------------------
# What listeners are told
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AircraftStep:
    """One aircraft's part of a step: its move (requested, commanded, flown) and what it saw."""

    index: int
    name: str
    role: str  # "search", "launch" (its sortie's first move) or "return" (on the way home)
    sortie: int  # 1 for the first sortie
    state: AgentState  # before the move (the fleet's visited cells at that moment)
    decision: Decision | None  # the planner's (None on the way home)
    requested: int  # the action asked for (the decision's, or the way home's)
    commanded: int  # after deconfliction
    moved: int  # what the vehicle flew
    advance: Advance  # state after, belief after this observation, obs, reward, found, terminal
    held: bool = False  # deconfliction changed the request
    displaced: bool = False  # pushed out of its cell by an aircraft on its way home


@dataclass(frozen=True)
class SortieEvent:
    """A sortie boundary: launched, turned home, landed, ready again after the swap."""

    step: int
    aircraft: str
    kind: EventKind
    sortie: int
    battery: int


@dataclass(frozen=True)
class FleetStepRecord:
    """Everything that happened in one step of the fleet."""

    step: int
    aircraft: tuple[AircraftStep, ...]  # in the order their observations updated the belief
    waiting: tuple[str, ...]  # ready to launch but held on the ground by deconfliction
    events: tuple[SortieEvent, ...]
    belief: Belief  # after every observation of the step
    reward: float  # the sum of the aircraft's rewards
    found_by: str | None
    problems: tuple[SearchProblem, ...]
    timing: dict[str, float]

    @property
    def order(self) -> tuple[str, ...]:
        """The names of the aircraft whose observations updated the belief, in order."""
        return tuple(a.name for a in self.aircraft)


@dataclass(frozen=True)
class FleetStart:
    """The first state: problems and policy of the first map, the launch belief."""

    problems: tuple[SearchProblem, ...]
    policy: FleetPolicy
    revision: MapLike
    belief: Belief


@dataclass
class AircraftTrack:
    """What one aircraft flew: the steps it was airborne, its cells, moves, observations, sorties."""

    name: str
    launch: tuple[int, int]
    steps: list[int] = field(default_factory=list)  # mission steps it flew
    cells: list[tuple[int, int]] = field(default_factory=list)  # the cell after each of those steps
    actions: list[int] = field(default_factory=list)
    observations: list[int] = field(default_factory=list)
    sorties: list[list[int | None]] = field(default_factory=list)  # [launch step, landing step or None]
    battery: list[int] = field(default_factory=list)  # battery after each flown step

    @property
    def path(self) -> np.ndarray:
        """(n + 1, 2) int64: the launch cell, then the cell of every flown step."""
        return np.asarray([self.launch, *self.cells], dtype=np.int64).reshape(-1, 2)


@dataclass
class FleetResult:
    """How a fleet mission ended and what every aircraft did."""

    found: bool
    steps: int
    reason: EndReason
    discounted_reward: float
    undiscounted_reward: float
    belief: Belief
    revisions: list[MapLike]
    tracks: tuple[AircraftTrack, ...]
    rewards: np.ndarray  # (steps,) float64, the fleet's reward of each step
    observations: list[tuple[int, str, int]]  # (step, aircraft, obs) in the order they updated the belief
    events: list[SortieEvent]
    found_by: str | None = None
    leftovers: list[Any] = field(default_factory=list)
    vehicle_error: str | None = None


class FleetListener:
    """Told of everything the fleet engine does; override what you need (no-ops here)."""

    def on_start(self, start: FleetStart) -> None:
        """Before step 0."""

    def on_step(self, record: FleetStepRecord) -> None:
        """After each step."""

    def on_arrivals(self, step: int, arrivals: Sequence[Any]) -> None:
        """After the arrivals of ``step`` (only when there were some)."""

    def on_end(self, result: FleetResult) -> None:
        """Once, at the end."""


# --------------------------------------------------------------------------------------------
# The engine
# --------------------------------------------------------------------------------------------


@dataclass
class _Craft:
    """One aircraft's running state."""

    index: int
    name: str
    launch: tuple[int, int]
    swap_steps: int
    sorties_max: int | None
    phase: Phase = "ready"
    state: AgentState | None = None  # airborne state (None on the ground)
    sortie: int = 0  # sorties begun
    ground_left: int = 0
    out_cell: tuple[int, int] | None = None  # where it was last known when it went out (airborne)

    def more_sorties(self) -> bool:
        """Whether it may fly another sortie after the current one."""
        return self.sorties_max is None or self.sortie < self.sorties_max


@dataclass
class FleetEngine:
    """Steps a fleet mission by the rules (module docstring)."""

    build: FleetBuilder
    fleet: Fleet
    updater: Updater
    moves: FleetMoveSource
    vehicles: Sequence[Vehicle]
    sensor: FleetObservationSource
    mission_seed: int
    arrivals: ArrivalSource = field(default_factory=NoArrivals)
    listeners: Sequence[FleetListener] = ()
    stop: StopCheck | None = None
    vehicle_failure: VehicleFailure = "end"
    no_follow: bool = False  # deconfliction's strict rule (flown aircraft): never into a cell being left

    def run(self, first: MapLike, max_steps: int) -> FleetResult:
        """Fly the fleet from the launch on ``first`` until found, battery, ``max_steps``, a stop or a vehicle failure."""
        if max_steps < 0:
            raise PlannerConfigError(f"max_steps: must be >= 0, got {max_steps}")
        if len(self.vehicles) != self.fleet.size:
            raise PlannerConfigError(f"vehicles: {len(self.vehicles)} for a fleet of {self.fleet.size}")
        problems, policy = self._build(first)
        run = _FleetRun(self, problems, first)
        belief = self.updater.initial(problems[0])
        run.belief = belief
        self._tell("on_start", FleetStart(tuple(problems), policy, first, belief))
        current = first
        for t in range(max_steps if run.anyone_searches() else 0):
            t0 = time.perf_counter()
            rev = _newest(run.revisions, t)
            if rev.revision != current.revision:
                problems, policy = self._build(rev)
                run.problems, current = list(problems), rev
            if not run.step(t, policy, rev, t0):
                break
            got = list(self.arrivals.arrivals(t))
            run.revisions.extend(item.revision for item in got if item.revision is not None)
            if got:
                self._tell("on_arrivals", t, got)
            if self.stop is not None and self.stop.is_set():
                run.reason = "interrupted"
                break
        else:
            if not run.anyone_searches():
                run.reason = "battery"
        result = run.result()
        result.leftovers = list(self.arrivals.leftovers(max(result.steps - 1, 0)))
        self._tell("on_end", result)
        return result

    def _build(self, rev: Any) -> tuple[list[SearchProblem], FleetPolicy]:
        problems, policy = self.build(rev)
        problems = list(problems)
        if len(problems) != self.fleet.size:
            raise PlannerConfigError(f"build: {len(problems)} problems for a fleet of {self.fleet.size}")
        for i, (p, a) in enumerate(zip(problems, self.fleet.aircraft, strict=True)):
            if p.start != a.launch:
                raise PlannerConfigError(f"fleet.aircraft[{i}].launch: {a.launch} differs from its problem's {p.start}")
        return problems, policy

    def _tell(self, hook: str, *args: Any) -> None:
        for listener in self.listeners:
            getattr(listener, hook)(*args)


class _FleetRun:
    """The running state of one fleet mission (the step's phases, see the module docstring)."""

    def __init__(self, engine: FleetEngine, problems: list[SearchProblem], first: MapLike) -> None:
        self.e = engine
        self.problems = problems
        self.revisions: list[MapLike] = [first]
        shape = problems[0].shape
        visited = np.zeros(shape, dtype=bool)
        for a in engine.fleet.aircraft:
            visited[a.launch] = True
        visited.setflags(write=False)
        self.visited = visited
        self.crafts = [_Craft(i, a.name, a.launch, a.swap_steps, a.sorties) for i, a in enumerate(engine.fleet.aircraft)]
        for c in self.crafts:
            if problems[c.index].battery_terminal(self._launch_state(c)):
                c.phase = "done"  # its battery does not even cover the reserve: it never flies
        self.tracks = tuple(AircraftTrack(a.name, a.launch) for a in engine.fleet.aircraft)
        self.belief: Belief = None  # type: ignore[assignment]
        self.reason: EndReason = "max_steps"
        self.vehicle_error: str | None = None
        self.found_by: str | None = None
        self.gamma = problems[0].config.discount
        self.disc, self.discounted, self.undiscounted = 1.0, 0.0, 0.0
        self.rewards: list[float] = []
        self.observations: list[tuple[int, str, int]] = []
        self.events: list[SortieEvent] = []

    def _launch_state(self, c: _Craft) -> AgentState:
        p = self.problems[c.index]
        return AgentState(robot=c.launch, battery=p.config.battery_max, visited=self.visited, step=0)

    def anyone_searches(self) -> bool:
        """Whether an aircraft searches or will search again."""
        return any(c.phase in ("ready", "search") or (c.phase in ("return", "ground") and c.more_sorties())
                   for c in self.crafts)

    def _planning_states(self) -> list[AgentState | None]:
        out: list[AgentState | None] = []
        for c in self.crafts:
            if c.phase == "search":
                assert c.state is not None
                out.append(replace(c.state, visited=self.visited))
            elif c.phase == "ready":
                out.append(self._launch_state(c))
            else:
                out.append(None)
        return out

    def _requests(self, states: list[AgentState | None], decisions: list[Decision | None]) -> list[Request]:
        reqs: list[Request] = []
        for c in self.crafts:
            d = decisions[c.index]
            if c.phase == "search" and d is not None:
                st = c.state
                assert st is not None
                reqs.append(Request(c.index, st.robot, self._within_reserve(c, st, d.action), "search"))
            elif c.phase == "ready" and d is not None:
                st = states[c.index]
                assert st is not None
                reqs.append(Request(c.index, None, self._within_reserve(c, st, d.action), "launch", pad=c.launch))
            elif c.phase == "return":
                st = c.state
                assert st is not None
                p = self.problems[c.index]
                moves = home_moves(st.robot, c.launch)
                slack = st.battery - int(p.home_distance[st.robot]) - p.config.home_margin
                reqs.append(Request(c.index, st.robot, moves[0] if moves else 4, "return", pad=c.launch, slack=slack))
        return reqs

    def _within_reserve(self, c: _Craft, st: AgentState, action: int) -> int:
        """``action``, unless it would leave less battery than the way home and the return reserve: then home.

        With ``home_margin >= 1`` (every preset) a searching aircraft's move never does (the sortie
        ends first), so this binds only for ``home_margin`` 0; the way home keeps the battery beyond
        the distance unchanged, so what is left for holds on the way home is at least the reserve.
        """
        p = self.problems[c.index]
        cell = p.move(st.robot, action)
        if st.battery - p.config.battery_cost >= int(p.home_distance[cell]) + self.e.fleet.reserve:
            return int(action)
        moves = home_moves(st.robot, c.launch)
        return moves[0] if moves else 4

    def step(self, t: int, policy: FleetPolicy, rev: MapLike, t0: float) -> bool:
        """One step of the fleet; False when the mission ends with it."""
        events: list[SortieEvent] = []
        for c in self.crafts:
            if c.phase == "ground":
                if c.ground_left > 0:
                    c.ground_left -= 1
                elif c.more_sorties():
                    c.phase = "ready"
                    events.append(SortieEvent(t, c.name, "ready", c.sortie + 1, self.problems[c.index].config.battery_max))
        states = self._planning_states()
        t_plan = time.perf_counter()
        decisions = self.e.moves.decide(t, states, self.belief, policy, rev)
        t_move = time.perf_counter()
        resolved = resolve(self.problems[0].shape, self._requests(states, decisions), blocked=self._blocked(),
                           strict=self.e.no_follow)
        flown = self._fly(t, states, resolved, events)
        if flown is None:
            return False
        steps, waiting = self._book(t, states, decisions, resolved, flown, events)
        reward = float(sum(s.advance.reward for s in steps))
        self.undiscounted += reward
        self.discounted += self.disc * reward
        self.disc *= self.gamma
        self.rewards.append(reward)
        self.events.extend(events)
        if self.e.listeners:
            t_end = time.perf_counter()
            timing = {"plan_ms": (t_move - t_plan) * 1e3, "update_ms": (t_end - t_move) * 1e3,
                      "step_ms": (t_end - t0) * 1e3}
            self.e._tell("on_step", FleetStepRecord(t, tuple(steps), tuple(waiting), tuple(events), self.belief,
                                                    reward, self.found_by, tuple(self.problems), timing))
        if self.found_by is not None:
            self.reason = "found"
            return False
        if not self.anyone_searches():
            self.reason = self._end_reason()
            return False
        return True

    def _blocked(self) -> dict[tuple[int, int], int]:
        """Cells kept for one aircraft this step (nobody else may enter): where each aircraft out of the search
        was last known, and the launch cell of an aircraft not in the grid whose vehicle ``occupies_pad``
        (it hovers there: flown; it may still launch from it, also in place)."""
        out: dict[tuple[int, int], int] = {}
        for c in self.crafts:
            if c.phase == "out" and c.out_cell is not None:
                out[c.out_cell] = c.index
            elif c.phase in ("ready", "ground", "done") and getattr(self.e.vehicles[c.index], "occupies_pad", False):
                out.setdefault(c.launch, c.index)
        return out

    def _end_reason(self) -> EndReason:
        """Why a mission nobody searches any more ends: battery, or (aircraft out) a stop or the vehicles."""
        if not any(c.phase == "out" for c in self.crafts):
            return "battery"
        if self.e.stop is not None and self.e.stop.is_set():
            return "interrupted"
        return "vehicle" if all(c.phase == "out" for c in self.crafts) else "battery"

    def _fly(self, t: int, states: list[AgentState | None], resolved: dict[int, Resolved],
             events: list[SortieEvent]) -> dict[int, int] | None:
        """Each vehicle flies its commanded move; the action that reached its cell, by aircraft (None: failure)."""
        jobs = []
        for i, res in sorted(resolved.items()):
            if res.action is None:
                continue
            c = self.crafts[i]
            state = c.state if c.phase in ("search", "return") else states[i]
            assert state is not None
            jobs.append((i, state, res.action))
        dones = self._execute(t, jobs)
        out: dict[int, int] = {}
        for (i, state, action), done in zip(jobs, dones, strict=True):
            c, p = self.crafts[i], self.problems[i]
            moved = _moved(p, state, action, done.cell)
            if moved is None:
                self.vehicle_error = done.reason or f"step {t}: {c.name}: cell {done.cell} is not one move from {state.robot}"
                stopped = self.e.stop is not None and self.e.stop.is_set()
                if self.e.vehicle_failure == "end" or stopped:  # a stop ends the mission, it takes nobody out
                    self.reason = "interrupted" if self.e.vehicle_failure == "out" else "vehicle"
                    return None
                self._take_out(c, t, state, events)
                continue
            out[i] = moved
        return out

    def _execute(self, t: int, jobs: list[tuple[int, AgentState, int]]) -> list[Any]:
        """The vehicles' ``execute`` of the step's moves: at once when every one of them is ``concurrent``."""
        vehicles = self.e.vehicles
        if len(jobs) > 1 and all(getattr(vehicles[i], "concurrent", False) for i, _, _ in jobs):
            with ThreadPoolExecutor(max_workers=len(jobs), thread_name_prefix="fleet-leg") as pool:
                futures = [pool.submit(vehicles[i].execute, t, st, a, self.problems[i]) for i, st, a in jobs]
                return [f.result() for f in futures]
        return [vehicles[i].execute(t, st, a, self.problems[i]) for i, st, a in jobs]

    def _take_out(self, c: _Craft, t: int, state: AgentState, events: list[SortieEvent]) -> None:
        """Aircraft ``c`` leaves the search (its vehicle failed): no more moves, its last known cell kept occupied."""
        airborne = c.phase in ("search", "return")
        hovering = airborne or getattr(self.e.vehicles[c.index], "occupies_pad", False)
        c.out_cell = state.robot if hovering else None  # on the ground (about to launch): in no cell
        c.phase = "out"
        c.state = None
        events.append(SortieEvent(t, c.name, "out", c.sortie if airborne else c.sortie + 1, int(state.battery)))

    def _book(self, t: int, states: list[AgentState | None], decisions: list[Decision | None],
              resolved: dict[int, Resolved], flown: dict[int, int],
              events: list[SortieEvent]) -> tuple[list[AircraftStep], list[str]]:
        """Book every flown move in the fleet's order: visited cells, observation, belief, reward, sorties."""
        steps: list[AircraftStep] = []
        waiting = [self.crafts[i].name for i, r in sorted(resolved.items()) if r.action is None]
        for i in sorted(flown):
            c, p, res = self.crafts[i], self.problems[i], resolved[i]
            role = "launch" if c.phase == "ready" else c.phase
            if role == "launch":
                c.sortie += 1
                c.phase = "search"
                c.state = states[i]
                self.tracks[i].sorties.append([t, None])
                events.append(SortieEvent(t, c.name, "launched", c.sortie, p.config.battery_max))
            assert c.state is not None
            before = replace(c.state, visited=self.visited)
            nxt = p.transition(before, flown[i])
            self.visited = nxt.visited
            obs = self.e.sensor.observe(t, i, nxt, p)
            self.belief = self.e.updater.update(self.belief, nxt, flown[i], obs,
                                                seed=step_seed(self.e.mission_seed, t, stream("belief", i)))
            found = int(obs) == int(Obs.FOUND)
            adv = Advance(nxt, self.belief, int(obs), p.step_reward(before, nxt, found=found), found,
                          found or p.battery_terminal(nxt))
            if found and self.found_by is None:
                self.found_by = c.name
            d = decisions[i]
            requested = d.action if d is not None else (home_moves(before.robot, c.launch) or [4])[0]
            steps.append(AircraftStep(i, c.name, role, c.sortie, before, d, requested, int(res.action or 0),
                                      flown[i], adv, res.held, res.displaced))
            self._track(i, t, nxt, flown[i], obs)
            c.state = nxt
            self._sortie_end(c, t, nxt, adv, events)
        return steps, waiting

    def _track(self, i: int, t: int, nxt: AgentState, moved: int, obs: int) -> None:
        tr = self.tracks[i]
        tr.steps.append(t)
        tr.cells.append(nxt.robot)
        tr.actions.append(int(moved))
        tr.observations.append(int(obs))
        tr.battery.append(int(nxt.battery))
        self.observations.append((t, tr.name, int(obs)))

    def _sortie_end(self, c: _Craft, t: int, nxt: AgentState, adv: Advance, events: list[SortieEvent]) -> None:
        """Turn home at the reserve; land at the launch cell (then swap, or done)."""
        if c.phase == "search" and adv.terminal and not adv.found:
            c.phase = "return"
            events.append(SortieEvent(t, c.name, "return", c.sortie, int(nxt.battery)))
        if c.phase == "return" and nxt.robot == c.launch:
            c.phase = "ground" if c.more_sorties() else "done"
            c.ground_left = c.swap_steps
            c.state = None
            self.tracks[c.index].sorties[-1][1] = t
            events.append(SortieEvent(t, c.name, "landed", c.sortie, int(nxt.battery)))

    def result(self) -> FleetResult:
        return FleetResult(
            found=self.reason == "found", steps=len(self.rewards), reason=self.reason,
            discounted_reward=float(self.discounted), undiscounted_reward=float(self.undiscounted),
            belief=self.belief, revisions=self.revisions, tracks=self.tracks,
            rewards=np.asarray(self.rewards, dtype=np.float64), observations=self.observations,
            events=self.events, found_by=self.found_by, vehicle_error=self.vehicle_error,
        )
