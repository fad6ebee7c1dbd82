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

from planner.handover import covered_cells
from planner.model import N_ACTIONS, AgentState, SearchProblem
from planner.policy import Policy
from planner.search_theory import look_window, map_poa


def gap_cells(sensed: np.ndarray, open_: np.ndarray) -> np.ndarray:
    """(rows, cols) bool: open, unsensed cells whose west and east, or north and south, neighbours are sensed."""
    s = np.pad(np.asarray(sensed, dtype=bool), 1, constant_values=True)  # outside the grid counts as sensed
    horiz = s[1:-1, :-2] & s[1:-1, 2:]
    vert = s[:-2, 1:-1] & s[2:, 1:-1]
    return (horiz | vert) & ~np.asarray(sensed, dtype=bool) & np.asarray(open_, dtype=bool)


class GapFill:
    """``primary``'s move, unless one move senses gap cells (then the move that senses most)."""

    def __init__(self, primary: Policy, problem: SearchProblem, *, battery_reserve: int = 2,
                 after_map_pos: float = 0.0) -> None:
        """``battery_reserve``: only deviate while more than this is left above the fly-home need;
        ``after_map_pos``: only once the looks covered this share of the map's POA (0: always)."""
        self.primary = primary
        self.problem = problem
        self.battery_reserve = int(battery_reserve)
        self.after_map_pos = float(after_map_pos)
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
        counts = np.zeros(N_ACTIONS, dtype=np.int64)
        for a in range(N_ACTIONS - 1):
            nxt = p.move(state.robot, a)
            if state.battery - p.config.battery_cost - int(p.home_distance[nxt]) <= p.config.home_margin + self.battery_reserve:
                continue
            r, c, _ = look_window(p.config, nxt, p.shape)
            counts[a] = int(gaps[r, c].sum())
        best = int(counts.max())
        if best == 0:
            return int(action), info
        if counts[int(action)] == best:
            return int(action), info
        return int(np.flatnonzero(counts == best)[0]), {**info, "gap_fill": True}


def gap_fill(primary: Policy, problem: SearchProblem, battery_reserve: int = 2, after_map_pos: float = 0.0) -> GapFill:
    """Factory: ``GapFill(primary, problem, battery_reserve=..., after_map_pos=...)``."""
    return GapFill(primary, problem, battery_reserve=battery_reserve, after_map_pos=after_map_pos)
