"""The launch opening: a short path planned once, at launch, for the earliest expected finds.

Before the sensor reports anything, every policy flies a fixed path (the only history is "none,
none, ..."), so the expected reward/step of an early find, ``sum_x p(x) * r_target *
discount**T_x / T_x`` (``planner.early``), is a function of that path alone. This module
maximises it by a beam search over paths of ``horizon`` moves: a cell counts at the step ``t``
the path enters it, or at ``t + neighbour_delay`` when it is first sensed from a cell within
``d_obs`` (a direction observation, then usually one step into it). The target distribution
``p`` is the planner's (the belief x the operator's map, clipped at 0, in POMCP). Stay moves
never help and are not searched; moves off the grid are skipped. With ``z_neg > 0`` the
objective is an approximation (it treats a sensed cell as cleared).

:func:`predicted_beliefs` gives the exact posterior after "none" at every step of the path
from a uniform prior, which is how POMCP checks that nothing was sensed yet (docs/planner.md).
"""

from __future__ import annotations

import numpy as np

from planner.errors import PlannerConfigError
from planner.model import ACTION_DELTAS, Obs, SearchProblem

Cell = tuple[int, int]
_MOVES: tuple[int, ...] = (0, 1, 2, 3)  # north, south, west, east (ACTION_DELTAS rows)


def _ball(shape: tuple[int, int], d_obs: int) -> list[tuple[int, ...]]:
    """For each flat cell, the flat cells within Manhattan ``d_obs`` of it, itself excluded."""
    rows, cols = shape
    out: list[tuple[int, ...]] = []
    for r in range(rows):
        for c in range(cols):
            cells = []
            for dr in range(-d_obs, d_obs + 1):
                for dc in range(-d_obs, d_obs + 1):
                    if (dr or dc) and abs(dr) + abs(dc) <= d_obs and 0 <= r + dr < rows and 0 <= c + dc < cols:
                        cells.append((r + dr) * cols + c + dc)
            out.append(tuple(cells))
    return out


def plan_opening(
    prob: np.ndarray,
    start: Cell,
    *,
    horizon: int,
    width: int = 256,
    d_obs: int = 1,
    discount: float = 0.95,
    neighbour_delay: float = 1.3,
) -> np.ndarray:
    """((n + 1), 2) int64 cells, ``start`` first: the best path of n <= ``horizon`` moves found.

    The beam keeps the ``width`` best partial paths a step (ties: the earlier one, moves in
    action order), merging paths that reach the same cell having sensed the same cells. The path
    is empty (``start`` only) when ``prob`` has no mass.
    """
    p = np.asarray(prob, dtype=np.float64)
    if p.ndim != 2 or not np.all(np.isfinite(p)) or np.any(p < 0):
        raise PlannerConfigError("prob: must be a 2-D finite, non-negative array")
    rows, cols = p.shape
    r0, c0 = int(start[0]), int(start[1])
    if not (0 <= r0 < rows and 0 <= c0 < cols):
        raise PlannerConfigError(f"start: cell {start} is outside the {rows} x {cols} grid")
    if horizon < 0:
        raise PlannerConfigError(f"horizon: must be >= 0, got {horizon}")
    if width < 1:
        raise PlannerConfigError(f"width: must be >= 1, got {width}")
    if d_obs < 1:
        raise PlannerConfigError(f"d_obs: must be >= 1, got {d_obs}")
    if not (0.0 < discount <= 1.0):
        raise PlannerConfigError(f"discount: must be in (0, 1], got {discount}")
    if not (np.isfinite(neighbour_delay) and neighbour_delay >= 0.0):
        raise PlannerConfigError(f"neighbour_delay: must be finite and >= 0, got {neighbour_delay}")
    total = float(p.sum())
    if total <= 0.0 or horizon == 0:
        return np.array([[r0, c0]], dtype=np.int64)
    w = (p / total).ravel().tolist()
    ball = _ball((rows, cols), d_obs)
    s0 = r0 * cols + c0
    # a beam entry: (score, cell, sensed bitset, moves so far)
    beams: list[tuple[float, int, int, tuple[int, ...]]] = [(0.0, s0, 1 << s0, ())]
    for t in range(1, horizon + 1):
        g_in = discount**t / t
        g_near = discount ** (t + neighbour_delay) / (t + neighbour_delay)
        best: dict[tuple[int, int], tuple[float, int, int, tuple[int, ...]]] = {}
        order: list[tuple[int, int]] = []
        for score, cell, sensed, moves in beams:
            r, c = divmod(cell, cols)
            for a in _MOVES:
                nr, nc = r + int(ACTION_DELTAS[a, 0]), c + int(ACTION_DELTAS[a, 1])
                if not (0 <= nr < rows and 0 <= nc < cols):
                    continue
                nxt = nr * cols + nc
                gain, bits = 0.0, sensed
                if not (bits >> nxt) & 1:
                    gain += w[nxt] * g_in
                    bits |= 1 << nxt
                for j in ball[nxt]:
                    if not (bits >> j) & 1:
                        gain += w[j] * g_near
                        bits |= 1 << j
                key = (nxt, bits)
                entry = (score + gain, nxt, bits, (*moves, a))
                old = best.get(key)
                if old is None:
                    best[key] = entry
                    order.append(key)
                elif entry[0] > old[0]:
                    best[key] = entry
        if not order:
            break  # a 1-cell-wide grid in both directions: no move leaves the launch cell
        ranked = sorted(range(len(order)), key=lambda i: -best[order[i]][0])  # stable: ties keep order
        beams = [best[order[i]] for i in ranked[:width]]
    moves = beams[0][3]
    path = [(r0, c0)]
    for a in moves:
        r, c = path[-1]
        path.append((r + int(ACTION_DELTAS[a, 0]), c + int(ACTION_DELTAS[a, 1])))
    return np.asarray(path, dtype=np.int64)


def predicted_beliefs(problem: SearchProblem, path: np.ndarray) -> np.ndarray:
    """(n, rows, cols): the exact posterior after "none" at every step of ``path`` that allows it.

    Entry t is the uniform prior times the likelihood of "none" from path[1], ..., path[t],
    renormalised: the Bayes filter's belief when the flight so far sensed nothing. It stops
    before the first step after which "none" is impossible (the path has sensed every cell).
    """
    cells = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    rows, cols = problem.shape
    out = [np.full((rows, cols), 1.0 / (rows * cols))]
    for t in range(1, cells.shape[0]):
        b = out[-1] * problem.observation_likelihood((int(cells[t, 0]), int(cells[t, 1])), int(Obs.NONE))
        s = float(b.sum())
        if s <= 0.0:
            break
        out.append(b / s)
    return np.stack(out)
