"""Live detections: JSON-line reports from a detector or an operator, mapped to the POMDP's observations.

A report is one JSON object a line::

    {"kind": "detection", "confidence": 0.82}            the target seen in the UAS's cell
    {"kind": "direction", "dir": "N", "confidence": 0.6}  the target seen to the north (N, E, S, W)
    {"kind": "clear"}                                     nothing seen at this step

(optional ``"source"``, ``"label"`` and ``"note"`` strings are kept in the log). A
:class:`Calibration` maps each report to one of the planner's observations (0 none, 1 found,
2 west, 3 east, 4 south, 5 north): the confidence is binned into low / medium / high at
``bins`` (default 0.33 and 0.66, the bins the paper's team used for their detector's score),
and each kind maps each bin to an observation (by default a high-confidence detection is
"found", a lower one "none"; a direction of medium or high confidence is that direction). A
bad report (not JSON or not UTF-8, an unknown kind or direction, a confidence that is not a
number in [0, 1]: strict types, so ``true`` and ``"0.9"`` are refused as the inputs parser
refuses them; a number too long or too large to hold) is rejected with a one-line reason and
logged; it never stops the mission. The text is parsed by :func:`missionlog.safe_json.parse_json`,
the project's rules for JSON from users.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from missionlog.core.errors import InputError, one_line, printable
from missionlog.core.json_input import escape_undecodable, parse_json
from missionlog.core.limits import MAX_CALIBRATION_BYTES, read_bounded
from missionlog.log.schemas.vehicle import DetectionRecord
from missionlog.mission.sensing import combine  # noqa: F401 - the rule lives with the mission

Bin = Literal["low", "medium", "high"]
ObservationName = Literal["none", "found"]
DIRECTION_CODES: dict[str, int] = {"W": 2, "E": 3, "S": 4, "N": 5}
CODE_NAMES = ("none", "found", "west", "east", "south", "north")
UNPARSED_KEY = "unparsed_line"
MAX_REPORT_CHARS = 100_000
MAX_REPORT_INT = 2**53  # integers beyond this magnitude are refused: no float holds them exactly


class _Report(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
    source: str | None = None
    label: str | None = None
    note: str | None = None


class DetectionReport(_Report):
    kind: Literal["detection"]
    confidence: Annotated[float, Field(ge=0.0, le=1.0)]


class DirectionReport(_Report):
    kind: Literal["direction"]
    dir: str
    confidence: Annotated[float, Field(ge=0.0, le=1.0)]

    @model_validator(mode="after")
    def _known_direction(self) -> DirectionReport:
        if self.dir not in DIRECTION_CODES:
            raise ValueError(f"dir: unknown direction {self.dir!r}; the planner senses N, E, S or W")
        return self


class ClearReport(_Report):
    kind: Literal["clear"]
    confidence: Annotated[float, Field(ge=0.0, le=1.0)] | None = None


Report = Annotated[DetectionReport | DirectionReport | ClearReport, Field(discriminator="kind")]
_REPORT = TypeAdapter(Report)


class Calibration(BaseModel):
    """How a report's confidence becomes an observation (settable with ``--calibration FILE.json``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    bins: tuple[float, float] = (0.33, 0.66)  # confidence < bins[0]: low; < bins[1]: medium; else high
    detection: dict[Bin, ObservationName] = Field(
        default_factory=lambda: {"low": "none", "medium": "none", "high": "found"})
    direction: dict[Bin, Literal["none", "direction"]] = Field(
        default_factory=lambda: {"low": "none", "medium": "direction", "high": "direction"})

    @model_validator(mode="after")
    def _ordered_complete(self) -> Calibration:
        lo, hi = self.bins
        if not (0.0 < lo < hi <= 1.0):
            raise ValueError(f"bins: need 0 < low < high <= 1, got {list(self.bins)}")
        for name in ("detection", "direction"):
            missing = {"low", "medium", "high"} - set(getattr(self, name))
            if missing:
                raise ValueError(f"{name}: no observation for bin {sorted(missing)[0]!r}")
        return self

    def bin(self, confidence: float) -> Bin:
        """The confidence bin of a score in [0, 1]."""
        if confidence < self.bins[0]:
            return "low"
        return "medium" if confidence < self.bins[1] else "high"

    def observation(self, report: DetectionReport | DirectionReport | ClearReport) -> tuple[int, Bin | None]:
        """(the POMDP observation code, the confidence bin) of a valid report."""
        if isinstance(report, ClearReport):
            return 0, None if report.confidence is None else self.bin(report.confidence)
        b = self.bin(report.confidence)
        if isinstance(report, DetectionReport):
            return (1 if self.detection[b] == "found" else 0), b
        return (DIRECTION_CODES[report.dir] if self.direction[b] == "direction" else 0), b


