"""POMCP's heuristics as objects with their own sections; the flat keys of 0.3.x and 0.1.0 keep working.

The rollout policy, the leaf estimate and the reward shaping (planner.pomcp.heuristics) and the
wrappers (planner.wrappers) register their settings sections; PomcpConfig holds the paper's fields.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _flat import flat_pomcp
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import Field
from test_pomcp import _small_problem

from planner import make_policy
from planner.config import (
    PlannerSettings,
    PomcpConfig,
    apply_overrides,
    settings_overrides,
    validated,
)
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.pomcp import POMCPPlanner, heuristics
from planner.pomcp.heuristics import (
    LEGACY_POMCP_FIELDS,
    GapLeafConfig,
    GapPenaltyLeaf,
    GreedyRollout,
    GreedyRolloutConfig,
    RolloutParams,
    RolloutPolicy,
    ShapingConfig,
)
from planner.presets import PRESETS, settings_for
from planner.sections import SettingsSection
from planner.wrappers import _RUNTIME, _RUNTIME_SECTIONS, register_wrapper

OLD_PRESETS = json.loads((Path(__file__).parent / "fixtures" / "presets_0.3.3.json").read_text(encoding="utf-8"))
PAPER_FIELDS = {"tree_queries", "max_time_s", "c", "max_depth", "rollout", "leaf"}


def _stats(planner: POMCPPlanner, seed: int = 11) -> tuple:
    p, s, b = _small_problem(seed=4, battery=30)
    info = planner.search(s, b, seed=seed)
    return info["action_visits"], info["action_values"], info["nodes"], info["depth"]


def test_pomcp_config_is_the_papers_fields_only() -> None:
    assert set(PomcpConfig.model_fields) == PAPER_FIELDS
    with pytest.raises(PlannerConfigError, match=r"^pomcp\.rollout: unknown rollout 'sweep'"):
        apply_overrides(PlannerSettings(), {"pomcp.rollout": "sweep"})
    with pytest.raises(PlannerConfigError, match=r"^pomcp\.leaf: unknown leaf estimate"):
        apply_overrides(PlannerSettings(), {"pomcp.leaf": "tail"})


@pytest.mark.parametrize("name", sorted(OLD_PRESETS.keys() - {"_about"}))
def test_the_presets_as_0_3_3_logged_them_load_as_today(name: str) -> None:
    """The 0.3.3 layout (flat POMCP keys, wrapper fields) is today's preset, value for value."""
    old = OLD_PRESETS[name]
    assert PlannerSettings.model_validate(old) == PRESETS[name]
    assert PlannerSettings.model_validate(json.loads(json.dumps(old))).model_dump(mode="json") == \
        PRESETS[name].model_dump(mode="json")
    # every old key still exists, in the section the mapping names
    new = PRESETS[name].model_dump(mode="json")
    for key, value in old["pomcp"].items():
        if key in LEGACY_POMCP_FIELDS and key != "gap_penalty":
            section, field = LEGACY_POMCP_FIELDS[key]
            assert new[section][field] == value, key
        elif key in PAPER_FIELDS:
            assert new["pomcp"][key] == value
    assert new["pomcp"]["leaf"] == ("zero" if old["pomcp"]["gap_penalty"] == 0 else "gap_penalty")
    for wrapper in ("greedy_fallback", "launch_opening", "gap_fill"):
        assert new[wrapper] == old[wrapper]


@pytest.mark.parametrize(("key", "value", "section", "field"), [
    (k, v, *LEGACY_POMCP_FIELDS[k]) for k, v in [
        ("greedy_candidates", 7), ("greedy_epsilon", 0.2), ("greedy_tail", True), ("expected_rollouts", True),
        ("mdp_target_seed", 9), ("gap_penalty", 2.5), ("gap_rollout", False), ("op_credit", "sensed"),
        ("op_clip_negative", True), ("planning_discount", 0.9), ("target_weight", 3.0), ("map_prior_floor", 0.1),
    ]
])
@pytest.mark.parametrize("spelling", ["pomcp.{}", "{}"])
def test_the_flat_set_keys_set_the_sections(key: str, value: Any, section: str, field: str, spelling: str) -> None:
    s = settings_for("default", {spelling.format(key): value})
    assert getattr(s.section(section), field) == value
    untouched = settings_for("default").model_dump()
    changed = s.model_dump()
    changed[section].pop(field)
    untouched[section].pop(field)
    if key == "gap_penalty":
        assert changed["pomcp"].pop("leaf") == "gap_penalty"
        untouched["pomcp"].pop("leaf")
    assert changed == untouched  # nothing else moved


