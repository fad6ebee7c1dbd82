"""Recordings in the console: a finished mission read once, then shown as it was at any step.

A :class:`RecordingTimeline` keeps, per step, the logged JSON of the planner step, observation
and belief, and every map revision and operator input with the step it was logged at. The
frame of step ``k`` is what the page shows at that point of the slider: the path flown up to
and including step ``k``, the belief after it, the map revision the planner used at step ``k``
(with the sketches and waypoints it held) and the inputs logged up to then. Frames have the
same shape as the live WebSocket frames, so one piece of page code draws both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from missionlog.console.bus import frame_text
from missionlog.console.fleet_view import FLEET_TOPIC, FLEET_TOPICS, FleetBoard, fleet_aircraft
from missionlog.console.view import MODE_TOPIC, PATH_TOPIC, MissionView
from missionlog.core.errors import RecordingError
from missionlog.log import topics
from missionlog.readback.reader import Recording
from planner.engine import revision_in_force

_WANTED = (topics.MISSION_START, topics.OPERATOR_INPUT, topics.FUSION_MAP, topics.OPERATOR_GEOJSON,
           topics.PLANNER_STEP, topics.UAS_OBSERVATION, topics.PLANNER_BELIEF, topics.MISSION_OUTCOME,
           *FLEET_TOPICS)  # a fleet recording's aircraft (console/fleet_view.py)


def _dump(msg: Any) -> dict[str, Any]:
    return json.loads(msg.__pydantic_serializer__.to_json(msg))


@dataclass
class RecordingTimeline:
    """One recording, indexed by step."""

    path: Path
    start: dict[str, Any]
    steps: list[dict[str, Any]] = field(default_factory=list)  # per step: planner_step, observation, belief
    revisions: list[dict[str, Any]] = field(default_factory=list)  # FusionMap JSON, in order
    geojson: list[dict[str, Any]] = field(default_factory=list)  # /operator/geojson beside each revision
    inputs: list[tuple[int, dict[str, Any]]] = field(default_factory=list)  # (logged at step, OperatorInputMsg)
    outcome: dict[str, Any] | None = None

    @classmethod
    def load(cls, path: str | Path) -> RecordingTimeline:
        """Read a finished recording; RecordingError when it is not one."""
        p = Path(path)
        by_step: dict[int, dict[str, Any]] = {}
        start = None
        tl: RecordingTimeline | None = None
        for env in Recording(p).messages(_WANTED):
            topic, msg = env.topic, env.message
            if topic == topics.MISSION_START:
                start = _dump(msg)
                tl = cls(path=p, start=start)
                continue
            if tl is None:
                raise RecordingError(f"{p}: {topic} before {topics.MISSION_START}")
            if topic == topics.FUSION_MAP:
                tl.revisions.append(_dump(msg))
            elif topic == topics.OPERATOR_GEOJSON:
                tl.geojson.append(_dump(msg))
            elif topic == topics.OPERATOR_INPUT:
                tl.inputs.append((int(msg.at_step), _dump(msg)))  # type: ignore[attr-defined]
            elif topic == topics.MISSION_OUTCOME:
                tl.outcome = _dump(msg)
            elif topic in FLEET_TOPICS:
                by_step.setdefault(int(msg.step), {}).setdefault("fleet", []).append((topic, _dump(msg)))  # type: ignore[attr-defined]
            else:
                key = {topics.PLANNER_STEP: "planner_step", topics.UAS_OBSERVATION: "observation",
                       topics.PLANNER_BELIEF: "belief"}[topic]
                by_step.setdefault(int(msg.step), {})[key] = _dump(msg)  # type: ignore[attr-defined]
        if tl is None or start is None:
            raise RecordingError(f"{p}: no {topics.MISSION_START} message")
        tl.steps = [by_step[k] for k in sorted(by_step)]
        return tl

    @property
    def is_fleet(self) -> bool:
        """Whether this is a fleet mission's recording (its aircraft drawn from ``/console/fleet``)."""
        return bool(fleet_aircraft(self.start))

    def fleet_at(self, upto: int) -> dict[str, Any]:
        """The ``/console/fleet`` event of every aircraft after step ``upto``."""
        board = FleetBoard(self.start)
        for s in self.steps[: upto + 1]:
            for topic, msg in s.get("fleet", ()):
                board.ingest(topic, msg)
        return board.data()

    @property
    def n_steps(self) -> int:
        return len(self.steps)

    def path_cells(self, upto: int) -> list[list[int]]:
        """Launch cell, then the cell after each step up to ``upto`` (inclusive)."""
        cells = [[self.start["start_row"], self.start["start_col"]]]
        for s in self.steps[: upto + 1]:
            obs = s.get("observation")
            if obs is not None:
                cells.append([obs["robot_row"], obs["robot_col"]])
        return cells

    def revision_at(self, step: int) -> int:
        """Index of the newest revision that applies at ``step``."""
        return max(0, revision_in_force([int(r["applies_from_step"]) for r in self.revisions], step))

    def summary(self) -> dict[str, Any]:
        """What the page needs to build the slider."""
        s = self.start
        return {"file": self.path.name, "steps": self.n_steps, "planner": s["planner"], "preset": s["preset"],
                "seed": s["seed"], "start_name": s.get("start_name"), "rescuer": s.get("rescuer"),
                "revisions": len(self.revisions), "inputs": len(self.inputs), "outcome": self.outcome,
                "scenario_name": s["scenario_name"], "scenario_hash": s["scenario_hash"],
                "aircraft": [str(a["name"]) for a in fleet_aircraft(s)] or None}

    def frames(self, step: int) -> list[str]:
        """The frames that show the mission as it was at ``step`` (clamped to the recording)."""
        k = min(max(int(step), 0), max(self.n_steps - 1, 0))
        out = [frame_text(MODE_TOPIC, None, {"mode": "replay", "step": k}), frame_text(topics.MISSION_START, 0, self.start)]
        if self.revisions:
            i = self.revision_at(k)
            out.append(frame_text(topics.FUSION_MAP, k, self.revisions[i]))
            if i < len(self.geojson):
                out.append(frame_text(topics.OPERATOR_GEOJSON, k, self.geojson[i]))
        out.extend(frame_text(topics.OPERATOR_INPUT, at, msg) for at, msg in self.inputs if at <= k)
        if self.is_fleet:  # no single path: each aircraft's, with its name, colour, sortie and battery
            out.append(frame_text(PATH_TOPIC, k, {"cells": []}))
            out.append(frame_text(FLEET_TOPIC, k, self.fleet_at(k)))
        else:
            out.append(frame_text(PATH_TOPIC, k, {"cells": self.path_cells(k)}))
        if self.steps:
            for key, topic in (("planner_step", topics.PLANNER_STEP), ("observation", topics.UAS_OBSERVATION),
                               ("belief", topics.PLANNER_BELIEF)):
                msg = self.steps[k].get(key)
                if msg is not None:
                    out.append(frame_text(topic, k, msg))
        out.extend(self._detections(k))
        if self.outcome is not None and k >= self.n_steps - 1:
            out.append(frame_text(topics.MISSION_OUTCOME, k, self.outcome))
        return out

    def _detections(self, upto: int) -> list[str]:
        """The sensor reports other than "none" up to ``upto``, as the live view lists them."""
        grid = self.start["grid"]
        view = MissionView(rows=int(grid["rows"]), cols=int(grid["cols"]))
        frames = []
        for s in self.steps[: upto + 1]:
            obs = s.get("observation")
            if obs is not None:
                frames.extend(view.ingest(topics.UAS_OBSERVATION, int(obs["step"]), obs))
        return frames
