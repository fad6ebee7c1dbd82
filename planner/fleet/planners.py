"""Fleet planners: K aircraft planned on one belief, together or side by side.

- ``fleet_pomcp``: sequential allocation (after Hollinger et al. 2009, implicit coordination):
  in the fleet's order each aircraft's POMCP (the ``pomcp`` planner with its wrappers) plans on
  the belief conditioned on the cells the aircraft before it committed to (as if each of them
  reported "none" there: ``b(x) * P(none | cell_j, x)``, renormalised) with those cells counted
  as visited, so it does not plan to search what another is about to search. A commitment is
  the aircraft's next cell and the ``horizon - 1`` cells the greedy map-follower would fly after
  it (``plugins.fleet_pomcp.horizon``, default 20; 1: the next cell only).
- ``independent``: K POMCPs sharing the belief and the visited cells, each planning alone.
- ``fleet_greedy``: K greedy map-followers (``greedy``) sharing belief and visited cells.
- ``fleet_lawnmower``: K lawnmowers, the grid split into K sectors of contiguous columns with
  about the same number of cells; aircraft ``i`` sweeps sector ``i`` (boustrophedon, column by
  column), skipping cells any aircraft has visited, then the nearest cell left anywhere.
- any single-aircraft planner name: K independent copies of it (``pomcp`` with K aircraft is
  ``independent``); with K = 1 every fleet planner is its single-aircraft planner's mission
  (``fleet_lawnmower`` is the sector sweep, not the ``lawnmower`` baseline's stages).

A fleet factory is ``factory(problems, settings, contexts) -> FleetPolicy`` (one problem and one
:class:`planner.registry.PlannerContext` per aircraft); see :mod:`planner.registry`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.baselines.lawnmower import boustrophedon
from planner.baselines.moves import manhattan_from, step_toward_x_first
from planner.belief import Belief, DiscreteBelief
from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.model import AgentState, Obs, SearchProblem
from planner.policy import Policy

Cell = tuple[int, int]


@dataclass
class IndependentFleet:
    """K policies, each planning its aircraft alone on the shared belief."""

    policies: Sequence[Policy]

    def plan_fleet(self, states: Sequence[AgentState | None], belief: Belief, *,
                   seeds: Sequence[int]) -> list[tuple[int, dict[str, Any]] | None]:
        """Each asking aircraft's own policy, with its own seed."""
        return [None if st is None else self.policies[i].plan(st, belief, seed=int(seeds[i]))
                for i, st in enumerate(states)]


def conditioned_belief(problem: SearchProblem, belief: Belief, cells: Sequence[Cell]) -> Belief:
    """``belief`` as if the sensor reported "none" at each of ``cells`` (the belief itself when none)."""
    if not cells:
        return belief
    w = np.array(belief.probabilities(), dtype=np.float64)  # a copy: finite, >= 0 (a belief)
    for cell in cells:
        w *= problem.observation_likelihood(cell, int(Obs.NONE))
    total = float(w.sum())
    if not total > 0.0:
        return belief  # every bit of mass sits where another aircraft is going: nothing to condition on
    w /= total
    w.setflags(write=False)
    return DiscreteBelief(w)


@dataclass
class SequentialFleet:
    """Sequential allocation: aircraft ``i`` plans given the cells aircraft ``0..i-1`` committed to.

    An aircraft's commitment is its next cell and, with ``horizon`` > 1, the ``horizon - 1`` cells
    its ``followers`` policy (the greedy map-follower) would fly after it if nothing were sensed.
    """

    policies: Sequence[Policy]
    problems: Sequence[SearchProblem]
    horizon: int = 1
    followers: Sequence[Policy] = ()

    def plan_fleet(self, states: Sequence[AgentState | None], belief: Belief, *,
                   seeds: Sequence[int]) -> list[tuple[int, dict[str, Any]] | None]:
        """In the fleet's order: condition on the committed cells, plan, commit."""
        return self.plan_views([None if st is None else (st, belief) for st in states], seeds=seeds)

    def plan_views(self, views: Sequence[tuple[AgentState, Belief] | None], *,
                   seeds: Sequence[int]) -> list[tuple[int, dict[str, Any]] | None]:
        """:meth:`plan_fleet` where each aircraft starts from its own (state, belief) view (None: not
        planned); the shared belief's view is conditioned cell by cell as it is committed."""
        out: list[tuple[int, dict[str, Any]] | None] = []
        committed: list[Cell] = []
        shared = next((v[1] for v in views if v is not None), None)  # the first asking aircraft's belief
        shared_cond = shared
        for i, got in enumerate(views):
            if got is None:
                out.append(None)
                continue
            view, own = got
            if committed:
                visited = view.visited.copy()
                for c in committed:
                    visited[c] = True
                visited.setflags(write=False)
                view = replace(view, visited=visited)
            is_shared = own is shared
            view_belief = shared_cond if is_shared else conditioned_belief(self.problems[i], own, committed)
            action, info = self.policies[i].plan(view, view_belief, seed=int(seeds[i]))
            info = dict(info)
            info["conditioned_on"] = [list(c) for c in committed]
            out.append((int(action), info))
            if any(v is not None for v in views[i + 1:]):  # what the next ones plan around
                path, after = self._commitment(i, view, int(action), view_belief)
                committed.extend(path)
                if is_shared:
                    shared_cond = after
        return out

    def _commitment(self, i: int, state: AgentState, action: int, belief: Belief) -> tuple[list[Cell], Belief]:
        """Aircraft ``i``'s committed cells from ``state`` (its action, then its follower's moves) and the
        belief conditioned on "none" at each."""
        p = self.problems[i]
        cells: list[Cell] = []
        st, a = state, action
        for h in range(max(1, self.horizon)):
            if h > 0:
                if not self.followers or p.battery_terminal(st):
                    break
                a = int(self.followers[i].plan(st, belief, seed=0)[0])
            st = p.transition(st, a)
            cells.append(st.robot)
            belief = conditioned_belief(p, belief, [st.robot])
        return cells, belief


