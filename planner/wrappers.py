"""Policy wrappers: heuristics that compose around any policy (the paper's POMCP, a baseline, a plug-in).

A wrapper is built as ``wrapper(inner, problem, settings, context)`` and is itself a
:class:`planner.policy.Policy`: it asks the inner policy first (so the inner policy's random
streams and statistics do not depend on the wrapper), then may replace its action; the one
exception is below (``launch_opening.ask_inner``).
BasicPOMCP's ``default_action`` / ``estimate_value`` objects and pomdp_py's ``rollout_policy=``
are the model: the solver stays the solver, the heuristics are separate objects.

- ``greedy_fallback`` takes the greedy baseline's action unless the inner policy's own value of
  its action (``info["action_values"]``, visited actions only) exceeds the greedy action's value
  by more than ``greedy_fallback.margin`` (and, with ``greedy_fallback.z > 0``, by more than z
  standard errors of the difference, from ``info["action_sd"]``) (``info["fallback"]``). An inner
  policy that reports no action values is never overruled.
- ``launch_opening`` flies the first ``launch_opening.steps`` moves along the path of
  :mod:`planner.opening` while nothing has been sensed (``info["opening"]``); it needs the exact
  belief from a uniform prior, and hands over near the end of the battery. With
  ``launch_opening.ask_inner = False`` it does not ask a *stateless* inner policy (one whose
  answer at a step does not depend on the earlier questions: POMCP, greedy, the fallback around
  them) on the opening's steps, whose answer it would discard: the same flight, less work.

- ``gap_fill`` / ``gap_fill_late`` (:mod:`planner.gapfill`) and ``late_handover``
  (:mod:`planner.handover`): candidates measured in docs/planner.md, in no preset.

``PlannerSettings.wrappers`` says which wrappers a planner gets, innermost first; presets fill it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from planner.baselines._moves import STAY
from planner.baselines.greedy import GreedyPolicy
from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.model import ACTION_DELTAS, AgentState, SearchProblem
from planner.opening import plan_opening, predicted_beliefs
from planner.policy import Policy
from planner.seeding import step_seed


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


def is_stateless(policy: Policy) -> bool:
    """Whether ``policy`` declares that its answer at a step does not depend on the earlier questions."""
    return bool(getattr(policy, "stateless", False))


def _visited_values(info: dict[str, Any]) -> np.ndarray | None:
    """The inner policy's action values, -inf where an action was never tried; None when not reported."""
    if info.get("action_values") is None or info.get("action_visits") is None:
        return None
    visits = np.asarray(info["action_visits"])
    return np.where(visits > 0, np.asarray(info["action_values"], dtype=np.float64), -np.inf)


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


WrapperFactory = Callable[[Policy, SearchProblem, PlannerSettings, Any], Policy]

# The wrapper registry: a new wrapper is one class and one entry here.
WRAPPERS: dict[str, WrapperFactory] = {
    "greedy_fallback": lambda inner, problem, settings, context: GreedyFallback(
        inner, problem, settings.greedy_fallback.margin, settings.greedy_fallback.z,
        settings.greedy_fallback.allow_stay_exploring, settings.greedy_fallback.paired,
        settings.greedy_fallback.paired_z,
    ),
    "launch_opening": lambda inner, problem, settings, context: LaunchOpening(
        inner, problem, settings.launch_opening.steps, settings.launch_opening.width,
        settings.launch_opening.ask_inner,
    ),
    # candidates of docs/planner.md ("Where POMCP loses the targets greedy finds"), in no preset
    "gap_fill": lambda inner, problem, settings, context: _gapfill().GapFill(
        inner, problem, battery_reserve=settings.gap_fill.battery_reserve,
        after_map_pos=settings.gap_fill.after_map_pos, max_coverage_loss=settings.gap_fill.max_coverage_loss,
    ),
    "gap_fill_late": lambda inner, problem, settings, context: _gapfill().GapFill(inner, problem, after_map_pos=0.5),
    "late_handover": lambda inner, problem, settings, context: _handover().LateHandover(inner, problem, threshold=0.6),
}


def _gapfill() -> Any:
    import planner.gapfill

    return planner.gapfill


def _handover() -> Any:
    import planner.handover

    return planner.handover


def wrap_policy(policy: Policy, names: tuple[str, ...], problem: SearchProblem, settings: PlannerSettings,
                context: Any = None) -> Policy:
    """``policy`` inside the wrappers ``names``, innermost first; PlannerConfigError on an unknown name."""
    for name in names:
        if name not in WRAPPERS:
            raise PlannerConfigError(f"wrappers: unknown wrapper {name!r}; use one of {sorted(WRAPPERS)}")
        policy = WRAPPERS[name](policy, problem, settings, context)
    return policy
