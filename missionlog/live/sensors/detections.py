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
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from missionlog.core.errors import InputError
from missionlog.live.detections import Calibration, load_calibration
from missionlog.live.feeds import MergedFeed, PushFeed, open_feed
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

FLAGS = {"detections": "--detections", "clear_after_s": "--clear-after", "calibration": "--calibration"}


class DetectionsSettings(BaseModel):
    """The ``detections`` source's settings section (recorded in this order under ``settings.live``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    detections: str = "stdin"  # stdin | FILE | FIFO | udp:[HOST:]PORT
    clear_after_s: float = 2.0  # seconds after arriving with no report before the step counts as clear
    calibration: Calibration = Field(default_factory=Calibration)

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
        group.add_argument("--detections", default="stdin",
                           help="stdin, FILE (one line a step), a FIFO or udp:[HOST:]PORT")
        group.add_argument("--calibration", default=None,
                           help="JSON file: confidence bins and what each bin means (see docs/live.md)")
        group.add_argument("--clear-after", type=float, default=2.0,
                           help="seconds after arriving with no report before the step counts as clear (2)")

    def settings_from_args(self, args: argparse.Namespace) -> BaseModel:
        return settings_of_flags(DetectionsSettings, {"detections": args.detections,
                                                      "calibration": load_calibration(args.calibration),
                                                      "clear_after_s": args.clear_after}, FLAGS)

    def settings_from_options(self, opts: Any) -> BaseModel:
        """From ``LiveOptions.detections``, ``.calibration`` and ``.clear_after_s`` (the 0.3 fields)."""
        return settings_of_flags(DetectionsSettings, {"detections": opts.detections, "calibration": opts.calibration,
                                                      "clear_after_s": opts.clear_after_s}, FLAGS)

    def check(self, settings: BaseModel, opts: Any) -> None:
        assert isinstance(settings, DetectionsSettings)
        if settings.detections == "stdin" and opts.inputs == "stdin":
            raise InputError("--inputs: stdin carries the detections; give the operator inputs a FIFO or "
                             "udp:PORT (--inputs), or the detections a file, FIFO or udp:PORT (--detections)")

    def open(self, settings: BaseModel, ctx: SensorContext) -> OpenedSensor:
        """Open ``--detections`` (and take Foxglove's publishes beside it)."""
        assert isinstance(settings, DetectionsSettings)
        if settings.detections == "stdin" and ctx.stdin is None:
            raise InputError("--detections: there is no stdin here; give a file, FIFO or udp:[HOST:]PORT")
        feed = open_feed(settings.detections, "--detections", stdin=ctx.stdin)
        ctx.stack.callback(feed.close)
        pushed = PushFeed("foxglove")
        reports: dict[int, list[Any]] = {}

        def build(run: SensorRun) -> LiveDetections:
            merged = MergedFeed(feed, pushed) if ctx.foxglove else feed
            return LiveDetections(merged, settings.calibration, settings.clear_after_s, run.beliefs, run.stop,
                                  records=reports, on_report=run.on_report)

        address = getattr(feed, "address", None)
        return OpenedSensor(build=build, reports=reports, urls={"detections": address} if address is not None else {},
                            push=pushed.push)


SOURCE = DetectionsSource()
