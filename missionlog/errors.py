"""The project's error types and their one-line rendering for the CLI (exit code 2).

``MissionlogError`` is the root of missionlog's own errors. The libraries raise their own
``ValueError`` subclasses (``fusion.errors.FusionInputError``, ``planner.errors.PlannerConfigError``)
so that they stay independent of missionlog; the CLI treats all of them, and pydantic's
``ValidationError``, as bad input.
"""

from __future__ import annotations

from pydantic import ValidationError

from fusion.errors import FusionInputError
from planner.errors import PlannerConfigError


class MissionlogError(Exception):
    """Root of missionlog's errors."""


class InputError(MissionlogError, ValueError):
    """Bad user input (file, flag, message). The message starts with the field that is wrong."""


class RecordingError(MissionlogError):
    """A recording cannot be read or is not a missionlog recording."""


BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (
    InputError,
    RecordingError,
    FusionInputError,
    PlannerConfigError,
    ValidationError,
)


def one_line(err: BaseException, *, source: str | None = None) -> str:
    """Render an error as a single line: ``<source>: <field>: <problem>``."""
    if isinstance(err, ValidationError):
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first.get("loc", ())) or "input"
        msg = f"{loc}: {first.get('msg', 'invalid')}"
        if len(err.errors()) > 1:
            msg += f" (and {len(err.errors()) - 1} more)"
    else:
        msg = str(err)
    msg = " ".join(msg.split())
    return f"{source}: {msg}" if source else msg


def validation_error_to_input_error(err: ValidationError, prefix: str = "") -> InputError:
    """Convert a pydantic ValidationError into an InputError with the field path prefixed."""
    line = one_line(err)
    return InputError(f"{prefix}{line}" if prefix else line)
