"""``missionlog console``: the operator's browser page to sketch, prioritise, watch a live mission and replay.

``--live`` takes the rest of the command line as ``missionlog live``'s own flags (``missionlog
console --port 8750 --live --rescuer 2 --step-seconds 1 -o live.mcap``): the console flies that
mission, records it, and takes its inputs from the page.
"""

from __future__ import annotations

import argparse
import sys
import time
import webbrowser
from pathlib import Path

from missionlog.cli._common import add_scenario_arg, parse_set_args
from missionlog.cli._ipp import add_ipp_args, ipp_of_args
from missionlog.core.errors import InputError, printable

# missionlog live's flags the console's live mission honours; any other one given is refused.
LIVE_FLAGS = {"scenario", "rescuer", "start", "planner", "preset", "set_items", "seed", "step_seconds",
              "features", "record_timing", "output", "force", "json", "verb", "func", "agl", "ground_speed",
              "ipp", "subject", "ecoregion", "terrain"}  # not "console": this is the console
# a fleet (simulated, or flown with --vehicle NAME=mavlink:URL once per aircraft: console/live_fleet.py)
FLEET_FLAGS = {"aircraft", "fleet", "endurance_min", "swap_min", "vehicle", "separation_m", "link_timeout",
               "link_lost", "takeoff", "tolerance", "leg_timeout", "min_battery", "battery_grace", "on_end"}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``console`` verb."""
    p = sub.add_parser("console", help="serve the operator console (a local web page): sketch, watch live, replay")
    add_scenario_arg(p)
    p.add_argument("--rescuer", type=int, default=None, help="start from rescuer K's shipped inputs")
    p.add_argument("--features", choices=("all", "geographic"), default="all", help="fusion features")
    add_ipp_args(p)
    p.add_argument("--recording", action="append", default=[], metavar="FILE.mcap",
                   help="a recording to replay (give it twice to compare two side by side)")
    p.add_argument("--tiles", default=None, metavar="URL",
                   help="basemap tile URL template, e.g. http://127.0.0.1:8080/{z}/{x}/{y}.png (default: none)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8750, help="port (default 8750; 0 picks a free one)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a --host other than loopback (then write routes need a token; see --token)")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a host name (or address) clients use to reach the console; repeatable. The Host header "
                        "must be one of them, the bound address or a loopback one (DNS rebinding)")
    p.add_argument("--token", default=None, metavar="TOKEN",
                   help="the token write routes need (Authorization: Bearer TOKEN); with --allow-remote one is "
                        "generated and printed when not given")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--record-dir", default=".", metavar="DIR",
                   help="where a mission started from the page is recorded (default: the current folder)")
    p.add_argument("--live", nargs=argparse.REMAINDER, default=None, metavar="LIVE-FLAGS",
                   help="fly a live mission; the rest of the line are `missionlog live` flags (-o OUT.mcap required)")
    p.set_defaults(func=run)


def parse_live_flags(flags: list[str], console_args: argparse.Namespace) -> argparse.Namespace:
    """``missionlog live``'s parser applied to ``flags``; the console's --scenario/--rescuer fill in what they leave out."""
    # the main line's parser: a negative LON,LAT (--ipp -105.3,39.9) is a value, not a flag
    from missionlog.cli import Parser
    from missionlog.cli import live as live_cli

    parser = Parser(prog="missionlog console --live", add_help=False)
    sub = parser.add_subparsers(dest="verb")
    live_cli.register(sub)
    live_parser = sub.choices["live"]
    live_parser.prog = "missionlog console --live"
    if any(f in ("-h", "--help") for f in flags):
        live_parser.print_help()
        raise SystemExit(0)

    def refuse(message: str) -> None:
        raise InputError(f"--live: {message} (see `missionlog live --help`)")

    live_parser.error = refuse  # type: ignore[method-assign]  # one line and exit 2, not a usage block
    args = live_parser.parse_args(flags)
    defaults = vars(live_parser.parse_args(["-o", "x.mcap"]))
    from missionlog.live.sensors import get_source, source_dests

    args.sensor = args.sensor or "sim"  # the console's vehicle is the simulated one
    allowed = LIVE_FLAGS | FLEET_FLAGS | {"sensor"} | source_dests(get_source(args.sensor))  # and the source's own
    for dest, value in vars(args).items():
        if dest not in allowed and value != defaults.get(dest):
            raise InputError(f"--live: --{dest.replace('_', '-')} is not supported by the console's live mission yet")
    _check_fleet_flags(args, defaults)
    if args.scenario == defaults["scenario"]:
        args.scenario = console_args.scenario
    if args.rescuer is None:
        args.rescuer = console_args.rescuer
    return args


def _check_fleet_flags(args: argparse.Namespace, defaults: dict) -> None:
    """InputError for a MAVLink flag the console's live mission cannot honour: it flies MAVLink aircraft as a
    fleet only (``--vehicle NAME=mavlink:URL`` once per aircraft), so a flight flag needs such a vehicle."""
    from missionlog.live.fleet_vehicles import parse_vehicles

    vehicle, named = parse_vehicles(args.vehicle)
    if vehicle.kind != "sim":
        raise InputError("--live: --vehicle: the console flies MAVLink aircraft as a fleet only so far: give "
                         "--vehicle NAME=mavlink:URL once per aircraft (uas1..uasK with --aircraft K, or the "
                         "names of --fleet)")
    flown = named is not None and any(v.kind == "mavlink" for v in named.values())
    for dest in sorted(FLEET_FLAGS - {"aircraft", "fleet", "endurance_min", "swap_min", "vehicle"}):
        if not flown and getattr(args, dest) != defaults.get(dest):
            raise InputError(f"--live: --{dest.replace('_', '-')} is only for aircraft flown on MAVLink "
                             "(--vehicle NAME=mavlink:URL once per aircraft)")


def _live_fleet(live: argparse.Namespace, spec: object) -> tuple[object, object]:
    """The live flags' fleet (a MissionFleet or None) and its flown aircraft (a FlownFleet or None)."""
    from missionlog.cli import _fleet
    from missionlog.live.fleet_vehicles import DEFAULT_SEPARATION_M, parse_vehicles

    mfleet = _fleet.fleet_of_args(live, spec) if _fleet.wants_fleet(live) else None  # type: ignore[arg-type]
    _, named = parse_vehicles(live.vehicle)
    if named is None:
        return mfleet, None
    from missionlog.cli.live import options_from
    from missionlog.console.live_fleet import FlownFleet
    from missionlog.live.fleet_vehicles import aircraft_settings, fleet_for_vehicles

    flight = options_from(live).flight
    sep = DEFAULT_SEPARATION_M if live.separation_m is None else live.separation_m
    mfleet = fleet_for_vehicles(spec, mfleet, named)  # type: ignore[arg-type]  # checked before anything is opened
    aircraft_settings(flight, mfleet, sep)
    return mfleet, FlownFleet(vehicles=named, flight=flight, separation_m=sep)


