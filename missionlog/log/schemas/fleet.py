"""Fleet messages (issue 29): each aircraft's part of a step, sortie boundaries and the step's decisions.

A fleet mission (``simulate --aircraft K`` / ``--fleet FILE.json``) logs, per step of the mission
clock, one :class:`FleetStep` (every planner decision of the step, the order in which the
aircraft's observations updated the one belief, who waited on the ground), one
:class:`FleetAircraftStep` per aircraft that flew (``/fleet/aircraft``: its state before, its move
requested, commanded and flown, what it saw), one :class:`FleetSortie` per sortie boundary
(launched, return, landed, ready) and one ``foxglove.LocationFix`` per flying aircraft on
``/uas/<name>/location``. docs/fleet.md describes them.
"""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import Field, model_validator

from missionlog.log.schemas.base import LogModel, Message
from missionlog.log.schemas.uas import OBSERVATION_NAMES

NonNegInt = Annotated[int, Field(ge=0)]
Action = Annotated[int, Field(ge=0, le=4)]
AircraftName = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")]


class FleetDecision(LogModel):
    """One planner decision of a fleet step, for aircraft ``aircraft`` (searching, or ready to launch)."""

    aircraft: AircraftName
    index: NonNegInt  # the aircraft's place in the fleet's order
    map_revision: NonNegInt
    robot_row: NonNegInt  # where it was asked (its launch cell when about to launch)
    robot_col: NonNegInt
    battery: int
    action: Action
    action_visits: list[NonNegInt] | None = None
    action_values: list[float] | None = None
    queries: NonNegInt | None = None
    depth: NonNegInt | None = None
    plan_seed: int

    @model_validator(mode="after")
    def _five_actions(self) -> Self:
        for name in ("action_visits", "action_values"):
            val = getattr(self, name)
            if val is not None and len(val) != 5:
                raise ValueError(f"{name}: {len(val)} entries, expected 5")
        return self


class FleetStep(Message):
    """A step of the fleet: its decisions (fleet order), the observation order, the waiting, the reward."""

    step: NonNegInt
    decisions: list[FleetDecision]
    order: list[AircraftName]  # the aircraft whose observations updated the belief, in that order
    waiting: list[AircraftName] = Field(default_factory=list)  # ready, held on the ground by deconfliction
    reward: float
    found_by: AircraftName | None = None


class FleetAircraftStep(Message):
    """One aircraft's part of a step: state before, the move (requested, commanded, flown), what it saw."""

    step: NonNegInt
    aircraft: AircraftName
    index: NonNegInt
    role: Literal["search", "launch", "return"]
    sortie: Annotated[int, Field(ge=1)]
    from_row: NonNegInt  # before the move (its launch cell on a sortie's first move)
    from_col: NonNegInt
    battery_before: int
    requested: Action
    commanded: Action
    moved: Action
    robot_row: NonNegInt  # after the move
    robot_col: NonNegInt
    lon_deg: float = Field(ge=-180, le=180)
    lat_deg: float = Field(ge=-90, le=90)
    battery: int  # after the move
    observation: Annotated[int, Field(ge=0, le=5)]
    observation_name: str
    reward: float
    found: bool
    held: bool = False
    displaced: bool = False

    @model_validator(mode="after")
    def _name_matches_code(self) -> Self:
        if self.observation_name != OBSERVATION_NAMES[self.observation]:
            raise ValueError(f"observation_name: {self.observation_name!r} does not match code {self.observation}")
        return self


class FleetSortie(Message):
    """A sortie boundary of one aircraft: launched, turned home (return), landed, ready after the swap, or
    out of the search (a flown fleet: its pilot took it back, its failsafe or its link ended its commanding)."""

    step: NonNegInt
    aircraft: AircraftName
    kind: Literal["launched", "return", "landed", "ready", "out"]
    sortie: Annotated[int, Field(ge=1)]
    battery: int
