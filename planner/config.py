"""Validated, frozen settings of the target-search POMDP (paper III-B) and of its solver (III-C).

``SearchConfig`` is the problem (sensor, rewards, battery); ``PomcpConfig`` the paper's solver
(its fields only, and the names of its rollout policy and leaf estimate); ``BeliefConfig`` the
belief updater; one section per built-in baseline (``lawnmower``, ``greedy``, and the SAR
patterns ``expanding_square``, ``sector``, ``parallel_track``, ``hasty``), which planners they
wrap (``wrappers``), how far each plans above the fused map's mean (``optimism``) and the
settings of third-party planners (``plugins``). The sections of POMCP's heuristics
(planner.pomcp.heuristics: ``rollout_greedy``, ``rollout_mdp``, ``leaf_gap``, ``shaping``) and
of the wrappers (planner.wrappers: ``greedy_fallback``, ``launch_opening``, ``gap_fill``) are
registered there, not written here (:func:`registered_sections`).
``PlannerSettings`` groups them and is what a preset resolves to and what missionlog logs as
JSON (``settings.model_dump(mode="json")``).
Every bad value raises :class:`planner.errors.PlannerConfigError` whose message starts with the
field path (``pomcp.c: ...``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from planner.errors import PlannerConfigError
from planner.sections import SettingsSection

BeliefKind = Literal["exact", "particle"]


_Frozen = SettingsSection  # every section's base (planner.sections; heuristics and wrappers register theirs)


class SearchConfig(_Frozen):
    """The POMDP's parameters; defaults are the paper's (section IV; sources in docs/reference.md)."""

    battery_max: int = Field(1000, ge=1, description="battery at launch, in steps of battery_cost")
    battery_cost: int = Field(1, ge=1, description="battery used per step (B_cost)")
    home_margin: int = Field(
        1, ge=0, description="terminal when battery - manhattan(robot, start) <= home_margin"
    )
    max_steps: int = Field(1000, ge=1, description="an episode stops after this many steps")
    d_obs: int = Field(1, ge=1, description="Manhattan distance within which the target is sensed")
    z_true: float = Field(0.8, ge=0.0, le=1.0, description="P(true direction) within d_obs")
    z_prox: float = Field(0.1, ge=0.0, le=1.0, description="P(each perpendicular direction)")
    z_neg: float = Field(0.0, ge=0.0, le=1.0, description="P(false 'none') within d_obs")
    r_time: float = Field(-1.0, allow_inf_nan=False, description="reward of every step (R_time)")
    r_target: float = Field(1000.0, allow_inf_nan=False, description="reward on finding the target")
    discount: float = Field(0.95, gt=0.0, le=1.0, description="discount factor gamma")
    abs_reward: bool = Field(
        False, description="use |operator reward| (the paper's code) instead of the signed map"
    )

    @model_validator(mode="after")
    def _sensor_sums_to_one(self) -> SearchConfig:
        total = self.z_true + 2.0 * self.z_prox + self.z_neg
        if not math.isclose(total, 1.0, abs_tol=1e-9):
            raise ValueError(f"z_true + 2*z_prox + z_neg must be 1, got {total:.12g}")
        return self


class PomcpConfig(_Frozen):
    """POMCP (Silver and Veness 2010) settings; the tree is rebuilt at every planning step."""

    tree_queries: int = Field(10000, ge=1, description="simulations per planning step (cap)")
    max_time_s: float = Field(
        0.0, ge=0.0, allow_inf_nan=False, description="wall-time cap per step; 0 = none"
    )
    c: float = Field(5.0, ge=0.0, allow_inf_nan=False, description="UCB1 exploration constant")
    max_depth: int = Field(20, ge=1, description="depth of a simulation (tree + rollout), steps")
    rollout: str = Field(
        "random", description="rollout policy beyond the tree, by name (planner.pomcp.heuristics: random, "
        "greedy, mdp); its settings are its own section (rollout_greedy, rollout_mdp)"
    )
    leaf: str = Field(
        "zero", description="leaf estimate of a simulation that reaches the depth, by name "
        "(planner.pomcp.heuristics: zero, gap_penalty); its settings are its own section (leaf_gap)"
    )

    @field_validator("rollout")
    @classmethod
    def _known_rollout(cls, value: str) -> str:
        from planner.pomcp.heuristics import rollout_names

        if value not in rollout_names():
            raise ValueError(f"unknown rollout {value!r}; use one of {list(rollout_names())}")
        return value

    @field_validator("leaf")
    @classmethod
    def _known_leaf(cls, value: str) -> str:
        from planner.pomcp.heuristics import leaf_names

        if value not in leaf_names():
            raise ValueError(f"unknown leaf estimate {value!r}; use one of {list(leaf_names())}")
        return value


class BeliefConfig(_Frozen):
    """Which belief updater tracks the target's cell."""

    kind: BeliefKind = Field("exact", description="exact Bayes posterior or particle filter")
    n_particles: int = Field(10000, ge=1, description="particle filter size")


