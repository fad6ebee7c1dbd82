"""One shared policy check run against every planner on tiny fixture problems.

Every policy built by ``planner.make_policy`` must return a valid action (0..4) and an info
dict, give the same action for the same inputs, keep the way home (the battery never falls
below the distance to the start), and find the target on a tiny grid with enough battery.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import POLICY_NAMES, make_policy, make_problem, make_updater
from planner.model import SearchProblem
from planner.simulate import run_episode

# POMCP kept cheap: a few hundred simulations a step are plenty on these grids
OVERRIDES = {"tree_queries": 300}


def _fixture_problems() -> list[tuple[str, SearchProblem, np.ndarray, list[np.ndarray]]]:
    rng = np.random.default_rng(11)
    out = []
    for name, shape, start, battery in [
        ("3x3 centre", (3, 3), (1, 1), 40),
        ("4x5 corner", (4, 5), (0, 0), 80),
        ("1x7 strip", (1, 7), (0, 3), 40),
    ]:
        reward = rng.random(shape) * 5.0
        problem = make_problem(
            reward, start, overrides={"battery_max": battery, "max_steps": battery}
        )
        visit = np.array([[shape[0] - 1, shape[1] - 1]])
        sketches = [np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])]
        out.append((name, problem, visit, sketches))
    return out


FIXTURES = _fixture_problems()


def _policy(name: str, problem: SearchProblem, visit: np.ndarray, sketches: list[np.ndarray]):
    return make_policy(
        name, problem, overrides=OVERRIDES, visit_cells=visit, sketch_polygons=sketches
    )


@pytest.mark.parametrize("planner", POLICY_NAMES)
@pytest.mark.parametrize("fixture", FIXTURES, ids=[f[0] for f in FIXTURES])
def test_policy_contract(planner: str, fixture) -> None:
    _, problem, visit, sketches = fixture
    policy = _policy(planner, problem, visit, sketches)
    rows, cols = problem.shape
    for target_flat in range(0, rows * cols, max(1, rows * cols // 5)):
        target = divmod(target_flat, cols)
        if target == problem.start:
            continue  # the simulator detects only on entering a cell; launch cell not re-entered
        seen: list[tuple[int, dict]] = []

        def check(rec, seen=seen, policy=policy) -> None:
            assert rec.action in range(5)
            assert isinstance(rec.info, dict)
            # the way home is kept at every step
            assert rec.next_state.battery >= problem.home_distance[rec.next_state.robot]
            seen.append((rec.action, rec.info))
            # same inputs, same action
            again, _ = policy.plan(rec.state, rec.belief_before, seed=rec.plan_seed)
            assert again == rec.action

        res = _run(problem, policy, target, check)
        assert res.found, f"{planner} did not find {target} on {problem.shape}"
        assert len(seen) == res.steps


class _Rec:
    """A StepRecord plus the belief the policy saw and its seed (for the replay check)."""

    def __init__(self, rec, belief_before, plan_seed: int) -> None:
        self.action, self.info, self.state, self.next_state = rec.action, rec.info, rec.state, rec.next_state
        self.belief_before, self.plan_seed = belief_before, plan_seed


def _run(problem: SearchProblem, policy, target, check):
    from planner.seeding import step_seed

    beliefs = [make_updater(overrides=OVERRIDES).initial(problem)]

    def on_step(rec) -> None:
        check(_Rec(rec, beliefs[-1], step_seed(7, rec.step, "plan")))
        beliefs.append(rec.belief)

    return run_episode(problem, policy, make_updater(overrides=OVERRIDES), target, seed=7, on_step=on_step)


@pytest.mark.parametrize("planner", POLICY_NAMES)
def test_return_home_when_the_target_is_out_of_reach(planner: str) -> None:
    # a 1 x 9 strip launched at the west end with 10 battery units: cells beyond 4 cannot be
    # reached and flown back from; the flight ends with the way home still possible
    problem = make_problem(np.ones((1, 9)), (0, 0), overrides={"battery_max": 10, "max_steps": 50})
    policy = _policy(planner, problem, np.zeros((0, 2), dtype=np.int64), [])
    res = run_episode(problem, policy, make_updater(), (0, 8), seed=2)
    assert not res.found and res.end_reason in ("battery", "max_steps")
    battery_left = problem.config.battery_max - res.steps * problem.config.battery_cost
    assert battery_left >= int(problem.home_distance[tuple(res.path[-1])])
