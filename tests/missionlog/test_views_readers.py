"""Views and exports read by readers missionlog does not write: Foxglove's official JSON schemas
(jsonschema), the GPX 1.1 and OGC KML 2.2 XSDs (lxml, and xmllint when installed), gpxpy.
Also the mission clock, ground metres and the UAS altitude/transform of a real recording."""

from __future__ import annotations

import json
import shutil
import subprocess
from datetime import UTC, datetime
from pathlib import Path

import gpxpy
import jsonschema
import numpy as np
import pytest
from lxml import etree
from mcap.reader import make_reader
from pyproj import Geod

from missionlog.area.clock import DEFAULT_START_TIME
from missionlog.area.scenario import load_scenario
from missionlog.cli import main
from missionlog.log import read_mission_start

FIX = Path(__file__).resolve().parents[1] / "fixtures"
SCHEMAS = {name: json.loads((FIX / "foxglove-schemas" / f"{name}.json").read_text())
           for name in ("LocationFix", "GeoJSON", "Grid", "FrameTransform")}
XSD = FIX / "xsd"


@pytest.fixture(scope="module")
def rec(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("views")
    inputs = tmp / "in.jsonl"
    inputs.write_text(
        '{"at_step": 2, "kind": "sketch", "name": "Bridge", "vertices": [{"lon": -105.335, "lat": 39.944}, '
        '{"lon": -105.331, "lat": 39.944}, {"lon": -105.331, "lat": 39.941}]}\n'
        '{"at_step": 3, "kind": "observation", "sketch": "Bridge", "label": "N"}\n')
    out = tmp / "m.mcap"
    assert main(["simulate", "--rescuer", "1", "--start", "north", "--planner", "lawnmower", "--set", "max_steps=40",
                 "--inputs-file", str(inputs), "--start-time", "2024-05-01T14:30:00Z", "--ground-speed", "8",
                 "-o", str(out)]) == 0
    return out


def _messages(path: Path) -> list[tuple[str, str, dict, int]]:
    with path.open("rb") as fh:
        return [(ch.topic, sch.name, json.loads(m.data), m.log_time) for sch, ch, m in make_reader(fh).iter_messages()]


def test_foxglove_messages_validate_against_the_official_schemas(rec: Path) -> None:
    seen = set()
    for _topic, schema, data, _ in _messages(rec):
        if schema.startswith("foxglove."):
            jsonschema.validate(data, SCHEMAS[schema.removeprefix("foxglove.")])
            seen.add(schema)
    assert seen == {"foxglove.LocationFix", "foxglove.GeoJSON", "foxglove.Grid", "foxglove.FrameTransform"}


def test_geojson_explains_itself(rec: Path) -> None:
    docs = [json.loads(d["geojson"]) for t, _, d, _ in _messages(rec) if t == "/operator/geojson"]
    feats = docs[-1]["features"]
    assert all("name" in f["properties"] and "style" in f["properties"] for f in feats)
    kinds = {f["properties"]["kind"] for f in feats}
    assert {"area", "launch", "sketch", "waypoint"} <= kinds
    visit = [f for f in feats if f["properties"].get("kind") == "waypoint" and f["properties"]["visit"]]
    avoid = [f for f in feats if f["properties"].get("kind") == "waypoint" and not f["properties"]["visit"]]
    assert visit and avoid
    assert {f["properties"]["style"]["color"] for f in visit} == {"#1a9850"}  # green
    assert {f["properties"]["style"]["color"] for f in avoid} == {"#d73027"}  # red
    assert {f["properties"]["name"] for f in feats if f["properties"]["kind"] == "launch"} == {
        "launch north", "launch south", "launch west", "launch northeast"}
    bridge = next(f for f in feats if f["properties"].get("sketch") == "Bridge")
    assert bridge["properties"]["name"] == "Bridge (N)"  # labelled with its observation


def test_grid_transform_and_fix_in_ground_metres(rec: Path) -> None:
    sc = load_scenario("walker-ranch")
    msgs = _messages(rec)
    grids = [d for t, _, d, _ in msgs if t == "/planner/belief_grid"]
    cell = grids[0]["cell_size"]["x"]
    # independent: the geodesic distance between two neighbouring cell centres at the grid's centre
    lon, lat = sc.grid.cell_to_lonlat(np.array([22, 22]), np.array([29, 30]))
    assert cell == pytest.approx(Geod(ellps="WGS84").inv(lon[0], lat[0], lon[1], lat[1])[2], rel=3e-3)
    assert cell == pytest.approx(76.6, abs=0.2)  # not the 100 projected units
    fixes = [d for t, _, d, _ in msgs if t == "/uas/location"]
    tfs = [d for t, _, d, _ in msgs if t == "/tf"]
    obs = [d for t, _, d, _ in msgs if t == "/uas/observation"]
    assert len(fixes) == len(tfs) == len(obs)
    for fix, tf, o in zip(fixes, tfs, obs, strict=True):
        r, c = o["robot_row"], o["robot_col"]
        assert fix["altitude"] == pytest.approx(sc.elevation_m[r, c] + 60.0)  # AMSL: terrain + agl
        assert tf["parent_frame_id"] == grids[0]["frame_id"] == "search_area" and tf["child_frame_id"] == "uas"
        assert tf["translation"]["x"] == pytest.approx((c + 0.5) * cell)
        assert tf["translation"]["y"] == pytest.approx((sc.grid.rows - 1 - r + 0.5) * cell)
        assert tf["translation"]["z"] == pytest.approx(60.0)


def test_mission_clock(rec: Path) -> None:
    start = read_mission_start(rec)
    assert start.start_time == "2024-05-01T14:30:00.000Z" and start.clock == "given"
    assert start.ground_speed_m_s == 8.0
    assert start.step_seconds == pytest.approx(start.grid.ground_cell_size_m / 8.0)
    t0 = datetime(2024, 5, 1, 14, 30, tzinfo=UTC).timestamp()
    assert start.start_ns == int(t0) * 1_000_000_000


def test_default_epoch_is_fixed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "d.mcap"
    assert main(["simulate", "--rescuer", "2", "--planner", "greedy", "--set", "max_steps=3", "-o", str(out)]) == 0
    start = read_mission_start(out)
    assert start.clock == "default-epoch" and start.start_time.startswith(DEFAULT_START_TIME[:19])
    for bad, field in ((["--start-time", "yesterday"], "start_time"), (["--start-time", "2024-05-01T14:30:00"], "start_time"),
                       (["--ground-speed", "0"], "ground_speed"), (["--agl", "-3"], "agl")):
        capsys.readouterr()
        assert main(["simulate", "--rescuer", "2", "--planner", "greedy", *bad, "-o", str(tmp_path / "x.mcap")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"missionlog simulate: error: {field}:") and "\n" not in err
    assert not list(tmp_path.glob("x.mcap*"))
    capsys.readouterr()
    # no input at all: the scenario's first rescuer, said on stderr (the fleet's `simulate --aircraft 2 -o f.mcap`)
    assert main(["simulate", "--planner", "greedy", "--set", "max_steps=3", "-o", str(tmp_path / "y.mcap")]) == 0
    assert "flying rescuer 1's shipped inputs" in capsys.readouterr().err
    assert read_mission_start(tmp_path / "y.mcap").rescuer == 1


def test_gpx_times_give_the_ground_speed(rec: Path, tmp_path: Path) -> None:
    out = tmp_path / "f.gpx"
    assert main(["flightplan", str(rec), "-o", str(out)]) == 0
    g = gpxpy.parse(out.read_text())
    pts = g.tracks[0].segments[0].points
    times = [p.time.timestamp() for p in pts]
    assert all(b > a for a, b in zip(times[:-1], times[1:], strict=False))  # no two points share a time
    from gpxpy.geo import distance

    speeds = [distance(pts[i].latitude, pts[i].longitude, None, pts[i + 1].latitude, pts[i + 1].longitude, None)
              / (times[i + 1] - times[i]) for i in range(len(pts) - 1)]  # gpxpy's 2D distance
    single = [s for s, a, b in zip(speeds, times[:-1], times[1:], strict=False) if b - a < 1.5 * (times[1] - times[0])]
    assert np.median(single) == pytest.approx(8.0, rel=0.01)  # the --ground-speed of the mission
    assert datetime.fromtimestamp(times[0], tz=UTC).year == 2024


def _xsd(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(XSD / name)))


@pytest.mark.parametrize("fmt", ["gpx", "kml"])
def test_exports_validate_against_the_xsds(rec: Path, tmp_path: Path, fmt: str) -> None:
    out = tmp_path / f"f.{fmt}"
    assert main(["flightplan", str(rec), "-o", str(out), "--include-truth"]) == 0
    schema = _xsd("gpx11.xsd" if fmt == "gpx" else "ogckml22.xsd")
    doc = etree.parse(str(out))
    assert schema.validate(doc), schema.error_log
    xmllint = shutil.which("xmllint")
    if xmllint is None:
        pytest.skip("xmllint (libxml2-utils) is not installed; validated with lxml only")
    xsd = XSD / ("gpx11.xsd" if fmt == "gpx" else "ogckml22.xsd")
    res = subprocess.run([xmllint, "--noout", "--schema", str(xsd), str(out)], capture_output=True, text=True,
                         timeout=60, check=False)
    assert res.returncode == 0, res.stderr


def test_foxglove_layout_export(rec: Path, tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    assert main(["export", str(rec), "--format", "foxglove-layout", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {"configById", "layout"} <= set(doc)
    panels = set(doc["configById"])
    assert any(p.startswith("Map!") for p in panels) and any(p.startswith("3D!") for p in panels)

    def leaves(node):
        if isinstance(node, str):
            yield node
        else:
            yield from leaves(node["first"])
            yield from leaves(node["second"])

    assert set(leaves(doc["layout"])) == panels  # every configured panel is placed, nothing else
    three = doc["configById"]["3D!missionlog-3d"]
    assert set(three["topics"]) == {"/planner/belief_grid", "/fusion/reward_grid"}
    topics = {ch.topic for ch in make_reader(rec.open("rb")).get_summary().channels.values()}
    assert {"/uas/location", "/planner/belief_grid", "/fusion/reward_grid", "/tf", "/operator/geojson"} <= topics
    assert doc["configById"]["Map!missionlog-map"]["followTopic"] in topics
