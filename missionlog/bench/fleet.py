"""Fleet speed: one planning step of the whole fleet (K = 1, 2, 4) against K single-aircraft steps.

Setting: Walker Ranch, rescuer 1's fused map, north start (every aircraft launched there), the
``default`` preset with its tree asked on the launch opening (as ``pomcp_step_ms``), uniform
belief. ``single_step_ms`` is one POMCP decision and one Bayes update of one aircraft;
every repetition plans on a fresh state object, as every step of a mission does (the solver
reuses its inputs for the object it has just searched, which only the paired check of the same
step may do);
``fleet_step_ms[K]`` the ``fleet_pomcp`` decision of K aircraft (sequential allocation, each
conditioned on the cells of those before it) and K updates; ``fleet_step_ratio[K]`` is
``fleet_step_ms[K] / (K * single_step_ms)`` (at or below 1: a fleet step costs no more than K steps);
``independent_step_ms[K]`` is the same step of ``independent`` (K POMCPs, no coordination), for scale.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from missionlog.bench import median_time_s
from missionlog.bench.planner import _reward_map
from planner import make_policy, make_problem, make_updater
from planner.fleet.episode import fleet_problems
from planner.fleet.registry import build_fleet_policy
from planner.fleet.spec import identical_fleet
from planner.presets import settings_for

SIZES: tuple[int, ...] = (1, 2, 4)
_OVER = {"launch_opening.ask_inner": True}


def _single(repeats: int) -> float:
    reward, start = _reward_map()
    problem = make_problem(reward, start, preset="default")
    policy = make_policy("pomcp", problem, preset="default", overrides=_OVER)
    updater = make_updater("default")
    belief, state = updater.initial(problem), problem.initial_state()
    seeds = iter(range(10**6))

    def step() -> None:
        fresh = replace(state)  # a new step's state: the solver's inputs are built for it
        action, _ = policy.plan(fresh, belief, seed=next(seeds))
        updater.update(belief, problem.transition(fresh, action), action, 0, seed=0)

    return median_time_s(step, repeats=repeats)


def _fleet(k: int, repeats: int, planner: str = "fleet_pomcp") -> float:
    reward, start = _reward_map()
    settings = settings_for("default", _OVER)
    fleet = identical_fleet(k, start, settings.search.battery_max)
    problems = fleet_problems(reward, fleet, settings.search)
    policy = build_fleet_policy(planner, problems, settings)
    updater = make_updater("default")
    belief = updater.initial(problems[0])
    states = [p.initial_state() for p in problems]
    seeds = iter(range(10**6))

    def step() -> None:
        fresh = [replace(st) for st in states]  # a new step's states, as in a mission
        planned = policy.plan_fleet(fresh, belief, seeds=[next(seeds) for _ in states])
        b = belief
        for p, st, got in zip(problems, fresh, planned, strict=True):
            assert got is not None
            b = updater.update(b, p.transition(st, got[0]), got[0], 0, seed=0)

    return median_time_s(step, repeats=repeats)


def run(quick: bool = False) -> dict[str, Any]:
    """``single_step_ms``; ``fleet_step_ms``, ``fleet_step_ratio``, ``independent_step_ms`` by fleet size (as strings)."""
    repeats = 3 if quick else 7
    single = _single(repeats)
    fleet_ms = {str(k): 1e3 * _fleet(k, repeats) for k in SIZES}
    independent_ms = {str(k): 1e3 * _fleet(k, repeats, "independent") for k in SIZES}
    return {"single_step_ms": 1e3 * single, "fleet_step_ms": fleet_ms,
            "fleet_step_ratio": {k: v / (int(k) * 1e3 * single) for k, v in fleet_ms.items()},
            "independent_step_ms": independent_ms}
