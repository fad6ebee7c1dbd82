"""Flight plans from a mission log: QGroundControl ``.plan``, KML and GPX a pilot can use.

The path is the sequence of grid cells the UAS flew (or that the planner chose, ``planned``),
read from the MCAP log; each cell becomes one waypoint at its centre. Consecutive repeats of a
cell ("stay" actions) are dropped; interior cells of straight runs can be dropped too
(``merge_straight``). Altitudes come from missionlog.views.profile: ``agl_m`` above the
scenario's terrain at every cell, legs checked against the highest terrain they cross.

Each format in the altitude frame its standard defines:

- ``plan``: QGroundControl Plan (JSON, ``fileType`` "Plan", ``version`` 1, mission version 2).
  Every position item is in MAV_FRAME_GLOBAL (0, metres above mean sea level) with QGC's
  AltitudeMode 3 ("calculated above terrain": ``Altitude`` = height above the terrain,
  ``AMSLAltAboveTerrain`` = the AMSL altitude flown); ``plannedHomePosition`` carries the launch
  point's terrain elevation. Items: take-off (22) straight up to the first altitude,
  DO_CHANGE_SPEED (178, ground speed), one waypoint (16) a cell after the launch cell (so the
  first leg is never zero-length) plus any climb/descent steps, return to launch (20). The
  geofence is the search area reduced to at most 64 vertices (missionlog.area.geo).
- ``kml``: KML 2.2, ``altitudeMode`` ``absolute`` (AMSL) for the path and the waypoints, each
  waypoint with its ``TimeStamp``; the search area clamped to the ground.
- ``gpx``: GPX 1.1, ``ele`` = metres above mean sea level, ``time`` from the mission clock.

Without terrain, ``reference="launch"`` writes heights above the launch point (.plan frame 3;
KML ``clampToGround`` and GPX without ``ele``, since neither can say "above launch").
Simulated truth is written only with ``include_truth`` and then named as simulated.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from fusion.grid import Grid
from missionlog.area.clock import bounded_positive, validate_speed
from missionlog.area.geo import area_outline_lonlat, geofence_polygon
from missionlog.area.terrain import DEFAULT_AGL_M, DEFAULT_GROUND_SPEED_M_S
from missionlog.core.errors import InputError, RecordingError
from missionlog.core.files import write_atomic
from missionlog.log import topics
from missionlog.log.schemas import MissionStart, PlannerStep, SimTruth, UasObservation
from missionlog.readback.reader import Recording
from missionlog.views.formats import FLIGHTPLAN_FORMATS, renderer
from missionlog.views.profile import (
    DEFAULT_CLEARANCE_M,
    Profile,
    Reference,
    build_profile,
    flight_time_s,
    leg_cells,
)
from planner.model import ACTION_DELTAS

__all__ = ["area_outline_lonlat"]  # re-exported (it lived here first)

FlightPlanFormat = Literal["plan", "kml", "gpx", "caltopo"]
FORMATS: tuple[str, ...] = tuple(FLIGHTPLAN_FORMATS)  # views/formats.py: one line a format

# MAVLink constants used by the .plan writer (MAV_CMD, MAV_FRAME, MAV_AUTOPILOT, MAV_TYPE).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0  # altitude above mean sea level
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param 1
QGC_ALTITUDE_MODE_RELATIVE = 1  # QGC AltitudeMode: relative to home
QGC_ALTITUDE_MODE_CALC_ABOVE_TERRAIN = 3  # QGC AltitudeMode: AMSL computed from a height above terrain
DEFAULT_ENDURANCE_MIN = 25.0

KML_NS = "http://www.opengis.net/kml/2.2"
GPX_NS = "http://www.topografix.com/GPX/1/1"
MAX_ALTITUDE_M = 10_000.0
TRUTH_NAME = "SIMULATED target (not a real clue)"
TRUTH_DESCRIPTION = ("Simulated target position drawn by missionlog for a simulated mission; "
                     "it is not a clue and says nothing about a real search.")


@dataclass(frozen=True)
class FlightPath:
    """A path over the grid in flight order: cells (n, 2) int (row, col) and their WGS84 centres."""

    name: str
    cells: np.ndarray  # (n, 2) int64, (row, col)
    lon_deg: np.ndarray  # (n,)
    lat_deg: np.ndarray  # (n,)
    times_ns: np.ndarray | None = None  # (n,) mission-clock time at each cell (ns since the Unix epoch)
    target_lon_lat: tuple[float, float] | None = None  # simulated target, when the log has one
    area_lon_lat: np.ndarray | None = None  # (k, 2) closed outline of the search area, lon/lat
    description: str = ""
    extra: dict[str, str] = field(default_factory=dict)
    elevation_m: np.ndarray | None = None  # (rows, cols) terrain AMSL of the scenario, when known
    start_name: str | None = None

    @property
    def n_waypoints(self) -> int:
        """Number of path cells (waypoints of the flight plan)."""
        return int(self.cells.shape[0])


@dataclass(frozen=True)
class PlanOptions:
    """How to fly the path: height, clearance, frame, speed, endurance, what to include."""

    agl_m: float = DEFAULT_AGL_M
    clearance_m: float = DEFAULT_CLEARANCE_M
    reference: Reference = "terrain"
    speed_m_s: float = DEFAULT_GROUND_SPEED_M_S
    endurance_min: float = DEFAULT_ENDURANCE_MIN
    include_truth: bool = False


@dataclass(frozen=True)
class PlanReport:
    """What a written plan holds and what the checks found (printed by the CLI)."""

    path: FlightPath
    profile: Profile
    flight_time_s: float
    fence_vertices: int
    warnings: list[str]

    def to_json(self) -> dict[str, Any]:
        p = self.profile
        return {
            "waypoints": len(p.points), "path_cells": self.path.n_waypoints, "reference": p.reference,
            "agl_m": p.agl_m, "clearance_m": p.clearance_m, "home_amsl_m": p.home.alt_m if p.terrain_known else None,
            "legs_below_clearance": [w.line() for w in p.leg_warnings],
            "min_leg_clearance_m": p.min_leg_clearance_m, "highest_terrain_m": p.highest_terrain_m,
            "estimated_flight_min": self.flight_time_s / 60.0, "fence_vertices": self.fence_vertices,
            "warnings": self.warnings,
        }


def validate_altitude(altitude_m: float) -> float:
    """A flying height in metres; InputError unless finite, > 0 and <= :data:`MAX_ALTITUDE_M`."""
    return bounded_positive(altitude_m, "agl", MAX_ALTITUDE_M, "m")


def validate_format(fmt: str) -> FlightPlanFormat:
    """``fmt`` as a FlightPlanFormat; InputError naming the choices otherwise."""
    if fmt not in FORMATS:
        raise InputError(f"format: {fmt!r} is not one of {', '.join(FORMATS)}")
    return fmt  # type: ignore[return-value]


def validate_options(opts: PlanOptions) -> PlanOptions:
    """InputError naming the first bad option."""
    validate_altitude(opts.agl_m)
    validate_speed(opts.speed_m_s, "speed")
    if opts.reference not in get_args(Reference):
        raise InputError(f"altitude_reference: {opts.reference!r} is not one of {', '.join(get_args(Reference))}")
    if not (math.isfinite(opts.endurance_min) and opts.endurance_min > 0):
        raise InputError(f"endurance_min: must be > 0, got {opts.endurance_min!r}")
    return opts


def dedupe_cells(cells: np.ndarray) -> np.ndarray:
    """Indices of ``cells`` (n, 2) that differ from the previous cell (drops "stay" repeats)."""
    cells = np.asarray(cells)
    if cells.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    keep = np.ones(cells.shape[0], dtype=bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    return np.flatnonzero(keep)


def merge_straight_runs(cells: np.ndarray) -> np.ndarray:
    """Indices of ``cells`` (n, 2) without repeats that remain when straight runs keep only their ends."""
    cells = np.asarray(cells, dtype=np.int64)
    idx = dedupe_cells(cells)
    if idx.size <= 2:
        return idx
    pts = cells[idx]
    step = pts[1:] - pts[:-1]  # (m-1, 2) direction of each leg
    a, b = step[:-1], step[1:]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    interior = (cross == 0) & (dot > 0)
    keep = np.ones(idx.size, dtype=bool)
    keep[1:-1] = ~interior
    return idx[keep]


def build_flight_path(
    grid: Grid,
    cells: Sequence[Sequence[int]] | np.ndarray,
    *,
    name: str = "missionlog flight",
    times_ns: Sequence[int] | np.ndarray | None = None,
    target_cell: tuple[float, float] | None = None,
    merge_straight: bool = False,
    description: str = "",
    elevation_m: np.ndarray | None = None,
    start_name: str | None = None,
    extra: dict[str, str] | None = None,
) -> FlightPath:
    """A FlightPath over ``grid`` from cells in flight order; repeats dropped, straight runs merged on request."""
    arr = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if arr.shape[0] == 0:
        raise InputError("cells: the path has no cells")
    bad = (arr[:, 0] < 0) | (arr[:, 0] >= grid.rows) | (arr[:, 1] < 0) | (arr[:, 1] >= grid.cols)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"cells[{i}]: cell {tuple(int(v) for v in arr[i])} is outside the {grid.rows} x {grid.cols} grid")
    if elevation_m is not None and np.asarray(elevation_m).shape != grid.shape:
        raise InputError(f"elevation_m: shape {np.asarray(elevation_m).shape} is not the grid's {grid.shape}")
    idx = merge_straight_runs(arr) if merge_straight else dedupe_cells(arr)
    kept = arr[idx]
    lon, lat = grid.cell_to_lonlat(kept[:, 0], kept[:, 1])
    t = None
    if times_ns is not None:
        t_all = np.asarray(times_ns, dtype=np.int64).reshape(-1)
        if t_all.shape[0] != arr.shape[0]:
            raise InputError(f"times_ns: {t_all.shape[0]} times for {arr.shape[0]} cells")
        t = t_all[idx]
    target = None
    if target_cell is not None:
        tlon, tlat = grid.cell_to_lonlat(float(target_cell[0]), float(target_cell[1]))
        target = (float(tlon), float(tlat))
    return FlightPath(
        name=name, cells=kept, lon_deg=np.atleast_1d(np.asarray(lon, dtype=float)),
        lat_deg=np.atleast_1d(np.asarray(lat, dtype=float)), times_ns=t, target_lon_lat=target,
        area_lon_lat=area_outline_lonlat(grid), description=description, elevation_m=elevation_m,
        start_name=start_name, extra=dict(extra or {}),
    )


def path_profile(path: FlightPath, opts: PlanOptions) -> Profile:
    """The vertical profile of ``path`` under ``opts`` (InputError without terrain in terrain mode)."""
    problem = path.extra.get("scenario_problem")
    if problem and opts.reference == "terrain" and path.elevation_m is None:
        raise InputError(f"terrain: the recording's scenario cannot be found ({problem}); pass --scenario, or "
                         "--altitude-reference launch to fly a constant height above the launch point")
    return build_profile(path.cells, path.lon_deg, path.lat_deg, path.times_ns, path.elevation_m,
                         agl_m=opts.agl_m, clearance_m=opts.clearance_m, reference=opts.reference)


def plan_report(path: FlightPath, opts: PlanOptions) -> PlanReport:
    """Profile, flight time, fence and warnings of ``path`` (no file written)."""
    validate_options(opts)
    prof = path_profile(path, opts)
    minutes = flight_time_s(prof, speed_m_s=opts.speed_m_s) / 60.0
    warnings = []
    if prof.leg_warnings:
        worst = min(prof.leg_warnings, key=lambda w: w.clearance_m)
        warnings.append(f"{len(prof.leg_warnings)} legs would have come closer than {prof.clearance_m:g} m to their "
                        f"highest terrain (worst {worst.line()}); each is flown with a vertical step instead")
    if minutes > opts.endurance_min:
        warnings.insert(0, f"estimated flight time {minutes:.1f} min exceeds the endurance of {opts.endurance_min:g} min: "
                        "split the plan or fly it in several sorties")
    if path.extra.get("clock") == "legacy":
        warnings.append("the recording has no start time (missionlog 0.1.0): GPX/KML times count from its logged "
                        "start_ns, 1970-01-01T00:00:00Z, one step a logged step_seconds")
    if not prof.terrain_known:
        warnings.append("altitudes are above the launch point and NOT checked against terrain (the scenario has none)")
    else:
        rtl = _rtl_height(path, prof)
        warnings.append(f"return to launch: set the autopilot's RTL altitude to at least {rtl:.0f} m above home "
                        "(the highest terrain between the last waypoint and home, plus the clearance)")
    fence = geofence_polygon(path.area_lon_lat) if path.area_lon_lat is not None else np.zeros((0, 2))
    return PlanReport(path=path, profile=prof, flight_time_s=minutes * 60.0, fence_vertices=int(len(fence)),
                      warnings=warnings)


def _rtl_height(path: FlightPath, prof: Profile) -> float:
    """Height above home the return to launch needs over the terrain on its straight line."""
    last = prof.points[-1].cell if prof.points else prof.home.cell
    crossed = leg_cells(last, prof.home.cell)
    assert path.elevation_m is not None
    top = float(np.max(path.elevation_m[crossed[:, 0], crossed[:, 1]]))
    return max(prof.agl_m, top + prof.clearance_m - prof.home.alt_m)


# --- QGroundControl .plan --------------------------------------------------------------------
def _simple_item(jump_id: int, command: int, frame: int, params: list[float | None],
                 altitude: tuple[float, float | None, int] | None) -> dict:
    """One QGC ``SimpleItem`` (a MAVLink MISSION_ITEM); params are p1..p4, lat, lon, alt.

    ``altitude`` = (QGC Altitude, AMSLAltAboveTerrain, AltitudeMode) of position items."""
    item: dict = {"autoContinue": True, "command": command, "doJumpId": jump_id, "frame": frame,
                  "params": params, "type": "SimpleItem"}
    if altitude is not None:
        item["AMSLAltAboveTerrain"] = altitude[1]
        item["Altitude"] = altitude[0]
        item["AltitudeMode"] = altitude[2]
    return item


def _position_item(jump_id: int, command: int, prof: Profile, lat: float, lon: float, alt: float,
                   ground: float | None) -> dict:
    if prof.terrain_known:
        assert ground is not None
        above = round(alt - ground, 3)
        return _simple_item(jump_id, command, MAV_FRAME_GLOBAL, [0, 0, 0, None, lat, lon, round(alt, 3)],
                            (above, round(alt, 3), QGC_ALTITUDE_MODE_CALC_ABOVE_TERRAIN))
    return _simple_item(jump_id, command, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0, 0, 0, None, lat, lon, round(alt, 3)],
                        (round(alt, 3), None, QGC_ALTITUDE_MODE_RELATIVE))


def plan_document(path: FlightPath, opts: PlanOptions | None = None) -> dict:
    """The QGroundControl Plan file (a JSON-ready dict); see the module docstring."""
    opts = validate_options(opts or PlanOptions())
    prof = path_profile(path, opts)
    home = prof.home
    items = [_position_item(1, MAV_CMD_NAV_TAKEOFF, prof, home.lat, home.lon, prof.takeoff_alt_m, home.ground_m)]
    items.append(_simple_item(2, MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION,
                              [SPEED_TYPE_GROUND, opts.speed_m_s, -1, 0, 0, 0, 0], None))
    for p in prof.points:
        items.append(_position_item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, prof, p.lat, p.lon, p.alt_m, p.ground_m))
    items.append(_simple_item(len(items) + 1, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION, [0, 0, 0, 0, 0, 0, 0], None))
    polygons = []
    if path.area_lon_lat is not None:
        fence = geofence_polygon(path.area_lon_lat)
        polygons.append({"inclusion": True, "polygon": [[float(la), float(lo)] for lo, la in fence], "version": 1})
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_PX4,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": opts.speed_m_s,
            "hoverSpeed": opts.speed_m_s,
            "globalPlanAltitudeMode": (QGC_ALTITUDE_MODE_CALC_ABOVE_TERRAIN if prof.terrain_known
                                       else QGC_ALTITUDE_MODE_RELATIVE),
            "items": items,
            "plannedHomePosition": [home.lat, home.lon, round(home.alt_m, 3) if prof.terrain_known else 0],
        },
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def plan_text(path: FlightPath, opts: PlanOptions | None = None) -> str:
    """The ``.plan`` file's text (indented JSON, no NaN)."""
    return json.dumps(plan_document(path, opts), indent=4, allow_nan=False) + "\n"