class LawnmowerConfig(_Frozen):
    """The operational lawnmower baseline (planner.baselines.lawnmower)."""

    sketch_mode: Literal["sweep", "boundary"] = Field(
        "sweep", description="cover each sketch by a sweep of its inside (the paper's text) or its boundary cells"
    )


class GreedyConfig(_Frozen):
    """The greedy map-follower baseline (planner.baselines.greedy)."""

    follow_threshold: float = Field(0.05, gt=0.0, le=1.0, description="follow a cell of at least this posterior")
    follow_factor: float = Field(2.0, ge=1.0, allow_inf_nan=False, description="... and this many times the mean")
    distance_power: float = Field(1.0, ge=0.0, allow_inf_nan=False, description="explore: reward / distance**p")
    reward_floor: float = Field(1e-3, gt=0.0, allow_inf_nan=False, description="explore: floor x max reward")
    home_margin: int | None = Field(None, ge=0, description="battery kept beyond the way home; None = search's + 1")


def _cell_pair(value: Any) -> Any:
    """``--set sector.datum=12,30`` arrives as the string "12,30": a (row, col) pair."""
    if isinstance(value, str):
        parts = [x.strip() for x in value.split(",")]
        if len(parts) != 2 or not all(x.lstrip("-").isdigit() for x in parts):
            raise ValueError(f"must be ROW,COL or [row, col], got {value!r}")
        return (int(parts[0]), int(parts[1]))
    return value


class _PatternConfig(_Frozen):
    """What the SAR patterns share (planner.baselines.patterns): the datum and detections."""

    datum: tuple[int, int] | None = Field(
        None, description="(row, col) of the pattern's datum; None = the IPP's cell when the map has one "
        "(PlannerContext.datum_cell), else the launch cell"
    )
    follow_detections: bool = Field(
        True, description="fly to a cell the belief singles out (the greedy baseline's follow rule), then resume"
    )

    @field_validator("datum", mode="before")
    @classmethod
    def _datum_pair(cls, value: Any) -> Any:
        return _cell_pair(value)


class ExpandingSquareConfig(_PatternConfig):
    """The expanding square search (IAMSAR SS; planner.baselines.expanding_square)."""

    track_spacing: int = Field(3, ge=1, description="S in cells: legs 1, 1, 2, 2, 3, 3, ... x S long, S apart")
    first_leg: Literal["north", "east", "south", "west"] = Field("north", description="direction of the first leg")
    turn: Literal["right", "left"] = Field("right", description="every turn is 90 degrees this way (IAMSAR: right)")
    max_legs: int | None = Field(None, ge=1, description="legs flown; None = until the square covers the grid")


class SectorConfig(_PatternConfig):
    """The sector search (IAMSAR VS; planner.baselines.sector)."""

    radius: int = Field(10, ge=1, description="leg length in cells (the pattern's radius)")
    first_leg_deg: float = Field(0.0, ge=0.0, lt=360.0, allow_inf_nan=False,
                                 description="bearing of the first leg, degrees clockwise from north")
    turn: Literal["right", "left"] = Field("right", description="every turn is 120 degrees this way (IAMSAR: right)")
    passes: int = Field(2, ge=1, le=12, description="patterns flown, each rotated 30 degrees from the one before")


class ParallelTrackConfig(_PatternConfig):
    """The parallel track search (IAMSAR PS; planner.baselines.parallel_track) over each sketch, else the grid."""

    track_spacing: int = Field(3, ge=1, description="S in cells between adjacent legs; the first S // 2 inside the edge")
    orientation: Literal["auto", "north-south", "east-west"] = Field(
        "auto", description="legs' direction; auto = along the area's long axis"
    )


