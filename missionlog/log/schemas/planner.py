"""Planner messages: each decision (``/planner/step``) and the belief after each update
(``/planner/belief``, the posterior over the target's cell).
"""

from __future__ import annotations

from typing import Annotated, Self

import numpy as np
from pydantic import Field, model_validator

from fusion.fixed_order import log, log_positive
from missionlog.log.schemas.base import Grid2D, Message
from planner.model import (
    ACTION_NAMES,  # action codes: 0 north (row-1), 1 south, 2 west (col-1), 3 east, 4 stay
)

__all__ = ["ACTION_NAMES", "PlannerBelief", "PlannerStep", "entropy_nats"]

NonNegInt = Annotated[int, Field(ge=0)]


class PlannerStep(Message):
    """One planner decision, made at ``robot_row``/``robot_col`` before the move."""

    step: NonNegInt
    map_revision: NonNegInt  # FusionMap.revision the policy was built from
    robot_row: NonNegInt
    robot_col: NonNegInt
    battery: int
    action: Annotated[int, Field(ge=0, le=4)]
    action_visits: list[NonNegInt] | None = None  # 5 per-action visit counts (POMCP)
    action_values: list[float] | None = None  # 5 per-action value estimates (POMCP)
    queries: NonNegInt | None = None  # tree queries spent
    depth: NonNegInt | None = None  # deepest tree depth reached
    plan_seed: int  # seed handed to policy.plan

    @model_validator(mode="after")
    def _five_actions(self) -> Self:
        for name in ("action_visits", "action_values"):
            val = getattr(self, name)
            if val is not None and len(val) != len(ACTION_NAMES):
                raise ValueError(f"{name}: {len(val)} entries, expected {len(ACTION_NAMES)}")
        return self

    @property
    def action_name(self) -> str:
        """The action as a word ("north", ...)."""
        return ACTION_NAMES[self.action]


class PlannerBelief(Message):
    """The belief after step ``step``'s update: probability of the target in each cell."""

    step: NonNegInt
    probabilities: Grid2D  # (rows, cols), sums to 1
    entropy_nats: Annotated[float, Field(ge=0)]
    searched_mass: Annotated[float, Field(ge=0, le=1)] | None = None  # prior mass of visited cells


def entropy_nats(probabilities: np.ndarray) -> float:
    """``entropy_nats`` of a belief: -sum p log p over the cells with p > 0, clipped at 0.

    The logarithm is fusion.fixed_order's (not numpy's, whose float64 log is the CPU's AVX-512
    variant or libm's), so the logged value is the same on every machine.
    """
    p = np.asarray(probabilities, dtype=np.float64)
    nz = p[p > 0]
    # log_positive: the same bits as log, in half the time (a recorded step computes this once)
    logs = log_positive(nz) if np.isfinite(nz.sum()) else log(nz)
    return float(max(0.0, -(nz * logs).sum()))
