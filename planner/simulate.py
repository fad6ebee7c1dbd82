"""Episode runner: fly any Policy with any belief Updater against a fixed hidden target.

One episode starts at ``problem.initial_state()`` with ``updater.initial(problem)`` and
repeats plan -> step -> update until the target is found, the battery only just suffices to
fly home, or ``max_steps`` steps were flown. Per step the planner, the sensor and the belief
draw from ``step_seed(seed, t, "plan" | "observe" | "belief")``, so an episode is a function of
(problem, policy settings, updater, target, seed). The discounted return uses the problem's
discount; ``reward_per_step`` is discounted return / steps (the paper's Reward/Timestep).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from planner.belief import Belief, Updater
from planner.errors import PlannerConfigError
from planner.model import AgentState, SearchProblem
from planner.policy import Policy
from planner.seeding import rng_for, step_seed

EndReason = Literal["found", "battery", "max_steps"]


@dataclass(frozen=True)
class StepRecord:
    """Everything that happened in one step (passed to ``on_step``)."""

    step: int  # 0-based index of this step
    state: AgentState  # before the step
    action: int
    info: dict[str, Any]  # the policy's info dict
    obs: int
    reward: float
    next_state: AgentState
    belief: Belief  # after the update


@dataclass(frozen=True)
class EpisodeResult:
    """The outcome of one episode."""

    found: bool
    steps: int
    end_reason: EndReason
    total_reward: float  # undiscounted sum of rewards
    discounted_reward: float  # sum of discount**t * r_t
    target: tuple[int, int]
    path: np.ndarray  # (steps + 1, 2) int64 robot cells, launch cell first
    actions: np.ndarray  # (steps,) int64
    observations: np.ndarray  # (steps,) int64
    rewards: np.ndarray  # (steps,) float64

    @property
    def reward_per_step(self) -> float:
        """Discounted return / steps (0 for an empty episode)."""
        return self.discounted_reward / self.steps if self.steps else 0.0


def run_episode(
    problem: SearchProblem,
    policy: Policy,
    updater: Updater,
    target: tuple[int, int],
    *,
    seed: int,
    on_step: Callable[[StepRecord], None] | None = None,
    max_steps: int | None = None,
) -> EpisodeResult:
    """Run one episode; ``max_steps`` defaults to ``problem.config.max_steps``."""
    rows, cols = problem.shape
    try:
        tgt = (int(target[0]), int(target[1]))
    except (TypeError, ValueError, IndexError):
        raise PlannerConfigError(f"target: must be (row, col), got {target!r}") from None
    if not (0 <= tgt[0] < rows and 0 <= tgt[1] < cols):
        raise PlannerConfigError(f"target: cell {tgt} is outside the {rows} x {cols} grid")
    limit = problem.config.max_steps if max_steps is None else int(max_steps)
    if limit < 0:
        raise PlannerConfigError(f"max_steps: must be >= 0, got {max_steps}")
    gamma = problem.config.discount
    state = problem.initial_state()
    belief = updater.initial(problem)
    path = [state.robot]
    actions: list[int] = []
    observations: list[int] = []
    rewards: list[float] = []
    discounted = 0.0
    disc = 1.0
    reason: EndReason = "max_steps"
    found = False
    if problem.battery_terminal(state):
        reason = "battery"
        limit = 0
    for t in range(limit):
        action, info = policy.plan(state, belief, seed=step_seed(seed, t, "plan"))
        out = problem.step(state, tgt, int(action), rng_for(seed, t, "observe"))
        belief = updater.update(belief, out.state, int(action), out.obs, seed=step_seed(seed, t, "belief"))
        if on_step is not None:
            on_step(StepRecord(t, state, int(action), info, out.obs, out.reward, out.state, belief))
        actions.append(int(action))
        observations.append(out.obs)
        rewards.append(out.reward)
        discounted += disc * out.reward
        disc *= gamma
        state = out.state
        path.append(state.robot)
        if out.found:
            found, reason = True, "found"
            break
        if out.terminal:
            reason = "battery"
            break
    return EpisodeResult(
        found=found,
        steps=len(actions),
        end_reason=reason,
        total_reward=float(np.sum(rewards)) if rewards else 0.0,
        discounted_reward=float(discounted),
        target=tgt,
        path=np.asarray(path, dtype=np.int64).reshape(-1, 2),
        actions=np.asarray(actions, dtype=np.int64),
        observations=np.asarray(observations, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float64),
    )
