"""Range checks of every value read from a recording: a recording is data, not trusted code.

The schemas check what a message can check alone (types, ``ge=0``, five action values). What
needs the mission's context is checked here, as the reader yields each message: cells inside
the grid of ``/mission/start``, grids of the grid's shape, steps and input
indices that strictly increase (a duplicated step is an integrity failure, not a second
truth), map revisions that exist. A failure is an :class:`~missionlog.core.errors.IntegrityError`
naming the topic, the step and the field, so no consumer (export, replan, replay, flightplan)
ever indexes an array with a value from a file it has not checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from missionlog.core.errors import IntegrityError, RecordingError
from missionlog.core.limits import MAX_GRID_CELLS, MAX_GRID_SIDE, MAX_STEP_SECONDS
from missionlog.log.envelope import Envelope
from missionlog.log.schemas import (
    FleetAircraftStep,
    FleetSortie,
    FleetStep,
    FusionMap,
    Grid2D,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SimTruth,
    UasObservation,
)

MAX_LOG_TIME_NS = (1 << 63) - 1  # log times are u64 in MCAP; keep them in int64 for every consumer


class IntegrityChecker:
    """Checks messages in log order; :meth:`check` raises IntegrityError on the first bad value."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        self.start: MissionStart | None = None
        self.rows = self.cols = 0
        self.last_step: dict[str, int] = {}
        self.last_input = -1
        self.last_revision = -1
        self._checks: dict[type, Callable[[str, object], None]] = {
            MissionStart: self._start,  # type: ignore[dict-item]
            PlannerStep: self._planner_step,  # type: ignore[dict-item]
            UasObservation: self._observation,  # type: ignore[dict-item]
            PlannerBelief: self._belief,  # type: ignore[dict-item]
            FusionMap: self._fusion_map,  # type: ignore[dict-item]
            SimTruth: self._truth,  # type: ignore[dict-item]
            MissionOutcome: self._outcome,  # type: ignore[dict-item]
            OperatorInputMsg: self._input,  # type: ignore[dict-item]
            FleetStep: self._fleet_step,  # type: ignore[dict-item]
            FleetAircraftStep: self._fleet_aircraft,  # type: ignore[dict-item]
            FleetSortie: self._fleet_sortie,  # type: ignore[dict-item]
        }
        self.last_sortie_step: dict[str, int] = {}

    def check(self, env: Envelope) -> None:
        """Raise IntegrityError when ``env``'s message is out of range or inconsistent."""
        fn = self._checks.get(type(env.message))
        if fn is not None:
            fn(env.topic, env.message)

    # --- helpers -------------------------------------------------------------------------
    def fail(self, topic: str, step: int | None, field: str, problem: str) -> IntegrityError:
        where = f"step {step}" if step is not None else "mission"
        return IntegrityError(f"{self.path}: integrity: {topic} {where}: {field}: {problem}")

    def _cell(self, topic: str, step: int | None, field: str, row: int | None, col: int | None) -> None:
        if self.start is None or row is None or col is None:
            return
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise self.fail(topic, step, field, f"cell ({row}, {col}) is outside the {self.rows} x {self.cols} grid")

    def _step(self, topic: str, step: int) -> None:
        last = self.last_step.get(topic)
        if last is not None and step <= last:
            what = "appears twice" if step == last else f"comes after step {last}"
            raise self.fail(topic, step, "step", f"step {step} {what} (steps must strictly increase)")
        self.last_step[topic] = step

    def _grid(self, topic: str, step: int | None, field: str, grid: Grid2D) -> None:
        if self.start is not None and tuple(grid.shape) != (self.rows, self.cols):
            raise self.fail(topic, step, field, f"shape {list(grid.shape)}, the grid is {self.rows} x {self.cols}")
        # values are not decoded here: grids stay lazy (reading speed); Grid2D checks the size
        # and the base64 when decoded, and the chunk CRC catches changed bytes.

    # --- per message kind ----------------------------------------------------------------
    def _start(self, topic: str, m: MissionStart) -> None:
        if self.start is not None:
            raise self.fail(topic, None, "mission_start", "a second /mission/start")
        g = m.grid
        if g.rows > MAX_GRID_SIDE or g.cols > MAX_GRID_SIDE or g.rows * g.cols > MAX_GRID_CELLS:
            raise self.fail(topic, None, "grid", f"{g.rows} x {g.cols} cells, over the limit of {MAX_GRID_CELLS}")
        if not (math.isfinite(m.step_seconds) and m.step_seconds <= MAX_STEP_SECONDS):
            raise self.fail(topic, None, "step_seconds", f"{m.step_seconds!r} is not in (0, {MAX_STEP_SECONDS:g}]")
        if m.start_ns > MAX_LOG_TIME_NS:
            raise self.fail(topic, None, "start_ns", f"{m.start_ns} does not fit a log time")
        for name in ("cell_size_m", "origin_east_m", "origin_north_m"):
            if not math.isfinite(getattr(g, name)):
                raise self.fail(topic, None, f"grid.{name}", "not a finite number")
        self.start, self.rows, self.cols = m, g.rows, g.cols
        self._cell(topic, None, "start_row/start_col", m.start_row, m.start_col)

    def _planner_step(self, topic: str, m: PlannerStep) -> None:
        self._step(topic, m.step)
        self._cell(topic, m.step, "robot_row/robot_col", m.robot_row, m.robot_col)
        if self.last_revision >= 0 and m.map_revision > self.last_revision:
            raise self.fail(topic, m.step, "map_revision", f"revision {m.map_revision} was never logged "
                            f"(last {self.last_revision})")
        if m.action_values is not None and not all(math.isfinite(v) for v in m.action_values):
            raise self.fail(topic, m.step, "action_values", "holds a non-finite value")

    def _observation(self, topic: str, m: UasObservation) -> None:
        self._step(topic, m.step)
        self._cell(topic, m.step, "robot_row/robot_col", m.robot_row, m.robot_col)

    def _belief(self, topic: str, m: PlannerBelief) -> None:
        self._step(topic, m.step)
        self._grid(topic, m.step, "probabilities", m.probabilities)

    def _fusion_map(self, topic: str, m: FusionMap) -> None:
        if m.revision <= self.last_revision:
            raise self.fail(topic, m.applies_from_step, "revision",
                            f"revision {m.revision} after revision {self.last_revision} (must strictly increase)")
        self.last_revision = m.revision
        self._grid(topic, m.applies_from_step, "reward_mean", m.reward_mean)
        self._grid(topic, m.applies_from_step, "reward_var", m.reward_var)

    def _truth(self, topic: str, m: SimTruth) -> None:
        self._cell(topic, None, "target_row/target_col", m.target_row, m.target_col)

    def _outcome(self, topic: str, m: MissionOutcome) -> None:
        self._cell(topic, m.steps, "final_row/final_col", m.final_row, m.final_col)
        for name in ("discounted_reward", "undiscounted_reward"):
            if not math.isfinite(getattr(m, name)):
                raise self.fail(topic, m.steps, name, "not a finite number")

    def _fleet_step(self, topic: str, m: FleetStep) -> None:
        self._step(topic, m.step)
        for i, d in enumerate(m.decisions):
            self._cell(topic, m.step, f"decisions[{i}].robot_row/robot_col", d.robot_row, d.robot_col)
            if self.last_revision >= 0 and d.map_revision > self.last_revision:
                raise self.fail(topic, m.step, f"decisions[{i}].map_revision",
                                f"revision {d.map_revision} was never logged (last {self.last_revision})")
            if d.action_values is not None and not all(math.isfinite(v) for v in d.action_values):
                raise self.fail(topic, m.step, f"decisions[{i}].action_values", "holds a non-finite value")

    def _fleet_aircraft(self, topic: str, m: FleetAircraftStep) -> None:
        self._step(f"{topic}[{m.aircraft}]", m.step)  # each aircraft's steps strictly increase
        self._cell(topic, m.step, "from_row/from_col", m.from_row, m.from_col)
        self._cell(topic, m.step, "robot_row/robot_col", m.robot_row, m.robot_col)

    def _fleet_sortie(self, topic: str, m: FleetSortie) -> None:
        last = self.last_sortie_step.get(m.aircraft)
        if last is not None and m.step < last:
            raise self.fail(topic, m.step, "step", f"{m.aircraft}'s event comes after its step {last}")
        self.last_sortie_step[m.aircraft] = m.step

    def _input(self, topic: str, m: OperatorInputMsg) -> None:
        if m.input_index <= self.last_input:
            what = "appears twice" if m.input_index == self.last_input else f"comes after {self.last_input}"
            raise self.fail(topic, m.at_step, "input_index", f"{m.input_index} {what} (must strictly increase)")
        self.last_input = m.input_index


