"""Baseline search policies: the paper's operational lawnmower and a greedy map-follower.

Both satisfy ``planner.policy.Policy`` (``plan(state, belief, *, seed) -> (action, info)``), so
the episode runner cannot tell them from POMCP. Build them through ``planner.make_policy``.
"""

from planner.baselines.greedy import GreedyPolicy
from planner.baselines.lawnmower import LawnmowerPolicy, plan_lawnmower

__all__ = ["GreedyPolicy", "LawnmowerPolicy", "plan_lawnmower"]
