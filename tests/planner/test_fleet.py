"""The fleet layer of the engine: K = 1 is the single-aircraft mission; hand-worked fleet steps; properties."""

from __future__ import annotations

import numpy as np
import pytest
from _fleet_helpers import RandomMoves, Records, Scripted
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner import make_policy, make_problem, make_updater
from planner.belief import BayesUpdater
from planner.config import SearchConfig
from planner.errors import PlannerConfigError
from planner.fleet import fleet_from, identical_fleet, minutes_of_steps, steps_of_minutes
from planner.fleet.deconflict import Request, home_moves, resolve
from planner.fleet.episode import fleet_problems, run_fleet_episode
from planner.fleet.planners import IndependentFleet
from planner.fleet.registry import build_fleet_policy
from planner.model import AgentState, Obs
from planner.presets import settings_for
from planner.simulate import run_episode


def _single_vs_fleet(reward: np.ndarray, start: tuple[int, int], target: tuple[int, int], name: str, seed: int,
                     overrides: dict) -> None:
    s = settings_for("default", overrides)
    p = make_problem(reward, start, overrides=overrides)
    ep = run_episode(p, make_policy(name, p, settings=s), make_updater(settings=s), target, seed=seed)
    fleet = identical_fleet(1, start, p.config.battery_max)
    probs = fleet_problems(reward, fleet, p.config)
    assert probs[0].config == p.config
    res = run_fleet_episode(probs, build_fleet_policy(name, probs, s), make_updater(settings=s), fleet, target,
                            seed=seed)
    tr = res.tracks[0]
    assert (res.steps, res.reason, res.found) == (ep.steps, ep.end_reason, ep.found)
    assert np.array_equal(tr.path, ep.path)
    assert np.array_equal(np.asarray(tr.actions, dtype=np.int64), ep.actions)
    assert np.array_equal(np.asarray(tr.observations, dtype=np.int64), ep.observations)
    assert np.array_equal(res.rewards, ep.rewards)  # bit for bit
    assert res.discounted_reward == ep.discounted_reward


@pytest.mark.parametrize("name", ["pomcp", "greedy", "lawnmower", "fleet_pomcp", "independent", "fleet_greedy",
                                  "fleet_wedges"])
def test_one_aircraft_is_the_single_aircraft_mission(name: str) -> None:
    single = {"fleet_pomcp": "pomcp", "independent": "pomcp", "fleet_greedy": "greedy", "fleet_wedges": "pomcp"}.get(
        name, name)
    rng = np.random.default_rng(3)
    reward = rng.random((14, 16))
    over = {"battery_max": 80, "max_steps": 120, "tree_queries": 200}
    for seed, target in ((1, (10, 12)), (2, (4, 3))):
        s = settings_for("default", over)
        p = make_problem(reward, (2, 2), overrides=over)
        ep = run_episode(p, make_policy(single, p, settings=s), make_updater(settings=s), target, seed=seed)
        fleet = identical_fleet(1, (2, 2), 80)
        probs = fleet_problems(reward, fleet, p.config)
        res = run_fleet_episode(probs, build_fleet_policy(name, probs, s), make_updater(settings=s), fleet, target,
                                seed=seed)
        assert np.array_equal(res.tracks[0].path, ep.path)
        assert np.array_equal(res.rewards, ep.rewards)
        assert (res.steps, res.reason) == (ep.steps, ep.end_reason)


def test_one_aircraft_particle_belief_paper_preset() -> None:
    rng = np.random.default_rng(5)
    reward = rng.random((10, 10))
    over = {"battery_max": 40, "max_steps": 60, "tree_queries": 150, "n_particles": 500}
    s = settings_for("paper", over)
    p = make_problem(reward, (0, 0), preset="paper", overrides=over)
    ep = run_episode(p, make_policy("pomcp", p, settings=s), make_updater(settings=s), (7, 6), seed=11)
    fleet = identical_fleet(1, (0, 0), 40)
    probs = fleet_problems(reward, fleet, p.config)
    res = run_fleet_episode(probs, build_fleet_policy("pomcp", probs, s), make_updater(settings=s), fleet, (7, 6),
                            seed=11)
    assert np.array_equal(res.tracks[0].path, ep.path) and np.array_equal(res.rewards, ep.rewards)


