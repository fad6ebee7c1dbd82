"""The fleet in Rerun (issue 29): every aircraft's own entities, for the ``.rrd`` export and the live view.

A fleet recording (``/mission/start`` ``settings.fleet``) has no ``/uas/observation``; each aircraft's
part of a step is on ``/fleet/aircraft`` and its sortie boundaries on ``/fleet/sortie``. Under the
recording's root, for each aircraft ``<name>`` (colour ``FLEET_PALETTE[i]``, i its place in the
fleet's order, ``views/fleet_colours.py``; its name as the label):

- ``map/fleet/<name>/position``: the cell it is in after each step it flew (2D, cell units);
- ``map/fleet/<name>/path``: its flown path so far, one strip a sortie from its launch cell;
- ``geo/fleet/<name>/position`` and ``geo/fleet/<name>/path``: the same in WGS84 (the logged lon/lat);
- ``series/fleet/<name>/battery`` (battery left after the move, in steps) and
  ``series/fleet/<name>/sortie`` (the sortie number), one row a step it flew;
- ``log/fleet``: one text entry a sortie boundary (launched, return, landed, ready).

The shared belief, maps, inputs, POS and outcome are the single-aircraft export's. The cumulative
reward and found series come from ``/fleet/step`` (the step's reward, every aircraft's sum).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from missionlog.log.schemas import FleetAircraftStep, FleetSortie, FleetStep, MissionStart
from missionlog.views.blueprint import GEO, LOG, MAP, SERIES
from missionlog.views.fleet_colours import FLEET_PALETTE, fleet_colour

FLEET = "fleet"
_DRAW_PATH = 8.5  # above the single trajectory's layer, below the positions
_DRAW_POSITION = 10.5


@dataclass
class AircraftTrack:
    """What one aircraft flew, accumulated from ``/fleet/aircraft``."""

    name: str
    index: int
    steps: list[int] = field(default_factory=list)
    sortie: list[int] = field(default_factory=list)
    battery: list[float] = field(default_factory=list)
    cells: list[tuple[int, int]] = field(default_factory=list)  # after each move
    lat_lon: list[tuple[float, float]] = field(default_factory=list)  # after each move (logged)
    launch: dict[int, tuple[int, int]] = field(default_factory=dict)  # sortie -> the cell its first move left

    @property
    def colour(self) -> tuple[int, int, int]:
        """Its fixed colour."""
        return fleet_colour(self.index)


@dataclass
class FleetView:
    """The per-aircraft tracks of a fleet recording and the fleet's step rewards."""

    tracks: dict[str, AircraftTrack] = field(default_factory=dict)
    reward_steps: list[int] = field(default_factory=list)
    sorties: int = 0  # sortie events logged
    sent: dict[str, int] = field(default_factory=dict)  # aircraft -> rows already logged (live)

    def track(self, name: str, index: int) -> AircraftTrack:
        """The track of aircraft ``name`` (created on its first message)."""
        if name not in self.tracks:
            self.tracks[name] = AircraftTrack(name=name, index=index)
        return self.tracks[name]


def fleet_names(start: MissionStart) -> list[str]:
    """The aircraft of a fleet recording in the fleet's order ([] for a single-aircraft one)."""
    fleet = start.settings.get("fleet") if isinstance(start.settings, dict) else None
    if not isinstance(fleet, dict):
        return []
    return [str(a.get("name")) for a in fleet.get("aircraft", []) if isinstance(a, dict)]


def view_of(ctx) -> FleetView:  # noqa: ANN001 - an ExportContext (views.rerun_export imports this module)
    """The context's fleet view, created (with every aircraft of ``/mission/start`` in order) on first use."""
    if ctx.fleet is None:
        ctx.fleet = FleetView()
        for i, name in enumerate(fleet_names(ctx.start) if ctx.start is not None else []):
            ctx.fleet.track(name, i)
    return ctx.fleet


def log_fleet_aircraft(rec: rr.RecordingStream, msg: FleetAircraftStep, ctx) -> None:  # noqa: ANN001
    """Accumulate one aircraft's step (position, battery, sortie); sent by :func:`finish_fleet` / :func:`send_fleet_rows`."""
    t = view_of(ctx).track(msg.aircraft, msg.index)
    if msg.sortie not in t.launch:
        t.launch[msg.sortie] = (msg.from_row, msg.from_col)
    t.steps.append(msg.step)
    t.sortie.append(msg.sortie)
    t.battery.append(float(msg.battery))
    t.cells.append((msg.robot_row, msg.robot_col))
    t.lat_lon.append((msg.lat_deg, msg.lon_deg))
    if ctx.visited is not None:
        ctx.visited[msg.robot_row, msg.robot_col] = True


def log_fleet_step(rec: rr.RecordingStream, msg: FleetStep, ctx) -> None:  # noqa: ANN001
    """The step's reward (every aircraft's) into the cumulative reward, and who found the target."""
    view = view_of(ctx)
    view.reward_steps.append(msg.step)
    prev = ctx.reward_cum[-1] if ctx.reward_cum else 0.0
    ctx.reward_cum.append(prev + float(msg.reward))
    ctx.found.append(1.0 if msg.found_by is not None or (ctx.found and ctx.found[-1] > 0) else 0.0)
    if msg.found_by is not None:
        ctx.at(rec, msg.step)
        rec.log(ctx.path(LOG, "mission"), rr.TextLog(f"target found at step {msg.step} by {msg.found_by}",
                                                     level=rr.TextLogLevel.INFO))


