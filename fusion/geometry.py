"""Plane geometry of sketches: convex hull, area, centroid, area-preserving vertex reduction.

Pure numpy on (N, 2) arrays in any Cartesian axes; "counter-clockwise" refers to those axes.
Sums go through :mod:`fusion.fixed_order` and bearings are told by sign tests, not arctan2, so
the results do not depend on the CPU.
"""

from __future__ import annotations

import numpy as np

from fusion import fixed_order as fo

# cos and sin of 22.5 degrees (the doubles nearest them): turning a bearing by half a sector
_COS_HALF_SECTOR = 0.9238795325112867  # sqrt(2 + sqrt 2) / 2
_SIN_HALF_SECTOR = 0.3826834323650898  # sqrt(2 - sqrt 2) / 2


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (H, 2) of points (N, 2), counter-clockwise in the given axes, no repeats.

    Andrew's monotone chain; collinear points are dropped, so a degenerate input gives fewer
    than three vertices.
    """
    pts = np.unique(np.asarray(points, dtype=float), axis=0)  # sorted by x, then y
    if len(pts) <= 2:
        return pts
    lst = [tuple(p) for p in pts]

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in lst:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(lst):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def polygon_area(poly: np.ndarray) -> float:
    """Signed shoelace area of a polygon (V, 2): positive when counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(fo.dot(x, np.roll(y, -1)) - fo.dot(y, np.roll(x, -1)))


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a simple polygon with non-zero area."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum()
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * a)


def reduce_polygon(poly: np.ndarray, max_vertices: int = 5) -> np.ndarray:
    """Drop vertices of a convex polygon one at a time, each time the one losing the least area.

    Removing vertex i of a convex polygon loses exactly the triangle (i-1, i, i+1); ties go to
    the lowest index, so the result is deterministic. Returns (min(V, max_vertices), 2), in the
    input's order.
    """
    pts = [np.asarray(p, dtype=float) for p in poly]
    while len(pts) > max_vertices:
        arr = np.array(pts)
        prev, nxt = np.roll(arr, 1, axis=0), np.roll(arr, -1, axis=0)
        tri = 0.5 * np.abs((arr[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1]) - (arr[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0]))
        del pts[int(np.argmin(tri))]
    return np.array(pts)


def point_to_polygon_distance(poly: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Distance (N,) from points (N, 2) to the boundary of polygon (V, 2) (0 on the boundary)."""
    ax, ay = poly[:, 0][:, None], poly[:, 1][:, None]  # (V, 1): edge starts
    bx, by = np.roll(poly[:, 0], -1)[:, None], np.roll(poly[:, 1], -1)[:, None]
    dx, dy = bx - ax, by - ay
    denom = np.maximum(dx * dx + dy * dy, 1e-300)
    px, py = x[:, 0][None, :] - ax, x[:, 1][None, :] - ay  # (V, N), edge-major for fast reductions
    t = np.clip((px * dx + py * dy) / denom, 0.0, 1.0)
    ex, ey = px - t * dx, py - t * dy
    return np.sqrt((ex * ex + ey * ey).min(axis=0))


def compass_sector(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """(N,) int 0..7: the 45-degree compass sector (N, NE, E, ..., NW, each centred on its bearing)
    of directions (east, north); a bearing on a sector boundary belongs to the clockwise sector.

    The same sectors as ``floor(((degrees(arctan2(east, north)) + 22.5) % 360) / 45)`` but told by
    signs and comparisons after turning the direction clockwise by 22.5 degrees (products with
    two constants), so no transcendental function and its machine-dependent last bits is involved.
    The zero direction is sector 0.
    """
    e0 = np.asarray(east, dtype=np.float64)
    n0 = np.asarray(north, dtype=np.float64)
    e = e0 * _COS_HALF_SECTOR + n0 * _SIN_HALF_SECTOR  # bearing + 22.5 degrees
    n = n0 * _COS_HALF_SECTOR - e0 * _SIN_HALF_SECTOR
    # quadrant of the turned bearing: [0, 90), [90, 180), [180, 270), [270, 360)
    q = np.select([(e >= 0) & (n > 0), (e > 0) & (n <= 0), (e <= 0) & (n < 0), (e < 0) & (n >= 0)], [0, 1, 2, 3], 0)
    # turned back by q quarter turns (exact: swaps and negations) into [0, 90)
    ee = np.select([q == 0, q == 1, q == 2], [e, -n, -e], n)
    nn = np.select([q == 0, q == 1, q == 2], [n, e, -n], -e)
    return (2 * q + ((ee >= nn) & (nn > 0))).astype(np.int64)  # nn > 0 but for the zero direction
