"""``missionlog simulate``: a simulated mission (rescuer inputs at step 0, timed inputs later), recorded to MCAP."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from missionlog.area.clock import DEFAULT_START_TIME, parse_start_time
from missionlog.area.scenario import Scenario, load_scenario
from missionlog.area.terrain import DEFAULT_AGL_M, DEFAULT_GROUND_SPEED_M_S
from missionlog.cli import _fleet
from missionlog.cli._common import add_json_arg, add_scenario_arg, parse_set_args, print_json
from missionlog.cli._ipp import add_ipp_args, ipp_of_args
from missionlog.core.errors import InputError, printable
from missionlog.core.outputs import check_recording_output
from missionlog.core.signals import StopFlag, stop_on_signals
from missionlog.mission.arrivals import TimedInputs
from missionlog.mission.fleet import record_fleet_mission
from missionlog.mission.inputs_file import TimedInput, read_inputs_file
from missionlog.mission.ipp import mission_ipp
from missionlog.mission.run import MissionResult, record_mission
from missionlog.mission.spec import make_spec
from planner import planner_names
from planner.presets import preset_names
from planner.search_theory import POA_PRIORS


def add_planner_args(p: argparse.ArgumentParser, *, required: bool = False) -> None:
    """``--planner``, ``--preset``, ``--set`` (shared by simulate, live and replan)."""
    p.add_argument("--planner", default=None if not required else "pomcp", metavar="NAME",
                   help="a registered planner: pomcp (default), lawnmower (operational baseline), greedy, "
                   "or one a package registers (missionlog.planners entry points; now: "
                   f"{', '.join(planner_names())})")
    p.add_argument("--preset", default=None, help=f"planner settings preset: {', '.join(preset_names())} (default: default)")
    p.add_argument("--set", dest="set_items", action="append", metavar="KEY=VALUE",
                   help="override a planner setting, e.g. --set tree_queries=200 or --set pomcp.c=10 (repeatable)")


def add_force_arg(p: argparse.ArgumentParser) -> None:
    """``--force``: discard an ``OUT.mcap.part`` left by a crash (otherwise refused: recover it first)."""
    p.add_argument("--force", action="store_true",
                   help="discard an OUT.mcap.part left by a crashed run (default: refuse; save it with missionlog recover)")


def add_ipp_from_arg(p: argparse.ArgumentParser) -> None:
    """``--ipp-from NAME``: the point of the team's map that is the IPP (simulate, live, fuse)."""
    p.add_argument("--ipp-from", default=None, metavar="NAME",
                   help="with a team's map as inputs: the title of its point that is the IPP (default: the point "
                   "titled IPP, PLS or LKP, if any)")


def add_seed_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="mission seed (all randomness derives from it; default 0)")