def log_fleet_sortie(rec: rr.RecordingStream, msg: FleetSortie, ctx) -> None:  # noqa: ANN001
    """A sortie boundary as a text entry of ``log/fleet``."""
    view_of(ctx).sorties += 1
    ctx.at(rec, msg.step)
    rec.log(ctx.path(LOG, FLEET), rr.TextLog(f"{msg.aircraft} {msg.kind} (sortie {msg.sortie}, battery {msg.battery})",
                                             level=rr.TextLogLevel.INFO))


def _strips(t: AircraftTrack, k: int, xy: bool, ctx) -> list[np.ndarray]:  # noqa: ANN001
    """The path after the aircraft's k-th flown step: one strip a sortie, each from its launch cell."""
    out: list[np.ndarray] = []
    for sortie in sorted({s for s in t.sortie[: k + 1]}):
        ks = [j for j in range(k + 1) if t.sortie[j] == sortie]
        r0, c0 = t.launch[sortie]
        if xy:
            cells = np.array([(r0, c0), *(t.cells[j] for j in ks)], dtype=np.float64)
            out.append(ctx.xy(cells[:, 0], cells[:, 1]))
        else:
            first = ctx.lat_lon(np.array([[r0, c0]], dtype=np.float64))
            out.append(np.vstack([first, np.array([t.lat_lon[j] for j in ks], dtype=np.float64)]))
    return out


def _style(rec: rr.RecordingStream, ctx, t: AircraftTrack) -> None:  # noqa: ANN001
    """The static colour, label and series style of one aircraft's entities."""
    colour = (*t.colour, 255)
    name = t.name
    rec.log(ctx.path(MAP, FLEET, name, "position"), rr.Points2D.from_fields(
        colors=[colour], radii=[0.5], labels=[name], show_labels=True, draw_order=_DRAW_POSITION), static=True)
    rec.log(ctx.path(MAP, FLEET, name, "path"), rr.LineStrips2D.from_fields(
        colors=[colour], radii=[0.12], labels=[name], draw_order=_DRAW_PATH), static=True)
    rec.log(ctx.path(GEO, FLEET, name, "position"), rr.GeoPoints.from_fields(
        colors=[colour], radii=rr.components.Radius.ui_points(7.0)), static=True)
    rec.log(ctx.path(GEO, FLEET, name, "path"), rr.GeoLineStrings.from_fields(
        colors=[colour], radii=rr.components.Radius.ui_points(2.0)), static=True)
    rec.log(ctx.path(SERIES, FLEET, name, "battery"), rr.SeriesLines(names=[f"{name} battery"], colors=[t.colour]),
            static=True)
    rec.log(ctx.path(SERIES, FLEET, name, "sortie"), rr.SeriesLines(names=[f"{name} sortie"], colors=[t.colour]),
            static=True)


def send_fleet_rows(rec: rr.RecordingStream, ctx, *, capped: bool = False) -> None:  # noqa: ANN001
    """Log every aircraft's rows not yet sent (``capped``: a path row only at the export's
    ``trajectory_rows``, the strips growing quadratically with the steps; the live view sends every row)."""
    view = view_of(ctx)
    for t in view.tracks.values():
        done = view.sent.get(t.name)
        if done is None:
            _style(rec, ctx, t)
            done = 0
        with_path = set(ctx.path_rows(len(t.steps))) if capped else set(range(done, len(t.steps)))
        for k in range(done, len(t.steps)):
            ctx.at(rec, t.steps[k])
            r, c = t.cells[k]
            rec.log(ctx.path(MAP, FLEET, t.name, "position"), rr.Points2D(ctx.xy(r, c)))
            rec.log(ctx.path(GEO, FLEET, t.name, "position"), rr.GeoPoints(lat_lon=[t.lat_lon[k]]))
            rec.log(ctx.path(SERIES, FLEET, t.name, "battery"), rr.Scalars(t.battery[k]))
            rec.log(ctx.path(SERIES, FLEET, t.name, "sortie"), rr.Scalars(float(t.sortie[k])))
            if k in with_path:
                rec.log(ctx.path(MAP, FLEET, t.name, "path"), rr.LineStrips2D(_strips(t, k, True, ctx)))
                rec.log(ctx.path(GEO, FLEET, t.name, "path"), rr.GeoLineStrings(lat_lon=_strips(t, k, False, ctx)))
        view.sent[t.name] = len(t.steps)


def finish_fleet(rec: rr.RecordingStream, ctx) -> None:  # noqa: ANN001
    """Send every aircraft's entities and the fleet's reward and found series (the export's ``finish``)."""
    view = view_of(ctx)
    send_fleet_rows(rec, ctx, capped=True)
    ctx.send_series(rec, ctx.path(SERIES, "cumulative_reward"), "cumulative reward", view.reward_steps,
                    ctx.reward_cum, (255, 80, 80))
    ctx.send_series(rec, ctx.path(SERIES, "found"), "found", view.reward_steps, ctx.found, (255, 0, 255))


__all__ = [
    "FLEET_PALETTE", "AircraftTrack", "FleetView", "finish_fleet", "fleet_colour", "fleet_names",
    "log_fleet_aircraft", "log_fleet_sortie", "log_fleet_step", "send_fleet_rows",
]
