"""Export a mission recording (MCAP) to a Rerun ``.rrd`` file, headless.

Everything is derived from the log: one ``log_<message>(rec, msg, ctx)`` function per message
kind logs what that message shows; the derived time series (cumulative reward, probability
found so far, ...) and the trajectory are accumulated in an :class:`ExportContext` and sent in
batches (``send_columns``) by :func:`finish`. Callers create and pass the recording stream;
this module never calls ``rr.init``.

Timelines: ``step`` (the planner step of the message, a sequence) and ``mission_time``
(``step * step_seconds`` of ``/mission/start``, a duration). Entities under the root of each
recording (``/`` or ``/<label>`` with ``--compare``):

- ``map/...``: 2D, in cell units (x = col + 0.5, y = row + 0.5, so that image pixel (col, row)
  is cell (row, col)). ``layers/<layer>`` feature maps exp(-d/100 m) (static), ``outline``
  (static), ``reward/mean`` and ``reward/var`` (each map revision), ``belief`` (every step),
  ``start``, ``target`` (simulated only), ``sketches``, ``waypoints``, ``trajectory``, ``uas``.
- ``geo/...``: the same places in WGS84 (``GeoPoints``/``GeoLineStrings``) for the map view.
- ``series/...``: ``battery``, ``belief_entropy`` (nats), ``p_found`` (prior mass of the
  visited cells: the probability the target has been found so far, paper III-B sensor),
  ``cumulative_reward`` (the POMDP reward of each move, undiscounted), ``found`` (0/1).
- ``timing/...``: wall-clock milliseconds of each phase (``/timing``).
- ``log/inputs``, ``log/maps``, ``log/mission``: text log entries.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import matplotlib
import numpy as np
import rerun as rr

from fusion import fixed_order
from fusion.grid import Grid
from missionlog.area.geo import area_outline_lonlat
from missionlog.area.scenario import Scenario, load_scenario
from missionlog.core.errors import InputError, RecordingError
from missionlog.core.files import atomic_path
from missionlog.log import topics
from missionlog.log.schemas import (
    FleetAircraftStep,
    FleetSortie,
    FleetStep,
    FusionMap,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SearchPos,
    SimTruth,
    Timing,
    UasObservation,
)
from missionlog.readback.reader import Recording
from missionlog.readback.scenario import scenario_for_recording
from missionlog.views.blueprint import GEO, LOG, MAP, SERIES, TIMING, entity, mission_blueprint

LOGGER = logging.getLogger("missionlog.views")
LOGGER.addHandler(logging.NullHandler())  # warnings are returned in ExportSummary; the CLI prints them
APPLICATION_ID = "missionlog"
STEP_TIMELINE = "step"
MAX_TRAJECTORY_ROWS = 2000  # trajectory rows per recording (growing strips: quadratic size)
TIME_TIMELINE = "mission_time"
UTC_TIMELINE = "utc_time"  # the mission clock (start_ns + step * step_seconds) as a date

# Topics the export reads (the Foxglove views duplicate these and are skipped).
EXPORT_TOPICS: tuple[str, ...] = (
    topics.MISSION_START,
    topics.OPERATOR_INPUT,
    topics.FUSION_MAP,
    topics.PLANNER_STEP,
    topics.UAS_OBSERVATION,
    topics.PLANNER_BELIEF,
    topics.SIM_TRUTH,
    topics.MISSION_OUTCOME,
    topics.TIMING,
    topics.SEARCH_POS,
    topics.FLEET_STEP,  # a fleet recording's aircraft: views/rerun_fleet.py
    topics.FLEET_AIRCRAFT,
    topics.FLEET_SORTIE,
)

# Draw order in the 2D views: images below, overlays above.
_ORDER = {
    "layers": 0.0, "reward": 1.0, "belief": 2.0, "outline": 5.0, "sketches": 6.0, "waypoints": 7.0,
    "trajectory": 8.0, "start": 9.0, "uas": 10.0, "target": 11.0,
}
_COLORS = {
    "outline": (255, 255, 255, 255), "trajectory": (255, 64, 64, 255), "uas": (255, 220, 0, 255),
    "start": (0, 200, 0, 255), "target": (255, 0, 255, 255), "sketch": (0, 200, 255, 255),
    "visit": (0, 255, 0, 255), "avoid": (255, 0, 0, 255),
}


@dataclass
class ExportContext:
    """Per-recording export state: entity root, grid, and what the time series accumulate."""

    root: str = ""  # entity root ("" for a single recording, "/label" side by side)
    start: MissionStart | None = None
    grid: Grid | None = None
    scenario: Scenario | None = None  # for the map layers; None when missing (layers skipped)
    scenario_checked: bool = False  # True once the scenario was resolved against /mission/start
    recording: Path | None = None  # the recording exported (its attached scenario, when it has one)
    warnings: list[str] = field(default_factory=list)
    # reward model of the logged planner configuration (planner.config.SearchConfig fields)
    r_time: float = -1.0
    r_target: float = 1000.0
    abs_reward: bool = False
    # accumulated by the log_* functions, sent by finish()
    maps: dict[int, np.ndarray] = field(default_factory=dict)  # revision -> reward mean
    step_revision: dict[int, int] = field(default_factory=dict)  # step -> map revision used
    visited: np.ndarray | None = None  # (rows, cols) bool, the start cell included
    obs_steps: list[int] = field(default_factory=list)
    obs_cells: list[tuple[int, int]] = field(default_factory=list)
    obs_lonlat: list[tuple[float, float]] = field(default_factory=list)
    reward_cum: list[float] = field(default_factory=list)
    found: list[float] = field(default_factory=list)
    p_found_uniform: list[float] = field(default_factory=list)  # visited share (uniform prior)
    battery_steps: list[int] = field(default_factory=list)
    battery: list[float] = field(default_factory=list)
    belief_steps: list[int] = field(default_factory=list)
    entropy: list[float] = field(default_factory=list)
    searched_mass: list[float | None] = field(default_factory=list)
    pos_prior: str | None = None  # /search/pos: the POA prior, and the cumulative POS a step
    pos_steps: list[int] = field(default_factory=list)
    pos: list[float] = field(default_factory=list)
    timing: dict[str, tuple[list[int], list[float]]] = field(default_factory=dict)
    sketches: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (k, 2) fractional (row, col)
    waypoints: list[tuple[float, float, bool]] = field(default_factory=list)  # (row, col, visit)
    sketch_steps: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # step -> sketches then
    waypoint_steps: dict[int, list[tuple[float, float, bool]]] = field(default_factory=dict)  # step -> waypoints
    n_inputs: int = 0
    n_maps: int = 0
    n_beliefs: int = 0
    outcome: MissionOutcome | None = None
    truth: SimTruth | None = None
    fleet: Any = None  # a fleet recording's views.rerun_fleet.FleetView (None for a single aircraft)

    @property
    def step_seconds(self) -> float:
        """Mission-clock seconds a step (1 before /mission/start)."""
        return self.start.step_seconds if self.start is not None else 1.0

    def path(self, *parts: str) -> str:
        """Entity path under this recording's root."""
        return entity(self.root, *parts)

    def warn(self, text: str) -> None:
        """Record a warning (also sent to the ``missionlog.views`` logger)."""
        self.warnings.append(text)
        LOGGER.warning(text)

    # What views/rerun_fleet.py draws with (it does not import this module: no import circle).
    def at(self, rec: rr.RecordingStream, step: int) -> None:
        """Set ``rec``'s timelines to ``step`` (:func:`_at`)."""
        _at(rec, self, step)

    def xy(self, rows: np.ndarray | float, cols: np.ndarray | float) -> np.ndarray:
        """2D-view positions of cells (:func:`_xy`)."""
        return _xy(rows, cols)

    def lat_lon(self, rc: np.ndarray) -> np.ndarray:
        """(lat, lon) of fractional (row, col) cells (:func:`_lat_lon`)."""
        return _lat_lon(self, rc)

    def send_series(self, rec: rr.RecordingStream, path: str, name: str, steps: Sequence[int],
                    values: Sequence[float], color: tuple[int, int, int]) -> None:
        """A batched time series (:func:`_send_series`)."""
        _send_series(rec, self, path, name, steps, values, color)

    def path_rows(self, n_steps: int) -> list[int]:
        """Which of ``n_steps`` steps get a path row (:func:`trajectory_rows`)."""
        return trajectory_rows(n_steps)


