"""``greedy_fallback``: the greedy baseline's action unless the inner policy's is clearly worth more."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from planner.baselines.greedy import GreedyPolicy
from planner.config import PlannerSettings
from planner.model import Action, AgentState, SearchProblem
from planner.policy import Policy
from planner.sections import SettingsSection
from planner.seeding import step_seed
from planner.wrappers.base import is_stateless


class GreedyFallbackConfig(SettingsSection):
    """The ``greedy_fallback`` wrapper: the greedy baseline's action unless the inner policy's is worth more."""

    margin: float = Field(
        10.0, ge=0.0, allow_inf_nan=False,
        description="take the greedy action unless the inner policy's action value exceeds its value by more",
    )
    z: float = Field(
        0.0, ge=0.0, allow_inf_nan=False,
        description="... and by more than z standard errors of the difference (0: the margin alone)",
    )
    allow_stay_exploring: bool = Field(
        True, description="the inner policy may overrule greedy by staying while greedy explores (nothing detected)"
    )
    paired: int = Field(
        0, ge=0, le=100000,
        description="check an overruling action on this many common-random-number rollout pairs (0: no check)",
    )
    paired_z: float = Field(
        1.0, ge=0.0, allow_inf_nan=False,
        description="... and keep it only if its mean paired advantage exceeds this many standard errors",
    )


STAY = int(Action.STAY)


class GreedyFallback:
    """The greedy baseline's action unless the inner policy's action is worth ``margin`` more.

    With ``z > 0`` the difference must also exceed ``z`` standard errors of the difference of the
    two values (from ``info["action_sd"]`` and the visits): a difference the search's own noise
    explains does not overrule greedy. With ``allow_stay_exploring=False`` the inner policy cannot
    overrule greedy by staying while greedy explores (no cell singled out by the belief): with
    nothing detected, staying senses again what was just sensed.

    With ``paired > 0`` and an inner policy that has ``paired_values`` (POMCP), an overruling
    action is checked once more: both actions are played ``paired`` times against the same
    targets and random streams (common random numbers) and the inner action stands only if its
    mean paired advantage exceeds ``paired_z`` standard errors of it (``info["paired"]``).
    """

    def __init__(self, inner: Policy, problem: SearchProblem, margin: float, z: float = 0.0,
                 allow_stay_exploring: bool = True, paired: int = 0, paired_z: float = 1.0) -> None:
        """Wrap ``inner``; the greedy baseline runs on ``problem`` with its default settings."""
        self.inner = inner
        self.stateless = is_stateless(inner)  # the greedy baseline keeps nothing between steps
        self.problem = problem
        self.margin = float(margin)
        self.z = float(z)
        self.allow_stay_exploring = bool(allow_stay_exploring)
        self.paired = int(paired)
        self.paired_z = float(paired_z)
        self._greedy = GreedyPolicy(problem)

    def plan(self, state: AgentState, belief: Any, *, seed: int) -> tuple[int, dict[str, Any]]:
        """The inner action, or the greedy one when the inner policy's values do not clearly prefer its own."""
        action, info = self.inner.plan(state, belief, seed=seed)
        values = _visited_values(info)
        if values is None:
            return action, info
        greedy_action, greedy_info = self._greedy.plan(state, belief)
        idle = (not self.allow_stay_exploring and action == STAY and greedy_action != STAY
                and greedy_info.get("mode") == "explore")
        fallback = bool(idle or (np.isfinite(values[greedy_action])
                        and values[action] - values[greedy_action] <= self._bar(info, action, greedy_action)))
        if not fallback and action != greedy_action and self.paired > 0 and hasattr(self.inner, "paired_values"):
            fallback = not self._paired_check(state, belief, int(action), int(greedy_action), info, seed)
        info["fallback"] = fallback
        return (int(greedy_action) if fallback else int(action)), info

    def _paired_check(self, state: AgentState, belief: Any, action: int, greedy_action: int,
                      info: dict[str, Any], seed: int) -> bool:
        """Whether ``action`` beats ``greedy_action`` on common random numbers by more than ``paired_z`` SE."""
        returns = self.inner.paired_values(  # type: ignore[attr-defined]
            state, belief, [action, greedy_action], self.paired, seed=step_seed(seed, 0, "paired")
        )
        diff = returns[0] - returns[1]
        mean = float(diff.mean())
        se = float(diff.std(ddof=1) / np.sqrt(diff.size)) if diff.size > 1 else 0.0
        info["paired"] = {"diff": mean, "se": se}
        return mean > self.paired_z * se and mean > 0.0

    def _bar(self, info: dict[str, Any], action: int, greedy_action: int) -> float:
        """How much more the inner action must be worth: the margin, or z standard errors if larger."""
        sd = info.get("action_sd")
        if self.z <= 0.0 or sd is None or action == greedy_action:
            return self.margin
        visits = np.asarray(info["action_visits"], dtype=np.float64)
        sd = np.asarray(sd, dtype=np.float64)
        se = np.sqrt(sd[action] ** 2 / visits[action] + sd[greedy_action] ** 2 / visits[greedy_action])
        return max(self.margin, self.z * float(se))


def _visited_values(info: dict[str, Any]) -> np.ndarray | None:
    """The inner policy's action values, -inf where an action was never tried; None when not reported."""
    if info.get("action_values") is None or info.get("action_visits") is None:
        return None
    visits = np.asarray(info["action_visits"])
    return np.where(visits > 0, np.asarray(info["action_values"], dtype=np.float64), -np.inf)


def make_greedy_fallback(inner: Policy, problem: SearchProblem, settings: PlannerSettings, context: Any) -> Policy:
    """The registered factory: the ``greedy_fallback`` settings section around ``inner``."""
    s = settings.greedy_fallback
    return GreedyFallback(inner, problem, s.margin, s.z, s.allow_stay_exploring, s.paired, s.paired_z)
