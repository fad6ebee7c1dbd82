"""fuse(): the contract, determinism, the growing/shrinking feature set, real rescuers, a property test."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fusion_helpers import small_grid, small_layers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusion import FusionInputError, FusionPrior, fuse, load_rescuer_inputs
from fusion.features import geographic_features
from fusion.inputs import LABELS
from fusion.laplace import laplace_fit, prior_moments

GRID = small_grid()
LAYERS = small_layers()
SKETCH = {"kind": "sketch", "name": "B", "vertices": [{"row": 1.0, "col": 4.0}, {"row": 1.0, "col": 8.0}, {"row": 5.0, "col": 8.0}, {"row": 5.0, "col": 4.0}]}


def wp(r, c, visit):
    return {"kind": "waypoint", "row": r, "col": c, "visit": visit}


def test_geographic_only_matches_a_hand_built_laplace_fit():
    inputs = [{"kind": "priority", "name": "trails"}, wp(3, 2, True), wp(0, 7, False), wp(6, 2, True)]
    res = fuse(inputs, GRID, LAYERS)
    assert res.feature_names == ["trails", "streams"]
    _, phi = geographic_features(LAYERS, 100.0)
    X = np.array([phi[:, 3, 2], phi[:, 6, 2], phi[:, 0, 7]])
    mean, prec = prior_moments(np.array([True, False]), FusionPrior())
    fit = laplace_fit(X, np.array([1.0, 1.0, 0.0]), mean, prec)
    np.testing.assert_allclose(res.weights_mean, fit.mean, rtol=1e-12)
    np.testing.assert_allclose(res.weights_cov, fit.cov, rtol=1e-12)
    flat = phi.reshape(2, -1).T
    np.testing.assert_allclose(res.reward_mean.ravel(), flat @ fit.mean)
    np.testing.assert_allclose(res.reward_var.ravel(), np.diag(flat @ fit.cov @ flat.T))
    assert res.reward_mean.shape == GRID.shape
    np.testing.assert_allclose(res.prior_mean, [5.625, 0.0])
    np.testing.assert_allclose(res.prior_var, [1.875, 2.5])


def test_feature_set_grows_and_shrinks_with_the_inputs():
    base = [SKETCH, wp(2, 6, True), wp(7, 0, False)]
    r0 = fuse(base, GRID, LAYERS)
    r1 = fuse([*base, {"kind": "observation", "sketch": "B", "label": "inside"}], GRID, LAYERS)
    r2 = fuse([*base, {"kind": "observation", "sketch": "B", "label": "inside"}, {"kind": "observation", "sketch": "B", "label": "SW"}], GRID, LAYERS)
    assert r0.feature_names == ["trails", "streams"]
    assert r1.feature_names == ["trails", "streams", "inside(B)"]
    assert r2.feature_names == ["trails", "streams", "inside(B)", "SW(B)"]
    assert r2.weights_cov.shape == (4, 4) and r2.feature_stack.shape == (4, *GRID.shape)
    # The inside feature raises the reward inside the sketch relative to the same map without it.
    gain = r1.reward_mean - r0.reward_mean
    assert gain[3, 6] > gain[7, 0] + 1.0


def test_sketch_priority_is_the_inside_observation():
    a = fuse([SKETCH, {"kind": "priority", "name": "B"}, wp(2, 6, True)], GRID, LAYERS)
    b = fuse([SKETCH, {"kind": "observation", "sketch": "B", "label": "inside"}, wp(2, 6, True)], GRID, LAYERS)
    np.testing.assert_array_equal(a.reward_mean, b.reward_mean)
    assert a.prioritized == [False, False, True]
    c = fuse([SKETCH, {"kind": "observation", "sketch": "B", "label": "inside"}, wp(2, 6, True)], GRID, LAYERS,
             prior=FusionPrior(observations_are_priorities=False))
    assert c.prioritized == [False, False, False] and c.prior_mean[2] == 0.0


def test_geographic_mode_ignores_semantic_features_but_validates_them():
    inputs = [SKETCH, {"kind": "priority", "name": "B"}, wp(2, 6, True)]
    res = fuse(inputs, GRID, LAYERS, features="geographic")
    assert res.feature_names == ["trails", "streams"] and res.features == "geographic"
    with pytest.raises(FusionInputError, match=r"^inputs\[1\]\.sketch"):
        fuse([SKETCH, {"kind": "observation", "sketch": "Z", "label": "N"}], GRID, LAYERS, features="geographic")
    with pytest.raises(FusionInputError, match="^features:"):
        fuse(inputs, GRID, LAYERS, features="semantic")  # type: ignore[arg-type]


def test_deterministic_and_json_ready():
    inputs = [SKETCH, {"kind": "observation", "sketch": "B", "label": "near"}, wp(2, 6, True), wp(7, 9, False)]
    a, b = fuse(inputs, GRID, LAYERS), fuse(inputs, GRID, LAYERS)
    np.testing.assert_array_equal(a.reward_mean, b.reward_mean)
    np.testing.assert_array_equal(a.weights_cov, b.weights_cov)
    out = json.loads(json.dumps(a.to_json(), allow_nan=False))
    for key in ("feature_names", "weights_mean", "weights_cov", "reward_mean", "reward_var", "fusion_ms"):
        assert key in out
    assert len(out["reward_mean"]) == GRID.rows and len(out["reward_mean"][0]) == GRID.cols
    assert out["reward_mean"][2][6] == a.reward_mean[2, 6]


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_real_rescuers_fuse(walker, k):
    res = fuse(load_rescuer_inputs(walker.load_rescuer(k)), walker.grid, walker.layer_distances_m)
    assert res.converged
    assert res.reward_mean.shape == (44, 59) and np.isfinite(res.reward_mean).all()
    assert np.all(res.reward_var > 0)
    assert res.feature_names[:6] == walker.layers
    # The rescuer's visit cells score higher on average than the avoid cells.
    v = res.reward_mean[res.visit_cells[:, 0], res.visit_cells[:, 1]].mean()
    a = res.reward_mean[res.avoid_cells[:, 0], res.avoid_cells[:, 1]].mean()
    assert v > a
    # Feature counts: one per layer plus one per sketch named as a priority.
    raw = walker.load_rescuer(k)
    n_sketch_prios = sum(p in {s["name"] for s in raw["sketches"]} for p in raw["priorities"])
    assert len(res.feature_names) == 6 + n_sketch_prios


def test_real_rescuer_map_matches_scipy_on_its_own_features(walker):
    from scipy.optimize import minimize

    res = fuse(load_rescuer_inputs(walker.load_rescuer(3)), walker.grid, walker.layer_distances_m)
    f = res.feature_stack
    X = np.concatenate([f[:, res.visit_cells[:, 0], res.visit_cells[:, 1]].T, f[:, res.avoid_cells[:, 0], res.avoid_cells[:, 1]].T])
    y = np.r_[np.ones(len(res.visit_cells)), np.zeros(len(res.avoid_cells))]

    def objective(w):
        z = X @ w
        return 0.5 * np.sum((w - res.prior_mean) ** 2 / res.prior_var) + np.sum(np.logaddexp(0, z) - y * z)

    ref = minimize(objective, np.zeros(len(res.feature_names)), method="BFGS", options={"gtol": 1e-8})
    np.testing.assert_allclose(res.weights_mean, ref.x, atol=1e-4)
    assert res.prior_mean.tolist()[6:] == [5.625] * 3  # inside(A), inside(C), inside(G)


def test_lonlat_only_rescuer_matches_row_col(walker):
    raw = walker.load_rescuer(4)
    geo = json.loads(json.dumps(raw))
    for s in geo["sketches"]:
        for v in s["vertices"]:
            del v["row"], v["col"]
    for key in ("waypoints_visit", "waypoints_avoid"):
        for v in geo[key]:
            del v["row"], v["col"]
    a = fuse(load_rescuer_inputs(raw), walker.grid, walker.layer_distances_m)
    b = fuse(load_rescuer_inputs(geo), walker.grid, walker.layer_distances_m)
    np.testing.assert_array_equal(a.visit_cells, b.visit_cells)
    np.testing.assert_allclose(a.reward_mean, b.reward_mean, atol=1e-3)


def test_other_grid_shapes_and_orientation():
    g = small_grid(5, 13, cell=30.0, row_0_is="south")
    rr, cc = np.meshgrid(np.arange(5), np.arange(13), indexing="ij")
    layers = {"a": np.abs(cc - 6) * 30.0, "b": rr * 30.0, "c": np.full((5, 13), 45.0)}
    tri = {"kind": "sketch", "name": "T", "vertices": [{"row": 0.0, "col": 0.0}, {"row": 4.0, "col": 2.0}, {"row": 0.0, "col": 4.0}]}
    res = fuse([tri, {"kind": "observation", "sketch": "T", "label": "E"}, wp(1, 12, True), wp(4, 0, False)], g, layers)
    assert res.reward_mean.shape == (5, 13) and np.isfinite(res.reward_var).all()
    assert res.feature_names == ["a", "b", "c", "E(T)"]


def test_layer_shape_mismatch_is_named():
    with pytest.raises(FusionInputError, match=r"^layer_distances_m\.streams: shape"):
        fuse([wp(1, 1, True)], GRID, {"trails": LAYERS["trails"], "streams": np.zeros((3, 3))})


# --- property test ----------------------------------------------------------------------------

point = st.tuples(st.floats(-2.0, 9.0), st.floats(-2.0, 11.0))


@st.composite
def input_sets(draw):
    """A valid random input set on the 8 x 10 test grid (sketches meet the grid, cells inside)."""
    items: list[dict] = []
    sketches: list[str] = []
    for i in range(draw(st.integers(0, 3))):
        base = draw(st.tuples(st.floats(0.0, 7.0), st.floats(0.0, 9.0)))
        rest = draw(st.lists(point, min_size=2, max_size=8))
        verts = [base, *rest]
        rc = np.array(verts)
        d1, d2 = rc[1] - rc[0], rc[2:] - rc[0]
        cross = d1[0] * d2[:, 1] - d1[1] * d2[:, 0]
        if np.abs(cross).max() < 0.5:  # keep clearly non-degenerate polygons
            continue
        items.append({"kind": "sketch", "name": f"s{i}", "vertices": [{"row": r, "col": c} for r, c in verts]})
        sketches.append(f"s{i}")
    for _ in range(draw(st.integers(0, 4))):
        if sketches:
            items.append({"kind": "observation", "sketch": draw(st.sampled_from(sketches)), "label": draw(st.sampled_from(LABELS))})
    for name in draw(st.lists(st.sampled_from(["trails", "streams", *sketches]), max_size=3)):
        items.append({"kind": "priority", "name": name})
    for _ in range(draw(st.integers(0, 25))):
        r, c, visit = draw(st.integers(0, 7)), draw(st.integers(0, 9)), draw(st.booleans())
        if draw(st.booleans()):
            items.append(wp(r, c, visit))
        else:  # the same cell by lon/lat, anywhere inside it
            lon, lat = GRID.cell_to_lonlat(r + draw(st.floats(-0.45, 0.45)), c + draw(st.floats(-0.45, 0.45)))
            items.append({"kind": "waypoint", "lon": float(lon), "lat": float(lat), "visit": visit})
    if not items:
        items.append(wp(0, 0, True))
    return items


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(items=input_sets(), mode=st.sampled_from(["all", "geographic"]))
def test_property_any_valid_input_set_fuses_to_finite_maps(items, mode):
    res = fuse(items, GRID, LAYERS, features=mode)  # type: ignore[arg-type]
    assert res.converged
    assert np.isfinite(res.reward_mean).all() and np.isfinite(res.reward_var).all()
    assert np.all(res.reward_var >= 0)
    f = len(res.feature_names)
    assert res.weights_cov.shape == (f, f) and np.all(np.linalg.eigvalsh(res.weights_cov) > 0)
    assert np.isfinite(res.feature_stack).all() and res.feature_stack.min() >= 0 and res.feature_stack.max() <= 1 + 1e-9