# --- helpers -----------------------------------------------------------------------------------
def _at(rec: rr.RecordingStream, ctx: ExportContext, step: int) -> None:
    """Set the timelines to planner step ``step`` (mission time rounded to the microsecond)."""
    rec.set_time(STEP_TIMELINE, sequence=int(step))
    us = round(float(step) * ctx.step_seconds * 1e6)  # whole microseconds, as _index
    rec.set_time(TIME_TIMELINE, duration=np.timedelta64(us, "us"))
    if ctx.start is not None:
        ns = ctx.start.start_ns + us * 1000
        rec.set_time(UTC_TIMELINE, timestamp=np.datetime64(int(ns), "ns"))


def _xy(rows: np.ndarray | float, cols: np.ndarray | float) -> np.ndarray:
    """2D-view positions (x, y) = (col + 0.5, row + 0.5) of cells; shape (n, 2)."""
    r = np.atleast_1d(np.asarray(rows, dtype=np.float64))
    c = np.atleast_1d(np.asarray(cols, dtype=np.float64))
    return np.column_stack([c + 0.5, r + 0.5]).astype(np.float32)


def colorize(values: np.ndarray, cmap: str, *, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """(rows, cols) values into (rows, cols, 3) uint8 RGB with a matplotlib colormap, min..max scaled."""
    v = np.asarray(values, dtype=np.float64)
    lo = float(np.min(v)) if vmin is None else vmin
    hi = float(np.max(v)) if vmax is None else vmax
    span = hi - lo
    norm = (v - lo) / span if span > 0 else np.zeros_like(v)
    lut = (matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)
    idx = np.clip(np.rint(norm * 255), 0, 255).astype(np.intp)
    return lut[idx]


def _image(rgb: np.ndarray, order: float) -> rr.Image:
    """An RGB image archetype drawn at ``order`` in the 2D views."""
    return rr.Image(rgb, draw_order=order)


def value_image(values: np.ndarray, order: float, *, colormap: str, lo: float | None = None,
                hi: float | None = None) -> rr.DepthImage:
    """A float image of the values themselves (shown on hover) with a colour map and its range.

    Rerun's DepthImage is its float image with a colour map and a value range (``depth_range``,
    shown with the map in the selection panel); ``meter=1`` makes the values read as they are."""
    v = np.ascontiguousarray(values, dtype=np.float32)
    a = float(np.min(v)) if lo is None else lo
    b = float(np.max(v)) if hi is None else hi
    if not b > a:
        b = a + 1e-12
    return rr.DepthImage(v, meter=1.0, colormap=colormap, depth_range=(a, b), draw_order=order)


def _config_value(config: dict, key: str, default: object) -> object:
    """A SearchConfig field from the logged planner configuration (nested under "search" or flat)."""
    search = config.get("search")
    if isinstance(search, dict) and key in search:
        return search[key]
    return config.get(key, default)


def _input_cells(ctx: ExportContext, vertex: dict) -> tuple[float, float] | None:
    """Fractional (row, col) of an input point given as row/col or lon/lat; None if neither."""
    if "row" in vertex and "col" in vertex:
        return float(vertex["row"]), float(vertex["col"])
    if "lon" in vertex and "lat" in vertex and ctx.grid is not None:
        r, c = ctx.grid.lonlat_to_cell(float(vertex["lon"]), float(vertex["lat"]))
        return float(r), float(c)
    return None


def _lat_lon(ctx: ExportContext, rc: np.ndarray) -> np.ndarray:
    """(n, 2) (lat, lon) of (n, 2) fractional (row, col)."""
    assert ctx.grid is not None
    lon, lat = ctx.grid.cell_to_lonlat(rc[:, 0], rc[:, 1])
    return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon)])


