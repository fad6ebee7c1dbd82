"""``missionlog flightplan IN.mcap --format plan|kml|gpx|caltopo -o FILE``: the flown path as a flight plan."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from missionlog.area.terrain import DEFAULT_AGL_M, DEFAULT_GROUND_SPEED_M_S
from missionlog.cli._common import add_json_arg, print_json, scenario_folder
from missionlog.core.errors import InputError, RecordingError
from missionlog.core.outputs import check_outputs
from missionlog.views.flightplan import DEFAULT_ENDURANCE_MIN, FORMATS
from missionlog.views.profile import DEFAULT_CLEARANCE_M


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``flightplan`` verb."""
    p = sub.add_parser("flightplan", help="write the flown (or planned) path as QGroundControl .plan, KML, GPX or CalTopo GeoJSON",
                       description="Every cell waypoint flies --agl metres above the scenario's terrain; legs are "
                       "checked against the highest terrain they cross and get climb/descent steps when they "
                       "would come closer than --clearance. .plan altitudes are AMSL (QGC 'calculated above "
                       "terrain'), GPX ele AMSL, KML absolute.")
    p.add_argument("recording", help="mission recording (.mcap)")
    p.add_argument("-o", "--output", required=True, help="file to write")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="plan (QGroundControl), kml, gpx or caltopo (a GeoJSON CalTopo/SARTopo imports: the path "
                   "as a line, waypoints and launch as markers, with titles; default: from the output's suffix, "
                   ".geojson is caltopo)")
    p.add_argument("--agl", type=float, default=DEFAULT_AGL_M,
                   help=f"flying height above the terrain at every cell, m (default {DEFAULT_AGL_M:g})")
    p.add_argument("--altitude-m", dest="agl", type=float, help=argparse.SUPPRESS)  # the old name
    p.add_argument("--clearance", type=float, default=DEFAULT_CLEARANCE_M,
                   help=f"least height above the highest terrain of any leg, m (default {DEFAULT_CLEARANCE_M:g})")
    p.add_argument("--altitude-reference", choices=("terrain", "launch"), default="terrain",
                   help="terrain (default; needs a scenario with terrain) or launch (constant height above the "
                   "launch point, NOT terrain-safe)")
    p.add_argument("--speed", type=float, default=DEFAULT_GROUND_SPEED_M_S,
                   help=f"ground speed, m/s (DO_CHANGE_SPEED, hoverSpeed; default {DEFAULT_GROUND_SPEED_M_S:g})")
    p.add_argument("--endurance-min", type=float, default=DEFAULT_ENDURANCE_MIN,
                   help=f"the vehicle's flight time, minutes: a warning when the plan needs more (default "
                   f"{DEFAULT_ENDURANCE_MIN:g})")
    p.add_argument("--include-truth", action="store_true",
                   help="also write the simulated target, named and described as simulated (never for a real search)")
    p.add_argument("--scenario", default=None, help="the recording's scenario, when neither installed nor attached")
    p.add_argument("--planned", action="store_true",
                   help="the cells the planner chose (/planner/step) instead of the flown ones (/uas/observation)")
    p.add_argument("--merge-straight", action="store_true",
                   help="keep only the ends of straight runs of cells (fewer waypoints, same path)")
    p.add_argument("--aircraft", default=None, metavar="NAME",
                   help="a fleet recording: only this aircraft's plans (with --sortie N and -o FILE: one plan); "
                   "without it -o is a folder that gets DIR/<aircraft>-sortie<N>.<format> for every sortie")
    p.add_argument("--sortie", type=int, default=None, metavar="N", help="a fleet recording: only sortie N (1 = first)")
    p.add_argument("--separation-m", type=float, default=None, metavar="M",
                   help="a fleet recording: aircraft i flies --agl + i * M above the terrain (default 20)")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the flight plan, print a short summary and the warnings; exit code."""
    from missionlog.views.flightplan import PlanOptions, write_flightplan

    if _is_fleet(args.recording):
        return _run_fleet(args)
    for flag, v in (("--aircraft", args.aircraft), ("--sortie", args.sortie), ("--separation-m", args.separation_m)):
        if v is not None:
            raise InputError(f"{flag}: only for a fleet recording (simulate --aircraft K / --fleet FILE.json)")
    check_outputs([("-o", args.output)], inputs=[("recording", args.recording),
                                               ("--scenario", scenario_folder(args.scenario))])

    suffix = Path(args.output).suffix.lstrip(".").lower()
    fmt = args.format or {"geojson": "caltopo"}.get(suffix, suffix)
    if fmt not in FORMATS:
        raise InputError(f"--format: cannot tell the format from {args.output!r}; give one of {', '.join(FORMATS)}")
    opts = PlanOptions(agl_m=args.agl, clearance_m=args.clearance, reference=args.altitude_reference,
                       speed_m_s=args.speed, endurance_min=args.endurance_min, include_truth=args.include_truth)
    report = write_flightplan(args.recording, args.output, fmt, opts, planned=args.planned,
                              merge_straight=args.merge_straight, scenario=args.scenario)
    if args.json:
        print_json({"output": args.output, "format": fmt, "planned": args.planned, **report.to_json()})
        return 0
    for w in report.warnings:
        print(f"missionlog flightplan: warning: {w}", file=sys.stderr)
    info = report.to_json()
    frame = (f"{args.agl:g} m above terrain (AMSL {info['home_amsl_m']:.0f} m at launch)"
             if info["reference"] == "terrain" else f"{args.agl:g} m above launch")
    print(f"wrote {args.output}: {fmt}, {info['waypoints']} waypoints at {frame}, about "
          f"{info['estimated_flight_min']:.1f} min at {args.speed:g} m/s, fence {info['fence_vertices']} vertices "
          f"({report.path.name})")
    return 0


def _is_fleet(recording: str) -> bool:
    """Whether ``recording`` is a fleet mission's (False for anything the single-aircraft path reports on)."""
    from missionlog.readback.fleet import is_fleet
    from missionlog.readback.reader import Recording

    if not Path(recording).is_file():
        return False
    try:
        return is_fleet(Recording(recording).start)
    except (RecordingError, InputError):
        return False  # the single-aircraft path says what is wrong with it


