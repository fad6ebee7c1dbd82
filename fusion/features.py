"""Geographic features Phi (paper section III-A): ``Phi_L = exp(-d_L / resolution)`` per layer.

``d_L`` is the distance in metres from a cell to the nearest feature of layer L (the scenario's
``layer_distances_m``) and the resolution is the grid's cell size, so a cell on a trail has
``Phi = 1`` and one a cell away ``exp(-1)``. Works for any layers and any grid shape.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fusion import fixed_order as fo
from fusion.errors import FusionInputError


def geographic_features(
    layer_distances_m: Mapping[str, np.ndarray], resolution_m: float, shape: tuple[int, int] | None = None
) -> tuple[list[str], np.ndarray]:
    """Layer names and their feature stack (L, rows, cols) in ``layer_distances_m``'s order.

    FusionInputError (``layer_distances_m.<layer>: ...``) when a layer's array has the wrong
    shape, is not finite or is negative, or when ``resolution_m`` is not a positive number.
    """
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise FusionInputError(f"resolution_m: must be a finite number > 0, got {resolution_m}")
    if len(layer_distances_m) == 0:
        raise FusionInputError("layer_distances_m: no layers")
    names = list(layer_distances_m)
    first = np.asarray(layer_distances_m[names[0]])
    want = tuple(shape) if shape is not None else first.shape
    stack = np.empty((len(names), *want))
    for i, name in enumerate(names):
        d = np.asarray(layer_distances_m[name], dtype=float)
        if d.shape != want:
            raise FusionInputError(f"layer_distances_m.{name}: shape {d.shape}, expected {want}")
        if not np.isfinite(d).all():
            raise FusionInputError(f"layer_distances_m.{name}: distances must be finite")
        if (d < 0).any():
            raise FusionInputError(f"layer_distances_m.{name}: distances must be >= 0")
        stack[i] = fo.exp(-d / resolution_m)
    return names, stack
