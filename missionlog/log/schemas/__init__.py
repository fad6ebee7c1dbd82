"""Typed log messages, one module per family, and the registry of MCAP schema names.

Our own messages are named ``missionlog.<Model>`` in MCAP (JSON Schema from pydantic); the
Foxglove ones keep Foxglove's names and schemas. ``MODELS`` maps every schema name to its model.
"""

from __future__ import annotations

import json
from functools import cache

from pydantic import BaseModel

from missionlog.log.schemas.base import Grid2D, JsonObject, LogModel, Message
from missionlog.log.schemas.fleet import FleetAircraftStep, FleetDecision, FleetSortie, FleetStep
from missionlog.log.schemas.foxglove import FOXGLOVE_MODELS, FoxgloveGrid, GeoJSON, LocationFix
from missionlog.log.schemas.fusion import FusionMap
from missionlog.log.schemas.mission import GridInfo, MissionOutcome, MissionStart
from missionlog.log.schemas.operator import OperatorInputMsg
from missionlog.log.schemas.planner import ACTION_NAMES, PlannerBelief, PlannerStep
from missionlog.log.schemas.search import SearchPos
from missionlog.log.schemas.sim import SimTruth
from missionlog.log.schemas.timing import Timing
from missionlog.log.schemas.uas import OBSERVATION_NAMES, UasObservation
from missionlog.log.schemas.vehicle import DetectionRecord, MavlinkFrame, UasState

MESSAGE_MODELS: tuple[type[Message], ...] = (
    MissionStart,
    OperatorInputMsg,
    FusionMap,
    PlannerStep,
    UasObservation,
    PlannerBelief,
    SimTruth,
    MissionOutcome,
    Timing,
    UasState,
    MavlinkFrame,
    SearchPos,
    FleetStep,
    FleetAircraftStep,
    FleetSortie,
)


def schema_name(model: type[BaseModel]) -> str:
    """MCAP schema name of a model class: ``missionlog.<Model>`` or Foxglove's own name."""
    return getattr(model, "SCHEMA_NAME", None) or f"missionlog.{model.__name__}"


MODELS: dict[str, type[LogModel]] = {schema_name(m): m for m in (*MESSAGE_MODELS, *FOXGLOVE_MODELS)}
"""Every known schema name -> its model class."""


@cache
def schema_bytes(model: type[BaseModel]) -> bytes:
    """The MCAP schema data of a model: its JSON Schema, serialised deterministically."""
    schema = getattr(model, "FOXGLOVE_SCHEMA", None) or model.model_json_schema()
    return json.dumps(schema, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def schema_version(model: type[BaseModel]) -> int | None:
    """Current schema version of a model (None for Foxglove messages, which have none)."""
    return getattr(model, "SCHEMA_VERSION", None)


__all__ = [
    "ACTION_NAMES",
    "MESSAGE_MODELS",
    "MODELS",
    "OBSERVATION_NAMES",
    "FoxgloveGrid",
    "FusionMap",
    "GeoJSON",
    "Grid2D",
    "GridInfo",
    "JsonObject",
    "LocationFix",
    "LogModel",
    "Message",
    "MissionOutcome",
    "MissionStart",
    "OperatorInputMsg",
    "PlannerBelief",
    "PlannerStep",
    "SearchPos",
    "SimTruth",
    "Timing",
    "UasObservation",
    "DetectionRecord",
    "FleetAircraftStep",
    "FleetDecision",
    "FleetSortie",
    "FleetStep",
    "MavlinkFrame",
    "UasState",
    "schema_bytes",
    "schema_name",
    "schema_version",
]