def column_sectors(shape: tuple[int, int], k: int) -> list[np.ndarray]:
    """K (rows, cols) bool masks of contiguous column strips with about rows * cols / K cells each."""
    rows, cols = shape
    k = max(1, min(int(k), cols))
    bounds = [round(j * cols / k) for j in range(k + 1)]
    masks = []
    for j in range(k):
        m = np.zeros(shape, dtype=bool)
        m[:, bounds[j]:bounds[j + 1]] = True
        masks.append(m)
    return masks


class SectorLawnmower:
    """One aircraft's lawnmower over its sector (module docstring): x-first to the first unvisited cell."""

    stateless = True

    def __init__(self, problem: SearchProblem, sector: np.ndarray) -> None:
        self.problem = problem
        self.order = boustrophedon(sector, problem.start)  # (M, 2), fixed at build

    def plan(self, state: AgentState, belief: Belief, *, seed: int) -> tuple[int, dict[str, Any]]:
        """Toward the first cell of the sector nobody visited that this battery can reach and come home
        from, else the nearest such cell anywhere, else home."""
        p = self.problem
        dist = manhattan_from(state.robot, p.shape)
        budget = state.battery - p.config.home_margin - 1  # never end the sortie before the goal
        reach = (dist + p.home_distance) <= budget
        open_cells = ~state.visited & reach
        if len(self.order):
            left = open_cells[self.order[:, 0], self.order[:, 1]]
            if left.any():
                r, c = self.order[int(np.argmax(left))]
                return step_toward_x_first(state.robot, (int(r), int(c))), {"stage": "sector"}
        cells = np.argwhere(open_cells)
        if cells.size == 0:
            return step_toward_x_first(state.robot, p.start), {"stage": "home"}
        r, c = cells[int(np.argmin(dist[cells[:, 0], cells[:, 1]]))]
        return step_toward_x_first(state.robot, (int(r), int(c))), {"stage": "rest"}


def _singles(name: str, problems: Sequence[SearchProblem], settings: PlannerSettings,
             contexts: Sequence[Any]) -> list[Policy]:
    from planner.registry import build_policy

    return [build_policy(name, p, settings, ctx) for p, ctx in zip(problems, contexts, strict=True)]


DEFAULT_HORIZON = 20


def fleet_horizon(settings: PlannerSettings) -> int:
    """``plugins.fleet_pomcp.horizon`` (default :data:`DEFAULT_HORIZON`): the committed cells per aircraft."""
    raw = settings.plugins.get("fleet_pomcp", {}).get("horizon", DEFAULT_HORIZON)
    if isinstance(raw, bool) or not isinstance(raw, int) or not 1 <= raw <= 1000:
        raise PlannerConfigError(f"plugins.fleet_pomcp.horizon: must be an integer in 1..1000, got {raw!r}")
    return int(raw)


def make_fleet_pomcp(problems: Sequence[SearchProblem], settings: PlannerSettings, contexts: Sequence[Any]) -> SequentialFleet:
    """The registry's ``fleet_pomcp``: sequential allocation over K ``pomcp`` policies, greedy continuations."""
    horizon = fleet_horizon(settings)
    followers = _singles("greedy", problems, settings, contexts) if horizon > 1 else []
    return SequentialFleet(_singles("pomcp", problems, settings, contexts), list(problems), horizon, followers)


def make_independent(problems: Sequence[SearchProblem], settings: PlannerSettings,
                     contexts: Sequence[Any]) -> IndependentFleet:
    """The registry's ``independent``: K ``pomcp`` policies, no coordination."""
    return IndependentFleet(_singles("pomcp", problems, settings, contexts))


def make_fleet_greedy(problems: Sequence[SearchProblem], settings: PlannerSettings,
                      contexts: Sequence[Any]) -> IndependentFleet:
    """The registry's ``fleet_greedy``: K greedy map-followers."""
    return IndependentFleet(_singles("greedy", problems, settings, contexts))


def make_fleet_lawnmower(problems: Sequence[SearchProblem], settings: PlannerSettings,
                         contexts: Sequence[Any]) -> IndependentFleet:
    """The registry's ``fleet_lawnmower``: K sector lawnmowers."""
    sectors = column_sectors(problems[0].shape, len(problems))
    return IndependentFleet([SectorLawnmower(p, sectors[i % len(sectors)]) for i, p in enumerate(problems)])
