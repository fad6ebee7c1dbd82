"""``fleet_wedges``: the belief split into K wedges of equal mass around the launch point.

From a shared launch point every aircraft pays the same transit out; what the fleet can share is
the search after it. Each step the cells are weighed by what is left to find there, the belief
times the greedy map-follower's exploration weight of the operator reward (``max(r, 0)`` plus a
floor) on the unvisited cells a full battery can reach and come home from; they are ordered by
their bearing from the fleet's launch point (the mean of the launch cells) and cut into K arcs of
equal weight, the first
cut at the emptiest direction (the lowest mass of 72 bearing bins of 5 degrees, smoothed over
three); the arcs go to the aircraft by the assignment that keeps the airborne ones closest to
their arc's mean bearing (every permutation for K <= 6, else rotations), so an aircraft keeps its
part of the sky while the belief moves. Each aircraft then plans with the sequential allocation
of ``fleet_pomcp`` on its own view: the cells outside its arc count as visited (no operator
reward there) and their belief is scaled by ``outside`` (default 0.1) and renormalised, so a
strong lead outside still draws it; an aircraft whose arc holds nothing plans on the whole belief.
With one aircraft asking (and so with one aircraft: ``pomcp``) there is no split. This is the
sector practice of ground teams from a common datum, weighted by the belief, made dynamic.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from planner.baselines.greedy import exploration_weights
from planner.belief import Belief, DiscreteBelief
from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.fleet.planners import SequentialFleet, _singles, fleet_horizon
from planner.model import AgentState, SearchProblem

N_BINS = 72
DEFAULT_OUTSIDE = 0.1


def bearings(shape: tuple[int, int], centre: tuple[float, float]) -> np.ndarray:
    """(rows, cols) bearing of every cell from ``centre``, radians clockwise from north in [0, 2 pi)."""
    rr, cc = np.indices(shape, dtype=np.float64)
    return np.mod(np.arctan2(cc - centre[1], centre[0] - rr), 2.0 * np.pi)


def wedge_labels(mass: np.ndarray, theta: np.ndarray, k: int) -> np.ndarray:
    """(rows, cols) int label 0..k-1 of the arc of each cell: k arcs of equal ``mass``, clockwise
    from the emptiest bearing bin."""
    flat_m, flat_t = mass.ravel(), theta.ravel()
    hist = np.bincount(np.minimum((flat_t / (2 * np.pi) * N_BINS).astype(np.int64), N_BINS - 1),
                       weights=flat_m, minlength=N_BINS)
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    cut = (int(np.argmin(smooth)) + 0.5) * 2 * np.pi / N_BINS  # the middle of the emptiest bin
    rotated = np.mod(flat_t - cut, 2 * np.pi)
    order = np.lexsort((np.arange(rotated.size), rotated))  # by bearing, then flat index: deterministic
    cum = np.cumsum(flat_m[order])
    total = cum[-1] if cum.size else 0.0
    labels = np.zeros(rotated.size, dtype=np.int64)
    if total > 0.0:
        # a cell belongs to the arc holding the middle of its mass
        labels[order] = np.minimum(((cum - 0.5 * flat_m[order]) / total * k).astype(np.int64), k - 1)
    return labels.reshape(mass.shape)


def arc_means(mass: np.ndarray, theta: np.ndarray, labels: np.ndarray, k: int) -> list[float | None]:
    """The mass-weighted circular mean bearing of each arc (None for an arc without mass)."""
    out: list[float | None] = []
    for j in range(k):
        sel = labels == j
        w = mass[sel]
        if not w.sum() > 0.0:
            out.append(None)
            continue
        out.append(float(np.mod(np.arctan2((w * np.sin(theta[sel])).sum(), (w * np.cos(theta[sel])).sum()),
                                2 * np.pi)))
    return out


def assign_arcs(aircraft: Sequence[float | None], arcs: Sequence[float | None]) -> tuple[int, ...]:
    """Arc of each aircraft: the permutation with the least summed angle between an airborne
    aircraft's bearing and its arc's mean (None on either side costs nothing); first on ties."""
    k = len(arcs)

    def cost(perm: Sequence[int]) -> float:
        """Summed angle between each aircraft with a side and its arc's mean under ``perm``."""
        total = 0.0
        for a, j in zip(aircraft, perm, strict=True):
            m = arcs[j]
            if a is not None and m is not None:
                d = abs(a - m) % (2 * np.pi)
                total += min(d, 2 * np.pi - d)
        return total

    perms = (itertools.permutations(range(k)) if k <= 6
             else (tuple((i + s) % k for i in range(k)) for s in range(k)))
    return min(perms, key=cost)


