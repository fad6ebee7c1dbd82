"""The expected reward/step of early finds: a screening proxy and an upper bound (docs/planner.md).

Reward/step (discounted return / steps) is dominated by the discounted ``r_target`` of very
early finds, ``r_target * discount**T / T``. Over 400 draws it is noisy, so planner settings are
screened by its expectation under a target distribution (the truth model, used only to score):

- :func:`first_find_times`: along a flight that sensed nothing (the target elsewhere), the step
  at which each cell would have been found: ``t`` when the flight enters it at step ``t`` before
  sensing it, ``t + neighbour_delay`` when it is first sensed from a neighbour at step ``t`` (a
  direction observation, then usually one step into it);
- :func:`expected_early_score`: ``sum_x p(x) * r_target * discount**T_x / T_x``;
- :func:`early_score_bound`: an upper bound of that expectation for any policy with a
  ``d_obs = 1``, ``z_neg = 0`` sensor (every cell but the first one entered is sensed before it is
  entered): at most one find at step 1, four at step 2 and three a step after that, none before
  its Manhattan distance from the launch; the heaviest cells take the earliest slots.
"""

from __future__ import annotations

import heapq

import numpy as np

from planner.errors import PlannerConfigError

Cell = tuple[int, int]


def first_find_times(
    path: np.ndarray, shape: tuple[int, int], *, d_obs: int = 1, neighbour_delay: float = 1.3
) -> np.ndarray:
    """(rows, cols) float: when each cell would be found along ``path`` ((N, 2), launch first).

    A cell entered at step t before it was sensed gets t; a cell first sensed from a cell within
    ``d_obs`` at step t gets ``t + neighbour_delay``; the launch cell and cells never sensed get inf.
    """
    p = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    if p.shape[0] < 1:
        raise PlannerConfigError("path: needs at least the launch cell")
    if d_obs < 1:
        raise PlannerConfigError(f"d_obs: must be >= 1, got {d_obs}")
    if not (np.isfinite(neighbour_delay) and neighbour_delay >= 0.0):
        raise PlannerConfigError(f"neighbour_delay: must be finite and >= 0, got {neighbour_delay}")
    rows, cols = shape
    times = np.full(shape, np.inf)
    sensed = np.zeros(shape, dtype=bool)
    sensed[int(p[0, 0]), int(p[0, 1])] = True  # the launch cell: never found (it is not entered)
    rr, cc = np.mgrid[0:rows, 0:cols]
    for t in range(1, p.shape[0]):
        r, c = int(p[t, 0]), int(p[t, 1])
        if not sensed[r, c]:
            times[r, c] = t
            sensed[r, c] = True
        ball = (np.abs(rr - r) + np.abs(cc - c) <= d_obs) & ~sensed
        times[ball] = t + neighbour_delay
        sensed |= ball
    return times


def _check_distribution(prob: np.ndarray) -> np.ndarray:
    q = np.asarray(prob, dtype=np.float64)
    if q.ndim != 2 or not np.all(np.isfinite(q)) or np.any(q < 0) or q.sum() <= 0:
        raise PlannerConfigError("prob: must be a 2-D finite, non-negative array, not all zero")
    return q / q.sum()


def expected_early_score(
    times: np.ndarray, prob: np.ndarray, *, r_target: float = 1000.0, discount: float = 0.95
) -> float:
    """``sum_x prob(x) * r_target * discount**T_x / T_x`` over the cells with a finite T_x >= 1."""
    q = _check_distribution(prob)
    t = np.asarray(times, dtype=np.float64)
    if t.shape != q.shape:
        raise PlannerConfigError(f"times: shape {t.shape} != prob {q.shape}")
    m = np.isfinite(t) & (t >= 1.0)
    return float(np.sum(q[m] * r_target * discount ** t[m] / t[m]))


def early_score_bound(
    prob: np.ndarray, start: Cell, *, r_target: float = 1000.0, discount: float = 0.95, horizon: int = 1000
) -> float:
    """Upper bound of :func:`expected_early_score` over policies (module docstring), finds <= ``horizon``."""
    q = _check_distribution(prob)
    rows, cols = q.shape
    if not (0 <= start[0] < rows and 0 <= start[1] < cols):
        raise PlannerConfigError(f"start: {start} is outside the {rows} x {cols} grid")
    rr, cc = np.mgrid[0:rows, 0:cols]
    dist = (np.abs(rr - start[0]) + np.abs(cc - start[1])).ravel()
    dist = np.maximum(dist, 1)  # the launch cell too is found no sooner than step 1
    mass = q.ravel()
    order = np.argsort(dist, kind="stable")
    heap: list[tuple[float, int]] = []
    i, total = 0, 0.0
    for t in range(1, horizon + 1):
        while i < order.size and dist[order[i]] <= t:
            heapq.heappush(heap, (-float(mass[order[i]]), int(order[i])))
            i += 1
        for _ in range(1 if t == 1 else 4 if t == 2 else 3):
            if not heap:
                break
            w, _cell = heapq.heappop(heap)
            total += -w * r_target * discount**t / t
    return total