# --- the metadata copy of /mission/start ---------------------------------------------------------
_COPIED_FIELDS = {"planner": "planner", "preset": "preset", "scenario": "scenario_name",
                  "scenario_hash": "scenario_hash", "software_version": "software_version"}
_OPTIONAL_KEYS = {"source_recording_hash", "scenario_attachment"}


def check_metadata_copy(path: str | Path, start: MissionStart, metadata: dict[str, dict[str, str]], *,
                        damage: str | None = None) -> None:
    """IntegrityError unless the ``missionlog`` MCAP metadata record repeats ``start`` exactly.

    The writer puts a copy of ``/mission/start`` (and a few of its fields, for tools that read
    only metadata) in a metadata record, outside every chunk, so no CRC covers it: a byte
    changed there (the planner, the rescuer) must still fail integrity. ``metadata`` is
    :func:`missionlog.log.reader.read_metadata` of the file.
    """
    import json

    from missionlog.log.attachments import SCENARIO_ATTACHMENT
    from missionlog.log.schemas import schema_name, schema_version
    from missionlog.log.upcast import UPCASTERS
    from missionlog.log.writer import METADATA_NAME

    checker = IntegrityChecker(path)

    def fail(field: str, problem: str) -> IntegrityError:
        return checker.fail(f"metadata {METADATA_NAME}", None, field, problem)

    if damage is not None:  # the record's bytes are not as written (its length, bytes past its map)
        raise fail("record", damage)
    if set(metadata) != {METADATA_NAME}:
        names = ", ".join(repr(n[:40]) for n in sorted(metadata)) or "none"
        raise fail("name", f"the recording's metadata records are {names}, not one {METADATA_NAME!r}")
    meta = metadata[METADATA_NAME]
    keys = set(meta)
    missing = (set(_COPIED_FIELDS) | {"mission_start"}) - keys
    extra = keys - set(_COPIED_FIELDS) - {"mission_start"} - _OPTIONAL_KEYS
    if missing or extra:
        what = ", ".join([f"{k!r} missing" for k in sorted(missing)] + [f"{k[:40]!r} unexpected" for k in sorted(extra)])
        raise fail("keys", what)
    try:
        payload = json.loads(meta["mission_start"])
        if not isinstance(payload, dict):
            raise ValueError("not a JSON object")
        copy = MissionStart.model_validate(UPCASTERS.upcast(schema_name(MissionStart), payload,
                                                            schema_version(MissionStart) or 1))
    except (ValueError, RecursionError) as exc:  # pydantic's ValidationError is a ValueError
        raise fail("mission_start", f"does not parse ({' '.join(str(exc).split())[:200]})") from None
    except RecordingError as exc:
        raise fail("mission_start", str(exc)[:200]) from None
    if copy != start:
        differing = [k for k in type(start).model_fields if getattr(copy, k) != getattr(start, k)]
        raise fail("mission_start", f"differs from /mission/start in {', '.join(differing) or 'its fields'}")
    for key, attr in _COPIED_FIELDS.items():
        if meta[key] != str(getattr(start, attr)):
            raise fail(key, f"{meta[key][:80]!r} differs from /mission/start's {str(getattr(start, attr))[:80]!r}")
    if meta.get("source_recording_hash") != (start.source_recording_hash or None):
        raise fail("source_recording_hash", "differs from /mission/start's")
    if "scenario_attachment" in meta and meta["scenario_attachment"] != SCENARIO_ATTACHMENT:
        raise fail("scenario_attachment", f"{meta['scenario_attachment'][:80]!r} is not the attachment's name "
                   f"{SCENARIO_ATTACHMENT!r}")
