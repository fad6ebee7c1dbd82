"""The one engine: a new observation source and a new vehicle plug in without touching the loop."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.belief import BayesUpdater
from planner.config import SearchConfig
from planner.engine import (
    Arrival,
    Engine,
    Executed,
    FixedMap,
    GridVehicle,
    Listener,
    PolicyMoves,
    SimulatedSensor,
    StepRecord,
)
from planner.model import AgentState, Obs, SearchProblem
from planner.seeding import rng_for, step_seed
from planner.simulate import run_episode


class Scripted:
    """A policy that flies a fixed list of actions."""

    def __init__(self, actions: list[int]) -> None:
        self.actions = actions

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict]:
        return self.actions[state.step], {}


class DetectorAt:
    """An observation source defined here: a noiseless detector of a person at ``cell`` (found, or the direction)."""

    def __init__(self, cell: tuple[int, int]) -> None:
        self.cell = cell
        self.asked: list[int] = []

    def observe(self, step: int, state: AgentState, problem: SearchProblem) -> int:
        self.asked.append(step)
        dr, dc = self.cell[0] - state.robot[0], self.cell[1] - state.robot[1]
        if dr == dc == 0:
            return int(Obs.FOUND)
        if abs(dr) + abs(dc) > problem.config.d_obs:
            return int(Obs.NONE)
        if abs(dr) >= abs(dc):
            return int(Obs.SOUTH if dr > 0 else Obs.NORTH)
        return int(Obs.EAST if dc > 0 else Obs.WEST)


class Steps(Listener):
    def __init__(self) -> None:
        self.records: list[StepRecord] = []
        self.ended = None

    def on_step(self, record: StepRecord) -> None:
        self.records.append(record)

    def on_end(self, result) -> None:  # noqa: ANN001
        self.ended = result


def _problem(cfg: SearchConfig | None = None) -> SearchProblem:
    reward = np.arange(12, dtype=float).reshape(3, 4)
    return SearchProblem(reward, (0, 0), cfg or SearchConfig(max_steps=10))


def test_an_observation_source_from_the_test_drives_the_engine():
    problem = _problem()
    sensor = DetectorAt((1, 2))
    listener = Steps()
    engine = Engine(build=lambda _rev: (problem, Scripted([3, 3, 1, 3])), updater=BayesUpdater(),
                    moves=PolicyMoves(0), vehicle=GridVehicle(), sensor=sensor, mission_seed=0, listeners=[listener])
    res = engine.run(FixedMap(), 10)
    # east, east, south: onto (1, 2) where the detector fires; the mission ends there.
    assert res.found and res.reason == "found" and res.steps == 3 and sensor.asked == [0, 1, 2]
    assert [tuple(c) for c in res.path] == [(0, 0), (0, 1), (0, 2), (1, 2)]
    cfg = problem.config
    # The rewards by hand: r_time + the new cell's operator reward (+ r_target on the last).
    want = [cfg.r_time + 1.0, cfg.r_time + 2.0, cfg.r_time + 6.0 + cfg.r_target]
    assert res.rewards.tolist() == want
    assert res.discounted_reward == want[0] + cfg.discount * want[1] + cfg.discount ** 2 * want[2]
    # The belief was updated with the detector's observations, by hand: "none" on (0, 1) rules out it and its
    # neighbours (z_neg = 0); "south" on (0, 2) leaves (1, 2) with z_true and (0, 3) with z_prox: 0.8 : 0.1.
    assert [r.advance.obs for r in listener.records] == [int(Obs.NONE), int(Obs.SOUTH), int(Obs.FOUND)]
    after_two = listener.records[1].advance.belief.probabilities()
    assert np.isclose(after_two[1, 2], 8 / 9) and np.isclose(after_two[0, 3], 1 / 9)
    assert np.isclose(after_two.sum(), 1.0) and np.isclose(after_two[1, 2] + after_two[0, 3], 1.0)
    assert listener.ended is res


class Drifting:
    """A vehicle that lands one cell south of where it was sent on step 1, and times out on step 2."""

    def execute(self, step: int, state: AgentState, action: int, problem: SearchProblem) -> Executed:
        if step == 1:
            return Executed((state.robot[0] + 1, state.robot[1]))
        if step == 2:
            return Executed(None, "vehicle: no position within 5 s")
        return Executed(problem.move(state.robot, action))


def test_a_vehicle_that_goes_elsewhere_or_times_out():
    problem = _problem()
    listener = Steps()
    engine = Engine(build=lambda _rev: (problem, Scripted([3, 3, 3, 3])), updater=BayesUpdater(),
                    moves=PolicyMoves(0), vehicle=Drifting(), sensor=DetectorAt((2, 3)), mission_seed=0,
                    listeners=[listener])
    res = engine.run(FixedMap(), 10)
    # Step 0 east as told; step 1 the vehicle went south: the state follows where it actually got.
    assert [r.moved for r in listener.records] == [3, 1]
    assert [r.decision.action for r in listener.records] == [3, 3]
    assert res.steps == 2 and res.reason == "vehicle" and res.vehicle_error == "vehicle: no position within 5 s"
    assert res.state.robot == (1, 1)


def test_run_episode_is_the_engine_with_the_simulated_parts():
    problem = _problem()
    a = run_episode(problem, Scripted([3] * 10), BayesUpdater(), (2, 3), seed=4)
    engine = Engine(build=lambda _rev: (problem, Scripted([3] * 10)), updater=BayesUpdater(), moves=PolicyMoves(4),
                    vehicle=GridVehicle(), sensor=SimulatedSensor((2, 3), 4), mission_seed=4)
    b = engine.run(FixedMap(), problem.config.max_steps)
    assert a.discounted_reward == b.discounted_reward and a.path.tolist() == b.path.tolist()
    assert a.observations.tolist() == b.observations.tolist()


class Revisions:
    """Arrivals from the test: a new map during step 1 (applies from step 2)."""

    def __init__(self, rev) -> None:  # noqa: ANN001
        self.rev = rev

    def arrivals(self, step: int):  # noqa: ANN201
        return [Arrival("operator said so", self.rev)] if step == 1 else []

    def leftovers(self, step: int):  # noqa: ANN201
        return [Arrival("too late")]


def test_a_revision_takes_effect_from_its_step_and_rebuilds_the_policy():
    built = []
    maps = {0: np.zeros((3, 4)), 1: np.full((3, 4), 5.0)}

    def build(rev):  # noqa: ANN001, ANN202
        built.append(rev.revision)
        return SearchProblem(maps[rev.revision], (0, 0), SearchConfig(max_steps=10)), Scripted([3, 1, 3, 1, 2])

    listener = Steps()
    engine = Engine(build=build, updater=BayesUpdater(), moves=PolicyMoves(0), vehicle=GridVehicle(),
                    sensor=DetectorAt((2, 3)), mission_seed=0, arrivals=Revisions(FixedMap(1, 2)),
                    listeners=[listener])
    res = engine.run(FixedMap(0, 0), 5)
    assert built == [0, 1]
    assert [r.decision.map_revision for r in listener.records] == [0, 0, 1, 1, 1]
    r_time = SearchConfig().r_time
    assert res.rewards.tolist() == [r_time, r_time, r_time + 5.0, r_time + 5.0, r_time + 5.0]
    assert [a.payload for a in res.leftovers] == ["too late"]


@settings(max_examples=40, deadline=None)
@given(rows=st.integers(2, 6), cols=st.integers(2, 6), seed=st.integers(0, 10_000),
       actions=st.lists(st.integers(0, 4), min_size=1, max_size=25), battery=st.integers(3, 40))
def test_the_engine_follows_the_pomdp_step_by_step(rows, cols, seed, actions, battery):
    """Against an independent loop over ``SearchProblem.step`` (the true POMDP, with the target known)."""
    rng = np.random.default_rng(seed)
    reward = rng.normal(size=(rows, cols))
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    target = (int(rng.integers(rows)), int(rng.integers(cols)))
    cfg = SearchConfig(max_steps=len(actions), battery_max=battery)
    problem = SearchProblem(reward, start, cfg)
    engine = Engine(build=lambda _rev: (problem, Scripted(actions)), updater=BayesUpdater(), moves=PolicyMoves(seed),
                    vehicle=GridVehicle(), sensor=SimulatedSensor(target, seed), mission_seed=seed)
    res = engine.run(FixedMap(), len(actions))
    # The reference: the POMDP's own step, terminal rules and discount, written out here.
    state, belief, up = problem.initial_state(), None, BayesUpdater()
    belief = up.initial(problem)
    rewards, total, disc, reason = [], 0.0, 1.0, "max_steps"
    if problem.battery_terminal(state):
        reason, actions = "battery", []
    for t, a in enumerate(actions):
        out = problem.step(state, target, a, rng_for(seed, t, "observe"))
        belief = up.update(belief, out.state, a, out.obs, seed=step_seed(seed, t, "belief"))
        rewards.append(out.reward)
        total += disc * out.reward
        disc *= cfg.discount
        state = out.state
        if out.found:
            reason = "found"
            break
        if out.terminal:
            reason = "battery"
            break
    assert res.rewards.tolist() == rewards and res.discounted_reward == total and res.reason == reason
    assert res.state.robot == state.robot and res.state.battery == state.battery
    assert np.array_equal(res.belief.probabilities(), belief.probabilities())
