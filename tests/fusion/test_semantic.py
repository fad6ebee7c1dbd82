"""Semantic features: hull and its reduction, the softmax classes, labels, Monte Carlo, Psi."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fusion_helpers import small_grid
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.errors import FusionInputError
from fusion.geometry import (
    convex_hull,
    point_to_polygon_distance,
    polygon_area,
    polygon_centroid,
    reduce_polygon,
)
from fusion.inputs import LABELS
from fusion.semantic import (
    SemanticConfig,
    SoftmaxPolygon,
    build_sketch_model,
    geometric_labels,
    semantic_feature,
    stratified_unit_samples,
)

SQUARE = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])


def _best_subset_area(hull: np.ndarray, k: int) -> float:
    """Brute force: the largest area of any k of the hull's vertices (kept in hull order)."""
    return max(polygon_area(hull[list(c)]) for c in itertools.combinations(range(len(hull)), k))


def test_hull_of_a_non_convex_sketch_and_collinear_points():
    l_shape = np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3], [1.5, 0]], dtype=float)
    hull = convex_hull(l_shape)
    assert polygon_area(hull) > 0  # counter-clockwise
    assert {tuple(p) for p in hull} == {(0, 0), (3, 0), (3, 1), (1, 3), (0, 3)}
    assert len(convex_hull(np.array([[0, 0], [1, 1], [2, 2.0]]))) == 2


def test_reduction_drops_the_vertex_losing_least_area():
    # A 4x4 square with a shallow bump on the east edge (triangle 0.2) and a deeper one on
    # the south edge (triangle 1.0): from six vertices to five, the east bump goes.
    pts = np.vstack([SQUARE, [[2.0, -0.5], [4.1, 2.0]]])
    hull = convex_hull(pts)
    assert len(hull) == 6
    red = reduce_polygon(hull, 5)
    assert len(red) == 5
    assert polygon_area(red) == pytest.approx(17.0)
    assert (4.1, 2.0) not in {tuple(p) for p in red}
    assert polygon_area(red) == pytest.approx(_best_subset_area(hull, 5))


def test_reduction_of_a_circle_keeps_five_vertices_near_the_best_area():
    # The greedy removal the paper describes is not optimal in general: on a 40-gon it keeps
    # 95% of the inscribed regular pentagon's area (the largest possible), never more.
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    red = reduce_polygon(convex_hull(circle), 5)
    assert len(red) == 5
    regular_pentagon = 2.5 * np.sin(2 * np.pi / 5)
    assert 0.94 * regular_pentagon <= polygon_area(red) <= regular_pentagon + 1e-12


@settings(max_examples=30, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=6, max_size=12))
def test_reduction_property_against_brute_force(pts):
    hull = convex_hull(np.array(pts))
    if len(hull) <= 5 or polygon_area(hull) < 1e-3:
        return
    red = reduce_polygon(hull, 5)
    assert len(red) == 5
    assert {tuple(p) for p in red} <= {tuple(p) for p in hull}
    best = _best_subset_area(hull, 5)
    assert polygon_area(red) <= best + 1e-9
    assert polygon_area(red) >= 0.7 * best
    small = reduce_polygon(SQUARE, 5)
    np.testing.assert_array_equal(small, SQUARE)  # already small: unchanged


def test_distance_to_polygon_against_shapely():
    from shapely.geometry import Point as ShPoint
    from shapely.geometry import Polygon as ShPolygon

    rng = np.random.default_rng(4)
    poly = reduce_polygon(convex_hull(rng.normal(0, 5, (30, 2))), 5)
    x = rng.uniform(-15, 15, (300, 2))
    ring = ShPolygon(poly).exterior
    expect = np.array([ring.distance(ShPoint(p)) for p in x])
    np.testing.assert_allclose(point_to_polygon_distance(poly, x), expect, atol=1e-9)