@dataclass
class WedgeFleet:
    """Sequential allocation of ``fleet_pomcp``, each aircraft on its own arc of the belief (module docstring)."""

    sequential: SequentialFleet
    outside: float = DEFAULT_OUTSIDE
    centre: tuple[float, float] = field(init=False)
    theta: np.ndarray = field(init=False)
    weight: np.ndarray = field(init=False)  # exploration weight on the cells in reach, 0 elsewhere

    def __post_init__(self) -> None:
        probs = self.sequential.problems
        starts = np.array([p.start for p in probs], dtype=np.float64)
        self.centre = (float(starts[:, 0].mean()), float(starts[:, 1].mean()))
        self.theta = bearings(probs[0].shape, self.centre)
        reach = np.zeros(probs[0].shape, dtype=bool)
        for p in probs:  # out and back on one battery
            reach |= 2 * np.asarray(p.home_distance) <= p.config.battery_max - p.config.home_margin
        self.weight = np.where(reach, exploration_weights(np.asarray(probs[0].op_reward, dtype=np.float64)), 0.0)

    def views(self, states: Sequence[AgentState | None], belief: Belief) -> list[tuple[AgentState, Belief] | None]:
        """Each asking aircraft's state and belief restricted to its arc (unchanged with one asking)."""
        asking = [i for i, st in enumerate(states) if st is not None]
        if len(asking) < 2:
            return [None if st is None else (st, belief) for st in states]
        belief_p = np.asarray(belief.probabilities(), dtype=np.float64)
        first = states[asking[0]]
        assert first is not None
        mass = belief_p * self.weight * ~first.visited  # what is left to find (the visited cells are the fleet's)
        labels = wedge_labels(mass, self.theta, len(asking))
        means = arc_means(mass, self.theta, labels, len(asking))
        own = [self._bearing(states[i].robot) for i in asking]  # type: ignore[union-attr]
        perm = assign_arcs(own, means)
        out: list[tuple[AgentState, Belief] | None] = [None] * len(states)
        for i, j in zip(asking, perm, strict=True):
            st = states[i]
            assert st is not None
            inside = labels == j
            if not mass[inside].sum() > 0.0:  # nothing left on its arc: the whole belief is its to plan on
                out[i] = (st, belief)
                continue
            visited = st.visited | ~inside
            visited.setflags(write=False)
            w = belief_p * np.where(inside, 1.0, self.outside)
            total = float(w.sum())
            if total > 0.0:
                w /= total
                w.setflags(write=False)
            view_belief: Belief = DiscreteBelief(w) if total > 0.0 else belief
            out[i] = (replace(st, visited=visited), view_belief)
        return out

    def _bearing(self, cell: tuple[int, int]) -> float | None:
        """The bearing of ``cell`` from the centre; None within one cell of it (on the pad: no side yet)."""
        dr, dc = cell[0] - self.centre[0], cell[1] - self.centre[1]
        if abs(dr) + abs(dc) <= 1.0:
            return None
        return float(np.mod(np.arctan2(dc, -dr), 2 * np.pi))

    def plan_fleet(self, states: Sequence[AgentState | None], belief: Belief, *,
                   seeds: Sequence[int]) -> list[tuple[int, dict[str, Any]] | None]:
        """Every asking aircraft planned by the sequential allocation, each on its own view."""
        views = self.views(states, belief)
        return self.sequential.plan_views(views, seeds=seeds)


def wedge_outside(settings: PlannerSettings) -> float:
    """``plugins.fleet_wedges.outside`` (default :data:`DEFAULT_OUTSIDE`): the weight of the belief outside an arc."""
    raw = settings.plugins.get("fleet_wedges", {}).get("outside", DEFAULT_OUTSIDE)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not 0.0 <= float(raw) <= 1.0:
        raise PlannerConfigError(f"plugins.fleet_wedges.outside: must be a number in 0..1, got {raw!r}")
    return float(raw)


def make_fleet_wedges(problems: Sequence[SearchProblem], settings: PlannerSettings, contexts: Sequence[Any]) -> WedgeFleet:
    """The registry's ``fleet_wedges``: ``fleet_pomcp``'s sequential allocation, one arc of the belief each."""
    horizon = fleet_horizon(settings)
    followers = _singles("greedy", problems, settings, contexts) if horizon > 1 else []
    seq = SequentialFleet(_singles("pomcp", problems, settings, contexts), list(problems), horizon, followers)
    return WedgeFleet(seq, wedge_outside(settings))
