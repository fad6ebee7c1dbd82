"""POMCP's heuristics as objects: the rollout policy, the leaf estimate and the planner's reward shaping.

BasicPOMCP's ``estimate_value`` and pomdp_py's ``rollout_policy=`` are the model: the solver
(:class:`planner.pomcp.POMCPPlanner`, with the paper's settings in ``PomcpConfig``) stays the
solver; what it plays beyond the tree, what a simulation that reaches the depth is worth, and
how the planner's reward differs from the POMDP's are separate objects, each with its own
settings section of :class:`planner.config.PlannerSettings`, registered here by name:

- rollout policies (``pomcp.rollout``): ``random`` (the paper's: uniform moves; no section),
  ``greedy`` (section ``rollout_greedy``: toward the best uncredited goal) and ``mdp`` (section
  ``rollout_mdp``: the paper's value-iteration abstraction with a target sampled at problem start);
- leaf estimates (``pomcp.leaf``): ``zero`` (the paper's: nothing beyond the rollout's return;
  no section) and ``gap_penalty`` (section ``leaf_gap``: minus the gap cells the simulation made);
- the reward shaping (section ``shaping``, always applied; its defaults are the POMDP's reward).

The simulations themselves are compiled (``planner.pomcp._kernels``): an object hands the
kernels their parameters (``kernel_params``); a policy that needs new compiled code also needs a
new kernel branch. :func:`register_rollout` / :func:`register_leaf` add one at run time, whose
section (if any) :func:`heuristic_sections` reports to the settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from planner.errors import PlannerConfigError
from planner.pomcp import _kernels
from planner.sections import SettingsSection


class GreedyRolloutConfig(SettingsSection):
    """Section ``rollout_greedy``: the greedy rollout (was ``pomcp.greedy_*``, ``pomcp.expected_rollouts``)."""

    candidates: int = Field(64, ge=1, description="best cells kept as goals at each planning step")
    epsilon: float = Field(0.1, ge=0.0, le=1.0, description="probability of a random move")
    tail: bool = Field(
        False,
        description="when the depth runs out, add gamma**d x value of the best goal still reachable "
        "(so distant goals pull the search)",
    )
    expected: bool = Field(
        False,
        description="earn r_target x the posterior mass newly sensed (the expectation over targets) "
        "instead of playing the sampled target, until the simulation has sensed it",
    )


class MdpRolloutConfig(SettingsSection):
    """Section ``rollout_mdp``: the MDP-abstraction rollout (was ``pomcp.mdp_target_seed``)."""

    target_seed: int = Field(0, ge=0, description="seed of the target sampled at problem start")


class GapLeafConfig(SettingsSection):
    """Section ``leaf_gap``: the gap-penalty leaf estimate (was ``pomcp.gap_penalty``, ``pomcp.gap_rollout``)."""

    penalty: float = Field(
        1.0,
        gt=0.0,
        allow_inf_nan=False,
        description="a simulation that reaches the depth pays this much for each gap cell it made "
        "(uncredited, its two opposite neighbours credited or off the grid): the flight back a gap "
        "between two swaths costs later",
    )
    in_rollout: bool = Field(True, description="count the gaps the rollout makes too (False: the tree's moves only)")


class ShapingConfig(SettingsSection):
    """Section ``shaping``: the planner's reward where it differs from the POMDP's (was ``pomcp.op_*`` and co.).

    The defaults are the POMDP's own reward (the paper's planner); episodes are always scored with it.
    """

    op_credit: Literal["visit", "sensed"] = Field(
        "visit",
        description="operator reward on visiting a cell (the POMDP's) or on first sensing it (visited or "
        "within d_obs; neighbours weighted by 1 - z_neg)",
    )
    op_clip_negative: bool = Field(False, description="the operator reward ignores negative values (max(r, 0))")
    planning_discount: float | None = Field(
        None, gt=0.0, le=1.0, allow_inf_nan=False,
        description="discount the planner optimises with (tree, rollouts, backups); None = search.discount",
    )
    target_weight: float = Field(
        1.0, gt=0.0, allow_inf_nan=False,
        description="reward for finding the target = target_weight x search.r_target (tree, rollouts, goals)",
    )
    map_prior_floor: float | None = Field(
        None, gt=0.0, allow_inf_nan=False,
        description="target distribution for root sampling and greedy goals: belief x (max(op_reward, 0) + "
        "floor x max(op_reward)), renormalised; None = the belief alone",
    )


_RANDOM, _MDP, _GREEDY = _kernels.ROLLOUT_RANDOM, _kernels.ROLLOUT_MDP, _kernels.ROLLOUT_GREEDY
_NO_POLICY = np.full((1, 1), 4, dtype=np.int8)


@dataclass(frozen=True)
class RolloutParams:
    """What the kernels read of a rollout policy."""

    kind: int  # _kernels.ROLLOUT_*
    mdp_policy: np.ndarray  # (battery + 1, cells) int8 for the mdp kind, else a (1, 1) placeholder
    candidates: int  # greedy goals kept per planning step (0: no goals)
    epsilon: float
    tail: bool
    expected: bool


class _Sectioned:
    """A heuristic known by name, with its settings section (or None) and those settings."""

    name: ClassVar[str]
    section: ClassVar[str | None] = None
    settings_model: ClassVar[type[BaseModel] | None] = None

    def __init__(self, settings: BaseModel | None = None) -> None:
        """``settings``: the heuristic's section (its defaults when None)."""
        model = self.settings_model
        self.settings = settings if settings is not None or model is None else model()


