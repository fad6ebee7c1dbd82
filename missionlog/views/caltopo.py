"""The team's maps out: CalTopo/SARTopo-importable GeoJSON of a mission's segments, searched cells and flight.

CalTopo imports GeoJSON (RFC 7946, WGS84 lon/lat) and shows each feature by its properties:
``title`` (the label), ``description``, ``class`` (``Shape`` for lines and polygons, ``Marker``
for points) and the simplestyle keys ``stroke``, ``stroke-width``, ``stroke-opacity``, ``fill``,
``fill-opacity``, ``marker-color`` (docs/export.md, with the sources). Two documents:

- :func:`poa_caltopo_text`: ``missionlog poa REC --format caltopo``: each segment the team drew
  (an accepted sketch of the recording) with its POA, POD and POS under the snapshot's prior,
  each searched cell (cumulative POD > 0) with its own, and the search area with the cumulative POS;
- :func:`flightplan_caltopo_text`: ``missionlog flightplan REC --format caltopo``: the sortie's
  path as a line, its waypoints and the launch point as markers, the search area.

The numbers are :mod:`missionlog.views.poa`'s (docs/search.md): POA is the prior in force (the one the
POD applies to), POS = sum of POA x cumulative POD over a segment's cells, POD = POS / POA.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely.geometry as sg
from shapely.geometry.polygon import orient

from missionlog.area.geo import area_outline_lonlat
from missionlog.core.errors import RecordingError
from missionlog.log.schemas import OperatorInputMsg
from missionlog.readback.reader import Recording

if TYPE_CHECKING:
    from missionlog.views.flightplan import FlightPath, PlanOptions
    from missionlog.views.poa import PoaSnapshot

PATH_STROKE = "#FF0000"
AREA_STROKE = "#000000"
CELL_STROKE = "#0000FF"
LAUNCH_COLOUR = "#00A000"
WAYPOINT_COLOUR = "#FFA500"
TRUTH_COLOUR = "#FF00FF"
POD_COLOURS = ((0.3, "#FF0000"), (0.7, "#FFA500"), (1.01, "#00A000"))
"""A segment's outline by its cumulative POD: below 0.3 red, below 0.7 orange, else green (our ramp)."""

__all__ = ["Segment", "flightplan_caltopo", "flightplan_caltopo_text", "poa_caltopo", "poa_caltopo_text",
           "recording_segments"]


@dataclass(frozen=True)
class Segment:
    """A named area of the mission (an accepted sketch): its outline as drawn, lon/lat, counter-clockwise."""

    name: str
    ring: np.ndarray  # (k, 2) lon/lat, closed


def feature(geometry: dict[str, Any], title: str, cls: str, description: str, **props: Any) -> dict[str, Any]:
    """One CalTopo-shaped GeoJSON feature: ``title``, ``class``, ``description`` first, then the rest."""
    return {"type": "Feature", "geometry": geometry,
            "properties": {"title": title, "class": cls, "description": description, **props}}


def _ring_coords(ring: np.ndarray) -> list[list[float]]:
    return [[round(float(x), 8), round(float(y), 8)] for x, y in ring]


def _polygon(ring: np.ndarray) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [_ring_coords(ring)]}


def _point(lon: float, lat: float) -> dict[str, Any]:
    return {"type": "Point", "coordinates": [round(float(lon), 8), round(float(lat), 8)]}


def _dumps(features: list[dict[str, Any]]) -> str:
    doc = {"type": "FeatureCollection", "features": features}
    return json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n"


def _area_feature(outline: np.ndarray, description: str) -> dict[str, Any]:
    """The search area's outline (lon/lat, closed) as an unfilled black polygon."""
    ring = orient(sg.Polygon(outline), sign=1.0).exterior.coords
    return feature(_polygon(np.asarray(ring)), "Search area", "Shape", description, stroke=AREA_STROKE,
                   **{"stroke-width": 2, "stroke-opacity": 1, "fill": AREA_STROKE, "fill-opacity": 0})