def _summary_of_input(raw: dict) -> str:
    """A one-line description of an operator input object (fusion.inputs JSON shape)."""
    kind = raw.get("kind", "?")
    if kind == "priority":
        return f"priority {raw.get('name')!r}"
    if kind == "sketch":
        return f"sketch {raw.get('name')!r} ({len(raw.get('vertices', []))} vertices)"
    if kind == "observation":
        return f"observation: target {raw.get('label')} of sketch {raw.get('sketch')!r}"
    if kind == "waypoint":
        where = (
            f"cell ({raw['row']}, {raw['col']})" if "row" in raw else f"lon {raw.get('lon')}, lat {raw.get('lat')}"
        )
        return f"waypoint {'visit' if raw.get('visit', True) else 'avoid'} at {where}"
    if kind == "review":
        return (f"review: {raw.get('verdict')} the {raw.get('observation')!r} of step {raw.get('step')} "
                f"at cell ({raw.get('row')}, {raw.get('col')})")
    return f"{kind} input"


# --- one function per message kind ---------------------------------------------------------------
def log_mission_start(rec: rr.RecordingStream, msg: MissionStart, ctx: ExportContext) -> None:
    """Static geometry (outline, start, layers when the scenario is found) and the mission text entry."""
    ctx.start = msg
    g = msg.grid
    ctx.grid = Grid(
        rows=g.rows, cols=g.cols, cell_size_m=g.cell_size_m, origin_east_m=g.origin_east_m,
        origin_north_m=g.origin_north_m, crs=g.crs, row_0_is=g.row_0_is,
    )
    cfg = msg.planner_config
    ctx.r_time = float(_config_value(cfg, "r_time", -1.0))  # type: ignore[arg-type]
    ctx.r_target = float(_config_value(cfg, "r_target", 1000.0))  # type: ignore[arg-type]
    ctx.abs_reward = bool(_config_value(cfg, "abs_reward", False))
    ctx.visited = np.zeros((g.rows, g.cols), dtype=bool)
    ctx.visited[msg.start_row, msg.start_col] = True

    rows, cols = g.rows, g.cols
    box = np.array([[0, 0], [cols, 0], [cols, rows], [0, rows], [0, 0]], dtype=np.float32)
    rec.log(ctx.path(MAP, "outline"), rr.LineStrips2D([box], colors=[_COLORS["outline"]],
                                                      draw_order=_ORDER["outline"]), static=True)
    rec.log(ctx.path(MAP, "start"), rr.Points2D(_xy(msg.start_row, msg.start_col), colors=[_COLORS["start"]],
                                                radii=[0.6], labels=[msg.start_name or "start"],
                                                draw_order=_ORDER["start"]), static=True)
    outline = area_outline_lonlat(ctx.grid)
    rec.log(ctx.path(GEO, "outline"), rr.GeoLineStrings(lat_lon=[outline[:, ::-1]], colors=[_COLORS["outline"]],
                                                        radii=rr.components.Radius.ui_points(1.5)), static=True)
    start_ll = _lat_lon(ctx, np.array([[msg.start_row, msg.start_col]], dtype=float))
    rec.log(ctx.path(GEO, "start"), rr.GeoPoints(lat_lon=start_ll, colors=[_COLORS["start"]],
                                                 radii=rr.components.Radius.ui_points(8.0)), static=True)
    for name, dist in _scenario_layers(ctx, msg).items():
        phi = fixed_order.exp(-np.asarray(dist, dtype=np.float64) / 100.0)  # paper III-A feature exp(-d/100)
        rec.log(ctx.path(MAP, "layers", name), value_image(phi, _ORDER["layers"], colormap="viridis", lo=0.0, hi=1.0),
                static=True)
    _at(rec, ctx, 0)
    rec.log(ctx.path(LOG, "mission"), rr.TextLog(
        f"mission start: scenario {msg.scenario_name}, start {msg.start_name or ''} ({msg.start_row}, "
        f"{msg.start_col}), planner {msg.planner} ({msg.preset}), seed {msg.seed}, mode {msg.mode}",
        level=rr.TextLogLevel.INFO))


