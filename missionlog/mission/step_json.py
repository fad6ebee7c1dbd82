"""The five messages of a recorded planner step, straight to JSON bytes (the recording's hot path).

A mission writes ``/planner/step``, ``/uas/observation``, ``/planner/belief``, ``/uas/location``
and ``/planner/belief_grid`` after every step. Building five pydantic models (nine with the
Foxglove grid's parts) and serializing them cost about a third of what recording adds to a step
inside a mission, where the planner's compiled search has just left the caches cold
(docs/mission.md). :class:`StepEncoder` fills fixed JSON templates instead: every number goes
through ``pydantic_core.to_json``, so the bytes are exactly those of
``Model(...).model_dump_json()`` for the same values; a test checks this for every step of real
missions and for random values, and that each document validates as its model. The models stay
the schema (the MCAP schema is their JSON Schema) and what readers validate against.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybase64
from pydantic_core import to_json

from missionlog.core.errors import InputError
from missionlog.log import topics
from missionlog.log.schemas import (
    OBSERVATION_NAMES,
    FoxgloveGrid,
    LocationFix,
    PlannerBelief,
    PlannerStep,
    UasObservation,
)
from missionlog.log.schemas.base import LogModel
from missionlog.log.schemas.foxglove import (
    GRID_FRAME_ID,
    UAS_FRAME_ID,
    FrameTransform,
    grid_message,
    uas_position_m,
    uas_transform,
)
from missionlog.log.schemas.planner import entropy_nats
from missionlog.log.writer import FiniteJson

_NAMES = tuple(to_json(n) for n in OBSERVATION_NAMES)


def _num(value: Any) -> bytes:
    """A number as pydantic writes it (ints as ints, floats in pydantic-core's format)."""
    return to_json(value)


def _optional_ints(values: Any) -> bytes:
    return b"null" if values is None else to_json([int(v) for v in values])


def _optional_floats(values: Any) -> bytes:
    return b"null" if values is None else to_json([float(v) for v in values])


def _optional_int(value: Any) -> bytes:
    return b"null" if value is None else to_json(int(value))


class StepEncoder:
    """Encodes one recorded step's five messages for a scenario (grid shape, cell size, lon/lat)."""

    def __init__(self, scenario: Any, view: Any = None) -> None:
        from missionlog.area.clock import default_view  # the views' cell size and UAS altitudes

        view = view or default_view(scenario)
        self._view = view
        self._lon = scenario.lon_deg
        self._lat = scenario.lat_deg
        self._lonlat_finite = bool(np.isfinite(self._lon).all() and np.isfinite(self._lat).all())
        grid = scenario.grid
        self._north_up = grid.row_0_is == "north"
        rows, cols = int(self._lon.shape[0]), int(self._lon.shape[1])
        self._grid_head = b'"probabilities":{"shape":' + to_json([rows, cols]) + b',"dtype":"float32","data_b64":"'
        # The Foxglove grid's constant middle, cut from a real one so that it cannot drift.
        probe = grid_message(np.zeros((rows, cols)), log_time_ns=0, cell_size_m=view.cell_size_m,
                             row_0_is=grid.row_0_is).model_dump_json().encode()
        start = probe.index(b',"frame_id":')
        end = probe.index(b',"data":"') + len(b',"data":"')
        self._fox_middle = probe[start:end]
        self._fix_tail = (b',"frame_id":' + to_json(UAS_FRAME_ID))
        assert GRID_FRAME_ID.encode() in self._fox_middle
        # /uas/transform: the frames between the stamp and x, and the rotation after z, cut from a real one
        self._grid = grid
        self._agl = float(view.agl_m) if view.agl_m is not None else 0.0
        tf = uas_transform(scenario, view, (0, 0), 0).model_dump_json().encode()
        self._tf_middle = tf[tf.index(b',"parent_frame_id":'):tf.index(b'"translation":{"x":') + len(b'"translation":{"x":')]
        self._tf_tail = tf[tf.index(b'},"rotation":'):]
        self._tf_finite = math.isfinite(self._agl) and math.isfinite(view.cell_size_m)

    def encode(self, state: Any, decision: Any, adv: Any, prior: np.ndarray,
               time_ns: int) -> list[tuple[str, type[LogModel], bytes]]:
        """(topic, model, JSON bytes) of the step's messages, in the order they are logged.

        ``state`` is the state the decision was made in, ``adv`` the advance that followed
        (its state, observation and belief), ``prior`` the launch belief (for the searched mass),
        ``time_ns`` the step's mission-clock time (the Foxglove stamps). InputError if the
        belief holds a non-finite value.
        """
        t = int(decision.step)
        info = decision.info
        step = b"".join((
            b'{"schema_version":1,"step":', _num(t),
            b',"map_revision":', _num(int(decision.map_revision)),
            b',"robot_row":', _num(int(state.robot[0])), b',"robot_col":', _num(int(state.robot[1])),
            b',"battery":', _num(int(state.battery)), b',"action":', _num(int(decision.action)),
            b',"action_visits":', _optional_ints(info.get("action_visits")),
            b',"action_values":', _optional_floats(info.get("action_values")),
            b',"queries":', _optional_int(info.get("queries")),
            b',"depth":', _optional_int(info.get("depth")),
            b',"plan_seed":', _num(int(decision.plan_seed)), b"}",
        ))
        r, c = int(adv.state.robot[0]), int(adv.state.robot[1])
        lon, lat = _num(float(self._lon[r, c])), _num(float(self._lat[r, c]))
        code = int(adv.obs)
        obs = b"".join((
            b'{"schema_version":1,"step":', _num(t), b',"robot_row":', _num(r), b',"robot_col":', _num(c),
            b',"lon_deg":', lon, b',"lat_deg":', lat, b',"observation":', _num(code),
            b',"observation_name":', _NAMES[code], b',"battery":', _num(int(adv.state.battery)), b"}",
        ))
        p = np.asarray(adv.belief.probabilities(), dtype=np.float64)
        enc = np.ascontiguousarray(p, dtype=np.float32)
        if not np.isfinite(enc).all():
            bad = np.argwhere(~np.isfinite(enc))[0]
            raise InputError(f"belief: non-finite probability at cell ({bad[0]}, {bad[1]})")
        entropy = entropy_nats(p)
        searched = float(min(1.0, max(0.0, prior[adv.state.visited].sum())))
        belief = b"".join((
            b'{"schema_version":1,"step":', _num(t), b",", self._grid_head,
            pybase64.b64encode(enc), b'"},"entropy_nats":', _num(entropy),
            b',"searched_mass":', _num(searched), b"}",
        ))
        altitude = self._view.altitude_at(r, c)
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        stamp = b'{"timestamp":{"sec":' + _num(sec) + b',"nsec":' + _num(nsec) + b"}"
        fix = b"".join((
            stamp, self._fix_tail, b',"latitude":', lat, b',"longitude":', lon,
            b',"altitude":', _num(altitude),
            b',"position_covariance":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],'
            b'"position_covariance_type":0}',
        ))
        view = np.ascontiguousarray(enc[::-1]) if self._north_up else enc
        fox = b"".join((stamp, self._fox_middle, pybase64.b64encode(view), b'"}'))
        # Marked FiniteJson (the writer skips its NaN scan) only when every float formatted is finite;
        # the Foxglove grid's numbers are the stamp's ints, the base64 and the validated probe's middle.
        values = info.get("action_values")
        step_finite = values is None or all(math.isfinite(float(v)) for v in values)
        place_finite = self._lonlat_finite and math.isfinite(altitude)
        return [
            (topics.PLANNER_STEP, PlannerStep, FiniteJson(step) if step_finite else step),
            (topics.UAS_OBSERVATION, UasObservation, FiniteJson(obs) if self._lonlat_finite else obs),
            (topics.PLANNER_BELIEF, PlannerBelief,
             FiniteJson(belief) if math.isfinite(entropy) and math.isfinite(searched) else belief),
            (topics.UAS_LOCATION, LocationFix, FiniteJson(fix) if place_finite else fix),
            (topics.PLANNER_BELIEF_GRID, FoxgloveGrid, FiniteJson(fox)),
        ]

    def transform(self, cell: tuple[int, int], time_ns: int) -> tuple[str, type[LogModel], bytes]:
        """(topic, model, JSON bytes) of ``/uas/transform`` over ``cell``: the bytes of
        ``missionlog.log.schemas.foxglove.uas_transform``'s model, without building it."""
        x, y = uas_position_m(self._grid, self._view.cell_size_m, int(cell[0]), int(cell[1]))
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        data = b"".join((b'{"timestamp":{"sec":', _num(sec), b',"nsec":', _num(nsec), b"}", self._tf_middle, _num(x),
                         b',"y":', _num(y), b',"z":', _num(self._agl), self._tf_tail))
        return topics.UAS_TRANSFORM, FrameTransform, FiniteJson(data) if self._tf_finite else data