# --- KML -----------------------------------------------------------------------------------
def _kml_coords(lon: Sequence[float], lat: Sequence[float], alt: Sequence[float] | float) -> str:
    """KML ``coordinates`` text: lon,lat,alt tuples separated by spaces."""
    alts = [float(alt)] * len(lon) if isinstance(alt, int | float) else [float(a) for a in alt]
    return " ".join(f"{float(lo):.8f},{float(la):.8f},{a:.3f}" for lo, la, a in zip(lon, lat, alts, strict=True))


def _kml_placemark(parent: ET.Element, name: str, style: str, description: str = "", *,
                   when_ns: int | None = None, span_ns: tuple[int, int] | None = None) -> ET.Element:
    """A named Placemark (with its time, then its style: the schema's order) under ``parent``."""
    pm = ET.SubElement(parent, f"{{{KML_NS}}}Placemark")
    ET.SubElement(pm, f"{{{KML_NS}}}name").text = name
    if description:
        ET.SubElement(pm, f"{{{KML_NS}}}description").text = description
    if when_ns is not None:
        ts = ET.SubElement(pm, f"{{{KML_NS}}}TimeStamp")
        ET.SubElement(ts, f"{{{KML_NS}}}when").text = _iso(int(when_ns))
    if span_ns is not None:
        span = ET.SubElement(pm, f"{{{KML_NS}}}TimeSpan")
        ET.SubElement(span, f"{{{KML_NS}}}begin").text = _iso(int(span_ns[0]))
        ET.SubElement(span, f"{{{KML_NS}}}end").text = _iso(int(span_ns[1]))
    ET.SubElement(pm, f"{{{KML_NS}}}styleUrl").text = f"#{style}"
    return pm