# --- hand-worked deconfliction --------------------------------------------------------------------


def test_two_searchers_asking_for_one_cell_first_in_order_wins() -> None:
    out = resolve((5, 5), [Request(0, (2, 1), 3, "search"), Request(1, (2, 3), 2, "search")])
    assert out[0].cell == (2, 2) and out[0].action == 3 and not out[0].held
    assert out[1].cell == (2, 3) and out[1].action == 4 and out[1].held  # holds its cell


def test_a_cell_of_an_aircraft_not_yet_moved_is_taken_and_no_swap() -> None:
    # 0 wants 1's cell; 1 moves away (east) but had not moved when 0 was resolved: 0 holds
    out = resolve((5, 5), [Request(0, (2, 1), 3, "search"), Request(1, (2, 2), 3, "search")])
    assert out[0].cell == (2, 1) and out[0].held
    assert out[1].cell == (2, 3) and not out[1].held
    # two aircraft asking to swap cells: both hold
    out = resolve((5, 5), [Request(0, (2, 1), 3, "search"), Request(1, (2, 2), 2, "search")])
    assert out[0].cell == (2, 1) and out[1].cell == (2, 2)


def test_returning_aircraft_pushes_a_searcher_off_its_way_home() -> None:
    # aircraft 1 at (2, 2) going home to (2, 0); searcher 0 sits at (2, 1) and asks to stay
    reqs = [Request(0, (2, 1), 4, "search"), Request(1, (2, 2), 2, "return", pad=(2, 0), slack=0)]
    out = resolve((5, 5), reqs)
    assert out[1].cell == (2, 1) and not out[1].held
    assert out[0].displaced and out[0].cell != (2, 1) and out[0].cell != (2, 2)
    assert out[0].cell == (1, 1) and out[0].action == 0  # the first free move in action order: north


def test_returning_aircraft_takes_its_other_shortest_move_before_pushing() -> None:
    assert home_moves((3, 3), (0, 1)) == [0, 2]  # 3 rows and 2 columns away: rows first
    reqs = [Request(0, (2, 3), 4, "search"), Request(1, (3, 3), 0, "return", pad=(0, 1), slack=2)]
    out = resolve((5, 5), reqs)
    assert out[1].cell == (3, 2) and out[1].held and out[0].cell == (2, 3) and not out[0].displaced


def test_launch_waits_on_the_ground_when_its_cell_is_claimed() -> None:
    reqs = [Request(0, (1, 0), 0, "search"), Request(1, None, 3, "launch", pad=(0, 0)),
            Request(2, None, 4, "launch", pad=(0, 0)), Request(3, None, 1, "launch", pad=(0, 0))]
    out = resolve((4, 4), reqs)
    assert out[0].cell == (0, 0)  # over the pad: airborne there
    assert out[1].cell == (0, 1) and out[1].action == 3
    assert out[2].action is None and out[2].held  # asked to hover over the pad, which 0 claimed: waits
    assert out[3].cell == (1, 0)  # the cell 0 left: free (it comes from the ground, no swap)


# --- hand-worked fleet steps ----------------------------------------------------------------------


def test_order_of_observations_updates_the_one_belief_in_fleet_order() -> None:
    reward = np.zeros((5, 5))
    cfg = SearchConfig(battery_max=30, max_steps=1)
    fleet = fleet_from({"aircraft": [{"name": "a", "launch": (0, 0), "endurance_steps": 30},
                                     {"name": "b", "launch": (4, 4), "endurance_steps": 30}]})
    probs = fleet_problems(reward, fleet, cfg)
    rec = Records()
    res = run_fleet_episode(probs, IndependentFleet([Scripted([3]), Scripted([0])]), BayesUpdater(), fleet, (1, 2),
                            seed=4, listeners=[rec])
    (step,) = rec.steps
    assert step.order == ("a", "b")
    a, b = step.aircraft
    assert a.advance.state.robot == (0, 1) and b.advance.state.robot == (3, 4)
    assert a.advance.obs == int(Obs.SOUTH) or a.advance.obs in (int(Obs.EAST), int(Obs.WEST), int(Obs.NONE))
    assert b.advance.obs == int(Obs.NONE)  # (3, 4) is 3 from the target: out of range
    # by hand: uniform prior, times P(obs_a | (0, 1)), times P(none | (3, 4)), normalised
    w = np.ones((5, 5)) * probs[0].observation_likelihood((0, 1), a.advance.obs)
    w = w * probs[1].observation_likelihood((3, 4), int(Obs.NONE))
    assert np.allclose(res.belief.probabilities(), w / w.sum(), rtol=0, atol=1e-15)
    assert np.allclose(a.advance.belief.probabilities(), (lambda v: v / v.sum())(
        np.ones((5, 5)) * probs[0].observation_likelihood((0, 1), a.advance.obs)))
    assert res.observations == [(0, "a", a.advance.obs), (0, "b", int(Obs.NONE))]
    # the reward of the step is both aircraft's: r_time each (zero map)
    assert res.rewards.tolist() == [-2.0]


