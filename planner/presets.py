"""Named planner settings: ``paper`` (the paper's runs, docs/reference.md) and ``default`` (measured best).

``settings_for(preset, overrides)`` resolves a preset and applies ``--set``-style overrides
(see :func:`planner.config.apply_overrides`). docs/planner.md explains how ``default`` was chosen.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from planner.config import (
    BeliefConfig,
    PlannerSettings,
    PomcpConfig,
    SearchConfig,
    apply_overrides,
)
from planner.errors import PlannerConfigError

# The default of missionlog 0.1 and 0.2 (see its comment in PRESETS). POMCP's own settings are the
# paper's fields; the heuristics are sections of their own (planner.pomcp.heuristics): greedy
# rollouts, the operator reward credited when sensed with negatives ignored; the wrappers' sections.
_DEFAULT_02 = PlannerSettings(
    search=SearchConfig(abs_reward=False),
    pomcp=PomcpConfig(tree_queries=1000, max_time_s=0.0, c=50.0, max_depth=30, rollout="greedy"),
    rollout_greedy={"candidates": 128, "epsilon": 0.1},
    shaping={"op_credit": "sensed", "op_clip_negative": True},
    belief=BeliefConfig(kind="exact"),
    greedy_fallback={"margin": 10.0},
    launch_opening={"steps": 20, "width": 256},
    wrappers={"pomcp": ("greedy_fallback", "launch_opening")},
)

PRESETS: dict[str, PlannerSettings] = {
    # The paper's runs (section IV; the solver settings of the authors' HIPPO.jl, docs/reference.md):
    # 10000 queries or 0.2 s, c = 5, depth 20, random rollouts, 10000-particle bootstrap filter,
    # |reward map|, uniform initial belief; POMCP alone, no wrappers. Here the 10000-query budget
    # stands in for the clock: on this machine 10000 queries take 10-14 ms (0.2 s would allow tens
    # to hundreds of thousands), so the query cap always decided first and the clock never did;
    # without it a recording replays step for step (docs/search.md, "The paper's POMCP").
    "paper": PlannerSettings(
        search=SearchConfig(abs_reward=True),
        pomcp=PomcpConfig(tree_queries=10000, max_time_s=0.0, c=5.0, max_depth=20, rollout="random", leaf="zero"),
        belief=BeliefConfig(kind="particle", n_particles=10000),
    ),
    # Ours (docs/planner.md): exact Bayes posterior; operator reward credited when a cell is first
    # sensed, negatives ignored by the planner; greedy belief- and reward-aware rollouts; c of
    # the order of the returns' spread; a fixed query budget (reproducible, cheap); signed map;
    # around POMCP (planner.wrappers) the greedy baseline's action unless the tree's best action
    # is worth more than 10 more, then the first 20 steps along the launch opening while nothing
    # is sensed. This was the default of missionlog 0.2; 0.3's adds the two settings below.
    "default-0.2": _DEFAULT_02,
    # The default since missionlog 0.3 (docs/planner.md, "Optimism"): 0.2's, plus a second opinion on
    # common random numbers before the tree overrules greedy (greedy_fallback.paired = 256) and
    # POMCP and its wrappers planning on the fused map's upper confidence bound, mean + 2 sd
    # (optimism.pomcp = 2); the mission is still scored on the mean.
    # Since 0.3.1 the opening's steps do not run the tree whose answer the opening discards
    # (launch_opening.ask_inner = False): the same flights, the tree's statistics not logged there.
    "default": apply_overrides(_DEFAULT_02, {"greedy_fallback.paired": 256, "optimism.pomcp": 2.0,
                                             "launch_opening.ask_inner": False}),
}


def preset_names() -> list[str]:
    """The available preset names."""
    return sorted(PRESETS)


def settings_for(preset: str = "default", overrides: Mapping[str, Any] | None = None) -> PlannerSettings:
    """The settings of ``preset`` with ``overrides`` applied; PlannerConfigError on bad names/values."""
    if preset not in PRESETS:
        raise PlannerConfigError(f"preset: unknown preset {preset!r}; use one of {preset_names()}")
    return apply_overrides(PRESETS[preset], overrides)
