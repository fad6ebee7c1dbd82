"""What the console knows of the mission it shows: the newest of each message, the path, inputs, detections.

:class:`MissionView` is fed every frame that goes to the page (the mission's logged messages and
the console's own events) and answers ``GET /api/state`` and the snapshot a new WebSocket client
starts from. It holds the messages' JSON as logged; grids stay base64 (decoded only for the
belief summary).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybase64

from missionlog.console.bus import frame_text
from missionlog.console.fleet_view import FLEET_TOPIC, FLEET_TOPICS, FleetBoard, fleet_aircraft
from missionlog.log import topics
from missionlog.log.schemas.uas import OBSERVATION_NAMES

PATH_TOPIC = "/console/path"  # console event: the whole path so far (snapshot only)
DETECTION_TOPIC = "/console/detection"  # console event: a detection and its review
MODE_TOPIC = "/console/mode"  # console event: what the console shows (planning / live / replay)
REVISIONS_TOPIC = "/console/revisions"  # console event (snapshot): the revision each accepted input made
SYNCED_TOPIC = "/console/synced"  # console event: the snapshot is over, the live stream follows
UNDO_TOPIC = "/console/undo"  # console event: an input taken back (planning), with the new revision

#: Observation code -> (d_row, d_col) from the robot's cell to where the sensor says the target is.
DIRECTION_DELTAS: dict[int, tuple[int, int]] = {1: (0, 0), 2: (0, -1), 3: (0, 1), 4: (1, 0), 5: (-1, 0)}


def grid_array(grid: dict[str, Any]) -> np.ndarray:
    """A logged Grid2D object (``shape``, ``dtype``, ``data_b64``) as a numpy array."""
    dtype = np.float32 if grid.get("dtype", "float32") == "float32" else np.float64
    raw = pybase64.b64decode(grid["data_b64"])
    return np.frombuffer(raw, dtype=dtype).reshape(tuple(grid["shape"]))


def belief_summary(belief: dict[str, Any]) -> dict[str, Any]:
    """The belief's most likely cell, its probability, entropy and searched mass."""
    p = grid_array(belief["probabilities"])
    r, c = np.unravel_index(int(np.argmax(p)), p.shape)
    return {"step": belief["step"], "max_cell": [int(r), int(c)], "max_probability": float(p[r, c]),
            "entropy_nats": belief["entropy_nats"], "searched_mass": belief.get("searched_mass")}


@dataclass
class Detection:
    """A sensor report other than "none", and the operator's review of it (confirm / reject)."""

    step: int
    robot: tuple[int, int]
    observation: int
    cell: tuple[int, int]  # where the report says the target is (clamped to the grid)
    review: dict[str, Any] | None = None

    def as_json(self) -> dict[str, Any]:
        return {"step": self.step, "robot": list(self.robot), "observation": self.observation,
                "observation_name": OBSERVATION_NAMES[self.observation], "cell": list(self.cell),
                "review": self.review}


