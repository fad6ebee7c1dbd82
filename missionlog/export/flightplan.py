"""Flight plans from a mission log: QGroundControl ``.plan``, KML and GPX with real lon/lat.

The path is the sequence of grid cells the UAS flew (or that the planner chose, ``planned``),
read from the MCAP log; each cell becomes one waypoint at its centre (``fusion.grid.Grid``
reference point), at a fixed altitude above the launch point. Consecutive repeats of a cell
("stay" actions) are dropped; interior cells of straight runs can be dropped too
(``merge_straight``), which keeps the flown geometry with fewer waypoints.

Formats:
- ``plan``: QGroundControl Plan file (JSON, ``fileType`` "Plan", ``version`` 1, mission version 2):
  takeoff (MAV_CMD_NAV_TAKEOFF = 22), one MAV_CMD_NAV_WAYPOINT (16) a cell, then
  MAV_CMD_NAV_RETURN_TO_LAUNCH (20); the search area as an inclusion geofence polygon.
- ``kml``: a Document with the path as a LineString and Placemarks for start and target.
- ``gpx``: GPX 1.1 with one track (one segment) and waypoints for start and target.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from fusion.grid import Grid
from missionlog import topics
from missionlog.errors import InputError, RecordingError
from missionlog.files import write_atomic
from missionlog.log import iter_mission
from missionlog.schemas import MissionStart, PlannerStep, SimTruth, UasObservation
from planner.model import ACTION_DELTAS

FlightPlanFormat = Literal["plan", "kml", "gpx"]
FORMATS: tuple[str, ...] = get_args(FlightPlanFormat)

# MAVLink constants used by the .plan writer (MAV_CMD, MAV_FRAME, MAV_AUTOPILOT, MAV_TYPE).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
QGC_ALTITUDE_MODE_RELATIVE = 1  # QGC "AltitudeMode"/"globalPlanAltitudeMode": relative to home

KML_NS = "http://www.opengis.net/kml/2.2"
GPX_NS = "http://www.topografix.com/GPX/1/1"
MAX_ALTITUDE_M = 10_000.0


@dataclass(frozen=True)
class FlightPath:
    """A path over the grid in flight order: cells (n, 2) int (row, col) and their WGS84 centres."""

    name: str
    cells: np.ndarray  # (n, 2) int64, (row, col)
    lon_deg: np.ndarray  # (n,)
    lat_deg: np.ndarray  # (n,)
    times_ns: np.ndarray | None = None  # (n,) log time of each cell (ns since the Unix epoch), if known
    target_lon_lat: tuple[float, float] | None = None  # simulated target, when the log has one
    area_lon_lat: np.ndarray | None = None  # (k, 2) closed outline of the search area, lon/lat
    description: str = ""
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def n_waypoints(self) -> int:
        """Number of path cells (waypoints of the flight plan)."""
        return int(self.cells.shape[0])


def validate_altitude(altitude_m: float) -> float:
    """The flight altitude above launch in metres; InputError unless finite, > 0 and sane."""
    try:
        alt = float(altitude_m)
    except (TypeError, ValueError):
        raise InputError(f"altitude_m: {altitude_m!r} is not a number") from None
    if not math.isfinite(alt) or alt <= 0 or alt > MAX_ALTITUDE_M:
        raise InputError(f"altitude_m: must be finite, > 0 and <= {MAX_ALTITUDE_M:g} m (got {altitude_m!r})")
    return alt


def validate_format(fmt: str) -> FlightPlanFormat:
    """``fmt`` as a FlightPlanFormat; InputError naming the choices otherwise."""
    if fmt not in FORMATS:
        raise InputError(f"format: {fmt!r} is not one of {', '.join(FORMATS)}")
    return fmt  # type: ignore[return-value]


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
    # A point is interior to a straight run when the leg into it and the leg out of it are parallel
    # and point the same way (cross product 0, dot product > 0).
    a, b = step[:-1], step[1:]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    interior = (cross == 0) & (dot > 0)
    keep = np.ones(idx.size, dtype=bool)
    keep[1:-1] = ~interior
    return idx[keep]


def area_outline_lonlat(grid: Grid) -> np.ndarray:
    """(k, 2) lon/lat of the grid's outer boundary, closed, densified along each edge (one point a cell)."""
    r0, c0, r1, c1 = grid.bounds_cells()
    top = np.column_stack([np.full(grid.cols + 1, r0), np.linspace(c0, c1, grid.cols + 1)])
    right = np.column_stack([np.linspace(r0, r1, grid.rows + 1), np.full(grid.rows + 1, c1)])[1:]
    bottom = np.column_stack([np.full(grid.cols + 1, r1), np.linspace(c1, c0, grid.cols + 1)])[1:]
    left = np.column_stack([np.linspace(r1, r0, grid.rows + 1), np.full(grid.rows + 1, c0)])[1:]
    rc = np.vstack([top, right, bottom, left])
    lon, lat = grid.cell_to_lonlat(rc[:, 0], rc[:, 1])
    return np.column_stack([np.atleast_1d(lon), np.atleast_1d(lat)])