def resolve_scenario(ctx: ExportContext, msg: MissionStart) -> Scenario | None:
    """The recording's scenario (``ctx.scenario`` or by name), checked by content hash; None with a warning."""
    if ctx.scenario_checked:
        return ctx.scenario
    ctx.scenario_checked = True
    scen = ctx.scenario
    ctx.scenario = None
    if scen is None:
        try:  # the one resolver: never a path written inside the recording
            scen = scenario_for_recording(msg, None, recording=ctx.recording)
        except (InputError, RecordingError) as exc:
            ctx.warn(f"scenario: map layers skipped ({exc})")
            return None
    if scen.content_hash != msg.scenario_hash:
        ctx.warn(f"scenario: {scen.name!r} differs from the recorded one (content hash), map layers skipped")
        return None
    if (scen.grid.rows, scen.grid.cols) != (msg.grid.rows, msg.grid.cols):
        ctx.warn(f"scenario: {scen.name!r} grid shape differs from the recording, map layers skipped")
        return None
    ctx.scenario = scen
    return scen


def _scenario_layers(ctx: ExportContext, msg: MissionStart) -> dict[str, np.ndarray]:
    """Layer distances of the recording's scenario; {} when it is missing or changed."""
    scen = resolve_scenario(ctx, msg)
    return dict(scen.layer_distances_m) if scen is not None else {}


def log_operator_input(rec: rr.RecordingStream, msg: OperatorInputMsg, ctx: ExportContext) -> None:
    """A text entry per input; accepted sketches and waypoints as 2D and geo entities."""
    ctx.n_inputs += 1
    _at(rec, ctx, msg.at_step)
    raw = msg.raw_input
    text = f"input #{msg.input_index} ({msg.source}) at step {msg.at_step}: {_summary_of_input(raw)}"
    if msg.accepted:
        rec.log(ctx.path(LOG, "inputs"), rr.TextLog(text, level=rr.TextLogLevel.INFO))
    else:
        rec.log(ctx.path(LOG, "inputs"), rr.TextLog(f"{text} REJECTED: {msg.rejection_reason}",
                                                    level=rr.TextLogLevel.WARN))
        return
    kind = raw.get("kind")
    if kind == "sketch":
        pts = [_input_cells(ctx, v) for v in raw.get("vertices", []) if isinstance(v, dict)]
        rc = np.array([p for p in pts if p is not None], dtype=float).reshape(-1, 2)
        if rc.shape[0] >= 2:
            ctx.sketches[str(raw.get("name", f"sketch {msg.input_index}"))] = np.vstack([rc, rc[:1]])
            ctx.sketch_steps[msg.at_step] = dict(ctx.sketches)  # the sketches as of this step
    elif kind == "waypoint":
        p = _input_cells(ctx, raw)
        if p is not None:
            ctx.waypoints.append((p[0], p[1], bool(raw.get("visit", True))))
            ctx.waypoint_steps[msg.at_step] = list(ctx.waypoints)  # the waypoints as of this step


def _log_sketches(rec: rr.RecordingStream, ctx: ExportContext, sketches: dict[str, np.ndarray]) -> None:
    """All sketches known at the current time: closed outlines, labelled with their names."""
    names = list(sketches)
    strips = [_xy(s[:, 0], s[:, 1]) for s in sketches.values()]
    rec.log(ctx.path(MAP, "sketches"), rr.LineStrips2D(strips, labels=names, colors=[_COLORS["sketch"]],
                                                      radii=[0.15], draw_order=_ORDER["sketches"]))
    if ctx.grid is not None:
        rec.log(ctx.path(GEO, "sketches"), rr.GeoLineStrings(
            lat_lon=[_lat_lon(ctx, s) for s in sketches.values()], colors=[_COLORS["sketch"]],
            radii=rr.components.Radius.ui_points(2.0)))


def _log_waypoints(rec: rr.RecordingStream, ctx: ExportContext, waypoints: list[tuple[float, float, bool]]) -> None:
    """All waypoints known at the current time: green to visit, red to avoid."""
    wp = np.array([(r, c) for r, c, _ in waypoints], dtype=float)
    colors = [_COLORS["visit"] if v else _COLORS["avoid"] for _, _, v in waypoints]
    labels = ["visit" if v else "avoid" for _, _, v in waypoints]
    rec.log(ctx.path(MAP, "waypoints"), rr.Points2D(_xy(wp[:, 0], wp[:, 1]), colors=colors, labels=labels,
                                                    radii=[0.4], draw_order=_ORDER["waypoints"]))
    if ctx.grid is not None:
        rec.log(ctx.path(GEO, "waypoints"), rr.GeoPoints(lat_lon=_lat_lon(ctx, wp), colors=colors,
                                                         radii=rr.components.Radius.ui_points(6.0)))


