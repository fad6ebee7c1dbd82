"""POMCP (Silver and Veness 2010) for the target-search POMDP, with compiled simulations."""

from __future__ import annotations

from typing import Any

from planner.pomcp.solver import POMCPPlanner

__all__ = ["POMCPPlanner", "make_pomcp"]


def make_pomcp(problem: Any, settings: Any, context: Any) -> POMCPPlanner:
    """The registry's factory (planner.registry): the paper's POMCP (``pomcp``) with the heuristics the settings choose."""
    return POMCPPlanner.from_settings(problem, settings)
