"""planner.registry and planner.wrappers: planners by name, wrappers around any policy, the settings sections."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import planner
from planner import make_policy, make_updater, register_planner
from planner.config import PlannerSettings, settings_overrides
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.presets import settings_for
from planner.registry import (
    PlannerContext,
    build_policy,
    planner_entries,
    planner_names,
    planner_version,
    unregister_planner,
)
from planner.simulate import run_episode
from planner.wrappers import GreedyFallback, LaunchOpening


class _East:
    """Always east; reports values that prefer east by ``lead`` over every other action."""

    def __init__(self, problem: SearchProblem, lead: float | None) -> None:
        self.problem, self.lead = problem, lead
        self.calls = 0

    def plan(self, state: Any, belief: Any, *, seed: int) -> tuple[int, dict[str, Any]]:
        self.calls += 1
        if self.lead is None:
            return 3, {}
        return 3, {"action_values": [0.0, 0.0, 0.0, self.lead, 0.0], "action_visits": [1, 1, 1, 1, 1]}


@pytest.fixture
def east_planner():
    seen: dict[str, Any] = {}

    def factory(problem: SearchProblem, settings: PlannerSettings, context: PlannerContext) -> _East:
        seen.update(settings=settings, context=context)
        return _East(problem, settings.planner_section("east").get("lead"))

    register_planner("east", factory)
    yield seen
    unregister_planner("east")


def _problem() -> SearchProblem:
    reward = np.zeros((6, 8))
    reward[0, 0] = 50.0  # the greedy baseline heads north-west, the test planner east
    return SearchProblem(reward, (3, 3))


def test_built_ins_and_their_sources() -> None:
    assert planner_names()[:3] == ("pomcp", "lawnmower", "greedy")
    assert planner.POLICY_NAMES == planner_names()
    assert {planner_entries()[n].source for n in ("pomcp", "lawnmower", "greedy")} == {"builtin"}
    assert planner_version("pomcp").startswith("missionlog ")


def test_a_runtime_planner_gets_settings_context_and_wrappers(east_planner: dict) -> None:
    p = _problem()
    assert "east" in planner_names() and planner_entries()["east"].source == "runtime"
    assert planner_version("east") == "runtime"
    cells = np.array([[1, 2]])
    policy = make_policy("east", p, overrides={"plugins.east.lead": 5.0}, visit_cells=cells,
                         sketch_polygons=[np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 0.0]])])
    ctx = east_planner["context"]
    assert ctx.launch_cell == (3, 3) and ctx.visit_cells.tolist() == [[1, 2]] and len(ctx.sketch_polygons) == 1
    assert isinstance(policy, _East)  # no wrappers unless the settings list them for this name
    s, b = p.initial_state(), make_updater().initial(p)
    assert policy.plan(s, b, seed=0)[0] == 3
    # the greedy fallback around a plug-in: its values (lead 5) do not beat a margin of 10 -> greedy's move
    wrapped = make_policy("east", p, overrides={"plugins.east.lead": 5.0, "wrappers.east": "greedy_fallback"})
    assert isinstance(wrapped, GreedyFallback)
    action, info = wrapped.plan(s, b, seed=0)
    assert info["fallback"] is True and action != 3 and wrapped.inner.calls == 1
    # a lead above the margin keeps the plug-in's move; no values at all: never overruled
    for lead, margin in ((30.0, 10.0), (None, 0.0)):
        w = make_policy("east", p, overrides={"plugins.east": {} if lead is None else {"lead": lead},
                                              "wrappers.east": ["greedy_fallback"], "greedy_fallback.margin": margin})
        assert w.plan(s, b, seed=0)[0] == 3


def test_the_opening_wraps_a_plug_in_and_hands_back(east_planner: dict) -> None:
    p = SearchProblem(np.pad(np.full((5, 3), 5.0), ((0, 0), (6, 0))), (2, 1))
    policy = make_policy("east", p, overrides={"wrappers.east": "launch_opening", "launch_opening.steps": 4})
    assert isinstance(policy, LaunchOpening)
    opening = policy.opening_path()
    seen: list[bool] = []
    res = run_episode(p, policy, make_updater(), (0, 0), seed=1, max_steps=7,
                      on_step=lambda rec: seen.append(rec.info["opening"]))
    np.testing.assert_array_equal(res.path[: opening.shape[0]], opening)
    assert seen == [True] * (opening.shape[0] - 1) + [False] * (7 - opening.shape[0] + 1)
    assert policy.inner.calls == 7  # the inner policy is asked every step, opening or not


def test_names_and_factories_are_checked(east_planner: dict) -> None:
    p = _problem()
    with pytest.raises(PlannerConfigError, match=r"^planner: unknown planner 'astar'; use one of pomcp, lawnmower"):
        make_policy("astar", p)
    for bad in ("Astar", "a.b", "a,b", "", "9x"):
        with pytest.raises(PlannerConfigError, match="register_planner: planner name"):
            register_planner(bad, lambda *a: None)
    for taken in ("pomcp", "east"):
        with pytest.raises(PlannerConfigError, match="already registered"):
            register_planner(taken, lambda *a: None)
    register_planner("broken", lambda problem, settings, context: object())
    try:
        with pytest.raises(PlannerConfigError, match="planner 'broken': its factory returned object"):
            build_policy("broken", p, settings_for("default"))
    finally:
        unregister_planner("broken")
    with pytest.raises(PlannerConfigError, match="^wrappers: east: unknown wrapper .no_such_wrapper."):
        make_policy("east", p, overrides={"wrappers.east": "greedy_fallback,no_such_wrapper"})
    with pytest.raises(PlannerConfigError, match="a wrapper is listed twice"):
        make_policy("east", p, overrides={"wrappers.east": "launch_opening,launch_opening"})


def test_presets_say_which_wrappers_they_use() -> None:
    assert settings_for("paper").wrappers == {}
    assert settings_for("default").wrappers == {"pomcp": ("greedy_fallback", "launch_opening")}
    p = _problem()
    assert type(make_policy("pomcp", p, preset="paper")).__name__ == "POMCPPlanner"
    assert type(make_policy("lawnmower", p)).__name__ == "LawnmowerPolicy"  # not wrapped by the default
    # settings of 0.1.0 (wrappers spelled as POMCP settings) read as 0.1's default (0.2's)
    old = settings_for("default-0.2").model_dump(mode="json")
    for key in ("greedy_fallback", "launch_opening", "wrappers", "plugins", "lawnmower", "greedy"):
        old.pop(key)
    old["pomcp"].update(greedy_fallback_margin=10.0, opening_steps=20, opening_width=256)
    assert PlannerSettings.model_validate(old) == settings_for("default-0.2")
    old["pomcp"].update(greedy_fallback_margin=None, opening_steps=0)
    assert PlannerSettings.model_validate(old).wrappers == {}
    # every preset rebuilds exactly from its overrides, whatever the base preset
    for name in ("paper", "default-0.2", "default"):
        for base in ("paper", "default-0.2", "default"):
            assert settings_for(base, settings_overrides(settings_for(name))) == settings_for(name)