def recording_scenario(path: Path) -> str:
    """The scenario name a recording was made on (its /mission/start; RecordingError when it has none)."""
    from missionlog.readback.reader import Recording

    return str(Recording(path).start.scenario_name)


def _live_spec(args: argparse.Namespace, scenario: object, ipp: dict | None = None):
    from missionlog.mission.ipp import mission_ipp
    from missionlog.mission.run import make_spec

    start = args.start if args.start is not None else next(iter(scenario.starts), None)  # type: ignore[attr-defined]
    if start is None:
        raise InputError("--start: the scenario has no named launch points")
    if not args.step_seconds > 0:
        raise InputError(f"--step-seconds: must be > 0, got {args.step_seconds}")
    from missionlog.cli import _fleet

    fleet = _fleet.wants_fleet(args) or bool(getattr(args, "vehicle", None))
    flight = {k: getattr(args, a) for k, a in (("agl_m", "agl"), ("ground_speed_m_s", "ground_speed"))
              if getattr(args, a, None) is not None}
    if fleet:  # the clock at the slowest aircraft's speed (as `live --fleet`)
        from missionlog.area.terrain import DEFAULT_GROUND_SPEED_M_S

        flight["ground_speed_m_s"] = _fleet.fleet_speed(args) or DEFAULT_GROUND_SPEED_M_S
    from missionlog.live.flight import live_overrides

    overrides = live_overrides(parse_set_args(args.set_items), getattr(args, "sensor", None) or "sim")
    return make_spec(scenario, planner=args.planner or (_fleet.DEFAULT_FLEET_PLANNER if fleet else "pomcp"),
                     start=start, rescuer=args.rescuer,  # type: ignore[arg-type]
                     preset=args.preset or "default", overrides=overrides, seed=args.seed,
                     features=args.features, mode="live", step_seconds=args.step_seconds,
                     start_ns=time.time_ns(), record_timing=args.record_timing,
                     ipp=mission_ipp(scenario, ipp_of_args(args) or ipp), **flight,  # type: ignore[arg-type]
                     **({"fleet": True} if fleet else {}))


