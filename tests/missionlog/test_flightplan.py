"""Flight plans: .plan/KML/GPX read back with real parsers, coordinates checked against the grid."""

from __future__ import annotations

import json
import warnings
import xml.etree.ElementTree as ET

import gpxpy
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Transformer

from fusion.grid import Grid
from missionlog.errors import InputError
from missionlog.export import flightplan as fp

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # fastkml warns that lxml is missing (pretty print only)
    import fastkml

GRID = Grid(rows=6, cols=8, cell_size_m=100.0, origin_east_m=-11728503.8199, origin_north_m=4859535.223)
PATH_CELLS = [(2, 1), (2, 2), (2, 2), (2, 3), (3, 3), (4, 3), (4, 2)]
KML = "{http://www.opengis.net/kml/2.2}"


def _lonlat(row: float, col: float) -> tuple[float, float]:
    """Independent lon/lat of a cell centre: the affine map by hand, then pyproj EPSG:3857 -> 4326."""
    east = -11728503.8199 + 100.0 * col
    north = 4859535.223 - 100.0 * row
    lon, lat = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True).transform(east, north)
    return float(lon), float(lat)


def _path(**kw) -> fp.FlightPath:
    return fp.build_flight_path(GRID, PATH_CELLS, name="test", target_cell=(4, 5), **kw)


def test_dedupe_drops_stays_only() -> None:
    idx = fp.dedupe_cells(np.array(PATH_CELLS))
    assert idx.tolist() == [0, 1, 3, 4, 5, 6]


def test_merge_straight_keeps_corners() -> None:
    idx = fp.merge_straight_runs(np.array(PATH_CELLS))
    # (2,1)->(2,3) east, corner at (2,3), (2,3)->(4,3) south, corner at (4,3), then west to (4,2)
    assert np.array(PATH_CELLS)[idx].tolist() == [[2, 1], [2, 3], [4, 3], [4, 2]]


def test_merge_straight_keeps_reversal() -> None:
    cells = np.array([(0, 0), (0, 1), (0, 2), (0, 1), (0, 0)])
    assert cells[fp.merge_straight_runs(cells)].tolist() == [[0, 0], [0, 2], [0, 0]]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)]), min_size=0, max_size=40))
