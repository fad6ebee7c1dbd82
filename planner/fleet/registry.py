"""The fleet planners by name: ``fleet_pomcp`` and its baselines, or K copies of any planner.

A fleet planner is a factory ``factory(problems, settings, contexts) -> FleetPolicy`` (one
:class:`planner.model.SearchProblem` and :class:`planner.registry.PlannerContext` per aircraft),
registered by one line in :data:`FLEET_PLANNERS`; any single-aircraft planner of
:mod:`planner.registry` flies a fleet as K independent copies. This module sits above the
single-aircraft registry, which knows nothing of fleets.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from planner.config import PlannerSettings
from planner.errors import PlannerConfigError
from planner.fleet.planners import IndependentFleet
from planner.model import SearchProblem
from planner.registry import PlannerContext, build_policy, load_target, planner_names

# name -> "module:attribute" of a fleet factory ``factory(problems, settings, contexts) -> FleetPolicy``
FLEET_PLANNERS: dict[str, str] = {
    "fleet_pomcp": "planner.fleet.planners:make_fleet_pomcp",
    "independent": "planner.fleet.planners:make_independent",
    "fleet_greedy": "planner.fleet.planners:make_fleet_greedy",
    "fleet_lawnmower": "planner.fleet.planners:make_fleet_lawnmower",
    "fleet_wedges": "planner.fleet.wedges:make_fleet_wedges",
}


# fleet planner -> the single-aircraft planner it is with one aircraft (the K = 1 property, tested
# bit for bit in tests/planner/test_fleet.py); a fleet planner not listed is its own
ONE_AIRCRAFT: dict[str, str] = {"fleet_pomcp": "pomcp", "independent": "pomcp", "fleet_greedy": "greedy",
                                 "fleet_wedges": "pomcp"}


def one_aircraft_planner(name: str) -> str:
    """The planner ``name`` flies with one aircraft: two names with the same one fly the same episodes."""
    return ONE_AIRCRAFT.get(name, name)


def fleet_planner_names() -> tuple[str, ...]:
    """The planners that can fly a fleet: the fleet planners, then every single-aircraft planner (K copies)."""
    return tuple(FLEET_PLANNERS) + planner_names()


def check_fleet_planner(name: str, where: str = "planner") -> str:
    """``name`` when it can fly a fleet; PlannerConfigError naming ``where`` otherwise."""
    names = fleet_planner_names()
    if name not in names:
        raise PlannerConfigError(f"{where}: unknown planner {name!r}; use one of {', '.join(names)}")
    return name


def build_fleet_policy(name: str, problems: Sequence[SearchProblem], settings: PlannerSettings,
                       contexts: Sequence[PlannerContext] | None = None) -> Any:
    """Planner ``name``'s fleet policy for one problem per aircraft: a fleet planner, or K copies of a single one."""
    check_fleet_planner(name)
    if not problems:
        raise PlannerConfigError("problems: a fleet needs at least one aircraft")
    ctxs = list(contexts) if contexts is not None else [PlannerContext.of(p) for p in problems]
    if len(ctxs) != len(problems):
        raise PlannerConfigError(f"contexts: {len(ctxs)} for {len(problems)} aircraft")
    if name in FLEET_PLANNERS:
        return load_target(FLEET_PLANNERS[name], name)(list(problems), settings, ctxs)
    return IndependentFleet([build_policy(name, p, settings, c) for p, c in zip(problems, ctxs, strict=True)])