def log_fusion_map(rec: rr.RecordingStream, msg: FusionMap, ctx: ExportContext) -> None:
    """Reward mean and variance images at the step the revision applies from, and a text entry."""
    ctx.n_maps += 1
    mean = np.asarray(msg.reward_mean.to_numpy(), dtype=np.float64)
    var = np.asarray(msg.reward_var.to_numpy(), dtype=np.float64)
    ctx.maps[msg.revision] = mean
    _at(rec, ctx, msg.applies_from_step)
    rec.log(ctx.path(MAP, "reward", "mean"), value_image(mean, _ORDER["reward"], colormap="viridis"))
    rec.log(ctx.path(MAP, "reward", "var"), value_image(var, _ORDER["reward"], colormap="magma", lo=0.0))
    weights = ", ".join(f"{n}={w:.3g}" for n, w in zip(msg.feature_names, msg.weights_mean, strict=True))
    rec.log(ctx.path(LOG, "maps"), rr.TextLog(
        f"map revision {msg.revision} from step {msg.applies_from_step}: inputs {msg.input_indices}; "
        f"reward {mean.min():.3g}..{mean.max():.3g}; weights {weights}", level=rr.TextLogLevel.INFO))


def log_planner_step(rec: rr.RecordingStream, msg: PlannerStep, ctx: ExportContext) -> None:
    """Battery before the move (series) and the map revision the decision used."""
    ctx.step_revision[msg.step] = msg.map_revision
    ctx.battery_steps.append(msg.step)
    ctx.battery.append(float(msg.battery))


def log_uas_observation(rec: rr.RecordingStream, msg: UasObservation, ctx: ExportContext) -> None:
    """The UAS position after the move; accumulates reward, found and trajectory (sent by finish)."""
    cell = (msg.robot_row, msg.robot_col)
    ctx.obs_steps.append(msg.step)
    ctx.obs_cells.append(cell)
    ctx.obs_lonlat.append((msg.lon_deg, msg.lat_deg))
    reward = ctx.r_time
    found = msg.observation == 1
    if found:
        reward += ctx.r_target
    if ctx.visited is not None and not ctx.visited[cell]:
        revision = ctx.step_revision.get(msg.step, max(ctx.maps) if ctx.maps else None)
        if revision is not None and revision in ctx.maps:
            op = float(ctx.maps[revision][cell])
            reward += abs(op) if ctx.abs_reward else op
        ctx.visited[cell] = True
    prev = ctx.reward_cum[-1] if ctx.reward_cum else 0.0
    ctx.reward_cum.append(prev + reward)
    ctx.found.append(1.0 if found or (ctx.found and ctx.found[-1] > 0) else 0.0)
    n = ctx.visited.size if ctx.visited is not None else 1
    ctx.p_found_uniform.append(float(ctx.visited.sum()) / n if ctx.visited is not None else 0.0)
    if found:
        _at(rec, ctx, msg.step)
        rec.log(ctx.path(LOG, "mission"), rr.TextLog(
            f"target found at step {msg.step} in cell ({msg.robot_row}, {msg.robot_col})", level=rr.TextLogLevel.INFO))


def log_planner_belief(rec: rr.RecordingStream, msg: PlannerBelief, ctx: ExportContext) -> None:
    """The belief over the target's cell as a heatmap image, and its entropy (series)."""
    ctx.n_beliefs += 1
    p = np.asarray(msg.probabilities.to_numpy(), dtype=np.float64)
    _at(rec, ctx, msg.step)
    rec.log(ctx.path(MAP, "belief"), value_image(p, _ORDER["belief"], colormap="viridis", lo=0.0))
    ctx.belief_steps.append(msg.step)
    ctx.entropy.append(float(msg.entropy_nats))
    ctx.searched_mass.append(msg.searched_mass)


def log_sim_truth(rec: rr.RecordingStream, msg: SimTruth, ctx: ExportContext) -> None:
    """The simulated target (static), in 2D and on the map."""
    ctx.truth = msg
    rec.log(ctx.path(MAP, "target"), rr.Points2D(_xy(msg.target_row, msg.target_col), colors=[_COLORS["target"]],
                                                 radii=[0.6], labels=["simulated target"], draw_order=_ORDER["target"]),
            static=True)
    rec.log(ctx.path(GEO, "target"), rr.GeoPoints(lat_lon=[[msg.lat_deg, msg.lon_deg]], colors=[_COLORS["target"]],
                                                  radii=rr.components.Radius.ui_points(8.0)), static=True)


def log_mission_outcome(rec: rr.RecordingStream, msg: MissionOutcome, ctx: ExportContext) -> None:
    """The outcome as a text entry at the last step."""
    ctx.outcome = msg
    total = ctx.reward_cum[-1] if ctx.reward_cum else 0.0
    if not math.isclose(total, msg.undiscounted_reward, rel_tol=1e-6, abs_tol=1e-3):
        ctx.warn(f"cumulative_reward: {total:.6g} from the logged maps and moves differs from the outcome's "
                 f"undiscounted_reward {msg.undiscounted_reward:.6g}")
    _at(rec, ctx, msg.steps)
    level = rr.TextLogLevel.INFO if msg.found else rr.TextLogLevel.WARN
    rec.log(ctx.path(LOG, "mission"), rr.TextLog(
        f"mission end: {msg.reason} after {msg.steps} steps, found={msg.found}, reward "
        f"{msg.undiscounted_reward:.6g} (discounted {msg.discounted_reward:.6g})", level=level))


def log_timing(rec: rr.RecordingStream, msg: Timing, ctx: ExportContext) -> None:
    """Wall-clock phase durations (ms) of a step, accumulated for the timing series."""
    if msg.step is None:
        return
    phases = {k: getattr(msg, k) for k in ("fusion_ms", "plan_ms", "update_ms", "write_ms", "step_ms")}
    phases.update(msg.other_ms)
    for name, value in phases.items():
        if value is None:
            continue
        steps, vals = ctx.timing.setdefault(name, ([], []))
        steps.append(msg.step)
        vals.append(float(value))