def test_sortie_end_return_swap_and_relaunch_timing() -> None:
    # launch (0, 0), 6 steps of battery, margin 1, reserve 0 (one aircraft), swap 2 steps, two sorties; flies east
    reward = np.zeros((3, 12))
    cfg = SearchConfig(battery_max=6, max_steps=50)
    fleet = fleet_from({"aircraft": [{"name": "a", "launch": (0, 0), "endurance_steps": 6, "swap_steps": 2,
                                      "sorties": 2}]})
    probs = fleet_problems(reward, fleet, cfg)
    rec = Records()
    res = run_fleet_episode(probs, IndependentFleet([Scripted([3] * 10)]), BayesUpdater(), fleet, (2, 11), seed=1,
                            listeners=[rec])
    tr = res.tracks[0]
    # steps 0-2 east to (0, 3): battery 3, distance 3: 3 - 3 <= 1, the way home; 3-5 home; landed at 5;
    # on the ground at 6 and 7; launched at 8; terminal again at 10 with no battery left to fly: the mission ends
    assert tr.steps == [0, 1, 2, 3, 4, 5, 8, 9, 10]
    assert tr.cells == [(0, 1), (0, 2), (0, 3), (0, 2), (0, 1), (0, 0), (0, 1), (0, 2), (0, 3)]
    assert tr.battery == [5, 4, 3, 2, 1, 0, 5, 4, 3]
    assert tr.sorties == [[0, 5], [8, None]]
    kinds = [(e.step, e.kind, e.sortie) for e in res.events]
    assert kinds == [(0, "launched", 1), (2, "return", 1), (5, "landed", 1), (8, "ready", 2), (8, "launched", 2),
                     (10, "return", 2)]
    assert (res.steps, res.reason) == (11, "battery")
    assert [r.aircraft[0].role if r.aircraft else None for r in rec.steps] == [
        "launch", "search", "search", "return", "return", "return", None, None, "launch", "search", "search"]
    assert res.rewards.tolist() == [-1.0] * 6 + [0.0, 0.0] + [-1.0] * 3


def test_swap_zero_relaunches_the_next_step() -> None:
    reward = np.zeros((2, 6))
    fleet = fleet_from({"aircraft": [{"name": "a", "launch": (0, 0), "endurance_steps": 4, "sorties": None}]})
    probs = fleet_problems(reward, fleet, SearchConfig(battery_max=4, max_steps=9))
    res = run_fleet_episode(probs, IndependentFleet([Scripted([3] * 9)]), BayesUpdater(), fleet, (1, 5), seed=1)
    # east to (0, 2) (battery 2, distance 2: home), back at 3, 4; landed 4, launched 5, ... the clock stops at 9
    assert res.tracks[0].sorties == [[0, 3], [4, 7], [8, None]]
    assert res.reason == "max_steps" and res.steps == 9


def test_bad_fleets_name_the_field() -> None:
    with pytest.raises(PlannerConfigError, match=r"^fleet\.aircraft\.0\.endurance_steps"):
        fleet_from({"aircraft": [{"name": "a", "launch": (0, 0), "endurance_steps": 0}]})
    with pytest.raises(PlannerConfigError, match=r"^fleet\.aircraft: "):
        fleet_from({"aircraft": [{"name": "a", "launch": (0, 0), "endurance_steps": 3},
                                 {"name": "a", "launch": (0, 0), "endurance_steps": 3}]})
    with pytest.raises(PlannerConfigError, match=r"^fleet\.aircraft\[0\]\.launch"):
        fleet_problems(np.zeros((3, 3)), identical_fleet(1, (5, 0), 3), SearchConfig())
    with pytest.raises(PlannerConfigError, match=r"^aircraft"):
        identical_fleet(0, (0, 0), 3)


