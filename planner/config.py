"""Validated, frozen settings of the target-search POMDP (paper III-B) and of its solver (III-C).

``SearchConfig`` is the problem (sensor, rewards, battery); ``PomcpConfig`` the solver;
``BeliefConfig`` the belief updater; ``PlannerSettings`` groups the three and is what a
preset resolves to and what missionlog logs as JSON (``settings.model_dump(mode="json")``).
Every bad value raises :class:`planner.errors.PlannerConfigError` whose message starts with the
field path (``pomcp.c: ...``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from planner.errors import PlannerConfigError

RolloutKind = Literal["random", "mdp", "greedy"]
BeliefKind = Literal["exact", "particle"]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SearchConfig(_Frozen):
    """The POMDP's parameters; defaults are the paper's (REFERENCE.md, paper section IV)."""

    battery_max: int = Field(1000, ge=1, description="battery at launch, in steps of battery_cost")
    battery_cost: int = Field(1, ge=1, description="battery used per step (B_cost)")
    home_margin: int = Field(
        1, ge=0, description="terminal when battery - manhattan(robot, start) <= home_margin"
    )
    max_steps: int = Field(1000, ge=1, description="an episode stops after this many steps")
    d_obs: int = Field(1, ge=1, description="Manhattan distance within which the target is sensed")
    z_true: float = Field(0.8, ge=0.0, le=1.0, description="P(true direction) within d_obs")
    z_prox: float = Field(0.1, ge=0.0, le=1.0, description="P(each perpendicular direction)")
    z_neg: float = Field(0.0, ge=0.0, le=1.0, description="P(false 'none') within d_obs")
    r_time: float = Field(-1.0, allow_inf_nan=False, description="reward of every step (R_time)")
    r_target: float = Field(1000.0, allow_inf_nan=False, description="reward on finding the target")
    discount: float = Field(0.95, gt=0.0, le=1.0, description="discount factor gamma")
    abs_reward: bool = Field(
        False, description="use |operator reward| (the paper's code) instead of the signed map"
    )

    @model_validator(mode="after")
    def _sensor_sums_to_one(self) -> SearchConfig:
        total = self.z_true + 2.0 * self.z_prox + self.z_neg
        if not math.isclose(total, 1.0, abs_tol=1e-9):
            raise ValueError(f"z_true + 2*z_prox + z_neg must be 1, got {total:.12g}")
        return self


class PomcpConfig(_Frozen):
    """POMCP (Silver and Veness 2010) settings; the tree is rebuilt at every planning step."""

    tree_queries: int = Field(10000, ge=1, description="simulations per planning step (cap)")
    max_time_s: float = Field(
        0.0, ge=0.0, allow_inf_nan=False, description="wall-time cap per step; 0 = none"
    )
    c: float = Field(5.0, ge=0.0, allow_inf_nan=False, description="UCB1 exploration constant")
    max_depth: int = Field(20, ge=1, description="depth of a simulation (tree + rollout), steps")
    rollout: RolloutKind = Field("random", description="rollout policy beyond the tree")
    greedy_candidates: int = Field(
        64, ge=1, description="greedy rollout: best cells kept as goals at each planning step"
    )
    greedy_epsilon: float = Field(
        0.1, ge=0.0, le=1.0, description="greedy rollout: probability of a random move"
    )
    greedy_tail: bool = Field(
        False,
        description="greedy rollout: when the depth runs out, add gamma**d x value of the best "
        "goal still reachable (so distant goals pull the search)",
    )
    op_credit: Literal["visit", "sensed"] = Field(
        "visit",
        description="planner's operator reward: on visiting a cell (the POMDP's) or on first "
        "sensing it (visited or within d_obs; neighbours weighted by 1 - z_neg)",
    )
    op_clip_negative: bool = Field(
        False, description="planner's operator reward ignores negative values (max(r, 0))"
    )
    greedy_fallback_margin: float | None = Field(
        None,
        ge=0.0,
        allow_inf_nan=False,
        description="root decision: take the greedy baseline's action (planner.baselines.greedy) "
        "unless the best root action's value exceeds its value by more than this margin; None = "
        "always the best value",
    )
    planning_discount: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        allow_inf_nan=False,
        description="discount the planner optimises with (tree, rollouts, backups); None = the "
        "problem's search.discount, which always scores the episodes",
    )
    target_weight: float = Field(
        1.0,
        gt=0.0,
        allow_inf_nan=False,
        description="planner's reward for finding the target = target_weight x search.r_target "
        "(tree, rollouts, greedy goals); episodes are scored with search.r_target",
    )
    map_prior_floor: float | None = Field(
        None,
        gt=0.0,
        allow_inf_nan=False,
        description="planner's target distribution for root sampling and greedy goals: belief x "
        "(max(op_reward, 0) + floor x max(op_reward)), renormalised (the operator's map as a "
        "prior); None = the belief alone",
    )
    opening_steps: int = Field(
        0,
        ge=0,
        description="launch opening: fly up to this many first steps along a path planned at launch "
        "for the earliest expected finds under belief x max(op_reward, 0) (planner.opening), as "
        "long as nothing was sensed; needs the exact belief from a uniform prior; 0 = none",
    )
    opening_width: int = Field(256, ge=1, description="launch opening: beam width of its path search")
    mdp_target_seed: int = Field(
        0, ge=0, description="mdp rollout: seed of the target sampled at problem start"
    )


class BeliefConfig(_Frozen):
    """Which belief updater tracks the target's cell."""

    kind: BeliefKind = Field("exact", description="exact Bayes posterior or particle filter")
    n_particles: int = Field(10000, ge=1, description="particle filter size")