def log_search_pos(rec: rr.RecordingStream, msg: SearchPos, ctx: ExportContext) -> None:
    """The cumulative POS of a step, accumulated for the POS series."""
    ctx.pos_prior = msg.prior
    ctx.pos_steps.append(msg.step)
    ctx.pos.append(float(msg.pos))


def log_fleet_message(rec: rr.RecordingStream, msg: FleetStep | FleetAircraftStep | FleetSortie,
                      ctx: ExportContext) -> None:
    """A fleet message: each aircraft's own entities (:mod:`missionlog.views.rerun_fleet`)."""
    from missionlog.views import rerun_fleet

    {FleetStep: rerun_fleet.log_fleet_step, FleetAircraftStep: rerun_fleet.log_fleet_aircraft,
     FleetSortie: rerun_fleet.log_fleet_sortie}[type(msg)](rec, msg, ctx)  # type: ignore[operator]


LOGGERS = {
    MissionStart: log_mission_start,
    OperatorInputMsg: log_operator_input,
    FusionMap: log_fusion_map,
    PlannerStep: log_planner_step,
    UasObservation: log_uas_observation,
    PlannerBelief: log_planner_belief,
    SimTruth: log_sim_truth,
    MissionOutcome: log_mission_outcome,
    Timing: log_timing,
    SearchPos: log_search_pos,
    FleetStep: log_fleet_message,
    FleetAircraftStep: log_fleet_message,
    FleetSortie: log_fleet_message,
}
"""Message class -> its log function."""


def log_message(rec: rr.RecordingStream, msg: object, ctx: ExportContext) -> bool:
    """Dispatch ``msg`` to its ``log_<message>``; False for message kinds the export ignores."""
    fn = LOGGERS.get(type(msg))
    if fn is None:
        return False
    if ctx.start is None and not isinstance(msg, MissionStart):
        raise RecordingError(f"recording: {type(msg).__name__} before /mission/start")
    fn(rec, msg, ctx)  # type: ignore[operator]
    return True


# --- batched series and trajectory ----------------------------------------------------------------
def _index(ctx: ExportContext, steps: Sequence[int]) -> list[rr.TimeColumn]:
    """Time columns (step, mission_time) of ``steps`` for send_columns."""
    s = np.asarray(steps, dtype=np.int64)
    us = np.round(s.astype(np.float64) * ctx.step_seconds * 1e6).astype(np.int64)  # whole microseconds
    cols = [
        rr.TimeColumn(STEP_TIMELINE, sequence=s),
        rr.TimeColumn(TIME_TIMELINE, duration=us.astype("timedelta64[us]")),
    ]
    if ctx.start is not None:
        ns = ctx.start.start_ns + us * 1000
        cols.append(rr.TimeColumn(UTC_TIMELINE, timestamp=ns.astype("datetime64[ns]")))
    return cols