def test_minutes_and_steps() -> None:
    # 25 min at 5 m/s over 77 m cells: 7500 m / 77 m = 97.4 -> 97 steps; 97 steps are 24.9 min
    assert steps_of_minutes(25, 77.0, 5.0) == 97
    assert minutes_of_steps(97, 77.0, 5.0) == pytest.approx(97 * 77 / 5 / 60)
    with pytest.raises(PlannerConfigError, match=r"^endurance_min"):
        steps_of_minutes(-1, 77.0, 5.0, where="endurance_min")


# --- properties over random small grids and fleets -----------------------------------------------


@st.composite
def fleets(draw: st.DrawFn) -> tuple:
    rows, cols = draw(st.integers(2, 6)), draw(st.integers(2, 6))
    k = draw(st.integers(1, 4))
    same = draw(st.booleans())
    first = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    aircraft = []
    for i in range(k):
        launch = first if same else (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
        aircraft.append({"name": f"u{i}", "launch": launch, "endurance_steps": draw(st.integers(1, 16)),
                         "swap_steps": draw(st.integers(0, 3)), "sorties": draw(st.sampled_from([1, 2, 3, None]))})
    target = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    return (rows, cols), fleet_from({"aircraft": aircraft, "return_reserve": draw(st.sampled_from([None, k - 1, k]))}), \
        target, draw(st.integers(0, 2**31)), draw(st.integers(0, 1))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fleets())
def test_never_two_aircraft_in_one_cell_and_none_strands(case: tuple) -> None:
    shape, fleet, target, seed, margin = case
    cfg = SearchConfig(battery_max=16, max_steps=40, home_margin=margin)
    probs = fleet_problems(np.zeros(shape), fleet, cfg)
    rec = Records()
    res = run_fleet_episode(probs, IndependentFleet([RandomMoves() for _ in fleet.aircraft]), BayesUpdater(), fleet,
                            target, seed=seed, listeners=[rec])
    airborne: dict[str, tuple[int, int]] = {}
    for step in rec.steps:
        landed = {e.aircraft for e in step.events if e.kind == "landed"}
        cells = [a.advance.state.robot for a in step.aircraft if a.name not in landed]
        assert len(set(cells)) == len(cells), f"step {step.step}: {cells}"
        for a in step.aircraft:
            st_after = a.advance.state
            home = fleet.aircraft[a.index].launch
            dist = abs(st_after.robot[0] - home[0]) + abs(st_after.robot[1] - home[1])
            assert st_after.battery >= dist, f"step {step.step}: {a.name} strands ({st_after.battery} < {dist})"
            if a.role != "launch":  # an airborne aircraft moves one cell at most from where it was
                prev = airborne[a.name]
                assert abs(prev[0] - st_after.robot[0]) + abs(prev[1] - st_after.robot[1]) <= 1
            airborne[a.name] = st_after.robot
        for e in step.events:
            if e.kind == "landed":
                airborne.pop(e.aircraft)
        # every aircraft in the air at the start of this step flew in it
        assert set(airborne) <= {a.name for a in step.aircraft}
    for tr in res.tracks:  # every finished sortie ends at its launch cell
        for _launch, land_step in tr.sorties:
            if land_step is not None:
                assert tr.cells[tr.steps.index(land_step)] == tr.launch


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 7), st.integers(2, 7), st.integers(0, 2**31), st.integers(1, 30), st.data())
def test_one_aircraft_equals_the_single_engine_step_for_step(rows: int, cols: int, seed: int, battery: int,
                                                             data: st.DataObject) -> None:
    start = (data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1)))
    target = (data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1)))
    reward = np.random.default_rng(seed).normal(size=(rows, cols))
    name = data.draw(st.sampled_from(["greedy", "lawnmower"]))
    _single_vs_fleet(reward, start, target, name, seed, {"battery_max": battery, "max_steps": 40})


class Spy:
    """Records what it was asked with and answers a fixed action."""

    def __init__(self, action: int) -> None:
        self.action = action
        self.asked: list[tuple[AgentState, np.ndarray]] = []

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict]:
        self.asked.append((state, np.array(belief.probabilities())))  # type: ignore[attr-defined]
        return self.action, {}


