"""The ``detections`` observation source: a detector's or an operator's JSON reports, one a step.

Its settings section (:class:`DetectionsSettings`: ``detections``, ``clear_after_s``,
``calibration``) comes from ``--detections``, ``--clear-after`` and ``--calibration``; the feed is
opened before the recording exists (:func:`missionlog.live.feeds.open_feed`), reports published
in Foxglove on ``/uas/detection`` join it, and the engine's part is
:class:`missionlog.live.parts.LiveDetections`. Each step's reports are recorded on
``/uas/observation`` and re-judged by replay. The planner then plans with a sensor that misses
(:data:`DETECTOR_SENSOR_MODEL`) unless ``--set`` gives one.
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from missionlog.core.errors import InputError
from missionlog.live.detections import Calibration, load_calibration
from missionlog.live.feeds import AircraftFeed, MergedFeed, PushFeed, open_feed
from missionlog.live.parts import LiveDetections
from missionlog.live.sensors.registry import (
    ObservationSourceType,
    OpenedSensor,
    SensorContext,
    SensorRun,
    settings_of_flags,
)

DETECTOR_SENSOR_MODEL: dict[str, float] = {"z_true": 0.6, "z_prox": 0.1, "z_neg": 0.2}
"""The planner's sensor model for live detections unless ``--set`` gives one: a real detector misses
(z_neg = 0.2: "clear" next to the target), so a detection next to a cell reported clear stays possible;
the paper's simulated sensor (z_neg = 0) would rule it out."""

FLAGS = {"detections": "--detections", "clear_after_s": "--clear-after", "calibration": "--calibration",
         "aircraft_feeds": "--detections"}
AIRCRAFT_FEED = re.compile(r"([A-Za-z][A-Za-z0-9_-]{0,31})=(.+)")  # --detections NAME=SPEC: one aircraft's feed


