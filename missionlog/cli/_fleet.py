"""The fleet flags of ``simulate`` (issue 29): ``--aircraft K``, ``--fleet FILE.json``, ``--endurance-min``, ``--swap-min``."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from missionlog.area.terrain import DEFAULT_GROUND_SPEED_M_S
from missionlog.core.errors import InputError
from missionlog.core.json_input import parse_json
from missionlog.core.limits import MAX_FUSE_INPUTS_BYTES, read_bounded
from missionlog.mission.fleet import (
    FleetMissionResult,
    MissionFleet,
    fleet_of_file,
    identical_aircraft,
)
from missionlog.mission.spec import MissionSpec

DEFAULT_FLEET_PLANNER = "fleet_pomcp"


def add_fleet_args(p: argparse.ArgumentParser) -> None:
    """The flags that make a mission a fleet's (docs/fleet.md)."""
    p.add_argument("--aircraft", type=int, default=None, metavar="K",
                   help="fly K identical aircraft from the --start launch point on one belief (default planner "
                   f"{DEFAULT_FLEET_PLANNER}; docs/fleet.md)")
    p.add_argument("--fleet", default=None, metavar="FILE.json",
                   help="the aircraft of the mission: a JSON list of {name, start, endurance_min, speed_m_s, swap_min}")
    p.add_argument("--endurance-min", type=float, default=None,
                   help="minutes of flight a battery (then as many sorties as the clock allows; default: one sortie "
                   "of the preset's battery_max)")
    p.add_argument("--swap-min", type=float, default=None, help="minutes on the ground between sorties (default 0)")
    p.add_argument("--takeoff-landing-min", type=float, default=None,
                   help="minutes of each battery kept for take-off, climb, descent and landing (with --endurance-min; "
                   "default 0)")


def fleet_speed(args: argparse.Namespace) -> float | None:
    """The mission clock's speed with ``--fleet`` and no ``--ground-speed``: the slowest aircraft's."""
    if args.fleet is None or args.ground_speed is not None:
        return args.ground_speed
    data = _read_fleet(args.fleet)
    items = data.get("aircraft") if isinstance(data, dict) else data
    if not isinstance(items, list):
        return None  # fleet_of_file says what is wrong with it
    speeds = [a.get("speed_m_s", DEFAULT_GROUND_SPEED_M_S) for a in items if isinstance(a, dict)]
    good = [float(v) for v in speeds if isinstance(v, int | float) and not isinstance(v, bool) and 0 < v <= 100]
    return min(good) if good and len(good) == len(speeds) else None  # a bad speed: fleet_of_file names it


def wants_fleet(args: argparse.Namespace) -> bool:
    """Whether any fleet flag was given (without one the mission is today's single-aircraft mission)."""
    return any(getattr(args, k, None) is not None
               for k in ("aircraft", "fleet", "endurance_min", "swap_min", "takeoff_landing_min"))


def _read_fleet(path: str) -> Any:
    data = read_bounded(path, MAX_FUSE_INPUTS_BYTES, label="--fleet")
    value, error = parse_json(data.decode("utf-8", errors="surrogateescape"), where="--fleet")
    if error is not None:
        raise InputError(error)
    return value


def fleet_of_args(args: argparse.Namespace, spec: MissionSpec) -> MissionFleet:
    """The mission's fleet from the flags (InputError naming the flag or ``fleet[i].field``)."""
    if args.fleet is not None:
        if args.aircraft is not None:
            raise InputError("--aircraft: give --aircraft K or --fleet FILE.json, not both")
        for flag, v in (("--endurance-min", args.endurance_min), ("--swap-min", args.swap_min),
                        ("--takeoff-landing-min", args.takeoff_landing_min)):
            if v is not None:
                raise InputError(f"{flag}: with --fleet each aircraft's file entry gives it")
        return fleet_of_file(spec, _read_fleet(args.fleet))
    return identical_aircraft(spec, 1 if args.aircraft is None else args.aircraft, endurance_min=args.endurance_min,
                              swap_min=args.swap_min, takeoff_landing_min=args.takeoff_landing_min)


def format_fleet_result(result: FleetMissionResult) -> str:
    """A short summary of a fleet mission: found (by whom), steps and minutes, then one line an aircraft."""
    s = result.summary()
    head = (f"found the target at step {s['steps']} ({s['minutes']:.1f} min) by {s['found_by']}" if s["found"]
            else f"target not found after {s['steps']} steps ({s['minutes']:.1f} min, {s['reason']})")
    lines = [head, f"  reward: discounted {s['discounted_reward']:.4g}, undiscounted {s['undiscounted_reward']:.4g}",
             f"  inputs: {s['inputs_accepted']} accepted, {s['inputs_rejected']} rejected; map revisions "
             f"{s['map_revisions']}"]
    for a in s["fleet"]:
        lines.append(f"  {a['name']}: from ({a['start'][0]}, {a['start'][1]}), {a['sorties']} sorties, "
                     f"{a['steps']} steps flown ({a['minutes_flown']:.1f} min)")
    if s["output"]:
        lines.append(f"  recording: {s['output']}")
    return "\n".join(lines)


def note(text: str) -> None:
    """A line on stderr from the fleet path."""
    print(f"missionlog: {text}", file=sys.stderr)


def is_fleet_recording(recording: str) -> bool:
    """Whether ``recording`` is a readable fleet recording (False otherwise: the verb reports on it)."""
    from pathlib import Path

    from missionlog.core.errors import RecordingError
    from missionlog.readback.fleet import is_fleet
    from missionlog.readback.reader import Recording

    if not Path(recording).is_file():
        return False
    try:
        return is_fleet(Recording(recording, allow_incomplete=True).start)
    except (RecordingError, InputError):
        return False