def build_flight_path(
    grid: Grid,
    cells: Sequence[Sequence[int]] | np.ndarray,
    *,
    name: str = "missionlog flight",
    times_ns: Sequence[int] | np.ndarray | None = None,
    target_cell: tuple[float, float] | None = None,
    merge_straight: bool = False,
    description: str = "",
) -> FlightPath:
    """A FlightPath over ``grid`` from cells in flight order; repeats dropped, straight runs merged on request."""
    arr = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if arr.shape[0] == 0:
        raise InputError("cells: the path has no cells")
    bad = (arr[:, 0] < 0) | (arr[:, 0] >= grid.rows) | (arr[:, 1] < 0) | (arr[:, 1] >= grid.cols)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"cells[{i}]: cell {tuple(int(v) for v in arr[i])} is outside the {grid.rows} x {grid.cols} grid")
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
        name=name,
        cells=kept,
        lon_deg=np.atleast_1d(np.asarray(lon, dtype=float)),
        lat_deg=np.atleast_1d(np.asarray(lat, dtype=float)),
        times_ns=t,
        target_lon_lat=target,
        area_lon_lat=area_outline_lonlat(grid),
        description=description,
    )


# --- QGroundControl .plan --------------------------------------------------------------------
def _simple_item(jump_id: int, command: int, frame: int, params: list[float | None], altitude_m: float | None) -> dict:
    """One QGC ``SimpleItem`` (a MAVLink MISSION_ITEM); params are p1..p4, lat, lon, alt."""
    item: dict = {
        "autoContinue": True,
        "command": command,
        "doJumpId": jump_id,
        "frame": frame,
        "params": params,
        "type": "SimpleItem",
    }
    if altitude_m is not None:
        item["AMSLAltAboveTerrain"] = None
        item["Altitude"] = altitude_m
        item["AltitudeMode"] = QGC_ALTITUDE_MODE_RELATIVE
    return item


def plan_document(
    path: FlightPath,
    *,
    altitude_m: float = 60.0,
    cruise_speed_m_s: float = 15.0,
    hover_speed_m_s: float = 5.0,
) -> dict:
    """The QGroundControl Plan file (a JSON-ready dict): takeoff, one waypoint a cell, return to launch."""
    alt = validate_altitude(altitude_m)
    lat0, lon0 = float(path.lat_deg[0]), float(path.lon_deg[0])
    items = [_simple_item(1, MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0, 0, 0, None, lat0, lon0, alt], alt)]
    for lat, lon in zip(path.lat_deg, path.lon_deg, strict=True):
        # p1 hold time s, p2 acceptance radius m, p3 pass radius m, p4 yaw (None = unchanged)
        items.append(
            _simple_item(
                len(items) + 1,
                MAV_CMD_NAV_WAYPOINT,
                MAV_FRAME_GLOBAL_RELATIVE_ALT,
                [0, 0, 0, None, float(lat), float(lon), alt],
                alt,
            )
        )
    items.append(_simple_item(len(items) + 1, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION, [0, 0, 0, 0, 0, 0, 0], None))
    polygons = []
    if path.area_lon_lat is not None:
        ring = path.area_lon_lat
        if ring.shape[0] > 1 and np.allclose(ring[0], ring[-1]):
            ring = ring[:-1]  # QGC polygons are implicitly closed
        polygons.append(
            {"inclusion": True, "polygon": [[float(la), float(lo)] for lo, la in ring], "version": 1}
        )
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_PX4,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": cruise_speed_m_s,
            "hoverSpeed": hover_speed_m_s,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "items": items,
            "plannedHomePosition": [lat0, lon0, 0],
        },
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def plan_text(path: FlightPath, *, altitude_m: float = 60.0) -> str:
    """The ``.plan`` file's text (indented JSON, no NaN)."""
    return json.dumps(plan_document(path, altitude_m=altitude_m), indent=4, allow_nan=False) + "\n"