def _kml_style(doc: ET.Element, style_id: str, *, line_abgr: str | None = None, icon_abgr: str | None = None) -> None:
    """A shared Style (line and/or icon colour, KML aabbggrr) in the document."""
    st = ET.SubElement(doc, f"{{{KML_NS}}}Style", id=style_id)
    if icon_abgr is not None:
        ic = ET.SubElement(st, f"{{{KML_NS}}}IconStyle")
        ET.SubElement(ic, f"{{{KML_NS}}}color").text = icon_abgr
    if line_abgr is not None:
        ls = ET.SubElement(st, f"{{{KML_NS}}}LineStyle")
        ET.SubElement(ls, f"{{{KML_NS}}}color").text = line_abgr
        ET.SubElement(ls, f"{{{KML_NS}}}width").text = "3"
        ps = ET.SubElement(st, f"{{{KML_NS}}}PolyStyle")
        ET.SubElement(ps, f"{{{KML_NS}}}fill").text = "0"


def _kml_point(parent: ET.Element, lon: float, lat: float, alt: float, mode: str) -> None:
    pt = ET.SubElement(parent, f"{{{KML_NS}}}Point")
    ET.SubElement(pt, f"{{{KML_NS}}}altitudeMode").text = mode
    ET.SubElement(pt, f"{{{KML_NS}}}coordinates").text = _kml_coords([lon], [lat], alt)