def load_calibration(path: str | Path | None) -> Calibration:
    """The default calibration, or one read from a JSON file (InputError naming the field)."""
    if path is None:
        return Calibration()
    p = Path(path)
    data = read_bounded(p, MAX_CALIBRATION_BYTES, label="--calibration", what="calibration file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"--calibration: {str(p)!r} is not UTF-8 text (byte {exc.start})") from None
    obj, problem = parse_json(text, where="file")
    if problem is not None:
        raise InputError(f"--calibration: {str(p)!r}: {printable(one_line(problem))}")
    if not isinstance(obj, dict):
        raise InputError("--calibration: must be a JSON object")
    try:
        return Calibration.model_validate(obj)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err.get("loc", ()))
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        raise InputError(f"--calibration: {loc + ': ' if loc else ''}{msg}") from None


@dataclass(frozen=True)
class ReportLine:
    """One report as it arrived: where from, when, and its text (or object, from a viewer)."""

    source: str
    line: int
    wall_time_ns: int
    text: str
    aircraft: str | None = None  # the aircraft whose own feed it came on (``--detections NAME=SPEC``)


def _huge_int_at(obj: Any, path: str = "") -> str | None:
    """The field path of the first integer beyond :data:`MAX_REPORT_INT` in magnitude, or None."""
    stack: list[tuple[str, Any]] = [(path, obj)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_REPORT_INT:
            return where or "line"
        if isinstance(value, dict):
            stack += [(f"{where}.{k}" if where else str(k), v) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(f"{where}[{i}]", v) for i, v in enumerate(value)]
    return None


def judge_report(item: ReportLine, calibration: Calibration) -> DetectionRecord:
    """Parse and map one report; a bad one comes back with ``accepted=False`` and the reason."""
    text = item.text.strip()

    def rejected(raw: dict[str, Any], reason: str) -> DetectionRecord:
        return DetectionRecord(source=item.source, line=item.line, wall_time_ns=item.wall_time_ns, raw=raw,
                               accepted=False, rejection_reason=printable(reason))

    if len(text) > MAX_REPORT_CHARS:
        return rejected({UNPARSED_KEY: escape_undecodable(text[:200])},
                        f"line: longer than {MAX_REPORT_CHARS} characters")
    obj, problem = parse_json(text)  # undecodable bytes, depth, over-long numbers, NaN, lone surrogates
    if problem is not None:
        if problem.startswith("line: not valid JSON"):
            problem = "line: not JSON" + problem.removeprefix("line: not valid JSON")
        if "(ValueError)" in problem:
            problem = "line: not JSON (a number too long to read)"
        return rejected({UNPARSED_KEY: escape_undecodable(text)}, problem)
    if not isinstance(obj, dict):
        return rejected({UNPARSED_KEY: text}, "line: a report must be a JSON object")
    huge = _huge_int_at(obj)
    if huge is not None:
        return rejected({UNPARSED_KEY: text}, f"{huge}: integer out of range (beyond 2**53)")
    try:
        report = _REPORT.validate_python(obj)
    except ValidationError as exc:
        return rejected(obj, _report_error(exc))
    code, b = calibration.observation(report)
    return DetectionRecord(source=item.source, line=item.line, wall_time_ns=item.wall_time_ns, raw=obj,
                           accepted=True, confidence_bin=b, observation=code)


def _report_error(exc: ValidationError) -> str:
    """One line for a bad report: the field, then the problem (no pydantic union noise)."""
    err = exc.errors()[0]
    loc = [str(p) for p in err.get("loc", ())]
    if err.get("type") == "union_tag_not_found":
        return "kind: missing ('detection', 'direction' or 'clear')"
    if err.get("type") == "union_tag_invalid":
        return f"kind: {err.get('input', {}).get('kind')!r} is not 'detection', 'direction' or 'clear'"
    loc = loc[1:] if loc and loc[0] in ("detection", "direction", "clear") else loc
    if loc == ["confidence"] and err.get("type") in ("less_than_equal", "greater_than_equal"):
        return f"confidence: must be in [0, 1], got {err.get('input')!r}"
    msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
    field = ".".join(loc)
    if msg.startswith(f"{field}:") or not field:
        return msg
    return f"{field}: {msg}"
