"""``launch_opening``: a path planned at launch, flown while nothing sensed has decided anything."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from planner.config import PlannerSettings
from planner.model import ACTION_DELTAS, AgentState, SearchProblem
from planner.opening import plan_opening, predicted_beliefs
from planner.policy import Policy
from planner.sections import SettingsSection
from planner.wrappers.base import is_stateless


class LaunchOpeningConfig(SettingsSection):
    """The ``launch_opening`` wrapper: a path planned at launch, flown while nothing is sensed."""

    steps: int = Field(20, ge=1, description="fly at most this many first steps along the opening")
    width: int = Field(256, ge=1, description="beam width of the opening's path search")
    ask_inner: bool = Field(
        True, description="on the opening's steps also run a stateless inner policy (its statistics are logged); "
                          "False skips that work, and the flight is the same"
    )


class LaunchOpening:
    """The launch opening's moves while the flight is on it and nothing was sensed; the inner action after."""

    def __init__(self, inner: Policy, problem: SearchProblem, steps: int, width: int, ask_inner: bool = True) -> None:
        """Wrap ``inner``; the opening's path is planned on first use (launch cell only if none)."""
        self.inner = inner
        self.problem = problem
        self.steps = int(steps)
        self.width = int(width)
        self.ask_inner = bool(ask_inner) or not is_stateless(inner)
        self.stateless = is_stateless(inner)
        self._opening: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def plan(self, state: AgentState, belief: Any, *, seed: int) -> tuple[int, dict[str, Any]]:
        """The inner policy's decision, replaced by the opening's next move while it applies."""
        opening = self._opening_action(state, belief)
        if opening is not None and not self.ask_inner:
            return opening, {"queries": 0, "opening": True}
        action, info = self.inner.plan(state, belief, seed=seed)
        info["opening"] = opening is not None
        return (opening if opening is not None else int(action)), info

    def opening_path(self) -> np.ndarray:
        """((n + 1), 2) the opening's cells, the launch cell first, planned on the clipped operator map."""
        if self._opening is None:
            problem = self.problem
            positive_reward = np.maximum(np.asarray(problem.op_reward, dtype=np.float64), 0.0)
            path = plan_opening(
                positive_reward, problem.start, horizon=self.steps, width=self.width,
                d_obs=problem.config.d_obs, discount=problem.config.discount,
            )
            beliefs = predicted_beliefs(problem, path)
            path = path[: beliefs.shape[0]]  # beyond, "none" is impossible: the target was sensed
            visited = np.zeros((path.shape[0], *problem.shape), dtype=bool)
            for t, (r, c) in enumerate(path.tolist()):
                if t:
                    visited[t] = visited[t - 1]
                visited[t, r, c] = True
            self._opening = (path, visited, beliefs)
        return self._opening[0]

    def _opening_action(self, state: AgentState, belief: Any) -> int | None:
        """The opening's next move, or None once the flight left it, sensed something or ran out of it."""
        path = self.opening_path()
        _, visited, expected = self._opening  # type: ignore[misc]
        t = int(state.step)
        if not 0 <= t < path.shape[0] - 1 or tuple(state.robot) != tuple(path[t].tolist()):
            return None
        if not np.array_equal(state.visited, visited[t]):
            return None
        probs = np.asarray(belief.probabilities(), dtype=np.float64)
        if not np.allclose(probs, expected[t], rtol=1e-9, atol=1e-15):
            return None  # something was sensed (or the belief is not the exact one from a uniform prior)
        delta = path[t + 1] - path[t]
        action = int(np.flatnonzero((ACTION_DELTAS == delta).all(axis=1))[0])
        if self.problem.battery_terminal(self.problem.transition(state, action)):
            return None  # near the end of the battery the inner policy decides
        return action


def make_launch_opening(inner: Policy, problem: SearchProblem, settings: PlannerSettings, context: Any) -> Policy:
    """The registered factory: the ``launch_opening`` settings section around ``inner``."""
    s = settings.launch_opening
    return LaunchOpening(inner, problem, s.steps, s.width, s.ask_inner)