# --- POA / POD / POS -------------------------------------------------------------------------------
def recording_segments(recording: str | Path, grid: Any, *, up_to_step: int) -> list[Segment]:
    """The accepted sketches of a recording that arrived by ``up_to_step``, as lon/lat outlines as drawn."""
    out: list[Segment] = []
    for msg in Recording(Path(recording)).inputs():
        if not isinstance(msg, OperatorInputMsg) or not msg.accepted or msg.at_step > max(up_to_step, 0):
            continue
        raw = msg.raw_input
        if raw.get("kind") != "sketch":
            continue
        pts = []
        for v in raw.get("vertices", []):
            if v.get("row") is not None:  # row/col is exact on the grid (fusion.inputs.Point)
                lon, lat = grid.cell_to_lonlat(float(v["row"]), float(v["col"]))
            else:
                lon, lat = v["lon"], v["lat"]
            pts.append((float(lon), float(lat)))
        if len(set(pts)) < 3:
            raise RecordingError(f"{recording}: /operator/input {msg.input_index}: an accepted sketch without 3 "
                                 "distinct vertices")
        poly = orient(sg.Polygon(pts), sign=1.0)
        out.append(Segment(name=str(raw.get("name", "")), ring=np.asarray(poly.exterior.coords)))
    return out


def _segment_cells(seg: Segment, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """(rows, cols) bool: the cells whose centre lies inside (or on) the segment's outline."""
    import shapely

    poly = sg.Polygon(seg.ring)
    return shapely.covers(poly, shapely.points(lon.ravel(), lat.ravel())).reshape(lon.shape)


def _pod_colour(pod: float) -> str:
    return next(c for top, c in POD_COLOURS if pod < top)


def _numbers(poa: float, pod: float, pos: float, where: str) -> str:
    return f"POA {poa:.4f}, POD {pod:.3f}, POS {pos:.4f} {where}"


def poa_caltopo(snap: PoaSnapshot, segments: list[Segment]) -> dict[str, Any]:
    """The FeatureCollection: segments, searched cells, the search area (see the module's docstring)."""
    from missionlog.views.poa import CONVENTION, cell_rings

    prior = snap.prior_poa if snap.prior_poa is not None else snap.poa
    pos_cells = prior * snap.pod
    rr, cc = np.indices(snap.grid.shape)
    lon, lat = snap.grid.cell_to_lonlat(rr, cc)
    where = f"({snap.prior} prior, after step {snap.step} of {snap.scenario})"
    feats = []
    for seg in segments:
        inside = _segment_cells(seg, np.asarray(lon), np.asarray(lat))
        poa, pos = float(prior[inside].sum()), float(pos_cells[inside].sum())
        pod = pos / poa if poa > 0 else 0.0
        colour = _pod_colour(pod)
        feats.append(feature(
            _polygon(seg.ring), seg.name, "Shape", _numbers(poa, pod, pos, where),
            stroke=colour, fill=colour, **{"stroke-width": 3, "stroke-opacity": 1, "fill-opacity": 0.1},
            poa=poa, pod=pod, pos=pos, poa_now=float(snap.poa[inside].sum()), cells=int(inside.sum()),
            searched_cells=int((inside & snap.searched).sum()), prior=snap.prior, step=snap.step))
    rings = cell_rings(snap.grid)
    top = float(prior.max()) or 1.0
    for r, c in zip(*np.nonzero(snap.searched), strict=True):
        p, d, s = float(prior[r, c]), float(snap.pod[r, c]), float(pos_cells[r, c])
        feats.append(feature(
            _polygon(rings[r, c]), f"Cell {r},{c}", "Shape", _numbers(p, d, s, where),
            stroke=CELL_STROKE, fill=CELL_STROKE,
            **{"stroke-width": 1, "stroke-opacity": 0.4, "fill-opacity": round(0.05 + 0.5 * p / top, 4)},
            row=int(r), col=int(c), poa=p, pod=d, pos=s, poa_now=float(snap.poa[r, c]), prior=snap.prior,
            step=snap.step))
    feats.append(_area_feature(area_outline_lonlat(snap.grid), f"The whole area: cumulative POS {snap.pos:.4f} "
                               f"{where}, {int(snap.searched.sum())} cells searched. {CONVENTION}."))
    return {"type": "FeatureCollection", "features": feats}


def poa_caltopo_text(snap: PoaSnapshot) -> str:
    """``poa --format caltopo``: :func:`poa_caltopo` with the recording's own segments, as JSON text."""
    segments = recording_segments(snap.recording, snap.grid, up_to_step=snap.step)
    return _dumps(poa_caltopo(snap, segments)["features"])


# --- the flight ------------------------------------------------------------------------------------
def _when(ns: int | None) -> str:
    from missionlog.views.flightplan import _iso

    return f", at {_iso(int(ns))}" if ns is not None else ""


def flightplan_caltopo(path: FlightPath, opts: PlanOptions | None = None) -> dict[str, Any]:
    """The sortie as CalTopo features: the path line, its waypoints, the launch, the area (and truth on request)."""
    from missionlog.views.flightplan import (
        TRUTH_DESCRIPTION,
        TRUTH_NAME,
        PlanOptions,
        _height_text,
        flight_time_s,
        path_profile,
        validate_options,
    )

    opts = validate_options(opts or PlanOptions())
    prof = path_profile(path, opts)
    minutes = flight_time_s(prof, speed_m_s=opts.speed_m_s) / 60.0
    line = [[round(prof.home.lon, 8), round(prof.home.lat, 8)]] + [[round(p.lon, 8), round(p.lat, 8)]
                                                                    for p in prof.points]
    frame = "AMSL" if prof.terrain_known else "above launch"
    feats = [feature({"type": "LineString", "coordinates": line}, f"Flight path: {path.name}", "Shape",
                     f"{len(prof.points)} waypoints, {_height_text(prof)}, about {minutes:.1f} min at "
                     f"{opts.speed_m_s:g} m/s. {path.description}".strip(),
                     stroke=PATH_STROKE, **{"stroke-width": 3, "stroke-opacity": 1})]
    for k, p in enumerate(prof.points, start=1):
        feats.append(feature(_point(p.lon, p.lat), f"WP {k} ({p.cell[0]},{p.cell[1]})", "Marker",
                             f"{p.kind} waypoint {k}: {p.alt_m:.1f} m {frame}{_when(p.time_ns)}",
                             **{"marker-color": WAYPOINT_COLOUR}, altitude_m=round(p.alt_m, 2), frame=frame,
                             row=int(p.cell[0]), col=int(p.cell[1])))
    launch = f"Launch {path.start_name}" if path.start_name else "Launch"
    feats.append(feature(_point(prof.home.lon, prof.home.lat), launch, "Marker",
                         f"launch cell ({prof.home.cell[0]}, {prof.home.cell[1]})", **{"marker-color": LAUNCH_COLOUR}))
    if path.area_lon_lat is not None:
        feats.append(_area_feature(path.area_lon_lat, "the mission's grid"))
    if opts.include_truth and path.target_lon_lat is not None:
        feats.append(feature(_point(*path.target_lon_lat), TRUTH_NAME, "Marker", TRUTH_DESCRIPTION,
                             **{"marker-color": TRUTH_COLOUR}))
    return {"type": "FeatureCollection", "features": feats}


def flightplan_caltopo_text(path: FlightPath, opts: PlanOptions | None = None) -> str:
    """``flightplan --format caltopo``: :func:`flightplan_caltopo` as JSON text."""
    return _dumps(flightplan_caltopo(path, opts)["features"])