class PlannerSettings(_Frozen):
    """Everything a preset fixes: problem, solver and belief settings."""

    search: SearchConfig = SearchConfig()
    pomcp: PomcpConfig = PomcpConfig()
    belief: BeliefConfig = BeliefConfig()


_SECTIONS: dict[str, type[_Frozen]] = {
    "search": SearchConfig,
    "pomcp": PomcpConfig,
    "belief": BeliefConfig,
}


def _raise_from_validation(err: ValidationError, prefix: str) -> PlannerConfigError:
    """A PlannerConfigError whose message starts with the failing field path."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first.get("loc", ()) if p != "__root__")
    path = ".".join(p for p in (prefix, loc) if p) or "settings"
    msg = first.get("msg", "invalid").removeprefix("Value error, ")
    return PlannerConfigError(f"{path}: {msg}")


def validated(model: type[_Frozen], data: Mapping[str, Any], prefix: str = "") -> Any:
    """Build ``model`` from ``data``; PlannerConfigError (field path first) on bad input."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as err:
        raise _raise_from_validation(err, prefix) from None


def apply_overrides(settings: PlannerSettings, overrides: Mapping[str, Any] | None) -> PlannerSettings:
    """Return ``settings`` with ``overrides`` applied.

    Keys are dotted (``"pomcp.c"``) or bare when the name belongs to one section only
    (``"tree_queries"``, ``"abs_reward"``); ``"belief"`` alone sets ``belief.kind``.
    """
    if not overrides:
        return settings
    data = settings.model_dump()
    for key, value in overrides.items():
        if not isinstance(key, str) or not key:
            raise PlannerConfigError(f"overrides: key {key!r} must be a non-empty string")
        if key == "belief" and not isinstance(value, Mapping):
            data["belief"]["kind"] = value
            continue
        if "." in key:
            section, _, field = key.partition(".")
            if section not in _SECTIONS:
                raise PlannerConfigError(
                    f"overrides.{key}: unknown section {section!r}; use one of {sorted(_SECTIONS)}"
                )
            if field not in _SECTIONS[section].model_fields:
                raise PlannerConfigError(f"overrides.{key}: unknown setting {field!r} of {section}")
        else:
            owners = [s for s, m in _SECTIONS.items() if key in m.model_fields]
            if not owners:
                raise PlannerConfigError(f"overrides.{key}: unknown setting")
            if len(owners) > 1:
                raise PlannerConfigError(f"overrides.{key}: ambiguous; write {owners[0]}.{key}")
            section, field = owners[0], key
        data[section][field] = value
    try:
        return PlannerSettings.model_validate(data)
    except ValidationError as err:
        raise _raise_from_validation(err, "") from None
