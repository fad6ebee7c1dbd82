"""Gap filling: sense the one-cell gaps the flight has left between its swaths as it passes them.

A candidate (docs/planner.md, "Where POMCP loses targets"): every rescuer-4 target that POMCP
missed and greedy found lay two cells from POMCP's path, in a one-cell gap between two sensed
swaths, never re-flown before the battery ran out. Search managers brief "no gaps between
tracks"; this wrapper does that locally: an open cell (the belief still allows the target there)
whose two opposite neighbours were both sensed (or lie outside the grid) is a gap cell; when a
single move would sense gap cells, the move that senses most of them is taken instead of the
wrapped policy's (ties: the wrapped policy's move if it is among the best). Pure function of
(state, belief): recordings stay reproducible. Wraps any :class:`planner.policy.Policy`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from planner.model import N_ACTIONS, AgentState, SearchProblem
from planner.policy import Policy
from planner.search_theory import look_window, map_poa
from planner.sections import SettingsSection
from planner.wrappers.late_handover import covered_cells


class GapFillConfig(SettingsSection):
    """The ``gap_fill`` wrapper (planner.wrappers.gap_fill): sense the one-cell gaps left between swaths."""

    after_map_pos: float = Field(0.0, ge=0.0, le=1.0, allow_inf_nan=False,
                                 description="only once the looks covered this share of the map's POA (0: always)")
    max_coverage_loss: int | None = Field(
        None, ge=0, description="only a gap move sensing at most this many fewer new cells than the inner move (None: any)"
    )
    battery_reserve: int = Field(2, ge=0, description="only while more than this is left above the fly-home need")


def gap_cells(sensed: np.ndarray, open_: np.ndarray) -> np.ndarray:
    """(rows, cols) bool: open, unsensed cells whose west and east, or north and south, neighbours are sensed."""
    s = np.pad(np.asarray(sensed, dtype=bool), 1, constant_values=True)  # outside the grid counts as sensed
    horiz = s[1:-1, :-2] & s[1:-1, 2:]
    vert = s[:-2, 1:-1] & s[2:, 1:-1]
    return (horiz | vert) & ~np.asarray(sensed, dtype=bool) & np.asarray(open_, dtype=bool)


class GapFill:
    """``primary``'s move, unless one move senses gap cells (then the move that senses most)."""

    def __init__(self, primary: Policy, problem: SearchProblem, *, battery_reserve: int = 2,
                 after_map_pos: float = 0.0, max_coverage_loss: int | None = None) -> None:
        """``battery_reserve``: only deviate while more than this is left above the fly-home need;
        ``after_map_pos``: only once the looks covered this share of the map's POA (0: always);
        ``max_coverage_loss``: only take a gap move that senses at most this many fewer new open
        cells than the wrapped policy's move (None: any gap move)."""
        self.primary = primary
        self.problem = problem
        self.battery_reserve = int(battery_reserve)
        self.after_map_pos = float(after_map_pos)
        self.max_coverage_loss = None if max_coverage_loss is None else int(max_coverage_loss)
        self._poa = map_poa(problem.op_reward) if self.after_map_pos > 0 else None

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict[str, Any]]:
        """The gap-filling move (``info["gap_fill"]``) or the wrapped policy's."""
        action, info = self.primary.plan(state, belief, seed=seed)  # type: ignore[arg-type]
        info = {**info, "gap_fill": False}
        if info.get("opening"):
            return int(action), info
        p = self.problem
        sensed = covered_cells(state.visited, p.config.d_obs)
        if self._poa is not None and float(self._poa[sensed].sum()) < self.after_map_pos:
            return int(action), info
        probs = np.asarray(belief.probabilities())  # type: ignore[attr-defined]
        gaps = gap_cells(sensed, probs > 0)
        if not gaps.any():
            return int(action), info
        counts, fresh = self._counts(state, gaps, ~sensed & (probs > 0))
        if self.max_coverage_loss is not None:
            counts[fresh < fresh[int(action)] - self.max_coverage_loss] = 0
        best = int(counts.max())
        if best == 0:
            return int(action), info
        if counts[int(action)] == best:
            return int(action), info
        return int(np.flatnonzero(counts == best)[0]), {**info, "gap_fill": True}


    def _counts(self, state: AgentState, gaps: np.ndarray, fresh_cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per move: the gap cells and the new open cells its look would sense (0 for moves the battery forbids)."""
        p = self.problem
        counts = np.zeros(N_ACTIONS, dtype=np.int64)
        fresh = np.zeros(N_ACTIONS, dtype=np.int64)
        for a in range(N_ACTIONS - 1):
            nxt = p.move(state.robot, a)
            r, c, _ = look_window(p.config, nxt, p.shape)
            fresh[a] = int(fresh_cells[r, c].sum())
            if state.battery - p.config.battery_cost - int(p.home_distance[nxt]) <= p.config.home_margin + self.battery_reserve:
                continue
            counts[a] = int(gaps[r, c].sum())
        return counts, fresh


def gap_fill(primary: Policy, problem: SearchProblem, battery_reserve: int = 2, after_map_pos: float = 0.0,
             max_coverage_loss: int | None = None) -> GapFill:
    """Factory: ``GapFill(primary, problem, battery_reserve=..., after_map_pos=..., max_coverage_loss=...)``."""
    return GapFill(primary, problem, battery_reserve=battery_reserve, after_map_pos=after_map_pos,
                   max_coverage_loss=max_coverage_loss)


def make_gap_fill(inner: Policy, problem: SearchProblem, settings: Any, context: Any) -> Policy:
    """The registered factory ``gap_fill``: the ``gap_fill`` settings section around ``inner``."""
    s = settings.gap_fill
    return GapFill(inner, problem, battery_reserve=s.battery_reserve, after_map_pos=s.after_map_pos,
                   max_coverage_loss=s.max_coverage_loss)


def make_gap_fill_late(inner: Policy, problem: SearchProblem, settings: Any, context: Any) -> Policy:
    """The registered factory ``gap_fill_late``: gap filling once the map's POS passes one half."""
    return GapFill(inner, problem, after_map_pos=0.5)
