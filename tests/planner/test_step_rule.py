"""The kernels' one step rule (planner.pomcp._kernels.step_rule / home_terminal) is the POMDP's (planner.model)."""

from __future__ import annotations

import inspect

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.config import SearchConfig
from planner.model import AgentState, SearchProblem
from planner.pomcp import _kernels


@st.composite
def _cases(draw):  # noqa: ANN001, ANN202
    rows, cols = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    start = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    cfg = SearchConfig(battery_max=draw(st.integers(1, 40)), battery_cost=draw(st.integers(1, 3)),
                       home_margin=draw(st.integers(0, 4)), r_time=draw(st.floats(-5, 0)),
                       r_target=draw(st.floats(0, 2000)))
    reward = np.zeros((rows, cols))
    robot = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    target = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    return SearchProblem(reward, start, cfg), robot, target, draw(st.integers(0, 4)), draw(st.integers(-3, 40))


@settings(max_examples=300, deadline=None)
@given(_cases(), st.booleans())
def test_step_rule_is_the_models_transition_reward_and_terminal(case, can_find) -> None:
    p, robot, target, action, battery = case
    cfg = p.config
    rows, cols = p.shape
    nr, nc, nb, rew, found = _kernels.step_rule(robot[0], robot[1], action, battery, target[0], target[1], rows, cols,
                                                cfg.battery_cost, cfg.r_time, cfg.r_target, can_find)
    assert (nr, nc) == p.move(robot, action)
    assert nb == battery - cfg.battery_cost
    assert found == (can_find and (nr, nc) == target)
    visited = np.ones(p.shape, dtype=bool)  # the operator reward is credit()'s: leave it out of the model too
    before = AgentState(robot=robot, battery=battery, visited=visited, step=0)
    after = AgentState(robot=(nr, nc), battery=nb, visited=visited, step=1)
    assert rew == p.step_reward(before, after, found=found)  # same floats, same order of additions
    assert _kernels.home_terminal(nr, nc, nb, p.start[0], p.start[1], cfg.home_margin) == p.battery_terminal(after)


def test_every_kernel_plays_the_shared_step_rule() -> None:
    """No kernel keeps its own copy of the move, battery, reward or home-margin rule."""
    for kernel in (_kernels.rollout, _kernels.search, _kernels.paired_returns, _kernels.mdp_value_iteration):
        src = inspect.getsource(kernel.py_func).replace(kernel.py_func.__doc__ or "", "")  # the code only
        assert "step_rule(" in src and "home_terminal(" in src, kernel.__name__
        for copy in ("move(", "-= cost", "= r_time", "+= r_target", "<= margin", "> margin"):
            assert copy not in src.replace("step_rule(", "").replace("home_terminal(", ""), (kernel.__name__, copy)
