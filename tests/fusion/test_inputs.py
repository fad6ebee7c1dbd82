"""Operator inputs: parsing, the rescuer format, and every bad-input path naming its field."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from fusion_helpers import small_grid, small_layers

from fusion.errors import FusionInputError
from fusion.inputs import (
    LABELS,
    ObservationInput,
    PriorityInput,
    SketchInput,
    WaypointInput,
    load_rescuer_inputs,
    parse_input,
    resolve_inputs,
)

TRI = [{"row": 1.0, "col": 1.0}, {"row": 1.0, "col": 5.0}, {"row": 5.0, "col": 3.0}]
GRID = small_grid()
LAYERS = list(small_layers())


def _resolve(items):
    return resolve_inputs(items, GRID, LAYERS)


def test_labels_are_the_eleven():
    assert LABELS == ("N", "NE", "E", "SE", "S", "SW", "W", "NW", "inside", "near", "outside")


def test_parse_each_kind():
    assert parse_input({"kind": "priority", "name": "streams"}) == PriorityInput(name="streams")
    sk = parse_input({"kind": "sketch", "name": "Bridge", "vertices": TRI})
    assert isinstance(sk, SketchInput) and len(sk.vertices) == 3
    ob = parse_input({"kind": "observation", "sketch": "Bridge", "label": "Inside"})
    assert isinstance(ob, ObservationInput) and ob.label == "inside"
    assert parse_input({"kind": "observation", "sketch": "B", "label": "ne"}).label == "NE"
    wp = parse_input({"kind": "waypoint", "lon": -105.3, "lat": 39.9, "visit": False})
    assert isinstance(wp, WaypointInput) and wp.visit is False
    assert parse_input(wp) is wp
    assert len({sk, parse_input({"kind": "sketch", "name": "Bridge", "vertices": TRI})}) == 1  # hashable, == ignores source
    # numpy scalars (as built by code) are accepted like their Python counterparts.
    npw = parse_input({"kind": "waypoint", "row": np.int64(3), "col": np.float32(2.0), "visit": np.bool_(True)})
    assert npw.row == 3.0 and npw.visit is True


@pytest.mark.parametrize(
    ("obj", "prefix"),
    [
        ({"kind": "teleport"}, "input.kind: must be one of"),
        ({"name": "x"}, "input.kind: must be one of"),
        ({"kind": "observation", "sketch": "B", "label": "up"}, "input.label:"),
        ({"kind": "sketch", "name": "B", "vertices": TRI[:2]}, "input.vertices: fewer than 3 distinct points"),
        ({"kind": "sketch", "name": "B", "vertices": [TRI[0], TRI[0], TRI[1], TRI[1]]}, "input.vertices: fewer than 3 distinct"),
        ({"kind": "sketch", "name": "B", "vertices": [TRI[0], {"row": math.nan, "col": 2.0}, TRI[2]]}, "input.vertices[1].row:"),
        ({"kind": "sketch", "name": "B", "vertices": [TRI[0], {"row": 2.0, "col": math.inf}, TRI[2]]}, "input.vertices[1].col:"),
        ({"kind": "sketch", "name": "B", "vertices": [TRI[0], {"row": 2.0}, TRI[2]]}, "input.vertices[1]: give both row and col"),
        ({"kind": "sketch", "name": "", "vertices": TRI}, "input.name:"),
        ({"kind": "waypoint", "row": 1, "col": 2, "visit": "yes"}, "input.visit:"),
        ({"kind": "waypoint", "row": 1, "col": 2, "visit": 1}, "input.visit:"),
        ({"kind": "waypoint", "row": 1, "visit": True}, "input: give both row and col"),
        ({"kind": "waypoint", "lon": math.nan, "lat": 39.9, "visit": True}, "input.lon:"),
        ({"kind": "waypoint", "lon": 500.0, "lat": 39.9, "visit": True}, "input.lon:"),
        ({"kind": "priority", "name": "trails", "rank": 1}, "input.rank:"),
    ],
)
def test_parse_errors_name_the_field(obj, prefix):
    with pytest.raises(FusionInputError) as info:
        parse_input(obj)
    assert str(info.value).startswith(prefix), str(info.value)
    assert "\n" not in str(info.value)


def test_parse_path_prefix():
    with pytest.raises(FusionInputError, match=r"^inputs\[3\]\.label:"):
        parse_input({"kind": "observation", "sketch": "B", "label": "up"}, path="inputs[3]")
    with pytest.raises(FusionInputError, match=r"^inputs\[0\]: must be a JSON object"):
        parse_input([1, 2], path="inputs[0]")


def test_rescuer_format(walker):
    raw = walker.load_rescuer(3)
    items = load_rescuer_inputs(raw)
    kinds = [i.kind for i in items]
    n_sk, n_pr = len(raw["sketches"]), len(raw["priorities"])
    assert kinds[:n_sk] == ["sketch"] * n_sk
    assert kinds[n_sk : n_sk + n_pr] == ["priority"] * n_pr
    wps = items[n_sk + n_pr :]
    assert sum(w.visit for w in wps) == len(raw["waypoints_visit"])
    assert sum(not w.visit for w in wps) == len(raw["waypoints_avoid"])
    assert items[1].source == "sketches[1]"
    assert wps[-1].source == f"waypoints_avoid[{len(raw['waypoints_avoid']) - 1}]"
    res = resolve_inputs(items, walker.grid, walker.layers)
    # Priorities naming sketches (A, C, G) are "inside" observations with the positive prior.
    assert res.layer_priorities == ["trails", "streams"]
    assert [(o.sketch, o.label, o.prioritized) for o in res.observations] == [
        ("A", "inside", True),
        ("C", "inside", True),
        ("G", "inside", True),
    ]
    assert len(res.visit_cells) == 65 and len(res.avoid_cells) == 12


def test_rescuer_errors_name_the_file_field(walker):
    raw = walker.load_rescuer(1)
    bad = copy.deepcopy(raw)
    bad["sketches"][1]["vertices"] = bad["sketches"][1]["vertices"][:2]
    with pytest.raises(FusionInputError, match=r"^sketches\[1\]\.vertices: fewer than 3 distinct points"):
        load_rescuer_inputs(bad)
    bad = copy.deepcopy(raw)
    bad["waypoints_visit"][4]["row"] = float("nan")
    with pytest.raises(FusionInputError, match=r"^waypoints_visit\[4\]\.row:"):
        load_rescuer_inputs(bad)
    bad = copy.deepcopy(raw)
    bad["colour"] = "red"
    with pytest.raises(FusionInputError, match=r"^colour:"):
        load_rescuer_inputs(bad)
    bad = copy.deepcopy(raw)
    bad["priorities"].append("trailz")
    with pytest.raises(FusionInputError, match=r"^priorities\[2\]: unknown layer or sketch 'trailz'"):
        resolve_inputs(load_rescuer_inputs(bad), walker.grid, walker.layers)
    bad = copy.deepcopy(raw)
    bad["waypoints_avoid"][0] = {"row": 60, "col": 3}
    with pytest.raises(FusionInputError, match=r"^waypoints_avoid\[0\]: waypoint \(row 60.0, col 3.0\) lies outside"):
        resolve_inputs(load_rescuer_inputs(bad), walker.grid, walker.layers)
    bad = copy.deepcopy(raw)
    bad["sketches"].append(copy.deepcopy(bad["sketches"][0]))
    with pytest.raises(FusionInputError, match=r"^sketches\[3\]\.name: duplicate sketch name 'A' \(first given at sketches\[0\]\)"):
        resolve_inputs(load_rescuer_inputs(bad), walker.grid, walker.layers)
    with pytest.raises(FusionInputError, match=r"^rescuer: must be a JSON object"):
        load_rescuer_inputs([])


def sk(name="B", vertices=None):
    return {"kind": "sketch", "name": name, "vertices": vertices or TRI}


@pytest.mark.parametrize(
    ("items", "prefix"),
    [
        ([], "inputs: empty input set"),
        ([{"kind": "priority", "name": "roads"}], "inputs[0].name: unknown layer or sketch 'roads'"),
        ([{"kind": "priority", "name": "B"}, sk()], "inputs[0].name: unknown layer or sketch 'B'"),
        ([{"kind": "observation", "sketch": "B", "label": "N"}, sk()], "inputs[0].sketch: no sketch 'B' given before"),
        ([sk(), {"kind": "observation", "sketch": "C", "label": "N"}], "inputs[1].sketch: no sketch 'C'"),
        ([sk(), sk()], "inputs[1].name: duplicate sketch name 'B'"),
        ([sk("trails")], "inputs[0].name: sketch name 'trails' is also a layer name"),
        ([sk(vertices=[{"row": 1.0, "col": 1.0}, {"row": 2.0, "col": 2.0}, {"row": 3.0, "col": 3.0}])], "inputs[0].vertices: the polygon has zero area"),
        ([sk(vertices=[{"row": 20.0, "col": 1.0}, {"row": 20.0, "col": 5.0}, {"row": 25.0, "col": 3.0}])], "inputs[0].vertices: the polygon lies wholly outside"),
        ([{"kind": "waypoint", "row": -0.6, "col": 2, "visit": True}], "inputs[0]: waypoint (row -0.6, col 2.0) lies outside"),
        ([{"kind": "waypoint", "row": 2, "col": 9.6, "visit": False}], "inputs[0]: waypoint (row 2.0, col 9.6) lies outside"),
        ([{"kind": "waypoint", "lon": 0.0, "lat": 0.0, "visit": False}], "inputs[0]: waypoint (lon 0.0, lat 0.0) lies outside"),
        ("trails", "inputs: must be a list"),
    ],
)
def test_resolve_errors_name_the_field(items, prefix):
    with pytest.raises(FusionInputError) as info:
        _resolve(items)
    assert str(info.value).startswith(prefix), str(info.value)


def test_polygon_crossing_the_grid_without_a_vertex_inside_is_accepted():
    # A band across the whole grid whose vertices all lie outside it.
    band = [{"row": 3.0, "col": -5.0}, {"row": 3.0, "col": 15.0}, {"row": 4.0, "col": 15.0}, {"row": 4.0, "col": -5.0}]
    res = _resolve([sk(vertices=band)])
    assert "B" in res.sketches


def test_waypoints_count_once_and_the_last_decides():
    res = _resolve(
        [
            {"kind": "waypoint", "row": 2, "col": 3, "visit": True},
            {"kind": "waypoint", "row": 2.2, "col": 2.9, "visit": True},  # same cell after rounding
            {"kind": "waypoint", "row": 4, "col": 4, "visit": True},
            {"kind": "waypoint", "row": 4, "col": 4, "visit": False},  # corrected to avoid
        ]
    )
    np.testing.assert_array_equal(res.visit_cells, [[2, 3]])
    np.testing.assert_array_equal(res.avoid_cells, [[4, 4]])


def test_fractional_waypoints_round_half_up():
    res = _resolve(
        [
            {"kind": "waypoint", "row": 2.5, "col": 3.5, "visit": True},  # banker's rounding would give (2, 4)
            {"kind": "waypoint", "row": -0.5, "col": 9.49, "visit": False},  # on the grid's outer edge
        ]
    )
    np.testing.assert_array_equal(res.visit_cells, [[3, 4]])
    np.testing.assert_array_equal(res.avoid_cells, [[0, 9]])


def test_lonlat_waypoint_maps_to_its_cell():
    lon, lat = GRID.cell_to_lonlat(3.0, 7.0)
    res = _resolve([{"kind": "waypoint", "lon": float(lon), "lat": float(lat), "visit": True}])
    np.testing.assert_array_equal(res.visit_cells, [[3, 7]])


def test_repeats_count_once_and_priority_plus_observation_share_a_feature():
    res = _resolve(
        [
            {"kind": "priority", "name": "trails"},
            {"kind": "priority", "name": "trails"},
            sk(),
            {"kind": "observation", "sketch": "B", "label": "inside"},
            {"kind": "priority", "name": "B"},
            {"kind": "observation", "sketch": "B", "label": "N"},
            {"kind": "observation", "sketch": "B", "label": "N"},
        ]
    )
    assert res.layer_priorities == ["trails"]
    assert [(o.label, o.prioritized, o.explicit) for o in res.observations] == [("inside", True, True), ("N", True, True)]
    paper = resolve_inputs([sk(), {"kind": "observation", "sketch": "B", "label": "N"}], GRID, LAYERS, observations_are_priorities=False)
    assert paper.observations[0].prioritized is False


def test_lonlat_sketch_equals_cell_sketch():
    lon, lat = GRID.cell_to_lonlat(np.array([1.0, 1.0, 5.0]), np.array([1.0, 5.0, 3.0]))
    geo = [{"lon": float(a), "lat": float(b)} for a, b in zip(lon, lat, strict=True)]
    res = _resolve([sk(vertices=geo)])
    np.testing.assert_allclose(res.sketches["B"].vertices_rc, [[1, 1], [1, 5], [5, 3]], atol=1e-6)
    both = [dict(g, row=p["row"] + 0.5, col=p["col"]) for g, p in zip(geo, TRI, strict=True)]
    res = _resolve([sk(vertices=both)])  # row/col preferred when both are given
    np.testing.assert_allclose(res.sketches["B"].vertices_rc, [[1.5, 1], [1.5, 5], [5.5, 3]])