def _fleet_outputs(args: argparse.Namespace, plans: list, fmt: str) -> list[Path]:
    """One file (``--aircraft NAME --sortie N -o FILE``) or ``DIR/<aircraft>-sortie<N>.<format>`` each."""
    if args.aircraft is not None and args.sortie is not None:
        return [Path(args.output)]
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"-o: {args.output!r} is a file; a fleet's plans go in a folder (or give --aircraft and --sortie)")
    if not out.parent.is_dir():
        raise InputError(f"-o: folder {str(out.parent)!r} does not exist")
    return [out / p.file_name(fmt) for p in plans]


def _run_fleet(args: argparse.Namespace) -> int:
    """Every sortie of every aircraft (or the one asked for) as a plan; nothing written unless all pass."""
    from missionlog.views.fleet_flightplan import (
        DEFAULT_SEPARATION_M,
        fleet_plans,
        write_fleet_plans,
    )
    from missionlog.views.flightplan import PlanOptions

    if args.planned:
        raise InputError("--planned: not for a fleet recording (its plans are the flown sorties)")
    if args.include_truth:
        raise InputError("--include-truth: not for a fleet recording's sortie plans")
    if args.sortie is not None and args.aircraft is None:
        raise InputError("--sortie: give --aircraft NAME with it")
    fmt = args.format or ({"geojson": "caltopo"}.get(Path(args.output).suffix.lstrip(".").lower(),
                                                       Path(args.output).suffix.lstrip(".").lower()))
    if fmt not in FORMATS:
        raise InputError(f"--format: give one of {', '.join(FORMATS)} for a fleet's plans")
    opts = PlanOptions(agl_m=args.agl, clearance_m=args.clearance, reference=args.altitude_reference,
                       include_truth=False)
    plans = fleet_plans(args.recording, opts, separation_m=DEFAULT_SEPARATION_M if args.separation_m is None
                        else args.separation_m, scenario=args.scenario, aircraft=args.aircraft, sortie=args.sortie)
    outputs = _fleet_outputs(args, plans, fmt)
    check_outputs([(f"-o ({o.name})", o) for o in outputs], inputs=[("recording", args.recording),
                                                                      ("--scenario", scenario_folder(args.scenario))])
    if len(outputs) > 1 or not Path(args.output).suffix:
        Path(args.output).mkdir(exist_ok=True)
    reports = write_fleet_plans(plans, fmt, outputs)
    rows = []
    for p, out, rep in zip(plans, outputs, reports, strict=True):
        info = rep.to_json()
        rows.append({"aircraft": p.aircraft, "sortie": p.sortie, "output": str(out), "landed": p.landed,
                     "moves": p.cells_flown, "agl_m": p.opts.agl_m, "speed_m_s": p.opts.speed_m_s,
                     "endurance_min": p.opts.endurance_min, "horizontal_flight_min": p.horizontal_min,
                     "estimated_flight_min": info["estimated_flight_min"],
                     "waypoints": info["waypoints"], "warnings": info["warnings"]})
    if args.json:
        print_json({"format": fmt, "plans": rows})
        return 0
    for r in rows:
        for w in r["warnings"]:
            print(f"missionlog flightplan: warning: {r['aircraft']} sortie {r['sortie']}: {w}", file=sys.stderr)
        print(f"wrote {r['output']}: {r['aircraft']} sortie {r['sortie']}, {r['moves']} moves at {r['agl_m']:g} m "
              f"above terrain, {r['horizontal_flight_min']:.1f} min of legs at {r['speed_m_s']:g} m/s (about "
              f"{r['estimated_flight_min']:.1f} with the climbs) of {r['endurance_min']:.1f} min")
    return 0
