"""Per-cell POA, cumulative POD and the searched cells of a recording, for incident command tools.

``poa_snapshot(recording, step=, prior=)`` rebuilds the search-theory state of a mission at a
step from what the recording logged: the grid and sensor settings (``/mission/start``), the
fused maps (``/fusion/map``, for the ``map`` prior) and every look (``/uas/observation``; a fleet
recording's ``/fleet/aircraft``, every aircraft's in the order of the observations, with each
aircraft's covered cells, looks and POS in ``coverage``/``aircraft_looks``/``aircraft_pos``); the
``truth`` prior is the scenario's truth model (simulated scenarios only), never ``/sim/truth``.
``write_poa`` writes it as GeoJSON (one polygon a cell, properties ``row``, ``col``, ``poa``,
``pod``, ``searched``), KML (one placemark a cell, shaded by POA) or CSV, atomically. POA sums
to 1 over the grid's cells (no rest-of-world share); every file names its prior.
docs/search.md ("Search theory") has the definitions.
"""

from __future__ import annotations

import csv
import io
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fusion.grid import Grid
from missionlog.core.errors import InputError, RecordingError, one_line
from missionlog.core.files import write_atomic
from missionlog.log import topics
from missionlog.log.schemas import (
    FleetAircraftStep,
    FleetStep,
    FusionMap,
    MissionStart,
    SearchPos,
    UasObservation,
)
from missionlog.readback.reader import Recording, map_in_force
from missionlog.views.formats import POA_FORMATS as FORMAT_TABLE
from missionlog.views.formats import renderer
from planner.config import SearchConfig
from planner.errors import PlannerConfigError
from planner.search_theory import POA_PRIORS, SearchTracker, map_poa, poa_prior

PoaFormat = Literal["geojson", "kml", "csv", "caltopo"]
POA_FORMATS: tuple[str, ...] = tuple(FORMAT_TABLE)  # views/formats.py: one line a format
CONVENTION = "POA sums to 1 over the grid's cells (no rest-of-world share)"


@dataclass(frozen=True)
class PoaSnapshot:
    """The search-theory state of a mission after the look of ``step`` (``step = -1``: before any)."""

    recording: str
    scenario: str
    grid: Grid
    prior: str  # "map" | "truth" | "uniform" | "lpb"
    step: int
    last_step: int
    map_revision: int | None  # the fused map the "map" prior was built from
    poa: np.ndarray  # (rows, cols), sums to 1
    pod: np.ndarray  # (rows, cols) cumulative POD
    searched: np.ndarray  # (rows, cols) bool, cumulative POD > 0
    pos: float  # cumulative POS under the prior
    pos_curve: np.ndarray  # (step + 2,) cumulative POS before any look, then after each
    prior_poa: np.ndarray | None = None  # (rows, cols) the prior in force, which the POD applies to (sums to 1)
    # a fleet recording: per aircraft (fleet order) the cells its looks covered (bool) and its looks' POS
    coverage: dict[str, np.ndarray] | None = None
    aircraft_pos: dict[str, float] | None = None
    aircraft_looks: dict[str, int] | None = None

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (no per-cell arrays; a fleet's ``aircraft``: each one's looks, cells, POS)."""
        out: dict[str, Any] = {
            "recording": self.recording, "scenario": self.scenario, "prior": self.prior, "step": self.step,
            "last_step": self.last_step, "map_revision": self.map_revision, "pos": self.pos,
            "searched_cells": int(self.searched.sum()), "poa_sum": float(self.poa.sum()),
            "convention": CONVENTION,
        }
        if self.coverage is not None:
            out["aircraft"] = [{"name": n, "looks": (self.aircraft_looks or {}).get(n, 0),
                                "searched_cells": int(cov.sum()), "pos": (self.aircraft_pos or {}).get(n, 0.0)}
                               for n, cov in self.coverage.items()]
        return out

    def covered_by(self, row: int, col: int) -> list[str]:
        """The aircraft whose looks covered cell (row, col), in the fleet's order ([] for one aircraft)."""
        return [n for n, cov in (self.coverage or {}).items() if cov[row, col]]


def grid_of(start: MissionStart) -> Grid:
    """The ``fusion.grid.Grid`` described by ``/mission/start``."""
    g = start.grid
    return Grid(rows=g.rows, cols=g.cols, cell_size_m=g.cell_size_m, origin_east_m=g.origin_east_m,
                origin_north_m=g.origin_north_m, crs=g.crs, row_0_is=g.row_0_is)


def search_config_of(start: MissionStart) -> SearchConfig:
    """The sensor and problem settings the mission flew with (``planner_config.search``)."""
    raw = start.planner_config.get("search", {}) if isinstance(start.planner_config, dict) else {}
    try:
        return SearchConfig.model_validate(raw)
    except ValueError as exc:
        raise RecordingError(one_line(exc, source="/mission/start: planner_config.search")) from None