class RolloutPolicy(_Sectioned):
    """A rollout policy: its name, settings section (or None) and the kernels' parameters."""

    def kernel_params(self, problem: Any) -> RolloutParams:
        """The kernels' parameters for ``problem``."""
        raise NotImplementedError


class RandomRollout(RolloutPolicy):
    """The paper's rollout: uniform random moves."""

    name = "random"

    def kernel_params(self, problem: Any) -> RolloutParams:
        """Kind random; nothing else is read."""
        return RolloutParams(_RANDOM, _NO_POLICY, 0, 0.0, False, False)


class GreedyRollout(RolloutPolicy):
    """Toward the uncredited goal of best value / (distance + 1), following the sensor when the target is in range."""

    name = "greedy"
    section = "rollout_greedy"
    settings_model = GreedyRolloutConfig

    def kernel_params(self, problem: Any) -> RolloutParams:
        """Kind greedy with the section's goal count, epsilon, tail and expected rewards."""
        s = self.settings
        return RolloutParams(_GREEDY, _NO_POLICY, int(s.candidates), float(s.epsilon), bool(s.tail),
                             bool(s.expected))


class MdpRollout(RolloutPolicy):
    """The paper's MDP abstraction: the optimal policy of position x battery for a target drawn at problem start."""

    name = "mdp"
    section = "rollout_mdp"
    settings_model = MdpRolloutConfig

    def target(self, problem: Any) -> tuple[int, int]:
        """The abstraction's target cell for ``problem``."""
        from planner.pomcp.mdp import sample_mdp_target

        return sample_mdp_target(problem, int(self.settings.target_seed))

    def kernel_params(self, problem: Any) -> RolloutParams:
        """Kind mdp with the value-iteration policy of the sampled target."""
        from planner.pomcp.mdp import solve_mdp

        return RolloutParams(_MDP, solve_mdp(problem, self.target(problem)), 0, 0.0, False, False)


class LeafEstimate(_Sectioned):
    """A leaf estimate: what a simulation that reaches the depth adds (the kernels' gap parameters)."""

    def gap_params(self) -> tuple[float, bool]:
        """(gap penalty per cell, counted in the rollout too); (0, True) adds nothing."""
        return 0.0, True


class ZeroLeaf(LeafEstimate):
    """The paper's: a simulation's value is its tree and rollout rewards, nothing more."""

    name = "zero"


class GapPenaltyLeaf(LeafEstimate):
    """Minus ``leaf_gap.penalty`` per gap cell made since the root: the flight back a gap will cost."""

    name = "gap_penalty"
    section = "leaf_gap"
    settings_model = GapLeafConfig

    def gap_params(self) -> tuple[float, bool]:
        """The section's penalty and whether the rollout's gaps count."""
        return float(self.settings.penalty), bool(self.settings.in_rollout)


@dataclass(frozen=True)
class RewardShaping:
    """The planner's reward: the POMDP's, changed as the ``shaping`` section says (never the episodes' score)."""

    settings: ShapingConfig = ShapingConfig()