def test_gap_penalty_zero_is_the_zero_leaf_and_a_bad_flat_value_names_the_key() -> None:
    s = settings_for("default", {"pomcp.gap_penalty": 4.0, "gap_rollout": False})
    assert s.pomcp.leaf == "gap_penalty" and s.leaf_gap == GapLeafConfig(penalty=4.0, in_rollout=False)
    assert apply_overrides(s, {"pomcp.gap_penalty": 0}).pomcp.leaf == "zero"
    with pytest.raises(PlannerConfigError, match=r"^pomcp\.greedy_epsilon: Input should be less than or equal to 1"):
        settings_for("default", {"pomcp.greedy_epsilon": 2.0})
    with pytest.raises(PlannerConfigError, match=r"^gap_penalty: Input should be greater than 0"):
        settings_for("default", {"gap_penalty": -1.0})
    with pytest.raises(PlannerConfigError, match=r"^rollout_greedy\.epsilon: Input should be less than or equal to 1"):
        settings_for("default", {"rollout_greedy.epsilon": 2.0})


def test_bare_keys_that_worked_still_work() -> None:
    s = settings_for("paper", {"rollout": "greedy", "tree_queries": 50, "margin": 3.0, "steps": 4, "epsilon": 0.0})
    assert (s.pomcp.rollout, s.pomcp.tree_queries) == ("greedy", 50)
    assert (s.greedy_fallback.margin, s.launch_opening.steps, s.rollout_greedy.epsilon) == (3.0, 4, 0.0)


def test_a_0_3_3_pomcp_section_is_moved_into_the_new_sections() -> None:
    old_pomcp = {"tree_queries": 77, "max_time_s": 0.0, "c": 9.0, "max_depth": 11, "rollout": "greedy",
                 "greedy_candidates": 5, "greedy_epsilon": 0.25, "greedy_tail": True, "op_credit": "sensed",
                 "op_clip_negative": True, "planning_discount": 0.9, "target_weight": 2.0, "map_prior_floor": 0.3,
                 "gap_penalty": 6.0, "gap_rollout": False, "expected_rollouts": True, "mdp_target_seed": 4}
    s = validated(PlannerSettings, {"pomcp": old_pomcp})
    assert s.pomcp == PomcpConfig(tree_queries=77, c=9.0, max_depth=11, rollout="greedy", leaf="gap_penalty")
    assert s.rollout_greedy == GreedyRolloutConfig(candidates=5, epsilon=0.25, tail=True, expected=True)
    assert s.rollout_mdp.target_seed == 4 and s.leaf_gap == GapLeafConfig(penalty=6.0, in_rollout=False)
    assert s.shaping == ShapingConfig(op_credit="sensed", op_clip_negative=True, planning_discount=0.9,
                                      target_weight=2.0, map_prior_floor=0.3)
    # the same settings rebuild exactly from their own overrides, from any preset
    assert apply_overrides(PRESETS["paper"], settings_overrides(s)) == s


def test_unknown_sections_and_bad_section_values_are_errors_with_their_path() -> None:
    with pytest.raises(PlannerConfigError, match=r"^rollout_sweep: Extra inputs are not permitted"):
        validated(PlannerSettings, {"rollout_sweep": {}})
    with pytest.raises(PlannerConfigError, match=r"^leaf_gap\.penalty: Input should be greater than 0"):
        validated(PlannerSettings, {"leaf_gap": {"penalty": 0}})
    with pytest.raises(PlannerConfigError, match=r"^greedy_fallback\.nope: Extra inputs are not permitted"):
        validated(PlannerSettings, {"greedy_fallback": {"nope": 1}})
    with pytest.raises(PlannerConfigError, match=r"^overrides\.shaping\.nope: unknown setting 'nope' of shaping"):
        settings_for("default", {"shaping.nope": 1})
    with pytest.raises(PlannerConfigError, match=r"^nope: unknown settings section"):
        PlannerSettings().section("nope")


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["random", "greedy", "mdp"]), st.floats(0.0, 1.0), st.booleans(),
       st.sampled_from([0.0, 3.5]), st.sampled_from(["visit", "sensed"]), st.integers(0, 2**31))