# --- KML -----------------------------------------------------------------------------------
def _kml_coords(lon: Sequence[float], lat: Sequence[float], alt: float) -> str:
    """KML ``coordinates`` text: lon,lat,alt tuples separated by spaces."""
    return " ".join(f"{float(lo):.8f},{float(la):.8f},{alt:g}" for lo, la in zip(lon, lat, strict=True))


def _kml_placemark(parent: ET.Element, name: str, style: str, description: str = "") -> ET.Element:
    """A named Placemark with a style reference under ``parent``."""
    pm = ET.SubElement(parent, f"{{{KML_NS}}}Placemark")
    ET.SubElement(pm, f"{{{KML_NS}}}name").text = name
    if description:
        ET.SubElement(pm, f"{{{KML_NS}}}description").text = description
    ET.SubElement(pm, f"{{{KML_NS}}}styleUrl").text = f"#{style}"
    return pm


def _kml_style(doc: ET.Element, style_id: str, *, line_abgr: str | None = None, icon_abgr: str | None = None) -> None:
    """A shared Style (line and/or icon colour, KML aabbggrr) in the document."""
    st = ET.SubElement(doc, f"{{{KML_NS}}}Style", id=style_id)
    if line_abgr is not None:
        ls = ET.SubElement(st, f"{{{KML_NS}}}LineStyle")
        ET.SubElement(ls, f"{{{KML_NS}}}color").text = line_abgr
        ET.SubElement(ls, f"{{{KML_NS}}}width").text = "3"
        ps = ET.SubElement(st, f"{{{KML_NS}}}PolyStyle")
        ET.SubElement(ps, f"{{{KML_NS}}}fill").text = "0"
    if icon_abgr is not None:
        ic = ET.SubElement(st, f"{{{KML_NS}}}IconStyle")
        ET.SubElement(ic, f"{{{KML_NS}}}color").text = icon_abgr


