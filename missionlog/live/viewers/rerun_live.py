"""The live Rerun view: the ``.rrd`` export's entities, logged as the mission records, served over gRPC.

Each recorded message goes through the export's own ``log_<message>`` functions
(:func:`missionlog.views.rerun_export.log_message`), so the entities are those of
``missionlog export``; what the export batches at the end (time series, the UAS position and
its trajectory, sketches, waypoints; a fleet's aircraft, :mod:`missionlog.views.rerun_fleet`) is sent here
row by row after each step. The server is
Rerun's gRPC server sink (what ``rr.serve_grpc`` starts), bound to 127.0.0.1 unless a host is
given (``rr.serve_grpc`` itself binds every interface); open it with ``rerun --connect URL``.
The server keeps at most ``memory_limit`` of the stream for viewers that connect late. The
messages are turned into Rerun's in a worker thread, so the view never holds up the flight.
"""

from __future__ import annotations

import queue
import socket
import sys
import threading

import numpy as np
import rerun as rr

from missionlog.core.errors import InputError
from missionlog.log.schemas import MODELS, MissionStart
from missionlog.log.schemas.base import LogModel
from missionlog.views.blueprint import GEO, MAP, SERIES, mission_blueprint
from missionlog.views.rerun_export import (
    _COLORS,
    APPLICATION_ID,
    ExportContext,
    _at,
    _lat_lon,
    _log_sketches,
    _log_waypoints,
    _xy,
    log_message,
    resolve_scenario,
)
from missionlog.views.rerun_fleet import fleet_names, send_fleet_rows

SERIES_STYLE = {  # entity -> (name, colour), as the export names them
    "battery": ("battery", (80, 160, 255)),
    "belief_entropy": ("belief entropy (nats)", (255, 160, 0)),
    "p_found": ("P(found so far)", (0, 200, 120)),
    "cumulative_reward": ("cumulative reward", (255, 80, 80)),
    "found": ("found", (255, 0, 255)),
}