def truth_model(start: MissionStart) -> np.ndarray:
    """The scenario's truth model (the recording's scenario, checked by content hash)."""
    from missionlog.area.scenario import load_scenario

    try:
        scen = load_scenario(start.scenario_name)
    except (InputError, ValueError, OSError):
        raise InputError(f"--poa-prior: truth needs scenario {start.scenario_name!r}, which is not available here") from None
    if scen.content_hash != start.scenario_hash:
        raise InputError(f"--poa-prior: scenario {start.scenario_name!r} here differs from the recording's "
                         f"(hash {scen.content_hash[:12]} != {start.scenario_hash[:12]})")
    if scen.truth is None:
        raise InputError(f"--poa-prior: scenario {start.scenario_name!r} has no truth model (use map or uniform)")
    return np.asarray(scen.truth, dtype=np.float64)


def recording_lpb(path: Path, grid: Grid) -> np.ndarray:
    """The lost-person prior of the recording's IPP: the ``ipp`` input fused into revision 0 (else the first
    accepted one), recomputed over the recording's grid (``fusion.lpb``, as the mission fused it)."""
    from fusion.errors import FusionInputError
    from fusion.inputs import IppInput, parse_input
    from fusion.lpb import lpb_prior
    from missionlog.log.schemas import OperatorInputMsg
    from missionlog.mission.opening import SHIPPED_SOURCE

    found: list[tuple[bool, IppInput]] = []
    for msg in Recording(path).inputs():
        if not isinstance(msg, OperatorInputMsg) or not msg.accepted or msg.raw_input.get("kind") != "ipp":
            continue
        try:
            ipp = parse_input(dict(msg.raw_input), path="raw_input")
        except FusionInputError:
            continue  # accepted once, unreadable now: replay reports it
        assert isinstance(ipp, IppInput)
        found.append((msg.source == SHIPPED_SOURCE, ipp))
    shipped = [ipp for first, ipp in found if first]
    chosen = shipped[-1] if shipped else (found[0][1] if found else None)
    if chosen is None:
        raise InputError("--poa-prior: lpb needs an IPP; the recording has no accepted ipp input")
    return lpb_prior(grid, chosen.lon, chosen.lat, chosen.subject, chosen.ecoregion, chosen.terrain).poa


Look = UasObservation | FleetAircraftStep  # a look: its step, cell after the move and observation


def _read(path: Path) -> tuple[MissionStart, list[FusionMap], list[Look], int]:
    """``/mission/start``, the fused maps, the looks (a fleet's: every aircraft's, in the order of the
    observations) and the last step, in one pass of the reader."""
    got = Recording(path).read([topics.FUSION_MAP, topics.UAS_OBSERVATION, topics.FLEET_AIRCRAFT, topics.FLEET_STEP])
    maps = [m for m in got.of(topics.FUSION_MAP) if isinstance(m, FusionMap)]
    looks: list[Look] = [m for m in got.of(topics.UAS_OBSERVATION) if isinstance(m, UasObservation)]
    looks += [m for m in got.of(topics.FLEET_AIRCRAFT) if isinstance(m, FleetAircraftStep)]
    steps = [m.step for m in got.of(topics.FLEET_STEP) if isinstance(m, FleetStep)]
    last = max([o.step for o in looks] + steps, default=-1)
    return got.start, maps, looks, last


def logged_prior(recording: str | Path) -> str:
    """The POA prior a recording logged (``/mission/start`` settings ``poa_prior``), else ``map``."""
    start = Recording(recording).start
    prior = start.settings.get("poa_prior") if isinstance(start.settings, dict) else None
    return str(prior) if prior in POA_PRIORS else "map"


def _map_at(maps: list[FusionMap], step: int) -> FusionMap | None:
    """The fused map revision in force at ``step`` (:func:`missionlog.readback.reader.map_in_force`)."""
    return map_in_force(maps, step)