def test_centroid_of_square():
    np.testing.assert_allclose(polygon_centroid(SQUARE), [2.0, 2.0])


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=3, max_size=25),
    qs=st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=1, max_size=30),
    k=st.floats(0.5, 20.0),
)
def test_softmax_classes_partition_the_plane(pts, qs, k):
    hull = convex_hull(np.array(pts))
    if len(hull) < 3 or polygon_area(hull) < 1.0:
        return
    poly = reduce_polygon(hull, 5)
    model = SoftmaxPolygon.from_polygon(poly, k)
    x = np.array(qs)
    p = model.probabilities(x)
    assert p.shape == (len(x), len(poly) + 1)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(p >= 0)
    # argmax region: interior inside the polygon, otherwise the edge the point is farthest beyond.
    signed = x @ model.normals.T - model.offsets
    far = np.abs(signed).min(axis=1) > 1e-6
    expect = np.where(signed.max(axis=1) < 0, 0, signed.argmax(axis=1) + 1)
    np.testing.assert_array_equal(p.argmax(axis=1)[far], expect[far])


def test_interior_class_dominates_inside():
    model = SoftmaxPolygon.from_polygon(SQUARE - 2.0, 10.0)
    rng = np.random.default_rng(0)
    inner = rng.uniform(-1.5, 1.5, (200, 2))  # at least 0.5 from every edge
    p = model.probabilities(inner)
    assert np.all(p[:, 0] > 0.98)
    outside = np.array([[0.0, 10.0], [10.0, 0.0], [0.0, -10.0], [-10.0, 0.0]])
    assert np.all(model.probabilities(outside)[:, 0] < 1e-10)


def test_geometric_labels_hand_cases():
    poly = SQUARE - 2.0  # square of side 4 centred on 0
    x = np.array([[0.0, 0.0], [0.0, 2.5], [3.0, 3.0], [0.0, -9.0], [-9.0, 0.0], [2.5, 0.0]])
    lab = geometric_labels(poly, x, near=1.0)
    idx = {name: i for i, name in enumerate(LABELS)}
    assert lab[0, idx["inside"]] and lab[0].sum() == 1
    assert lab[1, idx["near"]] and lab[1, idx["N"]] and lab[1].sum() == 2
    assert lab[2, idx["NE"]] and lab[2, idx["outside"]]  # distance sqrt(2) > 1
    assert lab[3, idx["S"]] and lab[3, idx["outside"]]
    assert lab[4, idx["W"]] and lab[4, idx["outside"]]
    assert lab[5, idx["E"]] and lab[5, idx["near"]]


def _model(grid=None, vertices=None, cfg=None):
    grid = grid or small_grid(30, 30)
    v = vertices if vertices is not None else np.array([[10.0, 10.0], [10.0, 18.0], [18.0, 18.0], [18.0, 10.0]])
    return grid, build_sketch_model("S", v, grid, cfg)


def test_label_table_is_a_probability_per_label_and_inside_is_sharp():
    _, m = _model()
    t = m.label_given_class
    assert t.shape == (5, 5, len(LABELS))
    assert np.all((t >= 0) & (t <= 1 + 1e-12))
    i = LABELS.index("inside")
    # Interior of both layers: inside, up to the soft boundary (width ~ 1/steepness of a cell,
    # about 3% of this 8 x 8 cell square's interior mass lies just outside it).
    assert t[0, 0, i] > 0.95
    assert t[1:, :, i].max() < 0.05  # any edge class of the sketch: not inside
    # inside / near / outside partition the plane: they sum to one for every class with mass.
    rng_sum = t[:, :, i] + t[:, :, LABELS.index("near")] + t[:, :, LABELS.index("outside")]
    has_mass = rng_sum > 0
    np.testing.assert_allclose(rng_sum[has_mass], 1.0, atol=1e-9)


