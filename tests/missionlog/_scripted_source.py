"""A third observation source, as a plug-in would write it: one module and one registration.

``scripted``: every step reports nothing in the sensed footprint (``clear``), except one scripted
report at ``at_step`` (found, or the target north, east, south or west of the UAS). It brings its
own settings section, its own flags and its own sensor model for the planner, and records its
reports, which replay re-judges.
"""

from __future__ import annotations

import argparse
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from missionlog.live.sensors import (
    ObservationSourceType,
    OpenedSensor,
    SensorContext,
    settings_of_flags,
)
from missionlog.log.schemas.vehicle import DetectionRecord
from planner.model import AgentState, SearchProblem

CODES = {"found": 1, "west": 2, "east": 3, "south": 4, "north": 5}


class ScriptedSettings(BaseModel):
    """The ``scripted`` source's settings section."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    at_step: int = Field(default=2, ge=0)
    report: Literal["found", "north", "east", "south", "west"] = "north"
    confidence: float = Field(default=0.9, ge=0.0, le=1.0)


class ScriptedSensor:
    """The engine's observation source: ``clear`` every step but the scripted one."""

    def __init__(self, settings: ScriptedSettings, reports: dict[int, list[DetectionRecord]]) -> None:
        self.settings = settings
        self.reports = reports

    def observe(self, step: int, state: AgentState, problem: SearchProblem) -> int:
        s = self.settings
        if step == s.at_step:
            code = CODES[s.report]
            raw: dict[str, Any] = {"kind": "scripted", "report": s.report, "confidence": s.confidence}
        else:
            code, raw = 0, {"kind": "clear"}
        self.reports[step] = [DetectionRecord(source="scripted", line=step + 1, raw=raw, accepted=True,
                                              observation=code)]
        return code


class ScriptedSource(ObservationSourceType):
    """``--sensor scripted``: see the module docstring."""

    name = "scripted"
    help = "clear everywhere, one scripted report (--scripted-step, --scripted-report)"
    settings_model = ScriptedSettings
    planner_overrides = {"z_true": 0.7, "z_prox": 0.1, "z_neg": 0.1}  # z_true + 2 z_prox + z_neg = 1
    records_reports = True

    def add_arguments(self, group: Any) -> None:
        group.add_argument("--scripted-step", type=int, default=2, help="the step of the scripted report (2)")
        group.add_argument("--scripted-report", default="north", help="found, north, east, south or west")

    def settings_from_args(self, args: argparse.Namespace) -> BaseModel:
        return settings_of_flags(ScriptedSettings, {"at_step": args.scripted_step, "report": args.scripted_report},
                                 {"at_step": "--scripted-step", "report": "--scripted-report"})

    def open(self, settings: BaseModel, ctx: SensorContext) -> OpenedSensor:
        assert isinstance(settings, ScriptedSettings)
        reports: dict[int, list[DetectionRecord]] = {}
        return OpenedSensor(build=lambda run: ScriptedSensor(settings, reports), reports=reports)