def _height_text(prof: Profile) -> str:
    if prof.terrain_known:
        return (f"{prof.agl_m:g} m above the terrain at every cell (altitudes AMSL), legs at least "
                f"{prof.clearance_m:g} m above their highest terrain")
    return f"{prof.agl_m:g} m above the launch point, NOT checked against terrain"


def kml_text(path: FlightPath, opts: PlanOptions | None = None) -> str:
    """A KML 2.2 document: the flight line (absolute altitudes), timed waypoints, area, launch, truth."""
    opts = validate_options(opts or PlanOptions())
    prof = path_profile(path, opts)
    mode = "absolute" if prof.terrain_known else "clampToGround"
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = ET.SubElement(root, f"{{{KML_NS}}}Document")
    ET.SubElement(doc, f"{{{KML_NS}}}name").text = path.name
    if path.description:
        ET.SubElement(doc, f"{{{KML_NS}}}description").text = path.description
    _kml_style(doc, "path", line_abgr="ff0000ff")
    _kml_style(doc, "area", line_abgr="ffffffff")
    _kml_style(doc, "start", icon_abgr="ff00ff00")
    _kml_style(doc, "waypoint", icon_abgr="ff00ffff")
    _kml_style(doc, "truth", icon_abgr="ffff00ff")
    seq = [(prof.home.lon, prof.home.lat, prof.takeoff_alt_m), *((p.lon, p.lat, p.alt_m) for p in prof.points)]
    span = None if path.times_ns is None else (int(path.times_ns[0]), int(path.times_ns[-1]))
    pm = _kml_placemark(doc, "Flight path", "path", f"{len(prof.points)} waypoints, {_height_text(prof)}",
                        span_ns=span)
    ls = ET.SubElement(pm, f"{{{KML_NS}}}LineString")
    ET.SubElement(ls, f"{{{KML_NS}}}tessellate").text = "1"
    ET.SubElement(ls, f"{{{KML_NS}}}altitudeMode").text = mode
    ET.SubElement(ls, f"{{{KML_NS}}}coordinates").text = _kml_coords(*zip(*seq, strict=True))  # type: ignore[arg-type]

    folder = ET.SubElement(doc, f"{{{KML_NS}}}Folder")
    ET.SubElement(folder, f"{{{KML_NS}}}name").text = "Waypoints"
    for p in prof.points:
        wp = _kml_placemark(folder, f"{p.kind} {p.cell[0]},{p.cell[1]}", "waypoint", when_ns=p.time_ns)
        _kml_point(wp, p.lon, p.lat, p.alt_m, mode)

    if path.area_lon_lat is not None:
        pm = _kml_placemark(doc, "Search area", "area")
        poly = ET.SubElement(pm, f"{{{KML_NS}}}Polygon")
        ET.SubElement(poly, f"{{{KML_NS}}}altitudeMode").text = "clampToGround"
        outer = ET.SubElement(poly, f"{{{KML_NS}}}outerBoundaryIs")
        ring = ET.SubElement(outer, f"{{{KML_NS}}}LinearRing")
        ET.SubElement(ring, f"{{{KML_NS}}}coordinates").text = _kml_coords(
            path.area_lon_lat[:, 0], path.area_lon_lat[:, 1], 0.0)
    launch = f"Launch {path.start_name}" if path.start_name else "Launch"
    pm = _kml_placemark(doc, launch, "start", f"launch cell ({prof.home.cell[0]}, {prof.home.cell[1]}), "
                        + (f"ground {prof.home.alt_m:.1f} m AMSL" if prof.terrain_known else "ground level unknown"))
    _kml_point(pm, prof.home.lon, prof.home.lat, prof.home.alt_m if prof.terrain_known else 0.0,
               mode if prof.terrain_known else "clampToGround")
    if opts.include_truth and path.target_lon_lat is not None:
        pm = _kml_placemark(doc, TRUTH_NAME, "truth", TRUTH_DESCRIPTION)
        _kml_point(pm, path.target_lon_lat[0], path.target_lon_lat[1], 0.0, "clampToGround")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# --- GPX -----------------------------------------------------------------------------------