def check_port(host: str, port: int) -> None:
    """InputError unless ``host:port`` can be listened on now (Rerun's sink reports a failed bind only later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            raise InputError(f"--rerun: cannot serve on {host}:{port} ({exc.strerror or exc})") from None


def free_port(host: str) -> int:
    """A port the OS says is free on ``host`` now (Rerun's sink does not report the one it picks for 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class RerunLive:
    """A listener that streams the mission to a Rerun gRPC server (and optionally to an .rrd file)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, memory_limit: str = "512MiB",
                 also_save: str | None = None) -> None:
        self.host = host
        self.port = port or free_port(host)
        check_port(host, self.port)
        self.rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        try:
            self.sink = rr.GrpcServerSink(bind_ip=host, port=self.port, server_memory_limit=memory_limit)
            sinks: list = [self.sink]
            if also_save is not None:
                sinks.append(rr.FileSink(also_save))
            self.rec.set_sinks(*sinks)
        except Exception as exc:  # noqa: BLE001 - rerun raises its own error types
            raise InputError(f"--rerun: cannot serve on {host}:{self.port} ({' '.join(str(exc).split())})") from None
        self.ctx = ExportContext()
        self._sent: dict[str, int] = {}
        self._styled = False
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._work, name="missionlog-rerun-live", daemon=True)
        self._worker.start()

    @property
    def url(self) -> str:
        """What ``rerun --connect`` takes."""
        return f"rerun+http://{self.host}:{self.port}/proxy"

    def on_message(self, topic: str, model: type[LogModel], data: bytes, log_time_ns: int) -> None:
        self._queue.put((model, data))

    def on_step_end(self, step: int) -> None:
        self._queue.put(step)

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                if isinstance(item, int):
                    self._step_end()
                else:
                    self._message(*item)
            except Exception as exc:  # noqa: BLE001 - the view stops, the flight does not
                print(f"missionlog live: the Rerun view stopped ({type(exc).__name__}: {exc})", file=sys.stderr,
                      flush=True)
                return

    def _message(self, model: type[LogModel], data: bytes) -> None:
        if model not in MODELS.values():
            return
        msg = model.model_validate_json(data)
        if isinstance(msg, MissionStart):
            self._start(msg)
        before = (len(self.ctx.sketch_steps), len(self.ctx.waypoint_steps))
        log_message(self.rec, msg, self.ctx)
        if (len(self.ctx.sketch_steps), len(self.ctx.waypoint_steps)) != before:
            self._inputs()

    def _start(self, msg: MissionStart) -> None:
        found = resolve_scenario(self.ctx, msg)
        layers = list(found.layers) if found is not None else []
        title = f"{msg.planner} live" + (f" from {msg.start_name}" if msg.start_name else "")
        self.rec.send_blueprint(mission_blueprint([("", title, layers)]))
        self.rec.send_recording_name(title)

    def _inputs(self) -> None:
        for step, sketches in sorted(self.ctx.sketch_steps.items())[-1:]:
            _at(self.rec, self.ctx, step)
            _log_sketches(self.rec, self.ctx, sketches)
        for step, waypoints in sorted(self.ctx.waypoint_steps.items())[-1:]:
            _at(self.rec, self.ctx, step)
            _log_waypoints(self.rec, self.ctx, waypoints)

    def _series(self, key: str, steps: list[int], values: list) -> None:
        path = self.ctx.path(SERIES, key)
        if not self._styled:
            fleet = bool(fleet_names(self.ctx.start)) if self.ctx.start is not None else False
            for k, (name, color) in SERIES_STYLE.items():
                if fleet and k == "battery":  # a fleet's batteries are per aircraft (series/fleet/<name>/battery)
                    continue
                self.rec.log(self.ctx.path(SERIES, k), rr.SeriesLines(names=[name], colors=[color]), static=True)
            self._styled = True
        for i in range(self._sent.get(key, 0), len(steps)):
            if values[i] is None:
                continue
            _at(self.rec, self.ctx, steps[i])
            self.rec.log(path, rr.Scalars(float(values[i])))
        self._sent[key] = len(steps)

    def _step_end(self) -> None:
        ctx = self.ctx
        if ctx.start is None:
            return
        self._series("battery", ctx.battery_steps, ctx.battery)
        self._series("belief_entropy", ctx.belief_steps, ctx.entropy)
        self._series("p_found", ctx.belief_steps, ctx.searched_mass)
        reward_steps = ctx.fleet.reward_steps if ctx.fleet is not None else ctx.obs_steps  # a fleet: /fleet/step
        self._series("cumulative_reward", reward_steps, ctx.reward_cum)
        self._series("found", reward_steps, ctx.found)
        pos_steps, pos = getattr(ctx, "pos_steps", []), getattr(ctx, "pos", [])
        if pos_steps and "pos" not in self._sent:  # /search/pos: the cumulative probability of success
            self.rec.log(ctx.path(SERIES, "pos"), rr.SeriesLines(names=[f"cumulative POS ({ctx.pos_prior} prior)"],
                                                               colors=[(160, 90, 255)]), static=True)
        if pos_steps:
            self._series("pos", pos_steps, pos)
        if ctx.fleet is not None:  # every aircraft's entities, as the export's (views/rerun_fleet.py)
            send_fleet_rows(self.rec, ctx)
        n, done = len(ctx.obs_steps), self._sent.get("uas", 0)
        if n == done:
            return
        s = ctx.start
        cells = np.array([(s.start_row, s.start_col), *ctx.obs_cells], dtype=np.float64)
        xy = _xy(cells[:, 0], cells[:, 1])
        ll = np.vstack([_lat_lon(ctx, cells[:1]),
                        np.array([(lat, lon) for lon, lat in ctx.obs_lonlat], dtype=np.float64)])
        for k in range(done, n):
            _at(self.rec, ctx, ctx.obs_steps[k])
            self.rec.log(ctx.path(MAP, "uas"), rr.Points2D(xy[k + 1: k + 2], colors=[_COLORS["uas"]], radii=[0.5]))
            self.rec.log(ctx.path(MAP, "trajectory"), rr.LineStrips2D([xy[: k + 2]], colors=[_COLORS["trajectory"]],
                                                                      radii=[0.12]))
            self.rec.log(ctx.path(GEO, "uas"), rr.GeoPoints(lat_lon=ll[k + 1: k + 2], colors=[_COLORS["uas"]],
                                                            radii=rr.components.Radius.ui_points(7.0)))
            self.rec.log(ctx.path(GEO, "trajectory"), rr.GeoLineStrings(lat_lon=[ll[: k + 2]],
                                                                        colors=[_COLORS["trajectory"]],
                                                                        radii=rr.components.Radius.ui_points(2.0)))
        self._sent["uas"] = n

    def close(self) -> None:
        """Send what is left and stop streaming."""
        self._queue.put(-1)
        self._queue.put(None)
        self._worker.join(timeout=60)
        try:
            self.rec.flush()
            self.rec.disconnect()
        except RuntimeError as exc:  # the server thread is gone: nothing left to send to
            print(f"missionlog live: the Rerun server stopped ({exc})", file=sys.stderr, flush=True)
