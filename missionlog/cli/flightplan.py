"""``missionlog flightplan IN.mcap --format plan|kml|gpx -o FILE``: the flown path as a flight plan."""

from __future__ import annotations

import argparse
from pathlib import Path

from missionlog.cli._common import add_json_arg, print_json
from missionlog.errors import InputError
from missionlog.export.flightplan import FORMATS
from missionlog.safe_files import check_outputs


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``flightplan`` verb."""
    p = sub.add_parser("flightplan", help="write the flown (or planned) path as QGroundControl .plan, KML or GPX")
    p.add_argument("recording", help="mission recording (.mcap)")
    p.add_argument("-o", "--output", required=True, help="file to write")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="plan (QGroundControl), kml or gpx (default: from the output's suffix)")
    p.add_argument("--altitude-m", type=float, default=60.0, help="flight altitude above launch, m (default 60)")
    p.add_argument("--planned", action="store_true",
                   help="the cells the planner chose (/planner/step) instead of the flown ones (/uas/observation)")
    p.add_argument("--merge-straight", action="store_true",
                   help="keep only the ends of straight runs of cells (fewer waypoints, same path)")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the flight plan, print a short summary; exit code."""
    from missionlog.export.flightplan import write_flightplan

    check_outputs([("-o", args.output)], inputs=[("recording", args.recording)])

    fmt = args.format or Path(args.output).suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise InputError(f"--format: cannot tell the format from {args.output!r}; give one of {', '.join(FORMATS)}")
    path = write_flightplan(args.recording, args.output, fmt, altitude_m=args.altitude_m, planned=args.planned,
                            merge_straight=args.merge_straight)
    if args.json:
        print_json({"output": args.output, "format": fmt, "waypoints": path.n_waypoints,
                    "altitude_m": args.altitude_m, "planned": args.planned})
    else:
        print(f"wrote {args.output}: {fmt}, {path.n_waypoints} waypoints at {args.altitude_m:g} m ({path.name})")
    return 0