def test_features_where_expected():
    grid, m = _model()
    inside = semantic_feature(m, "inside", grid)
    near = semantic_feature(m, "near", grid)
    outside = semantic_feature(m, "outside", grid)
    north = semantic_feature(m, "N", grid)
    south = semantic_feature(m, "S", grid)
    assert inside[14, 14] > 0.95 and inside[2, 2] < 0.01 and inside[28, 14] < 0.01
    # near = outside, within max(2 cells, sqrt(64) / 2 = 4 cells) of the square (rows/cols 10..18).
    assert m.near == pytest.approx(4.0)
    assert near[14, 14] < 0.05 and near[9, 14] > 0.8 and near[7, 14] > 0.8 and near[14, 21] > 0.8
    assert near[4, 14] < 0.2 and near[0, 0] < 0.05
    assert outside[0, 0] > 0.9 and outside[14, 14] < 0.05
    # Row 0 is north: "N of the sketch" is high above it and low below it, and vice versa.
    assert north[3, 14] > 0.3 and north[26, 14] < 0.05
    assert south[26, 14] > 0.3 and south[3, 14] < 0.05
    for f in (inside, near, outside, north, south):
        assert f.shape == grid.shape and np.all((f >= 0) & (f <= 1 + 1e-9))


def test_south_up_grid_flips_bearings():
    g_south = small_grid(30, 30, row_0_is="south")
    _, m = _model(grid=g_south)
    north = semantic_feature(m, "N", g_south)
    assert north[26, 14] > 0.3 and north[3, 14] < 0.05  # rows grow northwards here


def test_monte_carlo_is_seeded_and_deterministic():
    _, a = _model()
    _, b = _model()
    np.testing.assert_array_equal(a.label_given_class, b.label_given_class)
    _, c = _model(cfg=SemanticConfig(seed=1))
    assert not np.array_equal(a.label_given_class, c.label_given_class)
    np.testing.assert_allclose(a.label_given_class, c.label_given_class, atol=0.1)


def test_model_is_independent_of_cell_size_in_cell_units():
    # The same sketch in cells on a 30 m and a 100 m grid gives the same feature map.
    g1, m1 = _model(grid=small_grid(30, 30, cell=100.0))
    g2, m2 = _model(grid=small_grid(30, 30, cell=30.0))
    np.testing.assert_allclose(semantic_feature(m1, "near", g1), semantic_feature(m2, "near", g2), atol=1e-9)


def test_many_vertex_sketch_is_reduced(walker):
    raw = walker.load_rescuer(5)
    sk = next(s for s in raw["sketches"] if s["name"] == "Walker Trail Loop")
    v = np.array([[p["row"], p["col"]] for p in sk["vertices"]])
    m = build_sketch_model("loop", v, walker.grid)
    assert len(sk["vertices"]) > 100 and len(m.polygon) == 5


def test_config_is_validated():
    with pytest.raises(FusionInputError, match="^semantic.steepness"):
        SemanticConfig(steepness=0.0)
    with pytest.raises(FusionInputError, match="^semantic.max_vertices"):
        SemanticConfig(max_vertices=2)


def test_monte_carlo_converges_to_a_large_sample_estimate():
    # Stratified 64 x 64 samples stay within 0.03 of a 512 x 512 estimate with another seed
    # (plain uniform samples of the same size missed by up to 0.1 on the bearing labels).
    v = np.array([[5.0, 5.0], [8.0, 20.0], [20.0, 25.0], [25.0, 8.0]])
    grid, small = _model(vertices=v)
    _, large = _model(vertices=v, cfg=SemanticConfig(n_samples=262144, seed=99))
    for label in LABELS:
        a = semantic_feature(small, label, grid)
        b = semantic_feature(large, label, grid)
        assert np.abs(a - b).max() < 0.03, label


def test_stratified_samples_have_one_point_per_lattice_cell():
    u = stratified_unit_samples(4000, seed=3)  # rounded up to 64 x 64
    assert u.shape == (4096, 2) and u.min() >= 0.0 and u.max() < 1.0
    cells = np.floor(u * 64).astype(int)
    assert len({(a, b) for a, b in cells}) == 4096
    np.testing.assert_array_equal(u, stratified_unit_samples(4000, seed=3))
