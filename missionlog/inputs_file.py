"""Timed operator inputs: the JSONL inputs file of ``simulate`` and the stdin lines of ``live``.

Human-on-the-loop (paper section II): the operator may add inputs at any time during the search.
An inputs file holds one JSON object a line, an operator input (``fusion.inputs`` format) plus
``at_step``, the planner step during which it arrives; it is applied from the next step on.
``live`` reads the same objects without ``at_step`` from stdin.

Nothing is lost: a line that cannot be read becomes a :class:`TimedInput` with ``error`` set
(the field path first) and its raw text kept, so that the mission logs it as rejected and goes
on. Only a missing or unreadable file is a hard error (:class:`missionlog.errors.InputError`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from fusion.errors import FusionInputError
from fusion.inputs import OperatorInput, parse_input
from missionlog.errors import InputError, one_line

MAX_LINE_CHARS = 1_000_000  # a longer line is rejected rather than parsed


@dataclass(frozen=True)
class TimedInput:
    """One operator input line: when it arrives, its raw text, and the parsed input or why it is rejected."""

    line: int  # 1-based line number in its source (file or stdin)
    at_step: int  # the step during which it arrives; the planner uses it from at_step + 1
    raw: str  # the line as read, without its newline (kept so nothing is lost)
    payload: dict[str, Any] | None  # the finite JSON object without "at_step"; None when the line itself is bad
    parsed: OperatorInput | None  # the validated input, None when rejected
    error: str | None  # why the line is rejected ("<field>: <problem>"), None when it parsed

    @property
    def accepted(self) -> bool:
        """True when the line parsed into an operator input (fusion may still reject it)."""
        return self.error is None


def _rejected(line: int, at_step: int, raw: str, payload: dict[str, Any] | None, error: str) -> TimedInput:
    return TimedInput(line=line, at_step=at_step, raw=raw, payload=payload, parsed=None, error=error)


def _check_finite(obj: Any, path: str) -> str | None:
    """The path of the first non-finite number inside ``obj``, or None (JSON allows NaN/Infinity in Python)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return path or "input"
    if isinstance(obj, dict):
        for k, v in obj.items():
            bad = _check_finite(v, f"{path}.{k}" if path else str(k))
            if bad:
                return bad
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            bad = _check_finite(v, f"{path}[{i}]")
            if bad:
                return bad
    return None


def parse_input_object(obj: dict[str, Any]) -> tuple[OperatorInput | None, str | None]:
    """Validate one operator-input object; (input, None) or (None, "<field>: <problem>")."""
    bad = _check_finite(obj, "")
    if bad:
        return None, f"{bad}: must be a finite number"
    try:
        return parse_input(obj), None
    except (FusionInputError, ValidationError, InputError) as exc:
        return None, one_line(exc)


def parse_line(text: str, *, line: int, at_step: int | None = None) -> TimedInput | None:
    """Parse one line; ``at_step=None`` reads it from the object (inputs file), else it is given (live).

    Returns None for a blank line. A line whose ``at_step`` cannot be read arrives at step 0,
    so that it is logged (as rejected) before the first step.
    """
    raw = text.rstrip("\r\n")
    if not raw.strip():
        return None
    step_given = at_step is not None
    step = at_step if at_step is not None else 0
    if len(raw) > MAX_LINE_CHARS:
        return _rejected(line, step, raw[:MAX_LINE_CHARS], None, f"line: longer than {MAX_LINE_CHARS} characters")
    try:
        obj = json.loads(raw)
    except json.JSONDecodeError as exc:
        return _rejected(line, step, raw, None, f"line: not valid JSON ({exc.msg} at column {exc.colno})")
    if not isinstance(obj, dict):
        return _rejected(line, step, raw, None, f"line: must be a JSON object, got {type(obj).__name__}")
    # Rejections that are not about the input object itself keep no payload (the raw line is
    # logged instead), so that replay can tell them from inputs that fusion refused.
    payload = dict(obj)
    if step_given:
        if "at_step" in payload:
            return _rejected(line, step, raw, None, "at_step: not allowed in live input (inputs apply from the next step)")
    else:
        if "at_step" not in payload:
            return _rejected(line, step, raw, None, "at_step: missing (the step at which the input arrives)")
        value = payload.pop("at_step")
        if isinstance(value, bool) or not isinstance(value, int):
            return _rejected(line, step, raw, None, f"at_step: must be an integer >= 0, got {value!r}")
        if value < 0:
            return _rejected(line, step, raw, None, f"at_step: must be >= 0, got {value}")
        step = value
    bad = _check_finite(payload, "")
    if bad:
        return _rejected(line, step, raw, None, f"{bad}: must be a finite number")
    parsed, error = parse_input_object(payload)
    if error is not None:
        return _rejected(line, step, raw, payload, error)
    return TimedInput(line=line, at_step=step, raw=raw, payload=payload, parsed=parsed, error=None)


def parse_lines(lines: Iterable[str]) -> list[TimedInput]:
    """Parse inputs-file lines (each with ``at_step``), ordered by arrival step then line number."""
    out = []
    for lineno, text in enumerate(lines, start=1):
        item = parse_line(text, line=lineno)
        if item is not None:
            out.append(item)
    out.sort(key=lambda t: (t.at_step, t.line))
    return out


def read_inputs_file(path: str | Path) -> list[TimedInput]:
    """Read a JSONL inputs file; bad lines come back rejected (``error`` set), a missing file is InputError."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"--inputs-file: {str(p)!r} does not exist") from None
    except IsADirectoryError:
        raise InputError(f"--inputs-file: {str(p)!r} is a directory") from None
    except OSError as exc:
        raise InputError(f"--inputs-file: cannot read {str(p)!r} ({exc.strerror})") from None
    lines: list[str] = []
    bad: dict[int, str] = {}
    for lineno, chunk in enumerate(data.split(b"\n"), start=1):
        try:
            lines.append(chunk.decode("utf-8"))
        except UnicodeDecodeError as exc:
            lines.append(chunk.decode("utf-8", errors="replace"))
            bad[lineno] = f"line: not UTF-8 text (byte {exc.start})"
    out = []
    for lineno, text in enumerate(lines, start=1):
        if lineno in bad:
            out.append(_rejected(lineno, 0, text.rstrip("\r"), None, bad[lineno]))
            continue
        item = parse_line(text, line=lineno)
        if item is not None:
            out.append(item)
    out.sort(key=lambda t: (t.at_step, t.line))
    return out