_ROLLOUTS: dict[str, type[RolloutPolicy]] = {c.name: c for c in (RandomRollout, GreedyRollout, MdpRollout)}
_LEAVES: dict[str, type[LeafEstimate]] = {c.name: c for c in (ZeroLeaf, GapPenaltyLeaf)}
SHAPING_SECTION = "shaping"


def _register(table: dict[str, Any], what: str, cls: Any) -> None:
    """Add ``cls`` to ``table``; PlannerConfigError when its name or section is taken."""
    if cls.name in table:
        raise PlannerConfigError(f"pomcp.{what}: a {what} named {cls.name!r} exists already")
    if cls.section is not None and cls.section in heuristic_sections():
        raise PlannerConfigError(f"pomcp.{what}: the section {cls.section!r} exists already")
    table[cls.name] = cls


def register_rollout(cls: type[RolloutPolicy]) -> None:
    """Add a rollout policy (a :class:`RolloutPolicy` subclass with its name and section) at run time."""
    _register(_ROLLOUTS, "rollout", cls)


def register_leaf(cls: type[LeafEstimate]) -> None:
    """Add a leaf estimate (a :class:`LeafEstimate` subclass with its name and section) at run time."""
    _register(_LEAVES, "leaf", cls)


def rollout_names() -> tuple[str, ...]:
    """The registered rollout policies."""
    return tuple(_ROLLOUTS)


def leaf_names() -> tuple[str, ...]:
    """The registered leaf estimates."""
    return tuple(_LEAVES)


def heuristic_sections() -> dict[str, type[BaseModel]]:
    """Settings section -> model of every registered heuristic (and the shaping), in registration order."""
    out: dict[str, type[BaseModel]] = {}
    for cls in (*_ROLLOUTS.values(), *_LEAVES.values()):
        if cls.section is not None and cls.settings_model is not None:
            out[cls.section] = cls.settings_model
    out[SHAPING_SECTION] = ShapingConfig
    return out


def _section_of(settings: Any, cls: Any) -> BaseModel | None:
    """The section of ``cls`` in ``settings`` (PlannerSettings), None when it has none."""
    return None if cls.section is None else settings.section(cls.section)


def rollout_policy(name: str, settings: Any = None) -> RolloutPolicy:
    """Rollout policy ``name`` with its section of ``settings`` (PlannerSettings; None: the defaults)."""
    cls = _ROLLOUTS.get(name)
    if cls is None:
        raise PlannerConfigError(f"pomcp.rollout: unknown rollout {name!r}; use one of {list(_ROLLOUTS)}")
    return cls(None if settings is None else _section_of(settings, cls))


def leaf_estimate(name: str, settings: Any = None) -> LeafEstimate:
    """Leaf estimate ``name`` with its section of ``settings`` (PlannerSettings; None: the defaults)."""
    cls = _LEAVES.get(name)
    if cls is None:
        raise PlannerConfigError(f"pomcp.leaf: unknown leaf estimate {name!r}; use one of {list(_LEAVES)}")
    return cls(None if settings is None else _section_of(settings, cls))


def reward_shaping(settings: Any = None) -> RewardShaping:
    """The ``shaping`` section of ``settings`` (PlannerSettings; None: the POMDP's reward)."""
    return RewardShaping() if settings is None else RewardShaping(settings.section(SHAPING_SECTION))


# The flat POMCP settings of missionlog 0.3.x and 0.1.0 (logs, --set): key -> (section, field).
# ``gap_penalty`` also picks the leaf estimate (> 0: gap_penalty, 0: zero); see planner.config.
LEGACY_POMCP_FIELDS: Mapping[str, tuple[str, str]] = {
    "greedy_candidates": ("rollout_greedy", "candidates"),
    "greedy_epsilon": ("rollout_greedy", "epsilon"),
    "greedy_tail": ("rollout_greedy", "tail"),
    "expected_rollouts": ("rollout_greedy", "expected"),
    "mdp_target_seed": ("rollout_mdp", "target_seed"),
    "gap_penalty": ("leaf_gap", "penalty"),
    "gap_rollout": ("leaf_gap", "in_rollout"),
    "op_credit": ("shaping", "op_credit"),
    "op_clip_negative": ("shaping", "op_clip_negative"),
    "planning_discount": ("shaping", "planning_discount"),
    "target_weight": ("shaping", "target_weight"),
    "map_prior_floor": ("shaping", "map_prior_floor"),
}