class DetectionsSettings(BaseModel):
    """The ``detections`` source's settings section (recorded in this order under ``settings.live``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    detections: str | None = "stdin"  # stdin | FILE | FIFO | udp:[HOST:]PORT; None: the aircraft's own feeds only
    clear_after_s: float = 2.0  # seconds after arriving with no report before the step counts as clear
    calibration: Calibration = Field(default_factory=Calibration)
    # a fleet's per-aircraft feeds (--detections NAME=SPEC): aircraft name -> its feed; each line is its reports
    aircraft_feeds: dict[str, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _some_feed(self) -> DetectionsSettings:
        if self.detections is None and not self.aircraft_feeds:
            raise ValueError("give a feed (stdin, FILE, FIFO, udp:[HOST:]PORT) or one per aircraft (NAME=SPEC)")
        for name, spec in self.aircraft_feeds.items():
            if not AIRCRAFT_FEED.fullmatch(f"{name}={spec}"):
                raise ValueError(f"{name!r}: an aircraft's feed is NAME=SPEC, NAME a letter then letters, digits, _ or -")
        return self

    @field_validator("clear_after_s")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"must be a finite number >= 0, got {v!r}")
        return v


class DetectionsSource(ObservationSourceType):
    """Live reports (``--sensor detections``, the default with a MAVLink vehicle)."""

    name = "detections"
    help = "JSON reports from --detections and Foxglove's /uas/detection"
    settings_model = DetectionsSettings
    planner_overrides = DETECTOR_SENSOR_MODEL
    records_reports = True

    def add_arguments(self, group: Any) -> None:
        group.add_argument("--detections", action="append", default=None, metavar="[NAME=]SPEC",
                           help="stdin, FILE (one line a step), a FIFO or udp:[HOST:]PORT (default stdin); with a fleet "
                           "also NAME=SPEC once per aircraft: that aircraft's own feed")
        group.add_argument("--calibration", default=None,
                           help="JSON file: confidence bins and what each bin means (see docs/live.md)")
        group.add_argument("--clear-after", type=float, default=2.0,
                           help="seconds after arriving with no report before the step counts as clear (2)")

    def settings_from_args(self, args: argparse.Namespace) -> BaseModel:
        shared, named = split_feeds(args.detections)
        return settings_of_flags(DetectionsSettings, {"detections": shared, "aircraft_feeds": named,
                                                      "calibration": load_calibration(args.calibration),
                                                      "clear_after_s": args.clear_after}, FLAGS)

    def settings_json(self, settings: BaseModel) -> dict[str, Any]:
        """Recorded under ``settings.live``; ``aircraft_feeds`` only when given (single missions as before)."""
        out = settings.model_dump(mode="json")
        if not out.get("aircraft_feeds"):
            out.pop("aircraft_feeds", None)
        return out

    def settings_from_options(self, opts: Any) -> BaseModel:
        """From ``LiveOptions.detections``, ``.calibration`` and ``.clear_after_s`` (the 0.3 fields)."""
        return settings_of_flags(DetectionsSettings, {"detections": opts.detections, "calibration": opts.calibration,
                                                      "clear_after_s": opts.clear_after_s}, FLAGS)

    def check(self, settings: BaseModel, opts: Any) -> None:
        assert isinstance(settings, DetectionsSettings)
        feeds = [settings.detections, *settings.aircraft_feeds.values()]
        if feeds.count("stdin") > 1:
            raise InputError("--detections: stdin can be one feed only")
        if "stdin" in feeds and opts.inputs == "stdin":
            raise InputError("--inputs: stdin carries the detections; give the operator inputs a FIFO or "
                             "udp:PORT (--inputs), or the detections a file, FIFO or udp:PORT (--detections)")

    def open(self, settings: BaseModel, ctx: SensorContext) -> OpenedSensor:
        """Open ``--detections`` (and take Foxglove's publishes beside it)."""
        assert isinstance(settings, DetectionsSettings)
        if "stdin" in (settings.detections, *settings.aircraft_feeds.values()) and ctx.stdin is None:
            raise InputError("--detections: there is no stdin here; give a file, FIFO or udp:[HOST:]PORT")
        feeds: list[Any] = []
        if settings.detections is not None:
            feeds.append(open_feed(settings.detections, "--detections", stdin=ctx.stdin))
            ctx.stack.callback(feeds[-1].close)
        for name, spec in settings.aircraft_feeds.items():
            feeds.append(AircraftFeed(open_feed(spec, f"--detections {name}=", stdin=ctx.stdin), name))
            ctx.stack.callback(feeds[-1].close)
        if len({f.paced for f in feeds}) > 1:
            raise InputError("--detections: a FILE is read one line a look, a FIFO or UDP feed as reports arrive; "
                             "give the feeds of one kind")
        pushed = PushFeed("foxglove")
        reports: dict[int, list[Any]] = {}

        def build(run: SensorRun) -> LiveDetections:
            parts = [*feeds, pushed] if ctx.foxglove else feeds
            merged = parts[0] if len(parts) == 1 else MergedFeed(*parts)
            return LiveDetections(merged, settings.calibration, settings.clear_after_s, run.beliefs, run.stop,
                                  records=reports, on_report=run.on_report)

        urls = {("detections" if not isinstance(f, AircraftFeed) else f"detections {f.aircraft}"): f.address
                for f in feeds if getattr(f, "address", None) is not None}
        return OpenedSensor(build=build, reports=reports, urls=urls, push=pushed.push)


def split_feeds(values: list[str] | str | None) -> tuple[str | None, dict[str, str]]:
    """``--detections`` given 0..n times: (the shared feed, or "stdin" by default and None when only
    aircraft feeds are given; aircraft name -> its own feed). InputError naming the flag."""
    items = [values] if isinstance(values, str) else list(values or [])
    shared, named = [], {}
    for v in items:
        m = AIRCRAFT_FEED.fullmatch(v)
        if m is None:
            shared.append(v)
        elif m.group(1) in named:
            raise InputError(f"--detections: aircraft {m.group(1)!r} has two feeds")
        else:
            named[m.group(1)] = m.group(2)
    if len(shared) > 1:
        raise InputError(f"--detections: one shared feed at most, got {', '.join(shared)}; give each aircraft's "
                         "own as NAME=SPEC")
    return (shared[0] if shared else None if named else "stdin"), named


SOURCE = DetectionsSource()
