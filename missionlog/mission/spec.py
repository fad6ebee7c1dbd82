"""What determines a mission: the spec (scenario, planner, launch, rescuer, settings, seed) and its settings.

:func:`make_spec` validates a spec (InputError / PlannerConfigError naming the field), and
:func:`resolve_settings` turns a preset and ``--set`` overrides into the planner settings that
``/mission/start`` records in full.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from missionlog.area.clock import mission_clock
from missionlog.area.scenario import Scenario
from missionlog.area.terrain import DEFAULT_AGL_M
from missionlog.core.errors import InputError
from planner import POLICY_NAMES
from planner.config import PlannerSettings, settings_overrides
from planner.errors import PlannerConfigError
from planner.presets import settings_for
from planner.search_theory import POA_PRIORS

Mode = Literal["simulate", "live", "replan"]
Features = Literal["all", "geographic"]


def flat_overrides(settings: PlannerSettings) -> dict[str, Any]:
    """Every field of ``settings`` as overrides (``"pomcp.c": 20.0``) that rebuild it exactly."""
    return settings_overrides(settings)


def resolve_settings(preset: str, overrides: Mapping[str, Any] | None) -> PlannerSettings:
    """The preset's settings with ``--set`` overrides (PlannerConfigError naming the key when bad)."""
    return settings_for(preset, dict(overrides or {}))


@dataclass(frozen=True)
class MissionSpec:
    """Everything that determines a mission (with its inputs): what MissionStart records."""

    scenario: Scenario
    planner: str  # any registered planner (planner.registry.planner_names())
    start: tuple[int, int]  # launch cell (row, col)
    start_name: str | None = None
    rescuer: int | None = None  # shipped rescuer-K.json fused before step 0
    preset: str = "default"
    overrides: Mapping[str, Any] = field(default_factory=dict)  # --set, as given
    seed: int = 0
    features: Features = "all"
    mode: Mode = "simulate"
    step_seconds: float = 1.0  # mission-clock seconds a step (live: wall seconds)
    start_ns: int = 0  # mission-clock time of step 0
    clock: str = "default-epoch"  # where start_ns came from (MissionStart.clock)
    ground_speed_m_s: float | None = None  # step_seconds = ground cell / this (None: step_seconds as given)
    agl_m: float = DEFAULT_AGL_M  # flying height above the terrain (the UAS altitude in the views)
    record_timing: bool = False  # wall-clock figures on /timing (makes the file non-reproducible)
    target: tuple[int, int] | None = None  # a fixed target (replan); None: drawn from the truth model
    target_drawn_from: str | None = None  # how a fixed target was chosen ("source:truth-model")
    target_seed: int | None = None  # the seed a fixed target was once drawn with, when known
    source_recording_hash: str | None = None  # replan: sha256 of the source recording
    initial_inputs: tuple[dict[str, Any], ...] | None = None  # replan: the source's rescuer inputs
    poa_prior: str = "map"  # the prior of /search/pos: "map" | "truth" | "uniform" | "lpb" (docs/search.md)
    ipp: Mapping[str, Any] | None = None  # an ipp input fused into revision 0 after the rescuer's (mission/ipp.py)

    @property
    def settings(self) -> PlannerSettings:
        """The resolved planner settings."""
        return resolve_settings(self.preset, self.overrides)


def _check_datum(planner: str, settings: PlannerSettings, scenario: Scenario) -> None:
    """A pattern planner's datum (``<planner>.datum``) inside the grid, before any file is opened."""
    datum = getattr(settings.planner_section(planner), "datum", None)
    rows, cols = scenario.grid.rows, scenario.grid.cols
    if datum is not None and not (0 <= datum[0] < rows and 0 <= datum[1] < cols):
        raise PlannerConfigError(
            f"{planner}.datum: cell ({datum[0]}, {datum[1]}) is outside the {rows} x {cols} grid")


def make_spec(
    scenario: Scenario,
    *,
    planner: str,
    start: str | tuple[int, int],
    rescuer: int | None = None,
    preset: str = "default",
    overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    features: str = "all",
    fleet: bool = False,
    **kwargs: Any,
) -> MissionSpec:
    """A validated MissionSpec; InputError / PlannerConfigError naming the field otherwise.

    ``fleet``: the planner flies a fleet (mission/fleet.py): a fleet planner or any planner's K copies.
    """
    if fleet:
        from planner.fleet.registry import fleet_planner_names

        if planner not in fleet_planner_names():
            raise InputError(f"planner: unknown planner {planner!r}; use one of {', '.join(fleet_planner_names())}")
    elif planner not in POLICY_NAMES:
        raise InputError(f"planner: unknown planner {planner!r}; use one of {', '.join(POLICY_NAMES)}")
    if features not in ("all", "geographic"):
        raise InputError(f"features: must be 'all' or 'geographic', got {features!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed: must be an integer >= 0, got {seed!r}")
    if isinstance(start, str):
        cell, name = scenario.start(start), start
    else:
        cell, name = (int(start[0]), int(start[1])), None
        if not (0 <= cell[0] < scenario.grid.rows and 0 <= cell[1] < scenario.grid.cols):
            raise InputError(f"start: cell {cell} is outside the grid")
    if rescuer is not None:
        scenario.rescuer_file(rescuer)  # InputError when absent
    settings = resolve_settings(preset, overrides)  # validate now: unknown key or bad value -> exit 2
    _check_datum(planner, settings, scenario)
    prior = kwargs.get("poa_prior", "map")
    if prior not in POA_PRIORS:
        raise InputError(f"--poa-prior: unknown prior {prior!r}; use one of {', '.join(POA_PRIORS)}")
    if prior == "truth" and scenario.truth is None:
        raise InputError(f"--poa-prior: truth needs a truth model; scenario {scenario.name!r} has none (use map or uniform)")
    if prior == "lpb" and kwargs.get("ipp") is None and kwargs.get("initial_inputs") is None:
        raise InputError("--poa-prior: lpb needs an IPP (--ipp LON,LAT --subject CATEGORY, or a scenario with ipp.json)")
    kwargs.update(mission_clock(scenario, kwargs))
    return MissionSpec(
        scenario=scenario, planner=planner, start=cell, start_name=name, rescuer=rescuer, preset=preset,
        overrides=dict(overrides or {}), seed=seed, features=features, **kwargs,  # type: ignore[arg-type]
    )