def report_input(*, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None:
    """Print a rejected input on stderr, one line (the mission goes on)."""
    if not accepted:
        print(f"missionlog: input {index} (line {item.line}, step {item.at_step}) rejected: {printable(reason or '')}",
              file=sys.stderr)


def format_result(result: MissionResult) -> str:
    """A short summary: found, steps, path, rewards, inputs, output."""
    s = result.summary()
    head = (f"found the target at step {s['steps']}" if s["found"]
            else f"target not found after {s['steps']} steps ({s['reason']})")
    lines = [
        head,
        f"  path: {s['path_cells']} cells ({s['distinct_cells']} distinct), from ({result.path[0][0]}, "
        f"{result.path[0][1]}) to ({s['final_cell'][0]}, {s['final_cell'][1]}), battery left {s['battery']}",
        f"  reward: discounted {s['discounted_reward']:.4g}, undiscounted {s['undiscounted_reward']:.4g}, "
        f"per step {s['reward_per_step']:.4g}",
        f"  inputs: {s['inputs_accepted']} accepted, {s['inputs_rejected']} rejected; map revisions {s['map_revisions']}",
    ]
    if s["output"]:
        lines.append(f"  recording: {s['output']}")
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate a mission and record it to MCAP")
    add_scenario_arg(p)
    p.add_argument("--rescuer", type=int, default=None,
                   help="the rescuer whose shipped inputs arrive at step 0 (required without --inputs-file or an IPP)")
    p.add_argument("--start", default=None, help="named launch point of the scenario (default: its first)")
    add_planner_args(p)
    add_seed_arg(p)
    p.add_argument("--inputs-file", default=None,
                   help="JSONL of timed operator inputs (each with at_step), or a team's map exported from "
                   "CalTopo/SARTopo, Google Earth or QGIS (.geojson/.json FeatureCollection, .kml, .kmz): its features "
                   "arrive at step 0 (docs/incident.md)")
    add_ipp_from_arg(p)
    add_ipp_args(p)
    p.add_argument("--features", choices=("all", "geographic"), default="all",
                   help="fusion features: all (geographic + semantic) or geographic only")
    p.add_argument("--poa-prior", choices=POA_PRIORS, default="map",
                   help="prior of the per-step POA/POS log (/search/pos): map (the fused map, default), truth "
                   "(the scenario's truth model), uniform, or lpb (the IPP's lost-person prior)")
    p.add_argument("--record-timing", action="store_true",
                   help="also log wall-clock timings on /timing (the file is then not reproducible)")
    add_flight_args(p, start_time=True)
    _fleet.add_fleet_args(p)
    p.add_argument("-o", "--output", required=True, help="output recording OUT.mcap")
    add_force_arg(p)
    add_json_arg(p)
    p.set_defaults(func=run)


def add_flight_args(p: argparse.ArgumentParser, *, start_time: bool) -> None:
    """``--start-time`` (simulate), ``--ground-speed`` and ``--agl`` (simulate and live)."""
    if start_time:
        p.add_argument("--start-time", default=None, metavar="ISO8601",
                       help=f"mission-clock time of step 0, e.g. 2024-05-01T14:30:00Z (default: the fixed epoch "
                       f"{DEFAULT_START_TIME}, so that recordings are reproducible)")
    p.add_argument("--ground-speed", type=float, default=None, metavar="M_S",
                   help=f"UAS ground speed, m/s: a step lasts one ground cell at it (default {DEFAULT_GROUND_SPEED_M_S:g})")
    p.add_argument("--agl", type=float, default=DEFAULT_AGL_M, metavar="M",
                   help=f"flying height above the terrain, m (the UAS altitude in the views; default {DEFAULT_AGL_M:g})")


def resolve_start(scenario: Scenario, start: str | None) -> str:
    """The named start, or the scenario's first launch point; InputError when it has none."""
    if start is not None:
        return start
    first = scenario.first_start
    if first is None:
        raise InputError("--start: the scenario has no named launch points; pass --start")
    return first


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    ipp = mission_ipp(scenario, ipp_of_args(args, subject_alone_ok=bool(args.inputs_file)))
    if args.rescuer is None and not args.inputs_file and ipp is None and scenario.rescuer_files:
        args.rescuer = min(scenario.rescuer_files)  # the embedded default's first rescuer, as `make demo` flies
        print(f"missionlog simulate: no --rescuer, --inputs-file or --ipp: flying rescuer {args.rescuer}'s shipped "
              "inputs", file=sys.stderr)
    if args.rescuer is None and not args.inputs_file and ipp is None:
        raise InputError("--rescuer: give a rescuer (its shipped inputs), --inputs-file or an IPP (--ipp, or a "
                         "scenario with ipp.json), or several")
    overrides: dict[str, Any] = parse_set_args(args.set_items)
    fleet = _fleet.wants_fleet(args)
    clock: dict[str, Any] = {"agl_m": args.agl,
                             "ground_speed_m_s": _fleet.fleet_speed(args) if fleet else args.ground_speed}
    if args.start_time is not None:
        clock.update(start_ns=parse_start_time(args.start_time), clock="given")
    default_planner = _fleet.DEFAULT_FLEET_PLANNER if fleet else "pomcp"
    extra: dict[str, Any] = {"fleet": True} if fleet else {}
    spec = make_spec(scenario, planner=args.planner or default_planner, start=resolve_start(scenario, args.start),
                     rescuer=args.rescuer, preset=args.preset or "default", overrides=overrides, seed=args.seed,
                     features=args.features, record_timing=args.record_timing, poa_prior=args.poa_prior, ipp=ipp,
                     **extra, **clock)
    mission_fleet = _fleet.fleet_of_args(args, spec) if fleet else None
    if not str(args.output).endswith(".mcap"):
        raise InputError(f"-o: {args.output!r} must end in .mcap")
    timed = read_inputs_file(args.inputs_file, ipp_from=args.ipp_from, subject=getattr(args, "subject", None),
                             note=lambda text: print(f"missionlog simulate: {printable(text)}", file=sys.stderr)
                             ) if args.inputs_file else []
    if args.ipp_from is not None and not args.inputs_file:
        raise InputError("--ipp-from: only with --inputs-file (a team's map)")
    check_recording_output(args.output, force=args.force, inputs=[("--inputs-file", args.inputs_file)])
    stop = StopFlag()
    if mission_fleet is not None:  # K aircraft on one belief (docs/fleet.md)
        with stop_on_signals(stop):
            fresult = record_fleet_mission(spec, mission_fleet, args.output, inputs=TimedInputs(timed, "inputs-file"),
                                           stop=stop, on_input=report_input)
        if args.json:
            print_json(fresult.summary())
        else:
            print(_fleet.format_fleet_result(fresult))
        return 0
    with stop_on_signals(stop):  # Ctrl-C / SIGTERM: finish the step in flight, log "interrupted", close the file
        result = record_mission(spec, args.output, inputs=TimedInputs(timed, "inputs-file"), stop=stop,
                                on_input=report_input)
    if args.json:
        print_json(result.summary())
    else:
        print(format_result(result))
    return 0
