"""Shared CLI helpers: scenario flags, JSON output, atomic writes, --set parsing."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from missionlog.errors import InputError


def add_scenario_arg(parser: argparse.ArgumentParser) -> None:
    """``--scenario NAME|FOLDER`` (default: the embedded walker-ranch)."""
    parser.add_argument(
        "--scenario",
        default="walker-ranch",
        help="embedded scenario name or path to a scenario folder (default: walker-ranch)",
    )


def add_json_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one machine-readable JSON object")


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout; non-finite floats are an error, never NaN/null."""
    json.dump(obj, sys.stdout, allow_nan=False, separators=(",", ":"))
    sys.stdout.write("\n")
    sys.stdout.flush()


@contextmanager
def atomic_path(target: str | Path, suffix: str = ""):
    """Yield a temporary path beside ``target``; rename it onto ``target`` only on success."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or ".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the result the mode an ordinary open() would (umask applied).
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(target: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` then rename onto ``target`` (nothing half-written on failure)."""
    with atomic_path(target, suffix=Path(target).suffix) as tmp:
        write(tmp)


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
