"""Topic names of a mission recording, and the message model each topic carries.

``/timing`` is the only topic with wall-clock figures; everything in ``REPRODUCIBLE_TOPICS`` is
identical between two runs of the same command and seed. ``/sim/truth`` exists only in
simulated missions, and replay never reads it.
"""

from __future__ import annotations

from missionlog.log.schemas import (
    FoxgloveGrid,
    FusionMap,
    GeoJSON,
    LocationFix,
    LogModel,
    MavlinkFrame,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SearchPos,
    SimTruth,
    Timing,
    UasObservation,
    UasState,
)
from missionlog.log.schemas.fleet import FleetAircraftStep, FleetSortie, FleetStep
from missionlog.log.schemas.foxglove import FrameTransform

MISSION_START = "/mission/start"
OPERATOR_INPUT = "/operator/input"
FUSION_MAP = "/fusion/map"
PLANNER_STEP = "/planner/step"
UAS_OBSERVATION = "/uas/observation"
PLANNER_BELIEF = "/planner/belief"
SIM_TRUTH = "/sim/truth"
MISSION_OUTCOME = "/mission/outcome"
SEARCH_POS = "/search/pos"  # cumulative POS and per-cell POA (missionlog.mission.pos)
TIMING = "/timing"
# a flown vehicle (live missions with --vehicle mavlink:URL); wall-clock times inside
UAS_STATE = "/uas/state"
MAVLINK_IN = "/mavlink/in"
MAVLINK_OUT = "/mavlink/out"

# Foxglove well-known views of the same data
UAS_LOCATION = "/uas/location"
OPERATOR_GEOJSON = "/operator/geojson"
FUSION_REWARD_GRID = "/fusion/reward_grid"
PLANNER_BELIEF_GRID = "/planner/belief_grid"
UAS_TRANSFORM = "/tf"  # foxglove.FrameTransform: the UAS ("uas") over the grids ("search_area")

# a fleet mission (docs/fleet.md): no /planner/step, /uas/observation, /uas/location or /tf, these instead
FLEET_STEP = "/fleet/step"  # every decision of a step, the order of the observations
FLEET_AIRCRAFT = "/fleet/aircraft"  # one per aircraft that flew the step
FLEET_SORTIE = "/fleet/sortie"  # sortie boundaries: launched, return, landed, ready
AIRCRAFT_LOCATION_PREFIX = "/uas/"  # /uas/<name>/location: foxglove.LocationFix, one per step it flies

TOPIC_MODELS: dict[str, type[LogModel]] = {
    MISSION_START: MissionStart,
    OPERATOR_INPUT: OperatorInputMsg,
    FUSION_MAP: FusionMap,
    PLANNER_STEP: PlannerStep,
    UAS_OBSERVATION: UasObservation,
    PLANNER_BELIEF: PlannerBelief,
    SIM_TRUTH: SimTruth,
    MISSION_OUTCOME: MissionOutcome,
    TIMING: Timing,
    UAS_STATE: UasState,
    MAVLINK_IN: MavlinkFrame,
    MAVLINK_OUT: MavlinkFrame,
    SEARCH_POS: SearchPos,
    UAS_LOCATION: LocationFix,
    OPERATOR_GEOJSON: GeoJSON,
    FUSION_REWARD_GRID: FoxgloveGrid,
    PLANNER_BELIEF_GRID: FoxgloveGrid,
    UAS_TRANSFORM: FrameTransform,
}
"""The model each standard topic must carry (the writer checks it)."""

FOXGLOVE_TOPICS: frozenset[str] = frozenset(
    {UAS_LOCATION, OPERATOR_GEOJSON, FUSION_REWARD_GRID, PLANNER_BELIEF_GRID, UAS_TRANSFORM}
)
WALL_CLOCK_TOPICS: frozenset[str] = frozenset({TIMING, UAS_STATE, MAVLINK_IN, MAVLINK_OUT})
REPRODUCIBLE_TOPICS: frozenset[str] = frozenset(TOPIC_MODELS) - WALL_CLOCK_TOPICS

FLEET_TOPIC_MODELS: dict[str, type[LogModel]] = {
    FLEET_STEP: FleetStep,
    FLEET_AIRCRAFT: FleetAircraftStep,
    FLEET_SORTIE: FleetSortie,
}
"""The fleet topics' models (kept apart from TOPIC_MODELS: a single-aircraft mission advertises none)."""


def aircraft_location(name: str) -> str:
    """The topic of aircraft ``name``'s positions: ``/uas/<name>/location``."""
    return f"{AIRCRAFT_LOCATION_PREFIX}{name}/location"


def aircraft_of_location(topic: str) -> str | None:
    """The aircraft name of a ``/uas/<name>/location`` topic (None for any other topic)."""
    if topic.startswith(AIRCRAFT_LOCATION_PREFIX) and topic.endswith("/location"):
        name = topic[len(AIRCRAFT_LOCATION_PREFIX):-len("/location")]
        if name and "/" not in name:
            return name
    return None


AIRCRAFT_VEHICLE_LEAVES: dict[str, type[LogModel]] = {
    "state": UasState, "mavlink/in": MavlinkFrame, "mavlink/out": MavlinkFrame}
"""A flown fleet's per-aircraft vehicle topics ``/uas/<name>/<leaf>`` (docs/fleet.md, flying a fleet live)."""

AIRCRAFT_SENSOR_LEAVES: dict[str, type[LogModel]] = {"observation": UasObservation}
"""A live fleet's per-aircraft sensor topic ``/uas/<name>/observation``: the step's reports for it (--sensor
detections; docs/fleet.md)."""

AIRCRAFT_LEAVES: dict[str, type[LogModel]] = {**AIRCRAFT_VEHICLE_LEAVES, **AIRCRAFT_SENSOR_LEAVES}


def aircraft_topic(name: str, leaf: str) -> str:
    """Aircraft ``name``'s topic ``/uas/<name>/<leaf>`` (``state``, ``mavlink/in``, ``mavlink/out``, ``observation``)."""
    if leaf not in AIRCRAFT_LEAVES:
        raise ValueError(f"leaf: {leaf!r} is not one of {', '.join(AIRCRAFT_LEAVES)}")
    return f"{AIRCRAFT_LOCATION_PREFIX}{name}/{leaf}"


def aircraft_of_topic(topic: str) -> tuple[str, str] | None:
    """(aircraft name, leaf) of a ``/uas/<name>/<leaf>`` vehicle or sensor topic (None for any other topic)."""
    if not topic.startswith(AIRCRAFT_LOCATION_PREFIX):
        return None
    name, sep, leaf = topic[len(AIRCRAFT_LOCATION_PREFIX):].partition("/")
    return (name, leaf) if sep and name and leaf in AIRCRAFT_LEAVES else None


def expected_model(topic: str) -> type[LogModel] | None:
    """The model ``topic`` must carry (a standard, fleet or per-aircraft topic), None for any other."""
    known = TOPIC_MODELS.get(topic) or FLEET_TOPIC_MODELS.get(topic)
    if known is None and aircraft_of_location(topic) is not None:
        return LocationFix
    if known is None and (vehicle := aircraft_of_topic(topic)) is not None:
        return AIRCRAFT_LEAVES[vehicle[1]]
    return known
