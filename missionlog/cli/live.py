"""``missionlog live``: a mission in real time; operator inputs arrive as JSON lines on stdin while the UAS flies."""

from __future__ import annotations

import argparse
import sys
import time

from missionlog.cli._common import add_json_arg, add_scenario_arg, parse_set_args, print_json
from missionlog.cli.simulate import add_planner_args, add_seed_arg, format_result
from missionlog.errors import InputError
from missionlog.inputs_file import TimedInput
from missionlog.live import run_live
from missionlog.mission_spec import make_spec
from missionlog.scenario import load_scenario


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("live", help="fly a mission in real time, reading operator inputs (JSON lines) from stdin")
    add_scenario_arg(p)
    p.add_argument("--rescuer", type=int, default=None, help="a rescuer whose shipped inputs are fused before step 0")
    p.add_argument("--start", default=None, help="named launch point (default: the scenario's first)")
    add_planner_args(p)
    add_seed_arg(p)
    p.add_argument("--step-seconds", type=float, default=1.0, help="wall-clock seconds per planner step (default 1)")
    p.add_argument("--features", choices=("all", "geographic"), default="all", help="fusion features")
    p.add_argument("--record-timing", action="store_true", help="also log wall-clock timings on /timing")
    p.add_argument("-o", "--output", required=True, help="output recording OUT.mcap")
    p.add_argument("--console", default=None, metavar="URL",
                   help="attach to a running `missionlog console` (e.g. http://127.0.0.1:8750): shown on its page, "
                        "inputs from it instead of stdin")
    add_json_arg(p)
    p.set_defaults(func=run)


def _report(*, index: int, item: TimedInput, accepted: bool, reason: str | None) -> None:
    """One stderr line per input: accepted (applies from the next step) or rejected with the reason."""
    if accepted:
        print(f"missionlog live: input {index} accepted at step {item.at_step} (applies from step {item.at_step + 1})",
              file=sys.stderr, flush=True)
    else:
        print(f"missionlog live: input {index} (stdin line {item.line}) rejected: {reason}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.start is None:
        if not scenario.starts:
            raise InputError("--start: the scenario has no named launch points")
        start = next(iter(scenario.starts))
    else:
        start = args.start
    if not args.step_seconds > 0:
        raise InputError(f"--step-seconds: must be > 0, got {args.step_seconds}")
    spec = make_spec(scenario, planner=args.planner or "pomcp", start=start, rescuer=args.rescuer,
                     preset=args.preset or "default", overrides=parse_set_args(args.set_items), seed=args.seed,
                     features=args.features, mode="live", step_seconds=args.step_seconds,
                     start_ns=time.time_ns(), record_timing=args.record_timing)
    if not str(args.output).endswith(".mcap"):
        raise InputError(f"-o: {args.output!r} must end in .mcap")
    if getattr(args, "console", None):
        from missionlog.console.attach import run_attached

        result = run_attached(spec, args.output, args.console)
    else:
        result = run_live(spec, args.output, on_input=_report)
    if args.json:
        print_json(result.summary())
    else:
        print(format_result(result))
    return 0
