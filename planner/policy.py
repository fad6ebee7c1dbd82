"""The Policy protocol that POMCP, the lawnmower and the greedy baseline all satisfy.

A policy is built for one problem (reward map, start, config) and asked for one action at a
time: ``plan(state, belief, *, seed) -> (action, info)``. ``info`` carries what is meaningful
for that policy: "queries", "action_visits" (5 ints), "action_values" (5 floats), "depth",
"plan_ms". With a query budget the same (problem, state, belief, seed) gives the same action.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from planner.belief import Belief
from planner.model import AgentState


@runtime_checkable
class Policy(Protocol):
    """Chooses the next action from the agent's state and its belief over the target's cell."""

    def plan(self, state: AgentState, belief: Belief, *, seed: int) -> tuple[int, dict[str, Any]]:
        """The action (0..4) to take now and an info dict."""
        ...
