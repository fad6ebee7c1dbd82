"""Policy wrappers: heuristics that compose around any policy (the paper's POMCP, a baseline, a plug-in).

A wrapper is built as ``wrapper(inner, problem, settings, context)`` and is itself a
:class:`planner.policy.Policy`: it asks the inner policy first (so the inner policy's random
streams and statistics do not depend on the wrapper), then may replace its action; the one
exception is below (``launch_opening.ask_inner``).
BasicPOMCP's ``default_action`` / ``estimate_value`` objects and pomdp_py's ``rollout_policy=``
are the model: the solver stays the solver, the heuristics are separate objects.

- ``greedy_fallback`` takes the greedy baseline's action unless the inner policy's own value of
  its action (``info["action_values"]``, visited actions only) exceeds the greedy action's value
  by more than ``greedy_fallback.margin`` (and, with ``greedy_fallback.z > 0``, by more than z
  standard errors of the difference, from ``info["action_sd"]``) (``info["fallback"]``). An inner
  policy that reports no action values is never overruled.
- ``launch_opening`` flies the first ``launch_opening.steps`` moves along the path of
  :mod:`planner.opening` while nothing has been sensed (``info["opening"]``); it needs the exact
  belief from a uniform prior, and hands over near the end of the battery. With
  ``launch_opening.ask_inner = False`` it does not ask a *stateless* inner policy (one whose
  answer at a step does not depend on the earlier questions: POMCP, greedy, the fallback around
  them) on the opening's steps, whose answer it would discard: the same flight, less work.

- ``gap_fill`` / ``gap_fill_late`` (:mod:`planner.wrappers.gap_fill`) and ``late_handover``
  (:mod:`planner.wrappers.late_handover`): candidates measured in docs/planner.md, in no preset.

``PlannerSettings.wrappers`` says which wrappers a planner gets, innermost first; presets fill it.

A wrapper is one module and one registration: :data:`BUILTIN_WRAPPERS` names its factory and,
if it has settings, its settings model (``module:factory:Model``, imported on first use), or
:func:`register_wrapper` adds one at run time. The model is the wrapper's section of
:class:`planner.config.PlannerSettings`, named as the wrapper (``greedy_fallback.margin``):
adding a wrapper edits no settings file (docs/planner.md, "Adding a wrapper").
This module imports no other planner module, so the settings can check wrapper names against it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from planner.errors import PlannerConfigError

# factory(inner policy, problem, settings, context) -> policy; typed loosely here so that this
# module imports no other planner module (planner.wrappers.base.WrapperFactory is the full type)
Factory = Callable[[Any, Any, Any, Any], Any]

# name -> "module:factory[:SettingsModel]": the factory(inner, problem, settings, context) -> Policy and
# the model of the wrapper's settings section (named as the wrapper), if it has settings
BUILTIN_WRAPPERS: dict[str, str] = {
    "greedy_fallback": "planner.wrappers.greedy_fallback:make_greedy_fallback:GreedyFallbackConfig",
    "launch_opening": "planner.wrappers.launch_opening:make_launch_opening:LaunchOpeningConfig",
    # candidates of docs/planner.md ("Where POMCP loses the targets greedy finds"), in no preset
    "gap_fill": "planner.wrappers.gap_fill:make_gap_fill:GapFillConfig",
    "gap_fill_late": "planner.wrappers.gap_fill:make_gap_fill_late",
    "late_handover": "planner.wrappers.late_handover:make_late_handover",
}
_RUNTIME: dict[str, Factory] = {}
_RUNTIME_SECTIONS: dict[str, Any] = {}  # name -> settings model of a wrapper registered at run time
_CLASSES = {  # the wrapper classes, importable from here as before
    "GreedyFallback": "planner.wrappers.greedy_fallback",
    "LaunchOpening": "planner.wrappers.launch_opening",
    "GapFill": "planner.wrappers.gap_fill",
    "GreedyFallbackConfig": "planner.wrappers.greedy_fallback",
    "LaunchOpeningConfig": "planner.wrappers.launch_opening",
    "GapFillConfig": "planner.wrappers.gap_fill",
    "LateHandover": "planner.wrappers.late_handover",
    "is_stateless": "planner.wrappers.base",
}


def wrapper_names() -> tuple[str, ...]:
    """Every wrapper's name, sorted."""
    return tuple(sorted({*BUILTIN_WRAPPERS, *_RUNTIME}))


def register_wrapper(name: str, factory: Factory, settings: Any = None) -> None:
    """Add a wrapper at run time, with its settings model (a section named ``name``) if it has one.

    PlannerConfigError when the name is taken by a wrapper (the settings reject a section name taken).
    """
    if name in BUILTIN_WRAPPERS or name in _RUNTIME:
        raise PlannerConfigError(f"wrappers: a wrapper named {name!r} exists already")
    if settings is not None:
        _RUNTIME_SECTIONS[name] = settings  # planner.config.registered_sections rejects a section name taken
    _RUNTIME[name] = factory


def wrapper_sections() -> dict[str, Any]:
    """Section name -> settings model of every wrapper that has settings (imports their modules)."""
    out: dict[str, Any] = {}
    for name, target in BUILTIN_WRAPPERS.items():
        module, _, rest = target.partition(":")
        model = rest.partition(":")[2]
        if model:
            out[name] = getattr(importlib.import_module(module), model)
    out.update(_RUNTIME_SECTIONS)
    return out


def wrapper_factory(name: str) -> Factory:
    """The factory of wrapper ``name``; PlannerConfigError naming the known ones otherwise."""
    if name in _RUNTIME:
        return _RUNTIME[name]
    target = BUILTIN_WRAPPERS.get(name)
    if target is None:
        raise PlannerConfigError(f"wrappers: unknown wrapper {name!r}; use one of {list(wrapper_names())}")
    module, _, rest = target.partition(":")
    return getattr(importlib.import_module(module), rest.partition(":")[0])


def wrap_policy(policy: Any, names: tuple[str, ...], problem: Any, settings: Any, context: Any = None) -> Any:
    """``policy`` inside the wrappers ``names``, innermost first; PlannerConfigError on an unknown name."""
    for name in names:
        policy = wrapper_factory(name)(policy, problem, settings, context)
    return policy


def __getattr__(name: str) -> Any:
    """The wrapper classes, imported on first use."""
    module = _CLASSES.get(name)
    if module is None:
        raise AttributeError(f"module 'planner.wrappers' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
