"""Optimism (``settings.optimism``): a planner flies the map's mean + kappa standard deviations.

The planner's own problem changes, the mission's does not: rewards and scores stay on the mean.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import PlannerContext, make_policy, make_updater
from planner.config import PlannerSettings, settings_overrides
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.presets import settings_for
from planner.registry import build_policy, planning_problem
from planner.simulate import run_episode

# A 3 x 5 strip launched from its middle: the mean pays 1.0 two cells east, the west is worth
# nothing on the mean but is uncertain (sd 1.0): kappa = 2 makes the west worth 2.0 a cell.
MEAN = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],
                 [0.0, 0.0, 0.0, 0.0, 1.0],
                 [0.0, 0.0, 0.0, 0.0, 0.0]])
SD = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],
               [1.0, 0.0, 0.0, 0.0, 0.0],
               [0.0, 0.0, 0.0, 0.0, 0.0]])
START = (1, 2)
WEST, EAST = 2, 3  # planner.model.Action


def _problem() -> SearchProblem:
    return SearchProblem(MEAN, START, settings_for("default").search)


def test_the_setting_is_per_planner_validated_and_round_trips():
    s = settings_for("default", {"optimism.pomcp": "2"})  # --set values arrive as text
    assert s.optimism_of("pomcp") == 2.0 and s.optimism_of("greedy") == 0.0
    assert settings_for("default-0.2").optimism == {} and settings_for("default").optimism == {"pomcp": 2.0}
    again = settings_for("paper", settings_overrides(s))
    assert again == s
    assert settings_for("default", {"optimism": {"greedy": 1.5}}).optimism == {"greedy": 1.5}
    for bad in (-1.0, float("inf"), float("nan"), "lots"):
        with pytest.raises(PlannerConfigError, match=r"^optimism"):
            settings_for("default", {"optimism.pomcp": bad})


def test_planning_problem_is_the_upper_confidence_bound():
    problem = _problem()
    assert planning_problem(problem, 0.0, None) is problem  # off: the very same problem
    upper = planning_problem(problem, 1.5, SD)
    np.testing.assert_array_equal(upper.reward_map, MEAN + 1.5 * SD)
    assert upper.start == problem.start and upper.config == problem.config
    np.testing.assert_array_equal(problem.reward_map, MEAN)  # the mission's map is untouched
    assert planning_problem(problem, 1.0, None) is problem  # no sd: nothing to be optimistic about


def test_context_checks_the_standard_deviation():
    problem = _problem()
    assert PlannerContext.of(problem).reward_sd is None
    np.testing.assert_array_equal(PlannerContext.of(problem, reward_sd=SD).reward_sd, SD)
    for bad, why in ((np.ones((2, 2)), "shape"), (-SD, ">= 0"), (SD * np.nan, "finite")):
        with pytest.raises(PlannerConfigError, match=f"^reward_sd: .*{why}"):
            PlannerContext.of(problem, reward_sd=bad)


def test_greedy_turns_towards_the_uncertain_cell_only_when_optimistic():
    # Hand-worked: on the mean the only reward is east (1.0 at distance 2); at kappa = 2 the
    # west cell is worth 2.0 at distance 2, so greedy's best reward / distance is west.
    problem = _problem()
    belief = make_updater().initial(problem)
    state = problem.initial_state()
    mean_policy = make_policy("greedy", problem, reward_sd=SD)
    upper_policy = make_policy("greedy", problem, overrides={"optimism.greedy": 2.0}, reward_sd=SD)
    assert mean_policy.plan(state, belief, seed=0)[0] == EAST
    assert upper_policy.plan(state, belief, seed=0)[0] == WEST
    bare = make_policy("greedy", problem, overrides={"optimism.greedy": 2.0})  # a bare map: its mean
    assert bare.plan(state, belief, seed=0)[0] == EAST


def test_the_wrappers_plan_on_the_same_upper_bound():
    problem = _problem()
    settings = settings_for("default", {"optimism.pomcp": 2.0, "greedy_fallback.paired": 16})
    policy = build_policy("pomcp", problem, settings, PlannerContext.of(problem, reward_sd=SD))
    seen = []
    node = policy
    while node is not None:  # launch_opening -> greedy_fallback -> POMCP
        seen.append(np.asarray(node.problem.reward_map))
        node = getattr(node, "inner", None)
    assert len(seen) == 3
    for reward in seen:
        np.testing.assert_array_equal(reward, MEAN + 2.0 * SD)


def test_the_episode_is_scored_on_the_mean():
    # The uncertain cell next to the launch: kappa = 2 makes it worth 2.0 at distance 1, so the
    # optimistic greedy enters it first; the mission pays what the mean says there (nothing), so
    # that step earns r_time alone, not r_time + 2.0.
    sd_near = np.zeros_like(SD)
    sd_near[1, 1] = 1.0
    problem = _problem()
    policy = make_policy("greedy", problem, overrides={"optimism.greedy": 2.0}, reward_sd=sd_near)
    res = run_episode(problem, policy, make_updater(), target=(0, 4), seed=3, max_steps=12)
    assert tuple(res.path[1]) == (1, 1)
    cfg = problem.config
    visited = {START}
    for (r, c), got in zip(map(tuple, res.path[1:]), res.rewards, strict=True):
        want = cfg.r_time + (0.0 if (r, c) in visited else MEAN[r, c]) + (cfg.r_target if (r, c) == (0, 4) else 0.0)
        visited.add((r, c))
        assert got == pytest.approx(want)
    assert res.rewards[0] == cfg.r_time and res.found


def test_default_settings_plan_on_the_mean_episode_for_episode():
    # optimism off and a context with an sd: the same flight as without any sd
    problem = _problem()
    settings = PlannerSettings()
    a = build_policy("greedy", problem, settings, PlannerContext.of(problem, reward_sd=SD))
    b = build_policy("greedy", problem, settings, PlannerContext.of(problem))
    ra = run_episode(problem, a, make_updater(), target=(2, 0), seed=1, max_steps=40)
    rb = run_episode(problem, b, make_updater(), target=(2, 0), seed=1, max_steps=40)
    np.testing.assert_array_equal(ra.path, rb.path)
