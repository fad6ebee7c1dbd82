"""Target-search planning (paper III-B/C): the POMDP, beliefs, POMCP, baselines, episode runner.

Entry points: :func:`make_problem`, :func:`make_updater`, :func:`make_policy` (all driven by a
preset name and optional overrides) and :func:`planner.simulate.run_episode`.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from planner.belief import BayesUpdater, ParticleUpdater, Updater
from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.policy import Policy
from planner.presets import settings_for

POLICY_NAMES: tuple[str, ...] = ("pomcp", "lawnmower", "greedy")

__all__ = ["POLICY_NAMES", "make_policy", "make_problem", "make_updater", "settings_for"]


def make_problem(
    reward: np.ndarray,
    start: tuple[int, int],
    *,
    preset: str = "default",
    overrides: Mapping[str, Any] | None = None,
) -> SearchProblem:
    """A SearchProblem on ``reward`` (rows, cols) from ``start`` with the preset's search settings."""
    return SearchProblem(reward, start, settings_for(preset, overrides).search)


def make_updater(
    preset: str = "default",
    overrides: Mapping[str, Any] | None = None,
    *,
    settings: PlannerSettings | None = None,
) -> Updater:
    """The preset's belief updater: exact Bayes filter or bootstrap particle filter."""
    s = settings if settings is not None else settings_for(preset, overrides)
    if s.belief.kind == "particle":
        return ParticleUpdater(s.belief.n_particles)
    return BayesUpdater()


def make_policy(
    name: str,
    problem: SearchProblem,
    *,
    preset: str = "default",
    overrides: Mapping[str, Any] | None = None,
    visit_cells: np.ndarray | None = None,
    sketch_polygons: Sequence[np.ndarray] | None = None,
) -> Policy:
    """Build the policy ``name`` ("pomcp", "lawnmower", "greedy") for ``problem``.

    ``preset``/``overrides`` give POMCP's solver settings (the problem keeps its own search
    config; build it with :func:`make_problem` to apply a preset's). The lawnmower takes the
    operator's ``visit_cells`` ((K, 2) int, row/col) and ``sketch_polygons`` (list of (M, 2)
    float arrays in cell coordinates).
    """
    if not isinstance(problem, SearchProblem):
        raise PlannerConfigError(f"problem: must be a SearchProblem, got {type(problem).__name__}")
    if name == "pomcp":
        from planner.pomcp import POMCPPlanner

        return POMCPPlanner(problem, settings_for(preset, overrides).pomcp)
    if name == "lawnmower":
        module = importlib.import_module("planner.baselines.lawnmower")
        cells = np.zeros((0, 2), dtype=np.int64) if visit_cells is None else np.asarray(visit_cells)
        polys = [] if sketch_polygons is None else [np.asarray(p, dtype=float) for p in sketch_polygons]
        return module.LawnmowerPolicy(problem, visit_cells=cells, sketch_polygons=polys)
    if name == "greedy":
        module = importlib.import_module("planner.baselines.greedy")
        return module.GreedyPolicy(problem)
    raise PlannerConfigError(f"name: unknown policy {name!r}; use one of {list(POLICY_NAMES)}")
