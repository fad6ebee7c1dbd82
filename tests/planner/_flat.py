"""Tests' shorthand: POMCP built from the flat POMCP keys of 0.3 (``greedy_epsilon=0.2``, ``op_credit=...``).

The keys go through :func:`planner.config.apply_overrides`, whose legacy mapping moves them into
the heuristics' sections, and :meth:`POMCPPlanner.from_settings` builds the objects: the old
spelling keeps meaning what it meant.
"""

from __future__ import annotations

from typing import Any

from planner.config import PlannerSettings, apply_overrides
from planner.model import SearchProblem
from planner.pomcp import POMCPPlanner


def flat_settings(**flat: Any) -> PlannerSettings:
    """PlannerSettings from flat POMCP keys (``pomcp.KEY``), everything else at its defaults."""
    return apply_overrides(PlannerSettings(), {f"pomcp.{k}": v for k, v in flat.items()})


def flat_pomcp(problem: SearchProblem, **flat: Any) -> POMCPPlanner:
    """POMCP on ``problem`` with the flat POMCP keys ``flat``."""
    return POMCPPlanner.from_settings(problem, flat_settings(**flat))