def kml_text(path: FlightPath, *, altitude_m: float = 60.0) -> str:
    """A KML 2.2 document: the path as a LineString, the search area, start and target Placemarks."""
    alt = validate_altitude(altitude_m)
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = ET.SubElement(root, f"{{{KML_NS}}}Document")
    ET.SubElement(doc, f"{{{KML_NS}}}name").text = path.name
    if path.description:
        ET.SubElement(doc, f"{{{KML_NS}}}description").text = path.description
    _kml_style(doc, "path", line_abgr="ff0000ff")
    _kml_style(doc, "area", line_abgr="ffffffff")
    _kml_style(doc, "start", icon_abgr="ff00ff00")
    _kml_style(doc, "target", icon_abgr="ff0000ff")

    pm = _kml_placemark(doc, "Flight path", "path", f"{path.n_waypoints} waypoints at {alt:g} m above launch")
    ls = ET.SubElement(pm, f"{{{KML_NS}}}LineString")
    ET.SubElement(ls, f"{{{KML_NS}}}tessellate").text = "1"
    ET.SubElement(ls, f"{{{KML_NS}}}altitudeMode").text = "relativeToGround"
    ET.SubElement(ls, f"{{{KML_NS}}}coordinates").text = _kml_coords(path.lon_deg, path.lat_deg, alt)

    if path.area_lon_lat is not None:
        pm = _kml_placemark(doc, "Search area", "area")
        poly = ET.SubElement(pm, f"{{{KML_NS}}}Polygon")
        outer = ET.SubElement(poly, f"{{{KML_NS}}}outerBoundaryIs")
        ring = ET.SubElement(outer, f"{{{KML_NS}}}LinearRing")
        ET.SubElement(ring, f"{{{KML_NS}}}coordinates").text = _kml_coords(
            path.area_lon_lat[:, 0], path.area_lon_lat[:, 1], 0.0
        )

    pm = _kml_placemark(doc, "Start", "start", f"launch cell ({int(path.cells[0, 0])}, {int(path.cells[0, 1])})")
    pt = ET.SubElement(pm, f"{{{KML_NS}}}Point")
    ET.SubElement(pt, f"{{{KML_NS}}}coordinates").text = _kml_coords(path.lon_deg[:1], path.lat_deg[:1], 0.0)
    if path.target_lon_lat is not None:
        pm = _kml_placemark(doc, "Target", "target", "simulated target position")
        pt = ET.SubElement(pm, f"{{{KML_NS}}}Point")
        tlon, tlat = path.target_lon_lat
        ET.SubElement(pt, f"{{{KML_NS}}}coordinates").text = _kml_coords([tlon], [tlat], 0.0)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# --- GPX -----------------------------------------------------------------------------------
def _iso(ns: int) -> str:
    """ISO 8601 UTC text of ns since the Unix epoch (GPX ``time``)."""
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def gpx_text(path: FlightPath, *, altitude_m: float = 60.0) -> str:
    """A GPX 1.1 document: one track of the path (with times when known), start and target waypoints."""
    alt = validate_altitude(altitude_m)
    ET.register_namespace("", GPX_NS)
    root = ET.Element(f"{{{GPX_NS}}}gpx", version="1.1", creator="missionlog")
    meta = ET.SubElement(root, f"{{{GPX_NS}}}metadata")
    ET.SubElement(meta, f"{{{GPX_NS}}}name").text = path.name
    if path.description:
        ET.SubElement(meta, f"{{{GPX_NS}}}desc").text = path.description

    def wpt(tag: str, lon: float, lat: float, name: str, ele: float) -> ET.Element:
        """A GPX point element (``wpt``) with elevation and name."""
        el = ET.SubElement(root, f"{{{GPX_NS}}}{tag}", lat=f"{lat:.8f}", lon=f"{lon:.8f}")
        ET.SubElement(el, f"{{{GPX_NS}}}ele").text = f"{ele:g}"
        ET.SubElement(el, f"{{{GPX_NS}}}name").text = name
        return el

    wpt("wpt", float(path.lon_deg[0]), float(path.lat_deg[0]), "Start", 0.0)
    if path.target_lon_lat is not None:
        wpt("wpt", path.target_lon_lat[0], path.target_lon_lat[1], "Target", 0.0)
    trk = ET.SubElement(root, f"{{{GPX_NS}}}trk")
    ET.SubElement(trk, f"{{{GPX_NS}}}name").text = path.name
    seg = ET.SubElement(trk, f"{{{GPX_NS}}}trkseg")
    for i, (lon, lat) in enumerate(zip(path.lon_deg, path.lat_deg, strict=True)):
        pt = ET.SubElement(seg, f"{{{GPX_NS}}}trkpt", lat=f"{float(lat):.8f}", lon=f"{float(lon):.8f}")
        ET.SubElement(pt, f"{{{GPX_NS}}}ele").text = f"{alt:g}"
        if path.times_ns is not None:
            ET.SubElement(pt, f"{{{GPX_NS}}}time").text = _iso(int(path.times_ns[i]))
        ET.SubElement(pt, f"{{{GPX_NS}}}name").text = f"cell {int(path.cells[i, 0])},{int(path.cells[i, 1])}"
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def render_flightplan(path: FlightPath, fmt: str, *, altitude_m: float = 60.0) -> str:
    """The flight plan's file text in format ``fmt`` (plan, kml or gpx)."""
    kind = validate_format(fmt)
    if kind == "plan":
        return plan_text(path, altitude_m=altitude_m)
    if kind == "kml":
        return kml_text(path, altitude_m=altitude_m)
    return gpx_text(path, altitude_m=altitude_m)