@dataclass
class MissionView:
    """The newest state of one mission (or of the planning session), built from its frames."""

    rows: int
    cols: int
    mode: str = "planning"
    start: dict[str, Any] | None = None
    fusion_map: dict[str, Any] | None = None
    fusion_step: int | None = None
    operator_geojson: dict[str, Any] | None = None
    inputs: list[dict[str, Any]] = field(default_factory=list)
    planner_step: dict[str, Any] | None = None
    observation: dict[str, Any] | None = None
    belief: dict[str, Any] | None = None
    outcome: dict[str, Any] | None = None
    path: list[tuple[int, int]] = field(default_factory=list)
    detections: dict[int, Detection] = field(default_factory=dict)
    undone: list[dict[str, Any]] = field(default_factory=list)
    revision_of_input: dict[int, int] = field(default_factory=dict)
    messages: int = 0
    fleet: FleetBoard | None = None  # a fleet mission's aircraft (console/fleet_view.py)

    def ingest(self, topic: str, step: int | None, data: dict[str, Any]) -> list[str]:
        """Take one frame's message into the view; the console frames it gives rise to (a new detection)."""
        self.messages += 1
        if topic == topics.MISSION_START:
            self.start = data
            self.fleet = FleetBoard(data) if fleet_aircraft(data) else None
            self.path = [] if self.fleet is not None else [(data["start_row"], data["start_col"])]
        elif topic in FLEET_TOPICS and self.fleet is not None:
            if self.fleet.ingest(topic, data):
                return [frame_text(FLEET_TOPIC, step, self.fleet.data())]
        elif topic == topics.FUSION_MAP:
            self.fusion_map, self.fusion_step = data, step
            if data["input_indices"]:
                self.revision_of_input.setdefault(max(data["input_indices"]), int(data["revision"]))
        elif topic == topics.OPERATOR_GEOJSON:
            self.operator_geojson = data
        elif topic == topics.OPERATOR_INPUT:
            self.inputs.append(data)
        elif topic == topics.PLANNER_STEP:
            self.planner_step = data
        elif topic == topics.UAS_OBSERVATION:
            det = self._observe(data)
            if det is not None:
                return [frame_text(DETECTION_TOPIC, det.step, det.as_json())]
        elif topic == topics.PLANNER_BELIEF:
            self.belief = data
        elif topic == topics.MISSION_OUTCOME:
            self.outcome = data
        elif topic == UNDO_TOPIC:
            self.undone.append(data)
        return []

    def _observe(self, data: dict[str, Any]) -> Detection | None:
        self.observation = data
        cell = (int(data["robot_row"]), int(data["robot_col"]))
        self.path.append(cell)
        code = int(data["observation"])
        if code in DIRECTION_DELTAS:
            dr, dc = DIRECTION_DELTAS[code]
            target = (min(max(cell[0] + dr, 0), self.rows - 1), min(max(cell[1] + dc, 0), self.cols - 1))
            det = Detection(step=int(data["step"]), robot=cell, observation=code, cell=target)
            self.detections[det.step] = det
            return det
        return None

    @property
    def revision(self) -> int | None:
        """The newest map revision (None before the first)."""
        return None if self.fusion_map is None else int(self.fusion_map["revision"])

    def state(self) -> dict[str, Any]:
        """What ``GET /api/state`` answers."""
        ps, obs = self.planner_step, self.observation
        robot = list(self.path[-1]) if self.path else None
        battery = obs.get("battery") if obs is not None else (ps["battery"] if ps is not None else None)
        return {
            "mode": self.mode,
            "step": int(obs["step"]) if obs is not None else (
                int(self.belief["step"]) if self.fleet is not None and self.belief is not None else None),
            "robot_cell": robot,
            "battery": battery,
            "map_revision": self.revision,
            "map_revision_used": ps["map_revision"] if ps is not None else None,
            "belief": belief_summary(self.belief) if self.belief is not None else None,
            "inputs": len(self.inputs),
            "inputs_rejected": sum(1 for i in self.inputs if not i["accepted"]),
            "detections": [d.as_json() for d in self.detections.values()],
            "outcome": self.outcome,
            "path_cells": len(self.path),
            "fleet": self.fleet.summary() if self.fleet is not None else None,
        }

    def snapshot(self) -> list[str]:
        """Frames that bring a new page to the current state, in order."""
        frames = [frame_text(MODE_TOPIC, None, {"mode": self.mode})]
        if self.start is not None:
            frames.append(frame_text(topics.MISSION_START, 0, self.start))
        if self.fusion_map is not None:
            frames.append(frame_text(topics.FUSION_MAP, self.fusion_step, self.fusion_map))
        if self.operator_geojson is not None:
            frames.append(frame_text(topics.OPERATOR_GEOJSON, self.fusion_step, self.operator_geojson))
        frames.extend(frame_text(topics.OPERATOR_INPUT, i["at_step"], i) for i in self.inputs)
        frames.append(frame_text(REVISIONS_TOPIC, None, {"by_input": {str(k): v for k, v in self.revision_of_input.items()}}))
        frames.extend(frame_text(UNDO_TOPIC, None, u) for u in self.undone)
        frames.append(frame_text(PATH_TOPIC, None, {"cells": [list(c) for c in self.path]}))
        for topic, msg in ((topics.PLANNER_STEP, self.planner_step), (topics.UAS_OBSERVATION, self.observation),
                           (topics.PLANNER_BELIEF, self.belief), (topics.MISSION_OUTCOME, self.outcome)):
            if msg is not None:
                frames.append(frame_text(topic, msg.get("step"), msg))
        frames.extend(frame_text(DETECTION_TOPIC, d.step, d.as_json()) for d in self.detections.values())
        if self.fleet is not None:
            frames.append(frame_text(FLEET_TOPIC, None, self.fleet.data()))
        frames.append(frame_text(SYNCED_TOPIC, None, {"messages": self.messages}))
        return frames


def loads(data: bytes | str) -> dict[str, Any]:
    """A message's JSON as a dict."""
    return json.loads(data)
