"""A recording read back: the messages replay and replan need, and what its /mission/start says.

:func:`load_recording` groups a recording's replay topics (never ``/sim/truth``) into a
:class:`LoggedMission`; :func:`settings_of`, :func:`settings_of_source` and :func:`scenario_of`
read the planner settings and scenario it was made with. The file is read through
:class:`missionlog.readback.reader.Recording`. Shared by :mod:`missionlog.readback.replay` and
:mod:`missionlog.readback.replan`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from missionlog.area.scenario import Scenario
from missionlog.core.errors import RecordingError, one_line
from missionlog.log import topics
from missionlog.log.schemas import (
    FoxgloveGrid,
    FusionMap,
    GeoJSON,
    LocationFix,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SearchPos,
    UasObservation,
)
from missionlog.readback.reader import Recording
from missionlog.readback.scenario import scenario_for_recording
from planner.config import PlannerSettings

COUNTERFACTUAL = "counterfactual"  # MissionStart.settings["replan"] of a replan without truth

# Topics replay reads. Never /sim/truth; /timing and the Foxglove views are derived or wall-clock.
REPLAY_TOPICS: tuple[str, ...] = (
    topics.MISSION_START,
    topics.OPERATOR_INPUT,
    topics.FUSION_MAP,
    topics.PLANNER_STEP,
    topics.UAS_OBSERVATION,
    topics.PLANNER_BELIEF,
    topics.MISSION_OUTCOME,
    topics.UAS_LOCATION,
    topics.PLANNER_BELIEF_GRID,
    topics.FUSION_REWARD_GRID,
    topics.OPERATOR_GEOJSON,
    topics.SEARCH_POS,
)


@dataclass
class LoggedMission:
    """The messages of a recording that replay needs, grouped (never /sim/truth)."""

    path: Path
    start: MissionStart
    inputs: list[OperatorInputMsg] = field(default_factory=list)  # by input_index
    maps: list[FusionMap] = field(default_factory=list)  # by revision
    steps: dict[int, PlannerStep] = field(default_factory=dict)
    observations: dict[int, UasObservation] = field(default_factory=dict)
    beliefs: dict[int, PlannerBelief] = field(default_factory=dict)
    outcome: MissionOutcome | None = None
    # Foxglove views, in logging order: one location and belief grid a step, one reward grid and
    # GeoJSON a revision (absent from recordings that were written without them).
    locations: list[LocationFix] = field(default_factory=list)
    belief_grids: list[FoxgloveGrid] = field(default_factory=list)
    reward_grids: list[FoxgloveGrid] = field(default_factory=list)
    geojsons: list[GeoJSON] = field(default_factory=list)
    search_pos: dict[int, SearchPos] = field(default_factory=dict)  # /search/pos (absent before it existed)

    @property
    def n_steps(self) -> int:
        """Planner steps logged (with their observation: a step cut by a crash does not count)."""
        n = 0
        while n in self.steps and n in self.observations:
            n += 1
        return n


def load_recording(path: str | Path, *, allow_incomplete: bool = False) -> LoggedMission:
    """Read a recording's replay topics (RecordingError when it is not a missionlog recording)."""
    p = Path(path)
    start: MissionStart | None = None
    rec: LoggedMission | None = None
    for env in Recording(p, allow_incomplete=allow_incomplete).messages(REPLAY_TOPICS):
        msg = env.message
        if isinstance(msg, MissionStart):
            if start is None:
                start = msg
                rec = LoggedMission(path=p, start=msg)
            continue
        if rec is None:
            raise RecordingError(f"{p}: first message is {env.topic}, not {topics.MISSION_START}")
        if isinstance(msg, OperatorInputMsg):
            rec.inputs.append(msg)
        elif isinstance(msg, FusionMap):
            rec.maps.append(msg)
        elif isinstance(msg, PlannerStep):
            rec.steps[msg.step] = msg
        elif isinstance(msg, UasObservation):
            rec.observations[msg.step] = msg
        elif isinstance(msg, PlannerBelief):
            rec.beliefs[msg.step] = msg
        elif isinstance(msg, MissionOutcome):
            rec.outcome = msg
        elif isinstance(msg, SearchPos):
            rec.search_pos[msg.step] = msg
        elif isinstance(msg, LocationFix):
            rec.locations.append(msg)
        elif isinstance(msg, GeoJSON):
            rec.geojsons.append(msg)
        elif isinstance(msg, FoxgloveGrid):
            (rec.belief_grids if env.topic == topics.PLANNER_BELIEF_GRID else rec.reward_grids).append(msg)
    if rec is None:
        raise RecordingError(f"{p}: no {topics.MISSION_START} message")
    rec.inputs.sort(key=lambda m: m.input_index)
    rec.maps.sort(key=lambda m: m.revision)
    return rec


def has_truth(path: str | Path, *, allow_incomplete: bool = False) -> bool:
    """Whether the recording holds ``/sim/truth`` (reads only that topic)."""
    return Recording(path, allow_incomplete=allow_incomplete).has_truth()


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes (a replan records its source by it)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def settings_of(start: MissionStart) -> PlannerSettings:
    """The planner settings a recording was made with (its full logged config)."""
    try:
        return PlannerSettings.model_validate(start.planner_config)
    except ValidationError as exc:
        raise RecordingError(f"planner_config: not valid planner settings ({one_line(exc)})") from None


def settings_of_source(start: MissionStart) -> PlannerSettings:
    """The source mission's settings recorded by a counterfactual replan."""
    if "source_planner_config" not in start.settings:
        raise RecordingError("settings.source_planner_config: missing (a counterfactual replan records it)")
    try:
        return PlannerSettings.model_validate(start.settings["source_planner_config"])
    except ValidationError as exc:
        raise RecordingError(one_line(exc, source="settings.source_planner_config")) from None


def scenario_of(start: MissionStart, scenario: str | Path | None = None, *,
                recording: str | Path | None = None) -> Scenario:
    """The recording's scenario (see :func:`missionlog.readback.scenario.scenario_for_recording`)."""
    return scenario_for_recording(start, scenario, recording=recording)
