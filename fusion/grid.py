"""The search grid's geometry: an affine map between cell coordinates and a projected CRS.

Cells are addressed (row, col), 0-based, with fractional values allowed for points inside
a cell (a sketch vertex at row 17.0, col 28.0 is the reference point of that cell). The
reference point of cell (r, c) is ``east = origin_east_m + cell_size_m * c`` and
``north = origin_north_m + row_sign * cell_size_m * r`` where ``row_sign`` is -1 when row 0 is
the north edge (the usual case) and +1 when it is the south edge. Lon/lat (WGS84) go
through pyproj.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from pyproj import Transformer


@dataclass(frozen=True)
class Grid:
    """A regular grid of square cells in a projected CRS (units: metres of that CRS)."""

    rows: int
    cols: int
    cell_size_m: float
    origin_east_m: float  # east of the reference point of cell (0, 0)
    origin_north_m: float  # north of the reference point of cell (0, 0)
    crs: str = "EPSG:3857"
    row_0_is: Literal["north", "south"] = "north"

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (self.rows, self.cols)

    @property
    def n_cells(self) -> int:
        return self.rows * self.cols

    @property
    def row_sign(self) -> float:
        """-1.0 when rows grow southwards (row 0 north), +1.0 otherwise."""
        return -1.0 if self.row_0_is == "north" else 1.0

    # --- cell <-> projected -------------------------------------------------------------
    def cell_to_xy(self, row: np.ndarray | float, col: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Projected (east_m, north_m) of fractional cell coordinates."""
        east = self.origin_east_m + self.cell_size_m * np.asarray(col, dtype=float)
        north = self.origin_north_m + self.row_sign * self.cell_size_m * np.asarray(row, dtype=float)
        return east, north

    def xy_to_cell(self, east_m: np.ndarray | float, north_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of projected points; the inverse of :meth:`cell_to_xy`."""
        col = (np.asarray(east_m, dtype=float) - self.origin_east_m) / self.cell_size_m
        row = (np.asarray(north_m, dtype=float) - self.origin_north_m) / (self.row_sign * self.cell_size_m)
        return row, col

    # --- lon/lat ------------------------------------------------------------------------
    @cached_property
    def _to_xy(self) -> Transformer:
        return Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    @cached_property
    def _to_lonlat(self) -> Transformer:
        return Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    def lonlat_to_cell(self, lon_deg: np.ndarray | float, lat_deg: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of WGS84 points."""
        east, north = self._to_xy.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return self.xy_to_cell(east, north)

    def cell_to_lonlat(self, row: np.ndarray | float, col: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lon_deg, lat_deg) of fractional cell coordinates."""
        east, north = self.cell_to_xy(row, col)
        lon, lat = self._to_lonlat.transform(east, north)
        return np.asarray(lon), np.asarray(lat)

    # --- whole-grid helpers ---------------------------------------------------------------
    def cell_centers_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m), each of shape (rows, cols), of every cell's reference point."""
        rr, cc = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        return self.cell_to_xy(rr, cc)

    def contains_cell(self, row: float, col: float) -> bool:
        """True when the fractional point lies within the grid's outer cell boundary."""
        return -0.5 <= row <= self.rows - 0.5 and -0.5 <= col <= self.cols - 0.5

    def bounds_cells(self) -> tuple[float, float, float, float]:
        """(row_min, col_min, row_max, col_max) of the grid's outer boundary in cell units."""
        return (-0.5, -0.5, self.rows - 0.5, self.cols - 0.5)
