"""Semantic features Psi (paper section III-A): softmax models of a sketch and its labels.

A sketch becomes its convex hull, reduced to at most five vertices by repeatedly removing the
vertex whose removal loses the least area. A convex polygon of n edges is a softmax model of
n + 1 classes (Sweet & Ahmed 2016): the interior (logit 0) and one class per edge, whose logit
is ``steepness * (signed distance outside that edge)``, so class boundaries run along the
polygon's edges. Fusion uses two such models of the same polygon, the sketch itself and the
sketch grown outward by the "near" distance, and their product classes (at most 6 x 6), so
that "near" and "outside" are told apart; bearing and "inside" labels use the same classes.

``p(label | class)`` comes from a Monte Carlo integral over a window around the sketch (uniform
points from a seeded generator, each point's label read from the geometry, weighted by each
class's softmax probability) and ``Psi_g = sum_class p(label | class) p(class | g)``.

Geometry is local: east/north in units of the grid's cell size, relative to the polygon's
area centroid, so a steepness of 10 (the authors' lab's value, docs/reference.md) means a class boundary about
a tenth of a cell wide whatever the CRS units are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion import fixed_order as fo
from fusion.geometry import (
    compass_sector,
    convex_hull,
    point_to_polygon_distance,
    polygon_area,
    polygon_centroid,
    reduce_polygon,
)
from fusion.grid import Grid
from fusion.inputs import BEARINGS, LABELS

__all__ = [
    "LABEL_INDEX",
    "SemanticConfig",
    "SketchModel",
    "SoftmaxPolygon",
    "build_sketch_model",
    "convex_hull",
    "geometric_labels",
    "polygon_area",
    "reduce_polygon",
    "semantic_feature",
    "semantic_features",
]

LABEL_INDEX: dict[str, int] = {lab: i for i, lab in enumerate(LABELS)}


@dataclass(frozen=True)
class SemanticConfig:
    """Settings of the semantic sketch model (defaults documented in docs/fusion.md)."""

    steepness: float = 10.0  # softmax steepness per cell size of distance (the authors' lab: 10, docs/reference.md)
    max_vertices: int = 5  # the paper's reduction of a sketch to at most five vertices
    near_min_cells: float = 2.0  # "near" reaches at least this many cells out of the polygon
    near_area_fraction: float = 0.5  # ... or this fraction of sqrt(polygon area), if larger
    window_near_multiple: float = 3.0  # MC window: polygon bbox grown by this many near distances
    n_samples: int = 4096  # Monte Carlo points for p(label | class) (stratified, 64 x 64)
    seed: int = 0  # seed of the Monte Carlo generator (same sketch -> same floats)

    def __post_init__(self) -> None:
        """Reject settings that make the model meaningless."""
        from fusion.errors import FusionInputError

        if not (np.isfinite(self.steepness) and self.steepness > 0):
            raise FusionInputError(f"semantic.steepness: must be finite and > 0, got {self.steepness}")
        if self.max_vertices < 3:
            raise FusionInputError(f"semantic.max_vertices: must be >= 3, got {self.max_vertices}")
        if not self.near_min_cells > 0 or not self.near_area_fraction >= 0:
            raise FusionInputError("semantic.near_min_cells: must be > 0 (and near_area_fraction >= 0)")
        if not self.window_near_multiple >= 1:
            raise FusionInputError(f"semantic.window_near_multiple: must be >= 1, got {self.window_near_multiple}")
        if self.n_samples < 64:
            raise FusionInputError(f"semantic.n_samples: must be >= 64, got {self.n_samples}")


# --------------------------------------------------------------------------------------------
# Softmax polygon model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SoftmaxPolygon:
    """n + 1 softmax classes of a convex CCW polygon: class 0 interior, class i+1 edge i.

    Logit of the interior is 0; of edge i it is ``steepness * (normal_i . x - offset_i)``,
    the scaled signed distance beyond that edge (``normal_i`` the outward unit normal).
    """

    normals: np.ndarray  # (n, 2) outward unit normals
    offsets: np.ndarray  # (n,) normal_i . (a point of edge i), grown by the dilation
    steepness: float

    @classmethod
    def from_polygon(cls, poly: np.ndarray, steepness: float, dilation: float = 0.0) -> SoftmaxPolygon:
        """The model of a convex polygon (V, 2), counter-clockwise, grown outward by ``dilation``."""
        e = np.roll(poly, -1, axis=0) - poly
        length = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1])
        normals = np.stack([e[:, 1], -e[:, 0]], axis=1) / length[:, None]
        offsets = (normals * poly).sum(axis=1) + dilation
        return cls(normals=normals, offsets=offsets, steepness=float(steepness))

    @property
    def n_classes(self) -> int:
        return len(self.offsets) + 1

    def logits(self, x: np.ndarray) -> np.ndarray:
        """(N, n+1) class logits at points (N, 2) (a transposed view of a class-major array)."""
        out = np.zeros((self.n_classes, len(x)))
        out[1:] = self.steepness * (fo.matmul(self.normals, x.T) - self.offsets[:, None])
        return out.T

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """(N, n+1) p(class | x), a numerically stable softmax (rows sum to 1).

        Computed class-major (reductions over a short leading axis are several times faster
        in numpy than over a short trailing one) and returned as a transposed view.
        """
        z = self.logits(x).T  # (C, N), contiguous
        z -= z.max(axis=0)
        z = fo.exp(z)
        z /= fo.sum0(z)
        return z.T


def geometric_labels(poly: np.ndarray, x: np.ndarray, near: float) -> np.ndarray:
    """(N, 11) bool: which of LABELS each point (N, 2) has relative to a convex CCW polygon.

    inside: in the polygon; near: outside and within ``near`` of it; outside: farther.
    Bearings (outside points only): the compass sector of 45 degrees, centred on N, NE, ...,
    in which the point lies as seen from the polygon's area centroid (x east, y north).
    """
    n = len(x)
    out = np.zeros((len(LABELS), n), dtype=bool)  # label-major while filling, returned transposed
    model = SoftmaxPolygon.from_polygon(poly, 1.0)
    beyond = (fo.matmul(model.normals, x.T) - model.offsets[:, None]).max(axis=0)  # max signed edge distance
    inside = beyond <= 0.0
    outside_any = ~inside
    # The true distance to a convex polygon is >= the largest signed edge distance, so only
    # points with 0 < beyond <= near can be near; compute exact distances for those alone.
    band = np.flatnonzero(outside_any & (beyond <= near))
    near_mask = out[LABEL_INDEX["near"]]
    if band.size:
        near_mask[band] = point_to_polygon_distance(poly, x[band]) <= near
    out[LABEL_INDEX["inside"]] = inside
    np.logical_and(outside_any, ~near_mask, out=out[LABEL_INDEX["outside"]])
    c = polygon_centroid(poly)
    sector = compass_sector(x[:, 0] - c[0], x[:, 1] - c[1])
    sector[inside] = -1  # bearings only for points outside the polygon
    for k in range(len(BEARINGS)):
        np.equal(sector, k, out=out[k])
    return out.T


@dataclass(frozen=True)
class SketchModel:
    """The semantic model of one sketch: its reduced polygon, two softmax layers, p(label|class)."""

    name: str
    polygon: np.ndarray  # (K, 2) reduced convex polygon, local units (east, north) / cell size, CCW
    polygon_rc: np.ndarray  # (K, 2) the same polygon as fractional (row, col)
    origin_xy: np.ndarray  # (2,) projected metres of the local origin (the hull's area centroid)
    cell_size_m: float
    near: float  # "near" distance in cell units
    inner: SoftmaxPolygon  # the sketch
    outer: SoftmaxPolygon  # the sketch grown by ``near``
    label_given_class: np.ndarray  # (C_inner, C_outer, 11) p(label | product class)

    def class_probabilities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """p(inner class | x) (N, Ci) and p(outer class | x) (N, Co) at local points (N, 2)."""
        return self.inner.probabilities(x), self.outer.probabilities(x)

    def label_probability(self, label: str, x: np.ndarray) -> np.ndarray:
        """(N,) p(label | x) = sum over product classes of p(label | class) p(class | x)."""
        return self.label_probabilities([label], x)[0]

    def label_probabilities(self, labels: list[str], x: np.ndarray) -> np.ndarray:
        """(L, N) p(label | x) for several labels, the class probabilities computed once."""
        pi, po = self.class_probabilities(x)
        out = np.empty((len(labels), len(x)))
        for k, label in enumerate(labels):
            table = self.label_given_class[:, :, LABEL_INDEX[label]]
            out[k] = fo.rowdot(fo.matmul(pi, table), po)
        return out

    def to_local(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """(N, 2) local coordinates of projected points."""
        return np.stack(
            [(np.ravel(east_m) - self.origin_xy[0]) / self.cell_size_m, (np.ravel(north_m) - self.origin_xy[1]) / self.cell_size_m],
            axis=1,
        )


def build_sketch_model(name: str, vertices_rc: np.ndarray, grid: Grid, config: SemanticConfig | None = None) -> SketchModel:
    """Semantic model of a sketch given by vertices (V, 2) in fractional (row, col); assumes validated input."""
    cfg = config or SemanticConfig()
    east, north = grid.cell_to_xy(vertices_rc[:, 0], vertices_rc[:, 1])
    xy = np.stack([east, north], axis=1)
    hull = convex_hull(xy)  # CCW in (east, north)
    origin = polygon_centroid(hull)
    local = (hull - origin) / grid.cell_size_m
    poly = reduce_polygon(local, cfg.max_vertices)
    c = polygon_centroid(poly)  # re-centre on the reduced polygon
    origin = origin + c * grid.cell_size_m
    poly = poly - c
    area = polygon_area(poly)
    near = max(cfg.near_min_cells, cfg.near_area_fraction * float(np.sqrt(area)))
    inner = SoftmaxPolygon.from_polygon(poly, cfg.steepness)
    outer = SoftmaxPolygon.from_polygon(poly, cfg.steepness, dilation=near)
    table = _label_given_class(poly, inner, outer, near, cfg)
    r, col = grid.xy_to_cell(origin[0] + poly[:, 0] * grid.cell_size_m, origin[1] + poly[:, 1] * grid.cell_size_m)
    return SketchModel(
        name=name,
        polygon=poly,
        polygon_rc=np.stack([r, col], axis=1),
        origin_xy=origin,
        cell_size_m=float(grid.cell_size_m),
        near=near,
        inner=inner,
        outer=outer,
        label_given_class=table,
    )


def stratified_unit_samples(n: int, seed: int) -> np.ndarray:
    """(k*k, 2) jittered points in the unit square, k = ceil(sqrt(n)): one uniform point per cell
    of a k x k lattice, from a generator seeded with ``seed``.

    Stratification keeps the estimate unbiased and cuts its error for these piecewise-smooth
    integrands (label boundaries are curves) well below plain uniform sampling of the same size.
    """
    k = int(np.ceil(np.sqrt(n)))
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    base = np.stack([i.ravel(), j.ravel()], axis=1).astype(float)
    return (base + rng.random((k * k, 2))) / k


def _label_given_class(
    poly: np.ndarray, inner: SoftmaxPolygon, outer: SoftmaxPolygon, near: float, cfg: SemanticConfig
) -> np.ndarray:
    """Monte Carlo p(label | product class), (Ci, Co, 11), over a window around the polygon.

    p(label | c) = E[1(label at x) p(c | x)] / E[p(c | x)] for x uniform over the window, i.e.
    Bayes' rule with a uniform prior over the window, estimated with stratified samples.
    Classes with no mass in the window (e.g. inside the sketch but outside its grown copy)
    get probability 0 for every label.
    """
    margin = cfg.window_near_multiple * near
    lo = poly.min(axis=0) - margin
    hi = poly.max(axis=0) + margin
    x = lo + stratified_unit_samples(cfg.n_samples, cfg.seed) * (hi - lo)
    labels = geometric_labels(poly, x, near)  # (N, 11) bool
    pi = inner.probabilities(x)
    po = outer.probabilities(x)
    joint = np.multiply(pi[:, :, None], po[:, None, :], order="C").reshape(len(x), -1)  # (N, Ci*Co), rows contiguous
    mass = fo.sum0(joint)  # (C,)
    # joint.T @ labels with 0/1 labels: each label's sum of the joint rows that have it, in sample
    # order (the same floats as the products summed in order, at half the work)
    num = np.stack([fo.sum0(joint[labels[:, k]]) for k in range(labels.shape[1])], axis=1)  # (C, 11)
    with np.errstate(invalid="ignore", divide="ignore"):
        table = np.where(mass[:, None] > 1e-9 * len(x), num / mass[:, None], 0.0)
    return table.reshape(inner.n_classes, outer.n_classes, len(LABELS))


def semantic_feature(model: SketchModel, label: str, grid: Grid) -> np.ndarray:
    """Psi over the grid, (rows, cols): p(label | cell reference point) for one sketch model."""
    return semantic_features(model, [label], grid)[0]


def semantic_features(
    model: SketchModel, labels: list[str], grid: Grid, centers_xy: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Psi of several labels of one sketch over the grid, (L, rows, cols).

    ``centers_xy``: the grid's cell reference points (``grid.cell_centers_xy()``), when the
    caller already has them.
    """
    east, north = centers_xy if centers_xy is not None else grid.cell_centers_xy()
    return model.label_probabilities(labels, model.to_local(east, north)).reshape(len(labels), *grid.shape)