def run(args: argparse.Namespace) -> int:
    """Check the flags, build the console, serve it until Ctrl-C."""
    from missionlog.area.scenario import embedded_scenarios, load_scenario
    from missionlog.console.access import access_for
    from missionlog.console.app import build_app
    from missionlog.console.server import bind_socket, check_bind, make_server, url_of
    from missionlog.console.session import Console, ConsoleConfig

    warning = check_bind(args.host, args.port, allow_remote=args.allow_remote)
    access = access_for(args.host, args.allow_host, remote=warning is not None, token=args.token)
    for rec in args.recording:
        if not Path(rec).is_file():
            raise InputError(f"--recording: {rec!r} does not exist")
    if args.tiles is not None and not all(k in args.tiles for k in ("{z}", "{x}", "{y}")):
        raise InputError(f"--tiles: {args.tiles!r} must hold {{z}}, {{x}} and {{y}}")
    live = parse_live_flags(args.live, args) if args.live is not None else None
    name = live.scenario if live is not None else args.scenario
    if args.recording and name == "walker-ranch":  # the default: take the recording's own scenario when it is shipped
        recorded = recording_scenario(Path(args.recording[0]))
        name = recorded if recorded in embedded_scenarios() else name
    scenario = load_scenario(name)
    from missionlog.mission.ipp import mission_ipp

    given_ipp = ipp_of_args(args)
    config = ConsoleConfig(scenario=scenario, rescuer=args.rescuer, features=args.features,
                           ipp=mission_ipp(scenario, given_ipp),
                           recordings=[Path(r) for r in args.recording], tiles=args.tiles,
                           record_dir=Path(args.record_dir))
    if not config.record_dir.is_dir():  # type: ignore[union-attr]
        raise InputError(f"--record-dir: folder {args.record_dir!r} does not exist")
    if live is not None:
        config.live_spec = _live_spec(live, scenario, given_ipp)
        config.live_output = Path(live.output)
        config.live_force = bool(getattr(live, "force", False))
        from missionlog.live.sensors import get_source

        config.live_sensor = live.sensor  # any registered observation source, with its own flags
        config.live_sensor_settings = get_source(live.sensor).settings_from_args(live)
        config.live_fleet, config.live_flown = _live_fleet(live, config.live_spec)
    sock = bind_socket(args.host, args.port)  # before the console: a flown fleet's aircraft are prepared there
    console = Console(config)
    app = build_app(console, access=access)
    url = url_of(sock)
    if warning is not None:
        print(warning, file=sys.stderr, flush=True)
    if access.token is not None:
        print(f"missionlog console: write routes need the token: Authorization: Bearer {access.token} "
              f"(open the page once as {url}/?token={access.token})", flush=True)
    print(f"missionlog console: {url}/ ({console.view.mode}; Ctrl-C stops"
          f"{' and finishes ' + str(config.live_output) if live is not None else ''})", flush=True)
    if args.open:
        webbrowser.open(f"{url}/")
    try:
        make_server(app, sock).run(sockets=[sock])
    except KeyboardInterrupt:
        pass  # uvicorn re-raises Ctrl-C once it has shut down cleanly (the mission's recording is finished)
    if console.live is not None and console.live.result is not None:
        res = console.live.result
        print(f"missionlog console: mission {res.reason} after {res.steps} steps, recorded to {res.output}", flush=True)
        flown = getattr(console.live, "flown", None)  # a fleet flown on MAVLink: how each aircraft's part ended
        for e in flown.ends() if flown is not None else []:
            gone = f"out at step {e.out_step}: {printable(e.why or '')}" if e.out_step is not None else "flew to the end"
            told = f"; --on-end {e.end.action}: {printable(e.end.result)}" if e.end is not None else ""
            print(f"missionlog console: {e.name}: {gone}{told}", flush=True)
    return 0