def test_merge_straight_reconstructs_path(moves: list[tuple[int, int]]) -> None:
    """Property: re-expanding the merged waypoints along straight legs gives the deduplicated path."""
    cells = np.cumsum(np.array([(0, 0), *moves]), axis=0)
    dedup = cells[fp.dedupe_cells(cells)]
    merged = cells[fp.merge_straight_runs(cells)]
    expanded = [merged[0]]
    for a, b in zip(merged[:-1], merged[1:], strict=True):
        d = b - a
        n = int(np.abs(d).sum())
        assert (d == 0).any()  # every leg is axis-aligned
        for k in range(1, n + 1):
            expanded.append(a + d // n * k)
    assert np.array(expanded).tolist() == dedup.tolist()


def test_build_path_coordinates_match_grid() -> None:
    path = _path()
    assert path.cells.tolist() == [[2, 1], [2, 2], [2, 3], [3, 3], [4, 3], [4, 2]]
    for (r, c), lon, lat in zip(path.cells, path.lon_deg, path.lat_deg, strict=True):
        elon, elat = _lonlat(r, c)
        assert lon == pytest.approx(elon, abs=1e-9)
        assert lat == pytest.approx(elat, abs=1e-9)
    assert path.target_lon_lat == pytest.approx(_lonlat(4, 5), abs=1e-9)
    # outline: closed ring through the outer corners of the grid
    assert np.allclose(path.area_lon_lat[0], path.area_lon_lat[-1])
    assert path.area_lon_lat[0] == pytest.approx(_lonlat(-0.5, -0.5), abs=1e-9)


def test_build_path_rejects_bad_input() -> None:
    with pytest.raises(InputError, match=r"^cells\[1\]"):
        fp.build_flight_path(GRID, [(0, 0), (6, 0)])
    with pytest.raises(InputError, match=r"^cells"):
        fp.build_flight_path(GRID, [])
    with pytest.raises(InputError, match=r"^times_ns"):
        fp.build_flight_path(GRID, [(0, 0), (0, 1)], times_ns=[1])


@pytest.mark.parametrize("alt", [0.0, -5.0, float("nan"), float("inf"), 1e6, "high"])
def test_bad_altitude(alt: object) -> None:
    with pytest.raises(InputError, match=r"^altitude_m"):
        fp.render_flightplan(_path(), "plan", altitude_m=alt)  # type: ignore[arg-type]


def test_bad_format() -> None:
    with pytest.raises(InputError, match=r"^format"):
        fp.render_flightplan(_path(), "kmz")


def _check_plan_schema(doc: dict) -> None:
    """Structure of a QGroundControl Plan file (dev guide, 'Plan File Format')."""
    assert set(doc) == {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["groundStation"] == "QGroundControl"
    mission = doc["mission"]
    for key, typ in [("version", int), ("firmwareType", int), ("vehicleType", int), ("cruiseSpeed", float),
                     ("hoverSpeed", float), ("items", list), ("plannedHomePosition", list),
                     ("globalPlanAltitudeMode", int)]:
        assert isinstance(mission[key], typ), key
    assert mission["version"] == 2
    assert len(mission["plannedHomePosition"]) == 3
    for i, item in enumerate(mission["items"]):
        assert item["type"] == "SimpleItem"
        assert item["doJumpId"] == i + 1
        assert isinstance(item["command"], int) and isinstance(item["frame"], int)
        assert item["autoContinue"] is True
        assert len(item["params"]) == 7
        assert all(p is None or isinstance(p, (int, float)) for p in item["params"])
    assert doc["geoFence"]["version"] == 2 and doc["geoFence"]["circles"] == []
    for poly in doc["geoFence"]["polygons"]:
        assert poly["inclusion"] is True and poly["version"] == 1
        assert all(len(p) == 2 for p in poly["polygon"])
    assert doc["rallyPoints"] == {"points": [], "version": 2}


def test_plan_round_trip(tmp_path) -> None:
    path = _path()
    out = fp.write_flight_path(path, tmp_path / "f.plan", "plan", altitude_m=45.0)
    doc = json.loads(out.read_text())
    _check_plan_schema(doc)
    items = doc["mission"]["items"]
    assert [it["command"] for it in items] == [22] + [16] * 6 + [20]
    assert [it["frame"] for it in items] == [3] * 7 + [2]
    lat0, lon0 = _lonlat(2, 1)[1], _lonlat(2, 1)[0]
    assert doc["mission"]["plannedHomePosition"] == pytest.approx([lat0, lon0, 0])
    assert items[0]["params"][4:] == pytest.approx([lat0, lon0, 45.0])
    for it, (r, c) in zip(items[1:-1], path.cells, strict=True):
        lon, lat = _lonlat(r, c)
        assert it["params"][4] == pytest.approx(lat, abs=1e-9)
        assert it["params"][5] == pytest.approx(lon, abs=1e-9)
        assert it["params"][6] == 45.0 and it["Altitude"] == 45.0 and it["AltitudeMode"] == 1
    fence = doc["geoFence"]["polygons"][0]["polygon"]
    lats = [p[0] for p in fence]
    lons = [p[1] for p in fence]
    assert min(lats) == pytest.approx(_lonlat(5.5, 0)[1], abs=1e-9)
    assert max(lons) == pytest.approx(_lonlat(0, 7.5)[0], abs=1e-9)
    assert not list(tmp_path.glob(".f.plan*"))  # no temporary left behind


def test_kml_round_trip_fastkml_and_etree(tmp_path) -> None:
    path = _path()
    out = fp.write_flight_path(path, tmp_path / "f.kml", "kml", altitude_m=60.0)
    text = out.read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = fastkml.KML.from_string(text.encode())
    doc = next(iter(k.features))
    marks = {pm.name: pm for pm in doc.features}
    assert set(marks) == {"Flight path", "Search area", "Start", "Target"}
    coords = np.array(marks["Flight path"].geometry.coords)
    assert coords.shape == (6, 3)
    for (lon, lat, alt), (r, c) in zip(coords, path.cells, strict=True):
        assert (lon, lat) == pytest.approx(_lonlat(r, c), abs=1e-7)
        assert alt == 60.0
    assert marks["Target"].geometry.coords[0][:2] == pytest.approx(_lonlat(4, 5), abs=1e-7)
    assert marks["Start"].geometry.coords[0][:2] == pytest.approx(_lonlat(2, 1), abs=1e-7)
    root = ET.fromstring(text)
    assert root.find(f"{KML}Document/{KML}Placemark/{KML}LineString/{KML}altitudeMode").text == "relativeToGround"


def test_gpx_round_trip_gpxpy(tmp_path) -> None:
    t0 = 1_700_000_000_000_000_000
    times = [t0 + i * 2_000_000_000 for i in range(len(PATH_CELLS))]
    path = _path(times_ns=times)
    out = fp.write_flight_path(path, tmp_path / "f.gpx", "gpx", altitude_m=30.0)
    g = gpxpy.parse(out.read_text())
    assert len(g.tracks) == 1 and len(g.tracks[0].segments) == 1
    pts = g.tracks[0].segments[0].points
    assert len(pts) == 6
    kept_times = [times[i] for i in [0, 1, 3, 4, 5, 6]]
    for p, (r, c), t in zip(pts, path.cells, kept_times, strict=True):
        lon, lat = _lonlat(r, c)
        assert p.longitude == pytest.approx(lon, abs=1e-7)
        assert p.latitude == pytest.approx(lat, abs=1e-7)
        assert p.elevation == 30.0
        assert p.time.timestamp() == pytest.approx(t / 1e9, abs=1e-6)
    names = {w.name: w for w in g.waypoints}
    assert set(names) == {"Start", "Target"}
    assert (names["Target"].longitude, names["Target"].latitude) == pytest.approx(_lonlat(4, 5), abs=1e-7)
    # ~100 m legs (Web Mercator cells are 100 m in projected units, ~77 m on the ground at 40 N)
    assert g.length_2d() == pytest.approx(5 * 100 * np.cos(np.radians(39.94)), rel=0.01)


# --- from a recording (the hand-made fixture of _export_fixtures) ----------------------------
@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from _export_fixtures import write_fixture

    return write_fixture(tmp_path_factory.mktemp("fp") / "rec.mcap")


def test_read_flown_path(recording) -> None:
    from _export_fixtures import CELLS, START, TARGET

    from missionlog.scenario import load_scenario

    grid = load_scenario("walker-ranch").grid
    path = fp.read_flight_path(recording)
    # launch cell, then the cells after each move with the revisit kept and the "stay" dropped
    expected = [START, *CELLS]
    dedup = [c for i, c in enumerate(expected) if i == 0 or c != expected[i - 1]]
    assert path.cells.tolist() == [list(c) for c in dedup]
    lon, lat = grid.cell_to_lonlat(np.array(dedup)[:, 0], np.array(dedup)[:, 1])
    assert path.lon_deg == pytest.approx(lon, abs=1e-12) and path.lat_deg == pytest.approx(lat, abs=1e-12)
    tlon, tlat = grid.cell_to_lonlat(*TARGET)
    assert path.target_lon_lat == pytest.approx((float(tlon), float(tlat)), abs=1e-12)
    # mission clock: step k at k * 2 s (the stay at step 4 is dropped)
    assert ((path.times_ns - path.times_ns[0]) // 1_000_000_000).tolist() == [0, 0, 2, 4, 6, 10]


def test_planned_path_equals_flown_when_moves_are_exact(recording) -> None:
    flown = fp.read_flight_path(recording)
    planned = fp.read_flight_path(recording, planned=True)
    assert planned.cells.tolist() == flown.cells.tolist()
    assert "planned" in planned.name and "flown" in flown.name


def test_write_flightplan_all_formats(recording, tmp_path) -> None:
    from missionlog.scenario import load_scenario

    grid = load_scenario("walker-ranch").grid
    merged = fp.write_flightplan(recording, tmp_path / "m.plan", "plan", altitude_m=50.0, merge_straight=True)
    # (7,24)->(7,26) east, back west to (7,25), south to (9,25): ends of straight runs only
    assert merged.cells.tolist() == [[7, 24], [7, 26], [7, 25], [9, 25]]
    doc = json.loads((tmp_path / "m.plan").read_text())
    _check_plan_schema(doc)
    wps = [it for it in doc["mission"]["items"] if it["command"] == 16]
    for it, (r, c) in zip(wps, merged.cells, strict=True):
        lon, lat = grid.cell_to_lonlat(r, c)
        assert it["params"][4:] == pytest.approx([float(lat), float(lon), 50.0], abs=1e-12)
    gpx_path = fp.write_flightplan(recording, tmp_path / "f.gpx", "gpx")
    g = gpxpy.parse((tmp_path / "f.gpx").read_text())
    assert len(g.tracks[0].segments[0].points) == gpx_path.n_waypoints == 6
    fp.write_flightplan(recording, tmp_path / "f.kml", "kml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = fastkml.KML.from_string((tmp_path / "f.kml").read_bytes())
    marks = {pm.name: pm for pm in next(iter(k.features)).features}
    assert len(marks["Flight path"].geometry.coords) == 6 and "Target" in marks


def test_write_flightplan_bad_input(recording, tmp_path) -> None:
    with pytest.raises(InputError, match=r"^format"):
        fp.write_flightplan(recording, tmp_path / "x.txt", "txt")
    with pytest.raises(InputError, match=r"^recording"):
        fp.write_flightplan(tmp_path / "none.mcap", tmp_path / "x.gpx", "gpx")
    assert not (tmp_path / "x.gpx").exists()


def test_cli_flightplan_smoke(recording, tmp_path, capsys) -> None:
    from missionlog.cli import main

    out = tmp_path / "cli.gpx"
    assert main(["flightplan", str(recording), "-o", str(out), "--altitude-m", "40"]) == 0
    assert gpxpy.parse(out.read_text()).tracks[0].segments[0].points[0].elevation == 40.0
    assert "6 waypoints at 40 m" in capsys.readouterr().out
    assert main(["flightplan", str(recording), "-o", str(tmp_path / "x.plan"), "--altitude-m", "0"]) == 2
    assert capsys.readouterr().err.startswith("missionlog flightplan: error: altitude_m:")
    assert main(["flightplan", str(recording), "-o", str(tmp_path / "x.txt")]) == 2


@settings(max_examples=25, deadline=None)
@given(
    st.tuples(st.integers(0, 5), st.integers(0, 7)),
    st.lists(st.sampled_from([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)]), min_size=0, max_size=30),
    st.sampled_from(["plan", "kml", "gpx"]),
)
def test_any_walk_round_trips(start: tuple[int, int], moves: list[tuple[int, int]], fmt: str) -> None:
    """Property: every format, read back with its parser, gives the grid's lon/lat of each kept cell."""
    cells = [start]
    for dr, dc in moves:
        r, c = cells[-1]
        cells.append((min(max(r + dr, 0), GRID.rows - 1), min(max(c + dc, 0), GRID.cols - 1)))
    path = fp.build_flight_path(GRID, cells)
    text = fp.render_flightplan(path, fmt, altitude_m=70.0)
    if fmt == "plan":
        items = json.loads(text)["mission"]["items"]
        got = [(it["params"][5], it["params"][4]) for it in items if it["command"] == 16]
    elif fmt == "gpx":
        got = [(p.longitude, p.latitude) for p in gpxpy.parse(text).tracks[0].segments[0].points]
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            doc = next(iter(fastkml.KML.from_string(text.encode()).features))
        line = next(pm for pm in doc.features if pm.name == "Flight path")
        got = [(lon, lat) for lon, lat, _ in line.geometry.coords]
    assert len(got) == path.n_waypoints == len(fp.dedupe_cells(np.array(cells)))
    for (lon, lat), (r, c) in zip(got, path.cells, strict=True):
        assert (lon, lat) == pytest.approx(_lonlat(r, c), abs=1e-7)