def poa_snapshot(recording: str | Path, *, step: int | None = None, prior: str = "map") -> PoaSnapshot:
    """POA, cumulative POD and POS after the look of ``step`` (default: the last), under ``prior``."""
    path = Path(recording)
    if prior not in POA_PRIORS:
        raise InputError(f"--poa-prior: unknown prior {prior!r}; use one of {', '.join(POA_PRIORS)}")
    start, maps, looks, last = _read(path)
    grid = grid_of(start)
    at = last if step is None else int(step)
    if not -1 <= at <= last:
        raise InputError(f"--step: {at} is outside the recording's steps 0..{last}" if last >= 0
                         else f"--step: the recording has no steps (got {at})")
    fmap = _map_at(maps, at)
    try:
        p0 = poa_prior(prior, grid.shape,
                       reward=fmap.reward_mean.to_numpy() if fmap is not None else None,
                       truth=truth_model(start) if prior == "truth" else None,
                       lpb=recording_lpb(path, grid) if prior == "lpb" else None)
    except PlannerConfigError as exc:
        raise InputError(f"--poa-prior: {exc}") from None
    tracker = SearchTracker(search_config_of(start), p0)
    pos_at: dict[int, float] = {}
    fleet = _FleetCoverage(start, grid.shape)
    shown = fmap.revision if fmap is not None else None
    for o in sorted(looks, key=lambda o: o.step):  # stable: a fleet's step keeps the order of its observations
        if o.step > at:
            break
        if not (o.robot_row < grid.rows and o.robot_col < grid.cols):
            raise RecordingError(f"{path}: {_topic(o)} step {o.step}: cell outside the grid")
        now = _map_at(maps, o.step) if prior == "map" else None
        if now is not None and now.revision != shown:  # the curve follows the map in force, as recorded
            tracker.rebase(map_poa(now.reward_mean.to_numpy()))
            shown = now.revision
        pos_at[o.step] = tracker.look((o.robot_row, o.robot_col), o.observation)
        fleet.add(o, tracker)
    curve, p = [0.0], 0.0
    for t in range(at + 1):  # one value a step (a fleet's step where nobody flew keeps the last)
        p = pos_at.get(t, p)
        curve.append(p)
    if prior == "map" and fmap is not None and shown != fmap.revision:
        tracker.rebase(p0)
    return PoaSnapshot(
        recording=str(path), scenario=start.scenario_name, grid=grid, prior=prior, step=at, last_step=last,
        map_revision=fmap.revision if fmap is not None and prior == "map" else None, poa=tracker.poa(),
        pod=tracker.cumulative_pod(), searched=tracker.searched(), pos=tracker.pos,
        pos_curve=np.asarray(curve), prior_poa=tracker.prior.copy(), **fleet.fields(),
    )


def _topic(o: Look) -> str:
    return topics.FLEET_AIRCRAFT if isinstance(o, FleetAircraftStep) else topics.UAS_OBSERVATION


class _FleetCoverage:
    """Per aircraft of a fleet recording: the cells its looks covered, its looks and their POS increments."""

    def __init__(self, start: MissionStart, shape: tuple[int, int]) -> None:
        fleet = start.settings.get("fleet") if isinstance(start.settings, dict) else None
        names = [str(a.get("name")) for a in fleet.get("aircraft", [])] if isinstance(fleet, dict) else []
        self.active = bool(names)
        self.coverage = {n: np.zeros(shape, dtype=bool) for n in names}
        self.pos = dict.fromkeys(names, 0.0)
        self.looks = dict.fromkeys(names, 0)

    def add(self, o: Look, tracker: SearchTracker) -> None:
        """Book the look just applied to ``tracker`` (a fleet aircraft's only)."""
        if not isinstance(o, FleetAircraftStep) or o.aircraft not in self.coverage:
            return
        r, c, p = tracker.last_look
        self.coverage[o.aircraft][r[p > 0], c[p > 0]] = True
        self.pos[o.aircraft] += tracker.last_increment
        self.looks[o.aircraft] += 1

    def fields(self) -> dict[str, Any]:
        """The snapshot's fleet fields (empty for a single-aircraft recording)."""
        if not self.active:
            return {}
        return {"coverage": self.coverage, "aircraft_pos": self.pos, "aircraft_looks": self.looks}


# --- cell geometry ---------------------------------------------------------------------------------
def cell_rings(grid: Grid) -> np.ndarray:
    """(rows, cols, 5, 2) lon/lat rings of every cell's square, closed and counter-clockwise."""
    rr, cc = np.indices(grid.shape, dtype=np.float64)
    corners = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5), (-0.5, -0.5)]
    if grid.row_0_is == "south":  # rows grow northwards: the same corners run clockwise
        corners = corners[::-1]
    out = np.empty((*grid.shape, 5, 2), dtype=np.float64)
    for k, (dr, dc) in enumerate(corners):
        lon, lat = grid.cell_to_lonlat(rr + dr, cc + dc)
        out[:, :, k, 0], out[:, :, k, 1] = lon, lat
    return out


def _cells(snap: PoaSnapshot) -> list[tuple[int, int]]:
    rows, cols = snap.grid.shape
    return [(r, c) for r in range(rows) for c in range(cols)]


def _header(snap: PoaSnapshot) -> dict[str, Any]:
    return {"prior": snap.prior, "step": snap.step, "pos": round(snap.pos, 9), "map_revision": snap.map_revision,
            "scenario": snap.scenario, "convention": CONVENTION}