def _iso(ns: int) -> str:
    """ISO 8601 UTC text of ns since the Unix epoch (GPX ``time``, KML ``when``)."""
    return datetime.fromtimestamp(ns // 1_000_000_000, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S") + \
        f".{(ns % 1_000_000_000) // 1000:06d}Z"


def gpx_text(path: FlightPath, opts: PlanOptions | None = None) -> str:
    """A GPX 1.1 document: the launch waypoint, one track of the cells with AMSL ``ele`` and times."""
    opts = validate_options(opts or PlanOptions())
    prof = path_profile(path, opts)
    ET.register_namespace("", GPX_NS)
    root = ET.Element(f"{{{GPX_NS}}}gpx", version="1.1", creator="missionlog")
    meta = ET.SubElement(root, f"{{{GPX_NS}}}metadata")
    ET.SubElement(meta, f"{{{GPX_NS}}}name").text = path.name
    ET.SubElement(meta, f"{{{GPX_NS}}}desc").text = (path.description + "; " if path.description else "") + _height_text(prof)
    if path.times_ns is not None:
        ET.SubElement(meta, f"{{{GPX_NS}}}time").text = _iso(int(path.times_ns[0]))

    def wpt(tag: str, parent: ET.Element, lon: float, lat: float, ele: float | None, t: int | None,
            name: str, desc: str = "") -> ET.Element:
        """A GPX point (wpt or trkpt): ele, time, name, desc in the schema's order."""
        el = ET.SubElement(parent, f"{{{GPX_NS}}}{tag}", lat=f"{lat:.8f}", lon=f"{lon:.8f}")
        if ele is not None:
            ET.SubElement(el, f"{{{GPX_NS}}}ele").text = f"{ele:.3f}"
        if t is not None:
            ET.SubElement(el, f"{{{GPX_NS}}}time").text = _iso(int(t))
        ET.SubElement(el, f"{{{GPX_NS}}}name").text = name
        if desc:
            ET.SubElement(el, f"{{{GPX_NS}}}desc").text = desc
        return el

    home = prof.home
    wpt("wpt", root, home.lon, home.lat, home.alt_m if prof.terrain_known else None, None,
        f"Launch {path.start_name}" if path.start_name else "Launch", "launch point, on the ground")
    if opts.include_truth and path.target_lon_lat is not None:
        wpt("wpt", root, path.target_lon_lat[0], path.target_lon_lat[1], None, None, TRUTH_NAME, TRUTH_DESCRIPTION)
    trk = ET.SubElement(root, f"{{{GPX_NS}}}trk")
    ET.SubElement(trk, f"{{{GPX_NS}}}name").text = path.name
    seg = ET.SubElement(trk, f"{{{GPX_NS}}}trkseg")
    for i, (lon, lat) in enumerate(zip(path.lon_deg, path.lat_deg, strict=True)):
        cell = (int(path.cells[i, 0]), int(path.cells[i, 1]))
        t = None if path.times_ns is None else int(path.times_ns[i])
        # the cell waypoint's altitude: its terrain + agl, metres above mean sea level
        ele = float(path.elevation_m[cell]) + prof.agl_m if prof.terrain_known and path.elevation_m is not None else None
        wpt("trkpt", seg, float(lon), float(lat), ele, t, f"cell {cell[0]},{cell[1]}")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def render_flightplan(path: FlightPath, fmt: str, opts: PlanOptions | None = None) -> str:
    """The flight plan's file text in format ``fmt`` (plan, kml, gpx or caltopo: a CalTopo GeoJSON)."""
    return renderer(FLIGHTPLAN_FORMATS, validate_format(fmt), "format")(path, opts)


def write_flight_path(path: FlightPath, out_path: str | Path, fmt: str, opts: PlanOptions | None = None) -> Path:
    """Render ``path`` and write it atomically to ``out_path`` (temporary file, then rename)."""
    text = render_flightplan(path, fmt, opts)
    out = Path(out_path)
    write_atomic(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return out


# --- from a recording ----------------------------------------------------------------------


def grid_of(start: MissionStart) -> Grid:
    """The ``fusion.grid.Grid`` described by ``/mission/start``."""
    g = start.grid
    return Grid(rows=g.rows, cols=g.cols, cell_size_m=g.cell_size_m, origin_east_m=g.origin_east_m,
                origin_north_m=g.origin_north_m, crs=g.crs, row_0_is=g.row_0_is)


def _cell_times(start: MissionStart, n: int) -> np.ndarray:
    """Mission-clock time at each path cell: the launch at step 0, cell k reached at the end of step k-1."""
    from missionlog.log.writer import step_time_ns

    return np.array([step_time_ns(start.start_ns, start.step_seconds, k) for k in range(n)], dtype=np.int64)


def read_flight_path(mcap_path: str | Path, *, planned: bool = False, merge_straight: bool = False,
                     scenario: str | Path | None = None) -> FlightPath:
    """The flown path (launch cell + ``/uas/observation`` cells) or, with ``planned``, the cells
    the planner chose (``/planner/step``: its cell moved by its action, clamped to the grid); the
    terrain from the recording's scenario (installed, given or attached)."""
    from missionlog.readback.scenario import scenario_for_recording

    path = Path(mcap_path)
    if not path.is_file():
        raise InputError(f"recording: {str(path)!r} does not exist")
    start: MissionStart | None = None
    target: tuple[float, float] | None = None
    cells: list[tuple[int, int]] = []
    wanted = [topics.MISSION_START, topics.SIM_TRUTH, topics.PLANNER_STEP if planned else topics.UAS_OBSERVATION]
    for env in Recording(path).messages(wanted, truth=True):  # the target, named as simulated
        msg = env.message
        if isinstance(msg, MissionStart):
            start = msg
            cells.append((msg.start_row, msg.start_col))
        elif isinstance(msg, SimTruth):
            target = (float(msg.target_row), float(msg.target_col))
        elif isinstance(msg, UasObservation):
            cells.append((msg.robot_row, msg.robot_col))
        elif isinstance(msg, PlannerStep) and start is not None:
            dr, dc = (int(d) for d in ACTION_DELTAS[msg.action])
            r = min(max(msg.robot_row + dr, 0), start.grid.rows - 1)
            c = min(max(msg.robot_col + dc, 0), start.grid.cols - 1)
            cells.append((r, c))
    if start is None:
        raise RecordingError(f"{path}: no {topics.MISSION_START} message")
    elevation, problem = None, ""
    try:
        elevation = scenario_for_recording(start, scenario, recording=path).elevation_m
    except (InputError, RecordingError) as exc:
        problem = str(exc)  # only terrain-relative output needs the scenario: say why it is missing
    where = start.start_name or f"({start.start_row}, {start.start_col})"
    kind = "planned" if planned else "flown"
    return build_flight_path(
        grid_of(start), cells, name=f"{start.planner} from {where} ({kind})", times_ns=_cell_times(start, len(cells)),
        target_cell=target, merge_straight=merge_straight, elevation_m=elevation, start_name=start.start_name,
        extra={**({"scenario_problem": problem} if problem else {}), "clock": start.clock},
        description=(f"missionlog {kind} path of {path.name}: scenario {start.scenario_name}, planner {start.planner} "
                     f"({start.preset}), seed {start.seed}, {len(cells) - 1} moves"),
    )


def write_flightplan(mcap_path: str | Path, out_path: str | Path, fmt: str, opts: PlanOptions | None = None, *,
                     planned: bool = False, merge_straight: bool = False,
                     scenario: str | Path | None = None) -> PlanReport:
    """Write the recording's flown (or planned) path as a ``plan``/``kml``/``gpx`` file, atomically."""
    validate_format(fmt)
    opts = validate_options(opts or PlanOptions())
    path = read_flight_path(mcap_path, planned=planned, merge_straight=merge_straight, scenario=scenario)
    report = plan_report(path, opts)
    write_flight_path(path, out_path, fmt, opts)
    return report
