"""Shared CLI helpers: scenario flags, JSON output, --set parsing (atomic writes: missionlog.core.files)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from missionlog.core.errors import InputError
from missionlog.core.files import atomic_path, write_atomic

__all__ = [
    "add_json_arg", "add_scenario_arg", "atomic_path", "parse_int_list", "parse_name_list", "parse_set_args",
    "print_json", "scenario_folder", "write_atomic",
]


def add_scenario_arg(parser: argparse.ArgumentParser) -> None:
    """``--scenario NAME|FOLDER`` (default: the embedded walker-ranch)."""
    parser.add_argument(
        "--scenario",
        default="walker-ranch",
        help="embedded scenario name or path to a scenario folder (default: walker-ranch)",
    )


def scenario_folder(name_or_path: str | None) -> str | None:
    """The folder a ``--scenario`` value reads (an input: no output may be written into it), or None."""
    if not name_or_path:
        return None
    from missionlog.area.scenario import resolve_scenario_path

    try:
        return str(resolve_scenario_path(name_or_path))
    except InputError:
        return None  # the verb names the bad scenario itself


def add_json_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one machine-readable JSON object")


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout; non-finite floats are an error, never NaN/null."""
    json.dump(obj, sys.stdout, allow_nan=False, separators=(",", ":"))
    sys.stdout.write("\n")
    sys.stdout.flush()


def print_failures(exc: Any, results: Any) -> int:
    """Report an evaluation's failed episodes (``EvaluationFailed``) on stderr, at most 20 named; exit code 1."""
    for f in exc.failures[:20]:
        print(f"missionlog evaluate: failed: {f.line()}", file=sys.stderr)
    kept = f"; the finished ones are in {results}" if results else ""
    print(f"missionlog evaluate: {len(exc.failures)} episodes failed{kept}", file=sys.stderr)
    return 1


def parse_set_args(items: list[str] | None) -> dict[str, Any]:
    """``--set key=value`` pairs into a dict; values parsed as JSON when they can be."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(f"--set: {item!r} must be key=value")
        key, _, raw = item.partition("=")
        key = key.strip()
        if not key:
            raise InputError(f"--set: {item!r} has an empty key")
        try:
            val: Any = json.loads(raw)
        except json.JSONDecodeError:
            val = raw
        if isinstance(val, float) and not math.isfinite(val):
            raise InputError(f"--set: {key}: value must be finite")
        out[key] = val
    return out


def parse_int_list(text: str, flag: str) -> list[int]:
    """``1,2,3`` into [1, 2, 3]; InputError naming the flag otherwise."""
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"{flag}: {text!r} must be a comma-separated list of integers") from None
    if not vals:
        raise InputError(f"{flag}: empty list")
    return vals


def parse_name_list(text: str, flag: str) -> list[str]:
    vals = [x.strip() for x in text.split(",") if x.strip()]
    if not vals:
        raise InputError(f"{flag}: empty list")
    return vals