def geojson_text(snap: PoaSnapshot) -> str:
    """A GeoJSON FeatureCollection: one polygon feature a cell (RFC 7946, lon/lat)."""
    rings = cell_rings(snap.grid)
    feats = []
    for r, c in _cells(snap):
        feats.append({
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [[[round(x, 8), round(y, 8)] for x, y in rings[r, c]]]},
            "properties": {"row": r, "col": c, "poa": float(snap.poa[r, c]), "pod": float(snap.pod[r, c]),
                           "searched": bool(snap.searched[r, c]), "prior": snap.prior,
                           **({"aircraft": snap.covered_by(r, c)} if snap.coverage is not None else {})},
        })
    doc = {"type": "FeatureCollection", "name": f"missionlog POA ({snap.prior} prior, step {snap.step})",
           "missionlog": _header(snap), "features": feats}
    return json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n"


def _kml_colour(share: float) -> str:
    """KML aabbggrr: red, more opaque where the POA is higher (share of the largest POA)."""
    alpha = int(round(20 + 200 * min(max(share, 0.0), 1.0)))
    return f"{alpha:02x}0000ff"


def kml_text(snap: PoaSnapshot) -> str:
    """A KML document: one placemark a cell, shaded by POA, with row/col/poa/pod/searched data."""
    kml = ET.Element("kml", xmlns="http://www.opengis.net/kml/2.2")
    doc = ET.SubElement(kml, "Document")
    ET.SubElement(doc, "name").text = f"missionlog POA ({snap.prior} prior, step {snap.step})"
    ET.SubElement(doc, "description").text = (
        f"Per-cell probability of area under the {snap.prior} prior after step {snap.step} of {snap.scenario}; "
        f"cumulative POS {snap.pos:.4f}. {CONVENTION}.")
    rings = cell_rings(snap.grid)
    top = float(snap.poa.max()) or 1.0
    for r, c in _cells(snap):
        pm = ET.SubElement(doc, "Placemark")
        ET.SubElement(pm, "name").text = f"cell {r},{c}"
        style = ET.SubElement(pm, "Style")
        ET.SubElement(ET.SubElement(style, "LineStyle"), "width").text = "0"
        ET.SubElement(ET.SubElement(style, "PolyStyle"), "color").text = _kml_colour(float(snap.poa[r, c]) / top)
        data = ET.SubElement(pm, "ExtendedData")
        for key, val in (("row", r), ("col", c), ("poa", float(snap.poa[r, c])), ("pod", float(snap.pod[r, c])),
                         ("searched", str(bool(snap.searched[r, c])).lower()), ("prior", snap.prior)):
            ET.SubElement(ET.SubElement(data, "Data", name=key), "value").text = str(val)
        poly = ET.SubElement(ET.SubElement(ET.SubElement(pm, "Polygon"), "outerBoundaryIs"), "LinearRing")
        ET.SubElement(poly, "coordinates").text = " ".join(f"{x:.8f},{y:.8f},0" for x, y in rings[r, c])
    ET.indent(kml)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def csv_text(snap: PoaSnapshot) -> str:
    """CSV: one line a cell (row, col, cell-centre lon/lat, poa, pod, searched, prior, step)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["row", "col", "lon", "lat", "poa", "pod", "searched", "prior", "step"])
    rr, cc = np.indices(snap.grid.shape)
    lon, lat = snap.grid.cell_to_lonlat(rr, cc)
    for r, c in _cells(snap):
        w.writerow([r, c, f"{lon[r, c]:.8f}", f"{lat[r, c]:.8f}", repr(float(snap.poa[r, c])),
                    repr(float(snap.pod[r, c])), int(snap.searched[r, c]), snap.prior, snap.step])
    return buf.getvalue()


def write_poa(snap: PoaSnapshot, out_path: str | Path, fmt: str) -> Path:
    """Write ``snap`` as ``geojson``/``kml``/``csv``/``caltopo`` to ``out_path``, atomically."""
    text = renderer(FORMAT_TABLE, fmt)(snap)
    out = Path(out_path)
    write_atomic(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return out


def pos_series(recording: str | Path) -> tuple[str, np.ndarray, np.ndarray]:
    """(prior, steps, cumulative POS) of a recording: ``/search/pos`` if logged, else from its looks (map prior)."""
    steps, pos, prior = [], [], None
    for env in Recording(recording).messages([topics.SEARCH_POS]):
        msg = env.message
        if isinstance(msg, SearchPos):
            steps.append(msg.step)
            pos.append(msg.pos)
            prior = msg.prior
    if prior is not None:
        return prior, np.asarray(steps, dtype=np.int64), np.asarray(pos, dtype=np.float64)
    snap = poa_snapshot(recording, prior="map")
    return "map", np.arange(snap.pos_curve.size - 1, dtype=np.int64), snap.pos_curve[1:]