def write_flight_path(path: FlightPath, out_path: str | Path, fmt: str, *, altitude_m: float = 60.0) -> Path:
    """Render ``path`` and write it atomically to ``out_path`` (temporary file, then rename)."""
    text = render_flightplan(path, fmt, altitude_m=altitude_m)
    out = Path(out_path)
    write_atomic(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return out


# --- from a recording ----------------------------------------------------------------------


def grid_of(start: MissionStart) -> Grid:
    """The ``fusion.grid.Grid`` described by ``/mission/start``."""
    g = start.grid
    return Grid(rows=g.rows, cols=g.cols, cell_size_m=g.cell_size_m, origin_east_m=g.origin_east_m,
                origin_north_m=g.origin_north_m, crs=g.crs, row_0_is=g.row_0_is)


def read_flight_path(mcap_path: str | Path, *, planned: bool = False, merge_straight: bool = False) -> FlightPath:
    """The flown path (launch cell + ``/uas/observation`` cells) or, with ``planned``, the cells
    the planner chose (``/planner/step``: its cell moved by its action, clamped to the grid)."""
    path = Path(mcap_path)
    if not path.is_file():
        raise InputError(f"recording: {str(path)!r} does not exist")
    start: MissionStart | None = None
    target: tuple[float, float] | None = None
    cells: list[tuple[int, int]] = []
    times: list[int] = []
    wanted = [topics.MISSION_START, topics.SIM_TRUTH, topics.PLANNER_STEP if planned else topics.UAS_OBSERVATION]
    for env in iter_mission(path, topics=wanted):
        msg = env.message
        if isinstance(msg, MissionStart):
            start = msg
            cells.append((msg.start_row, msg.start_col))
            times.append(env.log_time_ns)
        elif isinstance(msg, SimTruth):
            target = (float(msg.target_row), float(msg.target_col))
        elif isinstance(msg, UasObservation):
            cells.append((msg.robot_row, msg.robot_col))
            times.append(env.log_time_ns)
        elif isinstance(msg, PlannerStep) and start is not None:
            dr, dc = (int(d) for d in ACTION_DELTAS[msg.action])
            r = min(max(msg.robot_row + dr, 0), start.grid.rows - 1)
            c = min(max(msg.robot_col + dc, 0), start.grid.cols - 1)
            cells.append((r, c))
            times.append(env.log_time_ns)
    if start is None:
        raise RecordingError(f"{path}: no {topics.MISSION_START} message")
    where = start.start_name or f"({start.start_row}, {start.start_col})"
    kind = "planned" if planned else "flown"
    return build_flight_path(
        grid_of(start),
        cells,
        name=f"{start.planner} from {where} ({kind})",
        times_ns=times,
        target_cell=target,
        merge_straight=merge_straight,
        description=(
            f"missionlog {kind} path of {path.name}: scenario {start.scenario_name}, planner {start.planner} "
            f"({start.preset}), seed {start.seed}, {len(cells) - 1} moves"
        ),
    )


def write_flightplan(
    mcap_path: str | Path,
    out_path: str | Path,
    fmt: str,
    *,
    altitude_m: float = 60.0,
    planned: bool = False,
    merge_straight: bool = False,
) -> FlightPath:
    """Write the recording's flown (or planned) path as a ``plan``/``kml``/``gpx`` file, atomically."""
    validate_format(fmt)
    validate_altitude(altitude_m)
    path = read_flight_path(mcap_path, planned=planned, merge_straight=merge_straight)
    write_flight_path(path, out_path, fmt, altitude_m=altitude_m)
    return path
