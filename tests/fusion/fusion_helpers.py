"""Helpers shared by the fusion tests: a small synthetic grid with hand-known layers."""

from __future__ import annotations

import numpy as np

from fusion.grid import Grid


def small_grid(rows: int = 8, cols: int = 10, cell: float = 100.0, row_0_is: str = "north") -> Grid:
    """A synthetic grid in EPSG:3857 near Boulder, cell (0, 0) at a fixed reference point."""
    return Grid(
        rows=rows,
        cols=cols,
        cell_size_m=cell,
        origin_east_m=-11728503.8199,
        origin_north_m=4859535.223,
        crs="EPSG:3857",
        row_0_is=row_0_is,  # type: ignore[arg-type]
    )


def small_layers(rows: int = 8, cols: int = 10, cell: float = 100.0) -> dict[str, np.ndarray]:
    """Two layers with hand-known distances: a north-south trail at col 2 and a stream on row 0."""
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return {
        "trails": np.abs(cc - 2).astype(float) * cell,
        "streams": rr.astype(float) * cell,
    }