@pytest.mark.parametrize("horizon", [1, 3])
def test_sequential_allocation_conditions_on_the_commitments_before(horizon: int) -> None:
    from planner.belief import uniform_belief
    from planner.fleet.planners import SequentialFleet

    cfg = SearchConfig(battery_max=30, d_obs=1)
    fleet = identical_fleet(3, (2, 2), 30)
    probs = fleet_problems(np.zeros((6, 6)), fleet, cfg)
    spies = [Spy(3), Spy(1), Spy(0)]
    follower = Scripted([3] * 10)  # the continuation flies east
    seq = SequentialFleet(spies, probs, horizon, [follower] * 3)
    b = uniform_belief(probs[0])
    states = [p.initial_state() for p in probs]
    out = seq.plan_fleet(states, b, seeds=[1, 2, 3])
    assert [a for a, _ in out] == [3, 1, 0]
    # aircraft 0 saw the belief itself; aircraft 1 the belief after "none" on 0's committed cells
    assert np.array_equal(spies[0].asked[0][1], b.probabilities())
    cells0 = [(2, 3), (2, 4), (2, 5)][:horizon]  # its move east, then the follower's east moves
    w = np.ones((6, 6))
    for c in cells0:
        w *= probs[0].observation_likelihood(c, int(Obs.NONE))
    assert np.allclose(spies[1].asked[0][1], w / w.sum(), rtol=0, atol=1e-15)
    assert all(spies[1].asked[0][0].visited[c] for c in cells0)
    # aircraft 2 also sees 1's commitment: south to (3, 2), then east
    cells1 = [(3, 2), (3, 3), (3, 4)][:horizon]
    for c in cells1:
        w *= probs[1].observation_likelihood(c, int(Obs.NONE))
    assert np.allclose(spies[2].asked[0][1], w / w.sum(), rtol=0, atol=1e-15)
    assert out[2][1]["conditioned_on"] == [list(c) for c in cells0 + cells1]
    assert not states[0].visited[2, 3]  # the fleet's own state is not touched


def test_revisions_rebuild_every_aircraft_and_a_vehicle_failure_ends_the_mission() -> None:
    from dataclasses import dataclass

    from planner.engine import Arrival, Executed, FixedMap, GridVehicle
    from planner.fleet.engine import FleetEngine, FleetPolicyMoves, SimulatedFleetSensor

    @dataclass(frozen=True)
    class Rev:
        revision: int
        applies_from_step: int

    class OneRevisionAt2:
        def arrivals(self, step: int) -> list:
            return [Arrival("input", Rev(1, 3))] if step == 2 else []

        def leftovers(self, step: int) -> list:
            return []

    class FailsAt(GridVehicle):
        def __init__(self, step: int) -> None:
            self.step = step

        def execute(self, step, state, action, problem):  # type: ignore[no-untyped-def]
            return Executed(None, "link lost") if step == self.step else super().execute(step, state, action, problem)

    fleet = identical_fleet(2, (0, 0), 30)
    built: list[int] = []

    def build(rev):  # type: ignore[no-untyped-def]
        built.append(rev.revision)
        reward = np.full((5, 5), float(rev.revision))
        probs = fleet_problems(reward, fleet, SearchConfig(battery_max=30))
        return probs, IndependentFleet([Scripted([3, 3, 1, 1, 1, 1]), Scripted([1, 1, 3, 3, 3, 3])])

    rec = Records()
    engine = FleetEngine(build, fleet, BayesUpdater(), FleetPolicyMoves(9), [GridVehicle(), FailsAt(5)],
                         SimulatedFleetSensor((4, 4), 9), 9, arrivals=OneRevisionAt2(), listeners=[rec])
    res = engine.run(FixedMap(), 20)
    assert built == [0, 1]
    assert [r.problems[0].reward_map[0, 0] for r in rec.steps] == [0.0, 0.0, 0.0, 1.0, 1.0]
    assert (res.reason, res.steps, res.vehicle_error) == ("vehicle", 5, "link lost")
    assert [len(t.steps) for t in res.tracks] == [5, 5]
    # the two aircraft from one launch cell never met: 1 launched south while 0 went east
    assert rec.steps[0].order == ("uas1", "uas2")