def test_objects_built_by_hand_plan_as_the_flat_keys(rollout, eps, tail, gap, credit, seed) -> None:
    """POMCPPlanner(config, rollout=, leaf=, shaping=) is the planner the old flat keys described."""
    p, _, _ = _small_problem(seed=4, battery=30)
    flat = flat_pomcp(p, tree_queries=120, max_depth=8, rollout=rollout, greedy_epsilon=eps, greedy_tail=tail,
                      gap_penalty=gap, op_credit=credit)
    roll = GreedyRollout(GreedyRolloutConfig(epsilon=eps, tail=tail)) if rollout == "greedy" else \
        heuristics.rollout_policy(rollout)
    leaf = GapPenaltyLeaf(GapLeafConfig(penalty=gap)) if gap else heuristics.leaf_estimate("zero")
    cfg = PomcpConfig(tree_queries=120, max_depth=8)  # rollout "random", leaf "zero": the objects win
    built = POMCPPlanner(p, cfg, rollout=roll, leaf=leaf, shaping=ShapingConfig(op_credit=credit))
    assert (built.config.rollout, built.config.leaf) == (rollout, "gap_penalty" if gap else "zero")
    assert _stats(built, seed) == _stats(flat, seed)


class _EvenRollout(RolloutPolicy):
    """A registered rollout of a test: the greedy kernel with epsilon = 1 - its own ``bias`` (its section)."""

    name = "test_even"
    section = "rollout_test_even"

    class Settings(SettingsSection):
        bias: float = Field(0.5, ge=0.0, le=1.0)

    settings_model = Settings

    def kernel_params(self, problem: SearchProblem) -> RolloutParams:
        """Greedy goals, random moves with probability 1 - bias."""
        return RolloutParams(heuristics._GREEDY, heuristics._NO_POLICY, 64, 1.0 - self.settings.bias, False, False)


def test_a_rollout_registered_at_run_time_brings_its_section() -> None:
    heuristics.register_rollout(_EvenRollout)
    try:
        with pytest.raises(PlannerConfigError, match="exists already"):
            heuristics.register_rollout(_EvenRollout)
        s = settings_for("default", {"pomcp.rollout": "test_even", "rollout_test_even.bias": 0.75})
        assert s.rollout_test_even.bias == 0.75 and "rollout_test_even" in s.model_dump()
        assert settings_for("default").section("rollout_test_even").bias == 0.5  # made before: the defaults
        p, _, _ = _small_problem(seed=4, battery=30)
        mine = POMCPPlanner.from_settings(p, s)
        same = flat_pomcp(p, tree_queries=1000, c=50.0, max_depth=30, rollout="greedy", greedy_epsilon=0.25,
                          op_credit="sensed", op_clip_negative=True)
        assert _stats(mine) == _stats(same)
    finally:
        heuristics._ROLLOUTS.pop("test_even", None)
    with pytest.raises(PlannerConfigError, match="unknown rollout 'test_even'"):
        settings_for("default", {"pomcp.rollout": "test_even"})


class _FixedConfig(SettingsSection):
    """The test wrapper's section."""

    action: int = Field(4, ge=0, le=4)


class _Fixed:
    """A test wrapper: always its section's action (the inner policy is asked first)."""

    stateless = True

    def __init__(self, inner: Any, action: int) -> None:
        self.inner, self.action = inner, action

    def plan(self, state: Any, belief: Any, *, seed: int) -> tuple[int, dict[str, Any]]:
        _, info = self.inner.plan(state, belief, seed=seed)
        return self.action, {**info, "fixed": True}


def test_a_wrapper_is_one_factory_and_one_registration_with_its_section() -> None:
    register_wrapper("test_fixed", lambda inner, problem, s, ctx: _Fixed(inner, s.section("test_fixed").action),
                     settings=_FixedConfig)
    try:
        s = settings_for("paper", {"wrappers.pomcp": "test_fixed", "test_fixed.action": 2, "tree_queries": 20})
        assert s.model_dump(mode="json")["test_fixed"] == {"action": 2}
        p = SearchProblem(np.ones((4, 4)), (1, 1))
        policy = make_policy("pomcp", p, settings=s)
        from planner.belief import uniform_belief

        action, info = policy.plan(p.initial_state(), uniform_belief(p), seed=3)
        assert action == 2 and info["fixed"] and info["queries"] == 20
        with pytest.raises(PlannerConfigError, match=r"^test_fixed\.action: Input should be less than or equal to 4"):
            settings_for("paper", {"test_fixed.action": 9})
    finally:
        _RUNTIME.pop("test_fixed", None)
        _RUNTIME_SECTIONS.pop("test_fixed", None)


def test_a_wrapper_section_may_not_take_a_settings_name() -> None:
    register_wrapper("shaping", lambda inner, problem, s, ctx: inner, settings=_FixedConfig)
    try:
        with pytest.raises(PlannerConfigError, match=r"wrappers\.shaping: a settings section of that name exists"):
            validated(PlannerSettings, {})
    finally:
        _RUNTIME.pop("shaping", None)
        _RUNTIME_SECTIONS.pop("shaping", None)
    assert PlannerSettings().shaping == ShapingConfig()
