"""One console session: the scenario, what the page shows (planning, a live mission, recordings), and its inputs.

Inputs go to the live mission when one flies (applied from the step after they arrive, as on
``missionlog live``'s stdin), otherwise to the planning book (fused at once). A detection's
review is an input of its own kind (``review``, missionlog.mission.reviews): confirming it is the
reported observation again at the UAS's cell of that step, rejecting it is "nothing here" there;
the mission applies it to the belief (not to the reward map) and logs it like any input.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from fusion import load_rescuer_inputs
from fusion.inputs import parse_input
from missionlog.area.scenario import Scenario
from missionlog.area.terrain import DEFAULT_GROUND_SPEED_M_S
from missionlog.console.attach import AttachedMission
from missionlog.console.bus import Bus, frame_text
from missionlog.console.exports import (
    flightplan_text,
    inputs_file_text,
    logged_operator_inputs,
    map_geojson,
)
from missionlog.console.live_mission import LiveMission
from missionlog.console.map_layers import layer_shape, topo_info
from missionlog.console.planning import InputAnswer, PlanningBook
from missionlog.console.replay_view import RecordingTimeline
from missionlog.console.scenario_view import scenario_payload
from missionlog.console.view import DETECTION_TOPIC, MODE_TOPIC, MissionView
from missionlog.core.errors import InputError
from missionlog.live.flight import live_overrides
from missionlog.live.sensors import source_settings
from missionlog.log.schemas.uas import OBSERVATION_NAMES
from missionlog.mission.spec import Features, MissionSpec, make_spec
from planner.registry import planner_names

MAX_RECORDINGS = 2  # side by side
Verdict = Literal["confirm", "reject"]


@dataclass
class ConsoleConfig:
    """How the console was started."""

    scenario: Scenario
    rescuer: int | None = None
    features: Features = "all"
    recordings: list[Path] = field(default_factory=list)
    live_spec: MissionSpec | None = None
    live_output: Path | None = None
    live_force: bool = False  # --force of the live flags: discard a crashed mission's .part there
    live_sensor: str = "sim"  # --sensor of the live flags: the observation source (missionlog.live.sensors)
    live_sensor_settings: BaseModel | None = None  # its settings section (None: its defaults)
    live_fleet: Any = None  # --aircraft K / --fleet of the live flags: a MissionFleet (None: one aircraft)
    live_flown: Any = None  # --vehicle NAME=mavlink:URL of the live flags: a console.live_fleet.FlownFleet
    tiles: str | None = None  # basemap tile URL template ({z}/{x}/{y}), or None: no basemap
    record_dir: Path | None = None  # where missions started from the page are recorded (None: they cannot be)
    ipp: dict[str, Any] | None = None  # the incident's ipp input (--ipp/--subject or ipp.json), fused at the start


class MissionRequest(BaseModel):
    """The body of ``POST /api/mission``: fly the planned inputs, live, from a launch point."""

    model_config = ConfigDict(extra="forbid")
    planner: str | None = Field(default=None, min_length=1)  # default pomcp (a fleet: fleet_pomcp)
    start: str | None = None  # a named launch point (default: the scenario's first)
    preset: str = Field(default="default", min_length=1)
    seed: int = Field(default=0, ge=0, le=(1 << 63) - 1)
    step_seconds: float = Field(default=1.0, gt=0, le=600, allow_inf_nan=False)
    sensor: str = Field(default="sim", min_length=1)  # an observation source (missionlog.live.sensors)
    sensor_settings: dict[str, Any] | None = None  # its settings section (None: its defaults)
    # a simulated fleet (docs/fleet.md): K identical aircraft from the launch point, with their battery
    # (minutes a sortie; None: one sortie of the preset's battery) and swap, or the --fleet file's JSON
    aircraft: int | None = Field(default=None, ge=1, le=16, strict=True)
    endurance_min: float | None = Field(default=None, gt=0, le=1440, allow_inf_nan=False)
    swap_min: float | None = Field(default=None, ge=0, le=1440, allow_inf_nan=False)
    takeoff_landing_min: float | None = Field(default=None, ge=0, le=1440, allow_inf_nan=False)
    fleet: list[Any] | dict[str, Any] | None = None


def _fleet_speed(fleet: Any) -> float | None:
    """The mission clock's speed of a fleet object: its slowest aircraft's (as ``simulate --fleet``)."""
    crafts = fleet.get("aircraft") if isinstance(fleet, dict) else fleet
    if not isinstance(crafts, list):
        return None
    speeds = [a.get("speed_m_s") for a in crafts if isinstance(a, dict) and "speed_m_s" in a]
    good = [float(v) for v in speeds if isinstance(v, int | float) and not isinstance(v, bool) and 0 < v <= 100]
    return min(good) if good and len(good) == len(speeds) else None  # a bad speed: fleet_of_file names it


def _mission_fleet(req: MissionRequest, spec: MissionSpec) -> Any:
    """The fleet of ``POST /api/mission``: ``aircraft`` K identical ones, or the ``fleet`` object (InputError
    naming the field: ``fleet[1].speed_m_s: ...``)."""
    from missionlog.mission.fleet import fleet_of_file, identical_aircraft

    if req.fleet is not None:
        if req.aircraft is not None or any(v is not None for v in (req.endurance_min, req.swap_min,
                                                                    req.takeoff_landing_min)):
            raise InputError("fleet: give aircraft (with endurance_min, swap_min, takeoff_landing_min) or a fleet "
                             "object, not both")
        return fleet_of_file(spec, req.fleet)
    assert req.aircraft is not None
    try:
        return identical_aircraft(spec, req.aircraft, endurance_min=req.endurance_min, swap_min=req.swap_min,
                                  takeoff_landing_min=req.takeoff_landing_min)
    except InputError as exc:  # the CLI's flag names become the body's keys
        raise InputError(str(exc).replace("--aircraft", "aircraft").replace("--endurance-min", "endurance_min")
                         .replace("--swap-min", "swap_min").replace("--takeoff-landing-min", "takeoff_landing_min")
                         ) from None


class Console:
    """The state behind the web app; thread-safe (the mission runs in its own thread)."""

    def __init__(self, config: ConsoleConfig) -> None:
        if len(config.recordings) > MAX_RECORDINGS:
            raise InputError(f"--recording: at most {MAX_RECORDINGS} recordings (side by side), got {len(config.recordings)}")
        self.config = config
        self.scenario = config.scenario
        self.bus = Bus()
        g = self.scenario.grid
        self.view = MissionView(rows=g.rows, cols=g.cols)
        self.recordings = [RecordingTimeline.load(p) for p in config.recordings]
        for tl in self.recordings:
            if tl.start["grid"]["rows"] != g.rows or tl.start["grid"]["cols"] != g.cols:
                raise InputError(f"--recording: {tl.path.name} is on a {tl.start['grid']['rows']} x "
                                 f"{tl.start['grid']['cols']} grid, not the scenario's {g.rows} x {g.cols}")
        self.live: LiveMission | AttachedMission | None = None
        self.planning: PlanningBook | None = None
        self._planning_kept: tuple[PlanningBook, MissionView] | None = None  # while a mission is attached
        self.last_mission: dict[str, Any] | None = None  # how the last attached mission ended
        self._scenario_json: dict[str, Any] | None = None
        if config.live_spec is not None:
            assert config.live_output is not None
            self.view.mode = "live"
            self.live = LiveMission(config.live_spec, config.live_output, self.view, self.bus, force=config.live_force,
                                    sensor=config.live_sensor, sensor_settings=config.live_sensor_settings,
                                    fleet=config.live_fleet, flown=config.live_flown)
        else:
            self.view.mode = ("replay" if self.recordings and config.rescuer is None and config.ipp is None
                              else "planning")
            initial = []
            if config.rescuer is not None:
                for model in load_rescuer_inputs(self.scenario.load_rescuer(config.rescuer)):
                    initial.append((model.model_dump(mode="json", exclude_none=True), model))
            if config.ipp is not None:
                initial.append((dict(config.ipp), parse_input(dict(config.ipp), path="ipp")))
            self.planning = PlanningBook(self.scenario, self.view, self.bus, features=config.features, initial=initial)

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start the live mission, if any."""
        if self.live is not None:
            self.live.start()

    def close(self) -> None:
        """Stop the live mission (its recording is finished properly) and end every stream."""
        if isinstance(self.live, LiveMission):
            self.live.stop()
        self.bus.close()

    def attach_refusal(self) -> str | None:
        """Why no mission may attach now (one flies, or this console replays); None when one may."""
        if self.live is not None and not self.live.done.is_set():
            return "a mission is flying here already"
        if self.recordings and self.view.mode == "replay":
            return "this console replays recordings"
        return None

    def attach(self, loop: asyncio.AbstractEventLoop, send: Any) -> AttachedMission | None:
        """A checked mission of another process attaches (``/ws/mission``); None when it may not.

        Called only once the mission's hello was checked (app.ws_mission): what a planning console
        holds (its book, its view) is kept aside and comes back when the mission detaches."""
        if self.attach_refusal() is not None:
            return None
        if self.planning is not None and self._planning_kept is None:
            self._planning_kept = (self.planning, self.view)
        g = self.scenario.grid
        self.view = MissionView(rows=g.rows, cols=g.cols, mode="live")
        self.planning = None
        self.live = AttachedMission(self.view, self.bus, loop, send)
        self._scenario_json = None  # the pages are told (a /console/mode frame) once the mission's start is in
        return self.live

    def detached(self, attached: AttachedMission) -> None:
        """The attached mission's link closed: a console that was planning plans again, with its inputs."""
        if self.live is not attached or self._planning_kept is None:
            return
        planning, view = self._planning_kept
        self._planning_kept = None
        self.last_mission = {"mission_running": False, "mission_error": attached.error,
                             "mission_outcome": attached.view.outcome}
        with self.bus.lock:
            self.planning, self.view, self.live, self._scenario_json = planning, view, None, None
            self.bus.publish_locked(frame_text(MODE_TOPIC, None, {"mode": "planning"}))

    def start_mission(self, req: MissionRequest) -> dict[str, Any]:
        """Fly the planned inputs: a live mission from the rescuer's inputs, with this console's arriving
        during step 0 (so they apply from step 1, as logged); InputError when it cannot start."""
        if self.live is not None and not self.live.done.is_set():
            raise InputError("mission: one is flying already")
        if self.planning is None or self.view.mode != "planning":
            raise InputError("mission: only a planning console starts a mission")
        if self.config.record_dir is None:
            raise InputError("mission: this console records nowhere; start it with --record-dir DIR")
        start = req.start if req.start is not None else next(iter(self.scenario.starts), None)
        if start is None:
            raise InputError("start: the scenario has no named launch points")
        section = source_settings(req.sensor, req.sensor_settings, "sensor_settings")  # InputError: unknown, bad
        flies_fleet = req.aircraft is not None or req.fleet is not None
        if getattr(section, "aircraft_feeds", None):
            raise InputError("sensor_settings: aircraft_feeds: a console's mission takes one detections feed")
        if not flies_fleet and any(v is not None for v in (req.endurance_min, req.swap_min, req.takeoff_landing_min)):
            raise InputError("endurance_min: only with aircraft (a fleet); one aircraft flies the preset's battery")
        planner = req.planner or ("fleet_pomcp" if flies_fleet else "pomcp")
        spec = make_spec(self.scenario, planner=planner, start=start, rescuer=self.config.rescuer,
                         preset=req.preset, seed=req.seed, features=self.config.features, mode="live",
                         step_seconds=req.step_seconds, start_ns=time.time_ns(), ipp=self.config.ipp,
                         overrides=live_overrides(None, req.sensor) or None, fleet=flies_fleet,
                         # a fleet's batteries and swaps are flight time at its speed, not the page's pacing
                         **({"ground_speed_m_s": _fleet_speed(req.fleet) or DEFAULT_GROUND_SPEED_M_S}
                            if flies_fleet else {}))
        mfleet = _mission_fleet(req, spec) if flies_fleet else None
        g = self.scenario.grid
        view = MissionView(rows=g.rows, cols=g.cols, mode="live")
        live = LiveMission(spec, _fresh_recording(self.config.record_dir, planner), view, self.bus,
                           sensor=req.sensor, sensor_settings=section, fleet=mfleet)
        for payload in self.planning.entries:
            live.submit(json.dumps(payload))  # arrive during step 0; answered on the page from the log
        self.view, self.live, self.planning, self._scenario_json = view, live, None, None
        live.start()
        self.bus.publish(frame_text(MODE_TOPIC, None, {"mode": "live"}))
        return {"started": True, "output": live.output.name, "planner": spec.planner, "start": start,
                "aircraft": [a.name for a in mfleet.aircraft] if mfleet is not None else None}

    # --- reading -----------------------------------------------------------------------------
    def scenario_json(self) -> dict[str, Any]:
        """``GET /api/scenario`` (computed once)."""
        if self._scenario_json is None:
            payload = scenario_payload(self.scenario)
            payload["mode"] = self.view.mode
            payload["tiles"] = self.config.tiles
            payload["recordings"] = [tl.summary() for tl in self.recordings]
            payload["planners"] = list(planner_names())
            payload["can_fly"] = self.config.record_dir is not None
            payload["topo"] = topo_info(self.scenario)
            payload["map_layers"] = {"features_geojson": "/api/map/features.geojson",
                                     "ipp_geojson": "/api/map/ipp.geojson",
                                     "shapes": {n: layer_shape(self.scenario, n) for n in self.scenario.layers}}
            if isinstance(self.live, LiveMission):
                spec = self.live.spec
                payload["live"] = {"planner": spec.planner, "start": spec.start_name, "seed": spec.seed,
                                   "step_seconds": spec.step_seconds, "output": self.live.output.name}
            elif isinstance(self.live, AttachedMission):
                start = self.live.start_msg or {}
                payload["live"] = {"planner": start.get("planner"), "start": start.get("start_name"),
                                   "seed": start.get("seed"), "step_seconds": start.get("step_seconds"),
                                   "output": "(recorded by the attached mission)"}
                if self.live.start_msg is None:
                    return payload  # not cached: the mission's start is still on its way
            self._scenario_json = payload
        return self._scenario_json

    def state(self) -> dict[str, Any]:
        """``GET /api/state``."""
        with self.bus.lock:
            out = self.view.state()
        if self.live is not None:
            out["mission_running"] = not self.live.done.is_set()
            out["mission_error"] = self.live.error
        elif self.last_mission is not None:
            out.update(self.last_mission)
        return out

    def snapshot(self) -> list[str]:
        """The frames a new WebSocket client starts from (called under the bus lock)."""
        return self.view.snapshot()

    def ipp_input(self) -> dict[str, Any] | None:
        """The newest accepted ``ipp`` input of the session still in force (its raw object), or None."""
        with self.bus.lock:
            undone = {int(u["input_index"]) for u in self.view.undone}
            for msg in reversed(self.view.inputs):
                raw = msg.get("raw_input") or {}
                if msg.get("accepted") and raw.get("kind") == "ipp" and msg.get("input_index") not in undone:
                    return dict(raw)
        return None

    # --- inputs ------------------------------------------------------------------------------
    async def submit(self, text: str) -> InputAnswer:
        """One input from the page or the API, validated like an inputs-file line; its answer."""
        if self.live is not None:
            fut = self.live.submit(text)
            step_s = self.view.start["step_seconds"] if self.view.start else 1.0
            timeout = 10.0 + 3 * step_s
            try:
                return await asyncio.wait_for(asyncio.wrap_future(fut), timeout)
            except TimeoutError:
                return InputAnswer(False, error=f"mission: no answer within {timeout:g} s (the input may still be applied)")
        if self.planning is None:
            return InputAnswer(False, error="inputs: a replay takes no inputs")
        return await asyncio.to_thread(self.planning.submit, text)

    async def undo(self) -> InputAnswer:
        """Take the last console input back (planning only: a mission's log is never rewritten)."""
        if self.planning is None:
            why = ("a live mission's inputs are on its log; add an input that counters it instead"
                   if self.live is not None else "a replay takes no inputs")
            return InputAnswer(False, error=f"undo: {why}")
        return await asyncio.to_thread(self.planning.undo)

    async def review(self, step: int, verdict: Verdict) -> InputAnswer:
        """Confirm or reject the detection of ``step``: a ``review`` input, an observation on the belief (mission.reviews)."""
        with self.bus.lock:
            det = self.view.detections.get(step)
        if det is None:
            return InputAnswer(False, error=f"step: no detection at step {step}")
        if verdict not in ("confirm", "reject"):
            return InputAnswer(False, error=f"verdict: must be 'confirm' or 'reject', got {verdict!r}")
        payload = {"kind": "review", "step": det.step, "verdict": verdict, "row": det.robot[0], "col": det.robot[1],
                   "observation": OBSERVATION_NAMES[det.observation]}
        answer = await self.submit(json.dumps(payload))
        with self.bus.lock:
            det.review = {"verdict": verdict, "input": payload, **answer.body()}
            self.bus.publish_locked(frame_text(DETECTION_TOPIC, det.step, det.as_json()))
        return answer

    # --- downloads ---------------------------------------------------------------------------
    def inputs_file(self) -> str:
        """The operator's accepted inputs (this console's, or the recording's) as an inputs file."""
        if self.planning is not None and self.live is None and self.view.mode == "planning":
            return inputs_file_text((0, obj) for obj in self.planning.entries)
        if self.live is not None:
            with self.bus.lock:
                return inputs_file_text(logged_operator_inputs(self.view))
        tl = self._recording(0)
        return inputs_file_text((at, dict(m["raw_input"])) for at, m in tl.inputs
                                if m["accepted"] and m["source"] != "rescuer-file")

    def flightplan(self, fmt: str, recording: int | None = None) -> str:
        """The flown path as a flight plan (the live mission's, or a recording's)."""
        if recording is not None or (self.live is None and self.recordings):
            tl = self._recording(recording or 0)
            return flightplan_text(self.scenario, tl.path_cells(tl.n_steps), fmt,
                                   name=f"{tl.start['planner']} from {tl.start.get('start_name') or 'launch'} ({tl.path.name})")
        with self.bus.lock:
            cells = list(self.view.path)
            planner = self.view.start["planner"] if self.view.start else "mission"
        return flightplan_text(self.scenario, cells, fmt, name=f"{planner} (live, console)")

    def map_geojson(self) -> dict[str, Any]:
        """The current map as GeoJSON."""
        with self.bus.lock:
            return map_geojson(self.scenario, self.view)

    def _recording(self, i: int) -> RecordingTimeline:
        if not 0 <= i < len(self.recordings):
            raise InputError(f"recording: no recording {i} (this console has {len(self.recordings)})")
        return self.recordings[i]

    def replay_frames(self, i: int, step: int) -> list[str]:
        """The frames of recording ``i`` at ``step``."""
        return self._recording(i).frames(step)


def _fresh_recording(folder: Path, planner: str) -> Path:
    """A recording name in ``folder`` that no file (nor its .part) has yet: console-<UTC time>-<planner>.mcap."""
    if not folder.is_dir():
        raise InputError(f"--record-dir: folder {str(folder)!r} does not exist")
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in planner)
    for n in range(1, 1000):
        name = f"console-{stamp}-{safe}" + (f"-{n}" if n > 1 else "") + ".mcap"
        path = folder / name
        if not path.exists() and not path.with_name(name + ".part").exists():
            return path
    raise InputError(f"--record-dir: no free recording name in {str(folder)!r}")