class HastyConfig(_PatternConfig):
    """The hasty search of the linear features nearest the datum (planner.baselines.hasty)."""

    features: tuple[str, ...] = Field(("trails", "roads", "streams"),
                                      description="the context's feature layers flown (names it lacks are skipped)")
    on_feature: float = Field(
        0.0, ge=0.0, allow_inf_nan=False,
        description="a cell is on a feature when its distance to it is at most this many cells (0: the feature "
                    "touches the cell, with distances from the cell's square as scenarios measure them)",
    )
    band: int = Field(5, ge=1, description="feature cells are flown band by band, each this many cells "
                                           "(Chebyshev distance from the datum) wide, nearest band first")
    max_distance: int | None = Field(None, ge=0, description="feature cells farther (Chebyshev, cells) from the "
                                                             "datum are left to the fallback; None = all")

    @field_validator("features", mode="before")
    @classmethod
    def _comma_list(cls, value: Any) -> Any:
        return _name_list(value)


WRAPPER_ORDER: tuple[str, ...] = ("greedy_fallback", "launch_opening")  # how the 0.1.0 keys nest them


class PlannerSettings(_Frozen):
    """Everything a preset fixes: problem, belief, every planner's, heuristic's and wrapper's settings.

    ``wrappers`` maps a planner name to the wrappers put around its policy, innermost first
    (``{"pomcp": ("greedy_fallback", "launch_opening")}``); ``optimism`` maps a planner name to
    kappa >= 0: that planner (and its wrappers) flies the map's mean + kappa standard deviations
    of the fusion's Laplace posterior, an upper confidence bound, while the mission is still
    scored on the mean (``planner.registry.planning_problem``); ``plugins`` holds the settings of
    planners registered by other packages, as JSON objects keyed by planner name.

    The registered sections follow the fields (:func:`registered_sections`): POMCP's heuristics
    (``rollout_greedy``, ``rollout_mdp``, ``leaf_gap``, ``shaping``: planner.pomcp.heuristics) and
    the wrappers' (``greedy_fallback``, ``launch_opening``, ``gap_fill``: planner.wrappers), each
    filled with its defaults when absent and read as an attribute (``settings.greedy_fallback``)
    or with :meth:`section`. The flat POMCP keys of 0.3.x and 0.1.0 are moved into them.
    """

    model_config = ConfigDict(extra="allow", frozen=True)  # the extras are the registered sections only

    search: SearchConfig = SearchConfig()
    pomcp: PomcpConfig = PomcpConfig()
    belief: BeliefConfig = BeliefConfig()
    lawnmower: LawnmowerConfig = LawnmowerConfig()
    greedy: GreedyConfig = GreedyConfig()
    expanding_square: ExpandingSquareConfig = ExpandingSquareConfig()
    sector: SectorConfig = SectorConfig()
    parallel_track: ParallelTrackConfig = ParallelTrackConfig()
    hasty: HastyConfig = HastyConfig()
    wrappers: dict[str, tuple[str, ...]] = Field(default_factory=dict)
    optimism: dict[str, float] = Field(default_factory=dict)
    plugins: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _upcast_legacy(cls, data: Any) -> Any:
        """Move the flat POMCP keys of 0.3.x and 0.1.0 into their sections, then build the registered sections."""
        if not isinstance(data, Mapping):
            return data
        data = dict(data)
        if isinstance(data.get("pomcp"), Mapping):
            pomcp = dict(data["pomcp"])
            data["pomcp"] = pomcp
            wrapper_keys = {k: pomcp.pop(k) for k in [k for k in pomcp if k in _LEGACY_POMCP_KEYS]}
            field_keys = {k: pomcp.pop(k) for k in [k for k in pomcp if k in _legacy_fields()]}
            for key, value in wrapper_keys.items():
                _apply_legacy(data, key, value)
            for key, value in field_keys.items():
                _apply_legacy_field(data, key, value)
        return _with_sections(cls, data)

    def section(self, name: str) -> BaseModel:
        """The registered section ``name`` (its defaults if it was registered after these settings were made)."""
        extra = self.__pydantic_extra__ or {}
        if name in extra:
            return extra[name]
        model = registered_sections().get(name)
        if model is None:
            raise PlannerConfigError(f"{name}: unknown settings section; use one of {sorted(registered_sections())}")
        return model()

    @field_validator("wrappers", mode="before")
    @classmethod
    def _comma_separated(cls, value: Any) -> Any:
        """``--set wrappers.pomcp=greedy_fallback,launch_opening`` arrives as one string."""
        if isinstance(value, Mapping):
            return {k: _name_list(v) for k, v in value.items()}
        return value

    @field_validator("wrappers")
    @classmethod
    def _known_unique_wrappers(cls, value: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
        from planner.wrappers import wrapper_names  # the name registry (imports no planner module)

        known = wrapper_names()
        for planner, names in value.items():
            if len(set(names)) != len(names):
                raise ValueError(f"{planner}: a wrapper is listed twice")
            unknown = [n for n in names if n not in known]
            if unknown:
                raise ValueError(f"{planner}: unknown wrapper {unknown[0]!r}; use one of {list(known)}")
        return value

    @field_validator("optimism")
    @classmethod
    def _finite_nonnegative(cls, value: dict[str, float]) -> dict[str, float]:
        """kappa is a number of standard deviations: finite and >= 0."""
        for planner, kappa in value.items():
            if not math.isfinite(kappa) or kappa < 0.0:
                raise ValueError(f"{planner}: must be a finite number >= 0, got {kappa}")
        return value

    def optimism_of(self, name: str) -> float:
        """kappa of planner ``name`` (0: it flies the map's mean)."""
        return float(self.optimism.get(name, 0.0))

    def planner_section(self, name: str) -> BaseModel | dict[str, Any]:
        """The settings of planner ``name``: its section (built-ins) or its ``plugins`` object ({} if none)."""
        section = _PLANNER_SECTIONS.get(name)
        return getattr(self, section) if section else dict(self.plugins.get(name, {}))

    def wrappers_of(self, name: str) -> tuple[str, ...]:
        """The wrappers put around planner ``name``'s policy, innermost first."""
        return tuple(self.wrappers.get(name, ()))


def _name_list(value: Any) -> Any:
    """``"a,b"`` -> ``("a", "b")``, ``""`` -> ``()``; anything else unchanged."""
    if isinstance(value, str):
        return tuple(x.strip() for x in value.split(",") if x.strip())
    return value


def registered_sections() -> dict[str, type[BaseModel]]:
    """Section -> model of the registered sections: POMCP's heuristics, then the wrappers (imported on use)."""
    from planner.pomcp.heuristics import heuristic_sections
    from planner.wrappers import wrapper_sections

    heuristics, wrappers = heuristic_sections(), wrapper_sections()
    taken = [n for n in wrappers if n in heuristics or n in PlannerSettings.model_fields]
    if taken:
        raise PlannerConfigError(f"wrappers.{taken[0]}: a settings section of that name exists already")
    return {**heuristics, **wrappers}


def section_names() -> tuple[str, ...]:
    """Every settings section: the fields of PlannerSettings and the registered sections."""
    return (*PlannerSettings.model_fields, *registered_sections())


def _section_dict(data: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Section ``name`` of settings dict ``data`` as a plain dict (a model is dumped; absent: {})."""
    value = data.get(name)
    if isinstance(value, BaseModel):
        return value.model_dump()
    return dict(value) if isinstance(value, Mapping) else {}


def _with_sections(cls: type[BaseModel], data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with every registered section validated (defaults when absent); unknown sections rejected."""
    sections = registered_sections()
    errors = [{"type": "extra_forbidden", "loc": (key,), "input": data[key]}
              for key in data if key not in cls.model_fields and key not in sections]
    out = {k: v for k, v in data.items() if k in cls.model_fields}
    for name, model in sections.items():
        value = data.get(name, {})
        try:
            out[name] = value if isinstance(value, model) else model.model_validate(value)
        except ValidationError as err:
            errors += [{**e, "loc": (name, *e["loc"])} for e in err.errors()]
    if errors:
        raise ValidationError.from_exception_data(cls.__name__, errors)  # type: ignore[arg-type]
    return out


def _legacy_fields() -> Mapping[str, tuple[str, str]]:
    """The flat POMCP keys of 0.3.x -> (section, field) (planner.pomcp.heuristics.LEGACY_POMCP_FIELDS)."""
    from planner.pomcp.heuristics import LEGACY_POMCP_FIELDS

    return LEGACY_POMCP_FIELDS


def _apply_legacy_field(data: dict[str, Any], key: str, value: Any) -> str:
    """Write flat POMCP setting ``key`` of 0.3.x into its section of ``data``; returns the new path.

    ``gap_penalty`` also picks the leaf estimate: > 0 is ``gap_penalty`` with that penalty, 0 is
    ``zero`` (the penalty of ``leaf_gap`` is then left as it is).
    """
    section, field = _legacy_fields()[key]
    if key == "gap_penalty":
        pomcp = _section_dict(data, "pomcp")
        if isinstance(value, int | float) and not isinstance(value, bool) and value == 0:
            data["pomcp"] = {**pomcp, "leaf": "zero"}
            return "pomcp.leaf"
        data["pomcp"] = {**pomcp, "leaf": "gap_penalty"}
    data[section] = {**_section_dict(data, section), field: value}
    return f"{section}.{field}"


# The settings of a built-in planner, by planner name (third-party planners use ``plugins``).
_PLANNER_SECTIONS: dict[str, str] = {"pomcp": "pomcp", "lawnmower": "lawnmower", "greedy": "greedy",
                                     "expanding_square": "expanding_square", "sector": "sector",
                                     "parallel_track": "parallel_track", "hasty": "hasty"}

_SECTIONS: dict[str, type[_Frozen]] = {
    "search": SearchConfig,
    "pomcp": PomcpConfig,
    "belief": BeliefConfig,
    "lawnmower": LawnmowerConfig,
    "greedy": GreedyConfig,
    "expanding_square": ExpandingSquareConfig,
    "sector": SectorConfig,
    "parallel_track": ParallelTrackConfig,
    "hasty": HastyConfig,
}


def _all_sections() -> dict[str, type[BaseModel]]:
    """The fixed sections and the registered ones, in the settings' order."""
    return {**_SECTIONS, **registered_sections()}


# 0.1.0 spelled the two POMCP wrappers as POMCP settings; these keys still work (logs, --set).
_LEGACY_POMCP_KEYS: tuple[str, ...] = ("greedy_fallback_margin", "opening_steps", "opening_width")


def _apply_legacy(data: dict[str, Any], key: str, value: Any) -> None:
    """Write a 0.1.0 POMCP wrapper setting into the wrapper sections of settings dict ``data``."""
    wrappers = {k: tuple(v) for k, v in dict(data.get("wrappers") or {}).items()}
    names = list(wrappers.get("pomcp", ()))

    def enable(name: str, on: bool) -> None:
        if on and name not in names:
            order = [n for n in WRAPPER_ORDER if n in names or n == name]  # fallback inside the opening
            names[:] = order
        elif not on and name in names:
            names.remove(name)

    if key == "greedy_fallback_margin":
        enable("greedy_fallback", value is not None)
        if value is not None:
            data["greedy_fallback"] = {**dict(data.get("greedy_fallback") or {}), "margin": value}
    elif key == "opening_steps":
        enable("launch_opening", value != 0)
        if value != 0:
            data["launch_opening"] = {**dict(data.get("launch_opening") or {}), "steps": value}
    else:  # opening_width
        data["launch_opening"] = {**dict(data.get("launch_opening") or {}), "width": value}
    wrappers["pomcp"] = tuple(names)
    if not names:
        wrappers.pop("pomcp")
    data["wrappers"] = wrappers


def validation_message(err: ValidationError, prefix: str = "") -> str:
    """``"field.path: problem"`` of the first error of a pydantic ValidationError (one line)."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first.get("loc", ()) if p != "__root__")
    path = ".".join(p for p in (prefix, loc) if p) or "settings"
    msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
    return f"{path}: {msg}"


def validated(model: type[_Frozen], data: Mapping[str, Any], prefix: str = "") -> Any:
    """Build ``model`` from ``data``; PlannerConfigError (field path first) on bad input."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as err:
        raise PlannerConfigError(validation_message(err, prefix)) from None


def _override_target(key: str) -> tuple[str, ...]:
    """The path inside the settings dict that override ``key`` sets; PlannerConfigError if unknown."""
    if key == "belief":
        return ("belief", "kind")
    if key in ("wrappers", "optimism", "plugins"):
        return (key,)  # the whole mapping
    sections = _all_sections()
    section, dot, rest = key.partition(".")
    if not dot:
        owners = [s for s, m in sections.items() if key in m.model_fields]
        if not owners:
            raise PlannerConfigError(f"overrides.{key}: unknown setting")
        if len(owners) > 1:
            raise PlannerConfigError(f"overrides.{key}: ambiguous; write {owners[0]}.{key}")
        return (owners[0], key)
    if section in ("wrappers", "optimism") and rest:
        return (section, rest)
    if section == "plugins":
        planner, dot2, field = rest.partition(".")
        if not planner:
            raise PlannerConfigError(f"overrides.{key}: write plugins.PLANNER.SETTING")
        return ("plugins", planner, field) if dot2 and field else ("plugins", planner)
    if section not in sections:
        names = sorted([*sections, "wrappers", "optimism", "plugins"])
        raise PlannerConfigError(f"overrides.{key}: unknown section {section!r}; use one of {names}")
    if rest not in sections[section].model_fields:
        raise PlannerConfigError(f"overrides.{key}: unknown setting {rest!r} of {section}")
    return (section, rest)


def settings_overrides(settings: PlannerSettings) -> dict[str, Any]:
    """Every value of ``settings`` as overrides that rebuild it exactly from any preset."""
    out: dict[str, Any] = {}
    for section, values in settings.model_dump().items():
        if section in ("wrappers", "optimism", "plugins"):
            out[section] = values
            continue
        for key, value in values.items():
            out[f"{section}.{key}"] = value
    return out


def apply_overrides(settings: PlannerSettings, overrides: Mapping[str, Any] | None) -> PlannerSettings:
    """Return ``settings`` with ``overrides`` applied.

    Keys are dotted (``"pomcp.c"``, ``"wrappers.pomcp"``, ``"plugins.NAME.SETTING"``) or bare
    when the name belongs to one section only (``"tree_queries"``, ``"abs_reward"``);
    ``"wrappers"``, ``"optimism"``, ``"plugins"`` and ``"plugins.NAME"`` replace a whole mapping
    (``"optimism.pomcp"`` sets one planner's kappa);
    ``"belief"`` alone sets ``belief.kind``. The 0.1.0 keys ``greedy_fallback_margin``,
    ``opening_steps`` and ``opening_width`` set (or, with null / 0, remove) POMCP's wrappers; the
    flat POMCP keys of 0.3.x (``pomcp.greedy_epsilon``, ``op_credit``, ``gap_penalty``, ...) set
    their sections' fields (planner.pomcp.heuristics.LEGACY_POMCP_FIELDS), and an error names the
    key as given.
    """
    if not overrides:
        return settings
    data = settings.model_dump()
    given: dict[str, str] = {}  # new path -> the flat key the user wrote
    for key, value in overrides.items():
        if not isinstance(key, str) or not key:
            raise PlannerConfigError(f"overrides: key {key!r} must be a non-empty string")
        legacy = key.removeprefix("pomcp.")
        if legacy in _LEGACY_POMCP_KEYS:
            _apply_legacy(data, legacy, value)
            continue
        if legacy in _legacy_fields():
            given[_apply_legacy_field(data, legacy, value)] = key
            continue
        path = _override_target(key)
        node = data
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = value
    try:
        return PlannerSettings.model_validate(data)
    except ValidationError as err:
        message = validation_message(err)
        path, sep, rest = message.partition(": ")
        raise PlannerConfigError(f"{given[path]}: {rest}" if sep and path in given else message) from None


def __getattr__(name: str) -> Any:
    """The wrapper settings models, which moved to their wrappers' modules, still importable from here."""
    if name in ("GreedyFallbackConfig", "LaunchOpeningConfig", "GapFillConfig"):
        import planner.wrappers as wrappers

        return getattr(wrappers, name)
    raise AttributeError(f"module 'planner.config' has no attribute {name!r}")
