"""The paper's MDP-abstraction rollout (section III-C): value iteration over position x battery.

Observations are removed and a target cell is sampled once at problem start; the resulting
policy (a table over battery level and cell) drives POMCP rollouts, which still collect the
full reward, operator map included. Solved once per problem by a compiled backward sweep
over battery levels (the battery strictly decreases, so one sweep is exact).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.pomcp import _kernels


def solve_mdp(problem: Any, target: tuple[int, int]) -> np.ndarray:
    """int8 (battery_max + 1, rows * cols): the optimal action for each battery level and cell of ``problem``.

    ``problem`` is a :class:`planner.model.SearchProblem` (not imported: planner.pomcp.heuristics, which
    the settings read, uses this module).
    """
    cfg = problem.config
    rows, cols = problem.shape
    return _kernels.mdp_value_iteration(
        rows, cols, problem.start[0], problem.start[1], problem.flat(target), cfg.battery_max,
        cfg.battery_cost, cfg.home_margin, float(cfg.r_time), float(cfg.r_target), float(cfg.discount),
    )


def sample_mdp_target(problem: Any, seed: int) -> tuple[int, int]:
    """The target cell of the abstraction: uniform over the grid (the initial belief), seeded."""
    rng = np.random.default_rng(seed)
    return problem.cell(int(rng.integers(problem.n_cells)))
