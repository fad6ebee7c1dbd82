"""Mission-level messages: what was run (``/mission/start``) and how it ended (``/mission/outcome``).

``MissionStart`` holds everything needed to rerun the mission: scenario identity, the grid,
the start cell, the planner and its full configuration, seeds, the fusion feature mode and the
mission clock (``start_ns``, ``step_seconds``: log time of step k is
``start_ns + k * step_seconds * 1e9`` ns).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from missionlog.schemas.base import JsonObject, LogModel, Message

NonNegInt = Annotated[int, Field(ge=0)]


class GridInfo(LogModel):
    """The search grid's geometry, as ``fusion.grid.Grid`` holds it."""

    rows: int = Field(gt=0)
    cols: int = Field(gt=0)
    cell_size_m: float = Field(gt=0)
    origin_east_m: float  # projected east of the reference point of cell (0, 0)
    origin_north_m: float  # projected north of the reference point of cell (0, 0)
    crs: str = "EPSG:3857"
    row_0_is: Literal["north", "south"] = "north"


class MissionStart(Message):
    """The first message of every recording (also stored as MCAP metadata ``missionlog``)."""

    scenario_name: str = Field(min_length=1)
    scenario_hash: str = Field(min_length=1)  # Scenario.content_hash
    grid: GridInfo
    start_name: str | None = None  # a named launch point, or None for an explicit cell
    start_row: NonNegInt
    start_col: NonNegInt
    rescuer: int | None = None  # shipped rescuer-K.json used as initial inputs
    planner: str = Field(min_length=1)  # "pomcp" | "lawnmower" | "greedy" | ...
    preset: str = "default"
    planner_config: JsonObject  # the full SearchConfig / solver settings, as a JSON object
    seed: int  # the mission seed; per-step seeds derive from it
    seeds: dict[str, int] = Field(default_factory=dict)  # other named seeds (target draw, ...)
    fusion_features: Literal["all", "geographic"] = "all"
    software_version: str = Field(min_length=1)  # missionlog.__version__
    step_seconds: float = Field(gt=0)  # mission-clock seconds per planner step
    start_ns: NonNegInt = 0  # mission-clock log time of step 0, ns
    mode: Literal["simulate", "live", "replan"] = "simulate"
    source_recording_hash: str | None = None  # sha256 of the recording a replan came from
    settings: JsonObject = Field(default_factory=dict)  # other mission settings (updater, ...)


class MissionOutcome(Message):
    """The last message of a finished mission."""

    found: bool
    steps: NonNegInt  # planner steps flown
    reason: str = Field(min_length=1)  # "found" | "battery" | "max_steps" | "stopped" | ...
    discounted_reward: float
    undiscounted_reward: float
    final_row: NonNegInt | None = None
    final_col: NonNegInt | None = None
    battery: int | None = None  # battery left at the end
