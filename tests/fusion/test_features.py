"""Geographic features Phi = exp(-d / resolution) against hand-worked cells."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.errors import FusionInputError
from fusion.features import geographic_features


def test_hand_worked_cells():
    d = {"trails": np.array([[0.0, 100.0, 250.0]]), "roads": np.array([[50.0, 0.0, 1000.0]])}
    names, phi = geographic_features(d, 100.0)
    assert names == ["trails", "roads"]
    assert phi.shape == (2, 1, 3)
    assert phi[0, 0, 0] == 1.0
    assert phi[0, 0, 1] == pytest.approx(math.exp(-1.0), rel=1e-15)
    assert phi[0, 0, 2] == pytest.approx(math.exp(-2.5), rel=1e-15)
    assert phi[1, 0, 0] == pytest.approx(math.exp(-0.5), rel=1e-15)
    assert phi[1, 0, 2] == pytest.approx(math.exp(-10.0), rel=1e-15)


def test_resolution_is_the_cell_size_and_any_shape_works():
    d = {"a": np.full((3, 7), 30.0)}
    _, phi = geographic_features(d, 30.0)
    np.testing.assert_allclose(phi, np.full((1, 3, 7), math.exp(-1.0)))


def test_walker_ranch_cell(walker):
    names, phi = geographic_features(walker.layer_distances_m, walker.grid.cell_size_m, walker.grid.shape)
    assert names == walker.layers
    # cells.csv row 0, col 1: structures 53.733 m, roads 47.147 m, trails 0 m.
    assert phi[names.index("structures"), 0, 1] == pytest.approx(math.exp(-0.53733))
    assert phi[names.index("roads"), 0, 1] == pytest.approx(math.exp(-0.47147))
    assert phi[names.index("trails"), 0, 1] == 1.0


@pytest.mark.parametrize(
    ("arr", "msg"),
    [
        (np.full((2, 2), -1.0), "layer_distances_m.a: distances must be >= 0"),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), "layer_distances_m.a: distances must be finite"),
        (np.zeros((2, 3)), "layer_distances_m.a: shape (2, 3), expected (2, 2)"),
    ],
)
def test_bad_layers_are_named(arr, msg):
    with pytest.raises(FusionInputError, match=r"^" + msg.replace("(", r"\(").replace(")", r"\)")):
        geographic_features({"a": arr}, 100.0, (2, 2))


def test_bad_resolution_and_no_layers():
    with pytest.raises(FusionInputError, match="^resolution_m"):
        geographic_features({"a": np.zeros((1, 1))}, 0.0)
    with pytest.raises(FusionInputError, match="^layer_distances_m: no layers"):
        geographic_features({}, 100.0)
