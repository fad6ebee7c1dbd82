"""Message models: JSON round trips, strictness, finite numbers, grids, Foxglove builders."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pydantic import ValidationError

from missionlog.log import topics
from missionlog.log.schemas import (
    MESSAGE_MODELS,
    MODELS,
    FoxgloveGrid,
    FusionMap,
    GeoJSON,
    Grid2D,
    LocationFix,
    MissionOutcome,
    OperatorInputMsg,
    PlannerStep,
    Timing,
    UasObservation,
    schema_bytes,
    schema_name,
)
from missionlog.log.schemas.foxglove import (
    FoxgloveTime,
    geojson,
    grid_message,
    location_fix,
    sketch_feature,
    waypoint_feature,
)
from missionlog.log.synthetic import one_of_each, synthetic_start


def test_every_model_is_sampled_and_on_its_topic() -> None:
    msgs = one_of_each()
    assert {type(m) for _, m in msgs} == set(MODELS.values())
    for topic, msg in msgs:
        assert isinstance(msg, topics.expected_model(topic))
    assert topics.expected_model("/uas/alpha/location") is LocationFix
    assert topics.expected_model("/uas/a/b/location") is None and topics.aircraft_of_location("/uas/location") is None


@pytest.mark.parametrize("index", range(13))
def test_json_round_trip(index: int) -> None:
    _, msg = one_of_each()[index]
    text = msg.model_dump_json()
    back = type(msg).model_validate_json(text)
    assert back == msg
    assert back.model_dump_json() == text


def test_schema_names_and_versions() -> None:
    assert schema_name(PlannerStep) == "missionlog.PlannerStep"
    assert schema_name(LocationFix) == "foxglove.LocationFix"
    assert schema_name(FoxgloveGrid) == "foxglove.Grid"
    current = {"MissionStart": 2, "UasState": 2}  # v2: clock, flight and terrain fields; the end action (v1 upcast)
    for model in MESSAGE_MODELS:
        assert model.SCHEMA_VERSION == current.get(model.__name__, 1)
        assert model.model_fields["schema_version"].default == model.SCHEMA_VERSION


@pytest.mark.parametrize("model", list(MODELS.values()), ids=lambda m: m.__name__)
def test_schema_data_is_json_schema_of_the_model(model: type) -> None:
    schema = json.loads(schema_bytes(model))
    assert schema["type"] == "object"
    # the MCAP schema describes exactly the fields the model writes
    assert set(schema["properties"]) == set(model.model_fields)
    assert schema_bytes(model) == schema_bytes(model)  # cached, deterministic


def test_extra_fields_and_wrong_version_rejected() -> None:
    with pytest.raises(ValidationError, match="extra"):
        Timing.model_validate({"schema_version": 1, "plan_ms": 1.0, "planms": 2.0})
    with pytest.raises(ValidationError, match="(?s)schema_version.*Input should be 1"):
        Timing.model_validate({"schema_version": 2})


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_rejected(bad: float) -> None:
    with pytest.raises(ValidationError):
        MissionOutcome(found=False, steps=1, reason="battery", discounted_reward=bad, undiscounted_reward=0.0)
    with pytest.raises(ValidationError):
        PlannerStep(step=0, map_revision=0, robot_row=0, robot_col=0, battery=1, action=0,
                    action_values=[0.0, 0.0, bad, 0.0, 0.0], plan_seed=0)
    with pytest.raises(ValidationError, match=r"(?s)planner_config.*c\.d\[1\]: non-finite"):
        type(synthetic_start()).model_validate(
            {**synthetic_start().model_dump(), "planner_config": {"c": {"d": [1.0, bad]}}})
    with pytest.raises(ValueError, match=r"data: non-finite value at cell \(1, 0\)"):
        Grid2D.from_numpy(np.array([[1.0, 2.0], [bad, 3.0]]))
    with pytest.raises(ValidationError):
        location_fix(log_time_ns=0, lat_deg=bad, lon_deg=0.0)
    with pytest.raises(ValueError, match="features"):
        geojson([{"type": "Feature", "properties": {"x": bad}}])


def test_json_objects_must_be_plain_json() -> None:
    with pytest.raises(ValidationError, match="raw_input"):
        OperatorInputMsg(input_index=0, at_step=0, source="live", accepted=True, raw_input={"x": {1, 2}})


def test_float32_overflow_is_non_finite() -> None:
    with pytest.raises(ValueError, match="as float32"):
        Grid2D.from_numpy(np.array([[1e39]]))
    assert Grid2D.from_numpy(np.array([[1e39]]), dtype="float64").to_numpy()[0, 0] == 1e39


def test_grid_encoding_by_hand() -> None:
    g = Grid2D.from_numpy(np.array([[1.0, 2.0]]))
    # 1.0f = 00 00 80 3f, 2.0f = 00 00 00 40 (little endian)
    assert g.data_b64 == base64.b64encode(bytes.fromhex("0000803f00000040")).decode() == "AACAPwAAAEA="
    assert g.shape == (1, 2) and g.dtype == "float32"
    back = Grid2D.model_validate_json(g.model_dump_json())
    np.testing.assert_array_equal(back.to_numpy(), [[1.0, 2.0]])
    assert back.to_numpy() is back.to_numpy()  # decoded once
    assert not back.to_numpy().flags.writeable


def test_grid_size_checked_without_decoding() -> None:
    with pytest.raises(ValidationError, match="data_b64: 16 base64 characters, expected 12"):
        Grid2D(shape=(1, 2), data_b64="AACAPwAAAEA=AAAA")
    with pytest.raises(ValueError, match="2-D"):
        Grid2D.from_numpy(np.zeros(3))
    bad = Grid2D(shape=(1, 2), data_b64="AACAP!AAAEA=")  # right length, not base64: found on decode
    with pytest.raises(ValueError, match="data_b64: not valid base64"):
        bad.to_numpy()


@settings(max_examples=40, deadline=None)
@given(arrays(np.float32, st.tuples(st.integers(0, 6), st.integers(0, 6)),
              elements=st.floats(width=32, allow_nan=False, allow_infinity=False)))
def test_grid_round_trip_property(arr: np.ndarray) -> None:
    g = Grid2D.from_numpy(arr)
    back = Grid2D.model_validate_json(g.model_dump_json())
    np.testing.assert_array_equal(back.to_numpy(), arr)
    assert back.shape == arr.shape


def test_fusion_map_shapes_checked() -> None:
    g = Grid2D.from_numpy(np.zeros((2, 2)))
    h = Grid2D.from_numpy(np.zeros((2, 3)))
    base = dict(revision=0, applies_from_step=0, input_indices=[], feature_names=["a"], weights_mean=[0.0],
                weights_cov=[[1.0]], reward_mean=g, reward_var=g)
    FusionMap(**base)
    with pytest.raises(ValidationError, match="weights_mean"):
        FusionMap(**{**base, "weights_mean": [0.0, 1.0]})
    with pytest.raises(ValidationError, match="weights_cov"):
        FusionMap(**{**base, "weights_cov": [[1.0, 0.0]]})
    with pytest.raises(ValidationError, match="reward_var"):
        FusionMap(**{**base, "reward_var": h})


def test_message_rules() -> None:
    with pytest.raises(ValidationError, match="rejection_reason: required"):
        OperatorInputMsg(input_index=0, at_step=0, source="live", accepted=False, raw_input={})
    with pytest.raises(ValidationError, match="rejection_reason: must be absent"):
        OperatorInputMsg(input_index=0, at_step=0, source="live", accepted=True, rejection_reason="x", raw_input={})
    with pytest.raises(ValidationError, match="observation_name"):
        UasObservation(step=0, robot_row=0, robot_col=0, lon_deg=0, lat_deg=0, observation=1,
                       observation_name="none")
    with pytest.raises(ValidationError, match="action_visits: 4 entries"):
        PlannerStep(step=0, map_revision=0, robot_row=0, robot_col=0, battery=1, action=0,
                    action_visits=[1, 2, 3, 4], plan_seed=0)
    with pytest.raises(ValidationError):
        PlannerStep(step=0, map_revision=0, robot_row=0, robot_col=0, battery=1, action=5, plan_seed=0)
    assert PlannerStep(step=0, map_revision=0, robot_row=0, robot_col=0, battery=1, action=2,
                       plan_seed=0).action_name == "west"
    assert UasObservation.make(step=0, robot_row=0, robot_col=0, lon_deg=0, lat_deg=0,
                               observation=5).observation_name == "north"


def test_messages_are_immutable() -> None:
    msg = Timing(plan_ms=1.0)
    with pytest.raises(ValidationError):
        msg.plan_ms = 2.0  # type: ignore[misc]


# --- Foxglove ------------------------------------------------------------------------------
def test_foxglove_time_split() -> None:
    assert FoxgloveTime.from_ns(5_000_000_001) == FoxgloveTime(sec=5, nsec=1)
    assert location_fix(log_time_ns=1_500_000_000, lat_deg=1, lon_deg=2).timestamp.model_dump() == {
        "sec": 1, "nsec": 500_000_000}


def test_foxglove_grid_layout() -> None:
    values = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])  # row 0 north
    msg = grid_message(values, log_time_ns=0, cell_size_m=50.0)
    raw = np.frombuffer(base64.b64decode(msg.data), dtype="<f4")
    # Foxglove grids are y-major from the south-west origin: the southern row comes first
    np.testing.assert_array_equal(raw, [4, 5, 6, 1, 2, 3])
    assert (msg.column_count, msg.row_stride, msg.cell_stride) == (3, 12, 4)
    assert msg.fields[0].type == 7 and msg.cell_size.x == 50.0
    np.testing.assert_array_equal(msg.to_numpy(), values)
    south_first = grid_message(values, log_time_ns=0, cell_size_m=50.0, row_0_is="south")
    np.testing.assert_array_equal(np.frombuffer(base64.b64decode(south_first.data), "<f4"), values.ravel())


def test_geojson_features() -> None:
    poly = sketch_feature("Bridge", [(-105.0, 39.0), (-105.1, 39.0), (-105.1, 39.1)])
    ring = poly["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) == 4
    with pytest.raises(ValueError, match="vertices"):
        sketch_feature("x", [(0.0, 0.0), (1.0, 1.0)])
    msg = geojson([poly, waypoint_feature(-105.0, 39.0, visit=False, name="avoid-1")])
    doc = json.loads(msg.geojson)
    assert doc["type"] == "FeatureCollection"
    assert [f["geometry"]["type"] for f in doc["features"]] == ["Polygon", "Point"]
    assert doc["features"][1]["properties"] == {"kind": "waypoint", "visit": False, "name": "avoid-1"}
    assert isinstance(msg, GeoJSON)