def _send_series(rec: rr.RecordingStream, ctx: ExportContext, path: str, name: str, steps: Sequence[int],
                 values: Sequence[float], color: tuple[int, int, int]) -> None:
    if not steps:
        return
    rec.log(path, rr.SeriesLines(names=[name], colors=[color]), static=True)
    rec.send_columns(path, indexes=_index(ctx, steps),
                     columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def _is_fleet(start: MissionStart) -> bool:
    """Whether ``/mission/start`` is a fleet mission's (its settings hold a fleet)."""
    return isinstance(start.settings, dict) and isinstance(start.settings.get("fleet"), dict)


def trajectory_rows(n_steps: int, max_rows: int | None = None) -> list[int]:
    """Which of ``n_steps`` steps get a trajectory row: all up to ``max_rows``, else an even stride
    ending at the last step (the cumulative strips grow quadratically with the step count)."""
    cap = MAX_TRAJECTORY_ROWS if max_rows is None else max_rows
    if n_steps <= cap:
        return list(range(n_steps))
    stride = -(-n_steps // cap)
    return list(range(n_steps - 1, -1, -stride))[::-1]


def finish(rec: rr.RecordingStream, ctx: ExportContext) -> None:
    """Send the accumulated trajectory, UAS position and time series as columns."""
    if ctx.start is None:
        raise RecordingError("recording: no /mission/start message")
    _send_series(rec, ctx, ctx.path(SERIES, "battery"), "battery", ctx.battery_steps, ctx.battery, (80, 160, 255))
    _send_series(rec, ctx, ctx.path(SERIES, "belief_entropy"), "belief entropy (nats)", ctx.belief_steps,
                 ctx.entropy, (255, 160, 0))
    if ctx.searched_mass and all(m is not None for m in ctx.searched_mass):
        p_steps, p_vals = ctx.belief_steps, [float(m) for m in ctx.searched_mass]  # type: ignore[arg-type]
    else:
        p_steps, p_vals = ctx.obs_steps, ctx.p_found_uniform
    _send_series(rec, ctx, ctx.path(SERIES, "p_found"), "P(found so far)", p_steps, p_vals, (0, 200, 120))
    _send_series(rec, ctx, ctx.path(SERIES, "cumulative_reward"), "cumulative reward", ctx.obs_steps,
                 ctx.reward_cum, (255, 80, 80))
    _send_series(rec, ctx, ctx.path(SERIES, "found"), "found", ctx.obs_steps, ctx.found, (255, 0, 255))
    _send_series(rec, ctx, ctx.path(SERIES, "pos"), f"cumulative POS ({ctx.pos_prior} prior)", ctx.pos_steps,
                 ctx.pos, (160, 90, 255))
    for name, (steps, vals) in sorted(ctx.timing.items()):
        _send_series(rec, ctx, ctx.path(TIMING, name), name, steps, vals, (180, 180, 180))
    # Sketches and waypoints: one row a step at which they changed (not one an input).
    for step, sketches in sorted(ctx.sketch_steps.items()):
        _at(rec, ctx, step)
        _log_sketches(rec, ctx, sketches)
    for step, waypoints in sorted(ctx.waypoint_steps.items()):
        _at(rec, ctx, step)
        _log_waypoints(rec, ctx, waypoints)
    if ctx.fleet is not None or _is_fleet(ctx.start):
        from missionlog.views.rerun_fleet import finish_fleet

        finish_fleet(rec, ctx)
    if not ctx.obs_steps:
        return
    s = ctx.start
    cells = np.array([(s.start_row, s.start_col), *ctx.obs_cells], dtype=np.float64)
    xy = _xy(cells[:, 0], cells[:, 1])
    n = len(ctx.obs_steps)
    idx = _index(ctx, ctx.obs_steps)
    rec.send_columns(ctx.path(MAP, "uas"), indexes=idx, columns=rr.Points2D.columns(positions=xy[1:]))
    rec.log(ctx.path(MAP, "uas"), rr.Points2D.from_fields(colors=[_COLORS["uas"]], radii=[0.5],
                                                          draw_order=[_ORDER["uas"]]), static=True)
    # The trajectory at step k is the path from the start to the position after move k (every
    # step up to MAX_TRAJECTORY_ROWS steps, then every stride-th step and the last one).
    rows = trajectory_rows(n)
    t_idx = _index(ctx, [ctx.obs_steps[k] for k in rows])
    strips = [xy[: k + 2] for k in rows]
    rec.send_columns(ctx.path(MAP, "trajectory"), indexes=t_idx, columns=rr.LineStrips2D.columns(strips=strips))
    rec.log(ctx.path(MAP, "trajectory"), rr.LineStrips2D.from_fields(
        colors=[_COLORS["trajectory"]], radii=[0.12], draw_order=_ORDER["trajectory"]), static=True)
    start_ll = _lat_lon(ctx, cells[:1])
    ll = np.vstack([start_ll, np.array([(lat, lon) for lon, lat in ctx.obs_lonlat], dtype=np.float64)])
    rec.send_columns(ctx.path(GEO, "uas"), indexes=idx, columns=rr.GeoPoints.columns(positions=ll[1:]))
    rec.log(ctx.path(GEO, "uas"), rr.GeoPoints.from_fields(colors=[_COLORS["uas"]],
                                                           radii=rr.components.Radius.ui_points(7.0)), static=True)
    rec.send_columns(ctx.path(GEO, "trajectory"), indexes=t_idx,
                     columns=rr.GeoLineStrings.columns(line_strings=[ll[: k + 2] for k in rows]))
    rec.log(ctx.path(GEO, "trajectory"), rr.GeoLineStrings.from_fields(
        colors=[_COLORS["trajectory"]], radii=rr.components.Radius.ui_points(2.0)), static=True)


# --- whole files ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_rrd` wrote."""

    rrd_path: Path
    labels: list[str]
    steps: list[int]  # UAS observations per recording (a fleet recording: its steps)
    beliefs: list[int]
    maps: list[int]
    inputs: list[int]
    warnings: list[str]


def _read_messages(mcap_path: Path, *, allow_incomplete: bool = False) -> Iterable[object]:
    """The typed messages of the export's topics, in log order, streamed (``/sim/truth``: the target is shown)."""
    for env in Recording(mcap_path, allow_incomplete=allow_incomplete).messages(EXPORT_TOPICS, truth=True):
        yield env.message


def log_recording(rec: rr.RecordingStream, mcap_path: str | Path, ctx: ExportContext, *,
                  allow_incomplete: bool = False) -> ExportContext:
    """Log every message of one recording under ``ctx.root``, then the batched series."""
    path = Path(mcap_path)
    if not path.is_file():
        raise InputError(f"recording: {str(path)!r} does not exist")
    for msg in _read_messages(path, allow_incomplete=allow_incomplete):
        log_message(rec, msg, ctx)
    if not ctx.pos_steps and ctx.obs_steps and not allow_incomplete:
        # an older recording without /search/pos: its POS rebuilt from the looks (map prior)
        from missionlog.views.poa import pos_series

        prior, steps, pos = pos_series(path)
        ctx.pos_prior, ctx.pos_steps, ctx.pos = prior, steps.tolist(), pos.tolist()
    finish(rec, ctx)
    return ctx


def _labels(paths: Sequence[Path], starts: Sequence[MissionStart | None]) -> list[str]:
    """Entity-root labels: planner names, else file stems, else a/b; escaped for entity paths."""
    cands = [s.planner if s is not None else p.stem for p, s in zip(paths, starts, strict=True)]
    if len(set(cands)) != len(cands):
        cands = [p.stem for p in paths]
    if len(set(cands)) != len(cands):
        cands = [f"{chr(ord('a') + i)}_{c}" for i, c in enumerate(cands)]
    return [rr.escape_entity_path_part(c) for c in cands]


def _peek_start(path: Path, *, allow_incomplete: bool = False) -> MissionStart:
    """The recording's /mission/start (RecordingError when it has none)."""
    return Recording(path, allow_incomplete=allow_incomplete).start


def _recording_id(paths: Sequence[Path]) -> str:
    """A deterministic recording id: sha256 of the input files' bytes."""
    h = hashlib.sha256()
    for p in paths:
        with p.open("rb") as fh:
            for block in iter(lambda fh=fh: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:32]


def export_rrd(
    mcap_path: str | Path,
    rrd_path: str | Path,
    *,
    compare: str | Path | None = None,
    scenario: str | Path | None = None,
    allow_incomplete: bool = False,
) -> ExportSummary:
    """Export one recording (or two side by side with ``compare``) to ``rrd_path``, atomically.

    ``scenario`` overrides the scenario named in ``/mission/start`` (for the map layers);
    ``allow_incomplete`` also reads recordings of missions that did not finish.
    """
    paths = [Path(mcap_path)] + ([Path(compare)] if compare is not None else [])
    for p in paths:
        if not p.is_file():
            raise InputError(f"recording: {str(p)!r} does not exist")
    scen = load_scenario(scenario) if scenario is not None else None
    starts = [_peek_start(p, allow_incomplete=allow_incomplete) for p in paths]
    if compare is None:
        roots, titles = [""], [_title(starts[0], paths[0])]
    else:
        labels = _labels(paths, starts)
        roots = [f"/{lab}" for lab in labels]
        titles = [_title(s, p) for s, p in zip(starts, paths, strict=True)]
        if titles[0] == titles[1]:
            titles = labels
    contexts = [ExportContext(root=root, scenario=scen, recording=p) for root, p in zip(roots, paths, strict=True)]
    if compare is not None and starts[0].scenario_hash != starts[1].scenario_hash:
        contexts[1].warn(f"compare: {paths[0].name} ({starts[0].scenario_name}) and {paths[1].name} "
                         f"({starts[1].scenario_name}) are of different scenarios (content hash)")
    layers = []
    for ctx, st in zip(contexts, starts, strict=True):
        found = resolve_scenario(ctx, st)  # type: ignore[arg-type]
        layers.append(list(found.layers) if found is not None else [])
    timed = [has_topic(p, topics.TIMING) for p in paths]
    blueprint = mission_blueprint(list(zip(roots, titles, layers, strict=True)), timing=timed)
    out = Path(rrd_path)
    with atomic_path(out, suffix=".rrd") as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=_recording_id(paths), make_default=False,
                                 make_thread_default=False)
        rec.set_log_time_enabled(False)  # wall-clock of the export is not part of the mission
        rec.set_log_tick_enabled(False)
        # Rerun encodes into memory and this process writes the file: a full disk or a size limit
        # is then an OSError here (one line naming the file), where Rerun's own file writer thread
        # would die and leave flush/disconnect waiting forever.
        stream = rec.binary_stream()
        try:
            with open(tmp, "wb") as fh:
                rec.send_blueprint(blueprint, make_active=False, make_default=True)
                rec.send_recording_name(" vs ".join(titles))
                for p, ctx in zip(paths, contexts, strict=True):
                    log_recording(rec, p, ctx, allow_incomplete=allow_incomplete)
                rec.flush()
                _drain(stream, fh)  # once: the rrd of a mission is a few MB at most
                fh.flush()
                os.fsync(fh.fileno())
        finally:
            rec.disconnect()
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise RecordingError(f"rrd: Rerun wrote nothing to {tmp}")
    return ExportSummary(
        rrd_path=out,
        labels=list(titles),
        steps=[len(c.fleet.reward_steps) if c.fleet is not None else len(c.obs_steps) for c in contexts],
        beliefs=[c.n_beliefs for c in contexts],
        maps=[c.n_maps for c in contexts],
        inputs=[c.n_inputs for c in contexts],
        warnings=[w for c in contexts for w in c.warnings],
    )


def _drain(stream: rr.BinaryStream, fh: BinaryIO) -> None:
    """Write what Rerun has encoded so far (the rrd bytes) to ``fh``."""
    data = stream.read(flush=True)
    if data:
        fh.write(data)


def has_topic(path: Path, topic: str) -> bool:
    """Whether the recording has messages on ``topic`` (True when its summary cannot tell)."""
    return Recording(path).has_topic(topic)


def _title(start: MissionStart | None, path: Path) -> str:
    """A human title of a recording: planner, rescuer, launch point."""
    if start is None:
        return path.stem
    where = start.start_name or f"({start.start_row}, {start.start_col})"
    rescuer = f" rescuer {start.rescuer}" if start.rescuer is not None else ""
    return f"{start.planner}{rescuer} from {where}"


__all__ = [
    "APPLICATION_ID", "EXPORT_TOPICS", "ExportContext", "ExportSummary", "LOGGERS", "colorize",
    "export_rrd", "finish", "log_fusion_map", "log_message", "log_mission_outcome", "log_mission_start",
    "log_operator_input", "log_planner_belief", "log_planner_step", "log_recording", "log_sim_truth",
    "log_timing", "log_uas_observation",
]
