"""``missionlog live``: a mission in real time, simulated or flown by a MAVLink vehicle, watched live.

Operator inputs arrive as JSON lines (``--inputs``: stdin, a FIFO or a UDP port) and from
Foxglove's Publish panel; with ``--vehicle mavlink:URL`` the planned cells are flown by an
ArduPilot Copter or PX4 vehicle and the observations come from a detector or an operator
(``--detections``). See README "Flying a real or SITL vehicle" for the safety notes.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

from missionlog.area.scenario import load_scenario
from missionlog.area.terrain import DEFAULT_GROUND_SPEED_M_S
from missionlog.cli import _fleet
from missionlog.cli._common import add_json_arg, add_scenario_arg, parse_set_args, print_json
from missionlog.cli._ipp import add_ipp_args, ipp_of_args
from missionlog.cli.simulate import (
    add_flight_args,
    add_force_arg,
    add_ipp_from_arg,
    add_planner_args,
    add_seed_arg,
    format_result,
    resolve_start,
)
from missionlog.core.errors import InputError, printable
from missionlog.core.limits import MAX_LINE_CHARS, MAX_STEP_SECONDS
from missionlog.core.outputs import check_recording_output, part_of
from missionlog.live.fleet_vehicles import parse_vehicles
from missionlog.live.flight import LiveOptions, LiveResult, fly_live, live_overrides
from missionlog.live.sensors import get_source, source_names
from missionlog.live.vehicle import FlightSettings
from missionlog.live.vehicle.flight import END_ACTIONS, EndReport
from missionlog.live.viewers.foxglove_live import parse_host_port
from missionlog.mission.inputs_file import TimedInput, read_inputs_file
from missionlog.mission.ipp import mission_ipp
from missionlog.mission.spec import make_spec

RERUN_DEFAULT = "127.0.0.1:9876"  # Rerun's usual gRPC port


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("live", help="fly a mission in real time (simulated or a MAVLink vehicle), inputs and "
                                    "detections as JSON lines, live Foxglove/Rerun views")
    add_scenario_arg(p)
    p.add_argument("--rescuer", type=int, default=None, help="a rescuer whose shipped inputs are fused before step 0")
    p.add_argument("--start", default=None, help="named launch point (default: the scenario's first)")
    add_planner_args(p)
    add_seed_arg(p)
    p.add_argument("--step-seconds", type=float, default=1.0,
                   help="wall-clock seconds per planner step of the simulated vehicle (default 1)")
    p.add_argument("--features", choices=("all", "geographic"), default="all", help="fusion features")
    p.add_argument("--inputs-file", default=None,
                   help="JSONL of timed operator inputs (each with at_step), arriving beside the live ones, or a "
                   "team's map (.geojson/.json FeatureCollection, .kml, .kmz) whose features arrive at step 0")
    add_ipp_from_arg(p)
    add_ipp_args(p)
    add_flight_args(p, start_time=False)  # --agl (also the flown vehicle's height) and --ground-speed
    p.add_argument("--record-timing", action="store_true", help="also log wall-clock timings on /timing")
    v = p.add_argument_group("vehicle")
    v.add_argument("--vehicle", action="append", default=None, metavar="[NAME=]sim|mavlink:URL",
                   help="sim (default) or mavlink:URL with a pymavlink connection string: udpin:0.0.0.0:14550, "
                   "udpout:HOST:PORT, tcp:127.0.0.1:5760, /dev/ttyUSB0,57600; a fleet flown live: NAME=mavlink:URL "
                   "once per aircraft (uas1..uasK with --aircraft K, the names of --fleet; NAME=sim beside them)")
    v.add_argument("--separation-m", type=float, default=None, metavar="M",
                   help="a fleet flown live: aircraft i of the fleet flies --agl + i * M above the terrain (default 20)")
    v.add_argument("--link-timeout", type=float, default=30.0, help="seconds to wait for the first HEARTBEAT (30)")
    v.add_argument("--link-lost", type=float, default=5.0,
                   help="seconds without a HEARTBEAT mid-flight that count as a lost link (5)")
    v.add_argument("--takeoff", action="store_true", help="arm and climb to --agl (else expect an airborne vehicle)")
    v.add_argument("--tolerance", type=float, default=None,
                   help="arrival tolerance in ground metres (default: a quarter of the cell)")
    v.add_argument("--leg-timeout", type=float, default=60.0, help="seconds before a leg ends as a timeout (60)")
    v.add_argument("--min-battery", type=float, default=25.0,
                   help="stop below this battery percentage (25; 0 also stops watching for an unknown level)")
    v.add_argument("--battery-grace", type=float, default=5.0,
                   help="seconds the battery level may be unknown (MAVLink -1) or unreported before the mission stops (5)")
    v.add_argument("--on-end", default="hold", metavar="|".join(END_ACTIONS),
                   help="what the vehicle is told when the mission stops commanding it: hold (default: ArduPilot "
                        "LOITER, PX4 HOLD), rtl, land or none; nothing on a pilot takeover, the autopilot's own "
                        "failsafe on a lost link (docs/live.md)")
    s = p.add_argument_group("sensor and inputs")
    names = source_names()
    s.add_argument("--sensor", choices=names, default=None,
                   help="the observation source: sim (default with --vehicle sim) or detections (default with a "
                        "MAVLink vehicle); " + "; ".join(f"{n}: {get_source(n).help}" for n in names).replace("%", "%%"))
    for name in names:  # each source brings its own flags (missionlog.live.sensors)
        get_source(name).add_arguments(s)
    s.add_argument("--inputs", default="stdin", help="operator inputs: stdin (default), a FIFO or udp:[HOST:]PORT")
    w = p.add_argument_group("live viewers")
    w.add_argument("--foxglove", default=None, metavar="[HOST:]PORT", help="serve a Foxglove WebSocket (127.0.0.1)")
    w.add_argument("--rerun", nargs="?", const=RERUN_DEFAULT, default=None, metavar="[HOST:]PORT",
                   help=f"serve the live Rerun view over gRPC (default {RERUN_DEFAULT})")
    w.add_argument("--rerun-memory", default="512MiB", help="memory the Rerun server keeps for late viewers")
    p.add_argument("-o", "--output", required=True, help="output recording OUT.mcap")
    p.add_argument("--console", default=None, metavar="URL",
                   help="attach to a running `missionlog console` (e.g. http://127.0.0.1:8750): shown on its page, "
                        "inputs from it instead of stdin")
    add_force_arg(p)
    _fleet.add_fleet_args(p)
    add_json_arg(p)
    p.set_defaults(func=run)


EXIT_INTERRUPTED = 130


def stdin_lines(fd: int | None = None, limit: int = MAX_LINE_CHARS) -> Iterator[str]:
    """Lines of stdin's bytes, decoded one by one; nothing but EOF ends the feed.

    A non-UTF-8 byte becomes a lone surrogate (``surrogateescape``), which the line parser
    rejects with its reason; a line over ``limit`` bytes is cut there (and rejected as too long),
    the rest of it skipped. Read with ``os.read`` on the descriptor: the reader thread then holds
    no lock of ``sys.stdin``'s buffer, which at interpreter exit would abort the process.
    """
    src = sys.stdin.fileno() if fd is None else fd
    buf = bytearray()
    skipping = False
    while True:
        try:
            block = os.read(src, 65536)
        except OSError:
            block = b""
        if not block:
            if buf and not skipping:
                yield buf.decode("utf-8", "surrogateescape")
            return
        buf += block
        while True:
            nl = buf.find(b"\n")
            if nl < 0:
                if len(buf) > limit:
                    if not skipping:
                        yield bytes(buf[: limit + 1]).decode("utf-8", "surrogateescape")
                    skipping = True
                    buf.clear()
                break
            line = bytes(buf[: nl + 1])
            del buf[: nl + 1]
            if skipping:
                skipping = False  # the end of an over-long line: already reported
                continue
            yield line[: limit + 1].decode("utf-8", "surrogateescape") if len(line) > limit + 1 else (
                line.decode("utf-8", "surrogateescape"))


def _report(*, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None:
    """One stderr line per input: accepted (applies from the next step) or rejected with the reason."""
    if accepted:
        print(f"missionlog live: input {index} accepted at step {item.at_step} (applies from step {item.at_step + 1})",
              file=sys.stderr, flush=True)
    else:
        print(f"missionlog live: input {index} (line {item.line}) rejected: {printable(reason or '')}",
              file=sys.stderr, flush=True)


def _report_detection(step: int, record: object, aircraft: str | None = None) -> None:
    """One stderr line per rejected report (a fleet's: the aircraft looking when it was taken)."""
    if not getattr(record, "accepted", True):
        who = f" for {aircraft}'s look" if aircraft is not None else ""
        print(f"missionlog live: report ({getattr(record, 'source', '?')} line {getattr(record, 'line', 0)}) at "
              f"step {step}{who} rejected: {printable(getattr(record, 'rejection_reason', '') or '')}", file=sys.stderr,
              flush=True)


def _end_after_error(report: EndReport) -> None:
    """One stderr line: what the vehicle was told after an error ended the mission."""
    print(f"missionlog live: on-end {report.action} after {printable(report.cause)}: "
          f"{report.commanded or 'nothing sent'}; {printable(report.result)}", file=sys.stderr, flush=True)


def _ready(urls: dict[str, str]) -> None:
    for name, url in urls.items():
        print(f"missionlog live: {name} at {url}", file=sys.stderr, flush=True)


def options_from(args: argparse.Namespace) -> LiveOptions:
    """The live options of the parsed flags (InputError naming the flag when bad)."""
    vehicle, _ = parse_vehicles(args.vehicle)
    flight = FlightSettings(agl_m=args.agl, takeoff=args.takeoff, tolerance_m=args.tolerance,
                            leg_timeout_s=args.leg_timeout, link_timeout_s=args.link_timeout,
                            link_lost_s=args.link_lost, min_battery_pct=args.min_battery,
                            battery_grace_s=args.battery_grace, on_end=args.on_end,
                            speed_mps=args.ground_speed if vehicle.kind == "mavlink" else None)  # asked when given
    # every source's flags are checked (a bad one is an error even for a source not chosen)
    sections = {name: get_source(name).settings_from_args(args) for name in source_names()}
    opts = LiveOptions(
        vehicle=vehicle, flight=flight, sensor=args.sensor, inputs=args.inputs,
        foxglove=parse_host_port(args.foxglove, "--foxglove") if args.foxglove is not None else None,
        rerun=parse_host_port(args.rerun, "--rerun") if args.rerun is not None else None,
        rerun_memory=args.rerun_memory,
    )
    opts = replace(opts, sensor_settings=sections[opts.sensor_kind])
    opts.check()
    return opts


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    start = resolve_start(scenario, args.start)
    if not (math.isfinite(args.step_seconds) and 0 < args.step_seconds <= MAX_STEP_SECONDS):
        raise InputError(f"--step-seconds: must be in (0, {MAX_STEP_SECONDS:g}], got {args.step_seconds!r}")
    if not str(args.output).endswith(".mcap"):
        raise InputError(f"-o: {args.output!r} must end in .mcap")
    opts = options_from(args)
    _, named = parse_vehicles(args.vehicle)
    ipp = mission_ipp(scenario, ipp_of_args(args, subject_alone_ok=bool(args.inputs_file)))
    fleet = _fleet.wants_fleet(args) or named is not None
    if not fleet and getattr(opts.sensor_section(), "aircraft_feeds", None):
        raise InputError("--detections: NAME=SPEC is an aircraft's own feed, only with a fleet (--aircraft, --fleet, "
                         "--vehicle NAME=...)")
    if fleet:
        from missionlog.live.fleet import check_fleet_options

        check_fleet_options(opts)
    speed = (_fleet.fleet_speed(args) or DEFAULT_GROUND_SPEED_M_S) if fleet else args.ground_speed
    spec = make_spec(scenario, planner=args.planner or (_fleet.DEFAULT_FLEET_PLANNER if fleet else "pomcp"),
                     start=start, rescuer=args.rescuer, preset=args.preset or "default", seed=args.seed,
                     overrides=live_overrides(parse_set_args(args.set_items), opts.sensor_kind),
                     features=args.features, mode="live", step_seconds=args.step_seconds,
                     start_ns=time.time_ns(), clock="wall-clock", record_timing=args.record_timing,
                     agl_m=args.agl, ground_speed_m_s=speed, ipp=ipp, **({"fleet": True} if fleet else {}))
    mission_fleet = _fleet.fleet_of_args(args, spec) if _fleet.wants_fleet(args) else None
    if named is not None:
        from missionlog.live.fleet_vehicles import (
            DEFAULT_SEPARATION_M,
            aircraft_settings,
            fleet_for_vehicles,
        )

        mission_fleet = fleet_for_vehicles(spec, mission_fleet, named)
        aircraft_settings(opts.flight, mission_fleet, DEFAULT_SEPARATION_M if args.separation_m is None
                          else args.separation_m)
    elif args.separation_m is not None:
        raise InputError("--separation-m: only for a fleet flown live (--vehicle NAME=mavlink:URL once per aircraft)")
    timed = read_inputs_file(args.inputs_file, ipp_from=args.ipp_from, subject=getattr(args, "subject", None),
                             note=lambda text: print(f"missionlog live: {printable(text)}", file=sys.stderr)
                             ) if args.inputs_file else []
    if args.ipp_from is not None and not args.inputs_file:
        raise InputError("--ipp-from: only with --inputs-file (a team's map)")
    check_recording_output(args.output, force=args.force, inputs=[("--inputs-file", args.inputs_file)])
    if mission_fleet is not None:
        return _run_fleet(args, spec, mission_fleet, opts, timed, named)
    try:
        if getattr(args, "console", None):
            from missionlog.console.attach import run_attached

            if timed or opts.vehicle.kind != "sim":
                raise InputError("--console: only with the simulated vehicle and without --inputs-file, for now")
            # run_attached gives the mission's result; the summary and the lines below want a LiveResult
            result = LiveResult(mission=run_attached(spec, args.output, args.console))
        else:
            result = fly_live(spec, args.output, opts, stdin=stdin_lines(), on_input=_report,  # type: ignore[arg-type]
                              on_report=_report_detection, on_ready=_ready, timed=timed, on_end=_end_after_error)
    except KeyboardInterrupt:  # a second Ctrl-C: stop now, the steps flushed so far stay in the .part
        part = part_of(args.output)
        if not part.exists():
            print("missionlog live: interrupted before the mission began; nothing was recorded", file=sys.stderr,
                  flush=True)
            return EXIT_INTERRUPTED
        print(f"missionlog live: interrupted twice; the recording is left unfinished in {part}: "
              f"save it with `missionlog recover {part} -o OUT.mcap`", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    if getattr(result, "interruption", None):
        print(f"missionlog live: mission interrupted: {result.interruption}", file=sys.stderr, flush=True)
    if args.json:
        print_json(result.summary())
    else:
        print(format_result(result.mission))
        if result.legs:
            print(f"  flight: {result.legs} legs, {result.timeouts} timed out")
        if result.reports:
            print(f"  reports: {result.reports} ({result.reports_rejected} rejected)")
        if result.end is not None:
            print(f"  end: --on-end {result.end.action}: {result.end.commanded or 'nothing sent'}; "
                  f"{printable(result.end.result)}")
    return 0


def _run_fleet(args: argparse.Namespace, spec: Any, mission_fleet: Any, opts: LiveOptions,
               timed: list[TimedInput], named: dict[str, Any] | None = None) -> int:
    """``live --aircraft K`` / ``--fleet`` / ``--vehicle NAME=...``: the fleet in real time (missionlog.live.fleet)."""
    from missionlog.live.fleet import fly_live_fleet

    ends: list[Any] = []
    taken = {"reports": 0, "reports_rejected": 0}

    def on_report(name: str, step: int, record: Any) -> None:
        taken["reports"] += 1
        taken["reports_rejected"] += int(not record.accepted)
        _report_detection(step, record, name)

    try:
        if getattr(args, "console", None):  # shown on and fed by a running console (console/attach_fleet.py)
            result, why = _attached_fleet(args, spec, mission_fleet, opts, timed, named, ends), None
        else:
            result, _, why = fly_live_fleet(spec, mission_fleet, args.output, opts, stdin=stdin_lines(),  # type: ignore[arg-type]
                                            on_input=_report, on_ready=_ready, timed=timed, vehicles=named,
                                            on_report=on_report, on_end=_end_after_error, ends=ends,
                                            **({} if args.separation_m is None else {"separation_m": args.separation_m}))
    except KeyboardInterrupt:
        print("missionlog live: interrupted twice; the fleet's recording is left as it is (recover the .part)",
              file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    if why:
        print(f"missionlog live: mission interrupted: {why}", file=sys.stderr, flush=True)
    if args.json:
        print_json({**result.summary(), **({"flown": [e.to_json() for e in ends]} if ends else {}),
                    **(taken if opts.sensor_kind == "detections" else {})})
    else:
        print(_fleet.format_fleet_result(result))
        if taken["reports"]:
            print(f"  reports: {taken['reports']} ({taken['reports_rejected']} rejected)")
        for e in ends:
            gone = f"out at step {e.out_step}: {printable(e.why or '')}" if e.out_step is not None else "flew to the end"
            told = (f"; --on-end {e.end.action}: {e.end.commanded or 'nothing sent'}; {printable(e.end.result)}"
                    if e.end is not None else "")
            print(f"  {e.name}: {gone}{told}")
    return 0


def _attached_fleet(args: argparse.Namespace, spec: Any, mission_fleet: Any, opts: LiveOptions,
                    timed: list[TimedInput], named: dict[str, Any] | None, ends: list[Any]) -> Any:
    """``live --aircraft K | --fleet F [--vehicle NAME=mavlink:URL ...] --console URL``: the fleet's result."""
    from missionlog.console.attach_fleet import run_attached_fleet
    from missionlog.console.live_fleet import FlownFleet
    from missionlog.live.fleet_vehicles import DEFAULT_SEPARATION_M

    if timed or opts.inputs != "stdin" or opts.foxglove is not None or opts.rerun is not None:
        raise InputError("--console: a fleet attached to a console takes its inputs from the page only and no "
                         "other viewer (no --inputs-file, --inputs, --foxglove, --rerun)")
    flown = None if named is None else FlownFleet(vehicles=named, flight=opts.flight, separation_m=(
        DEFAULT_SEPARATION_M if args.separation_m is None else args.separation_m))
    result, flown_ends = run_attached_fleet(spec, mission_fleet, args.output, args.console, flown=flown)
    ends.extend(flown_ends)
    return result
