"""``missionlog live``: a mission in real time; operator inputs arrive as JSON lines on stdin while the UAS flies."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Iterator

from missionlog.cli._common import add_json_arg, add_scenario_arg, parse_set_args, print_json
from missionlog.cli.simulate import (
    add_flight_args,
    add_force_arg,
    add_planner_args,
    add_seed_arg,
    format_result,
    resolve_start,
)
from missionlog.errors import InputError, printable
from missionlog.inputs_file import TimedInput, read_inputs_file
from missionlog.limits import MAX_LINE_CHARS, MAX_STEP_SECONDS
from missionlog.live import run_live
from missionlog.mission_spec import make_spec
from missionlog.safe_files import check_recording_output, part_of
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
    p.add_argument("--inputs-file", default=None,
                   help="JSONL of timed operator inputs (each with at_step), arriving beside those on stdin")
    add_flight_args(p, start_time=False)
    p.add_argument("--record-timing", action="store_true", help="also log wall-clock timings on /timing")
    p.add_argument("-o", "--output", required=True, help="output recording OUT.mcap")
    p.add_argument("--console", default=None, metavar="URL",
                   help="attach to a running `missionlog console` (e.g. http://127.0.0.1:8750): shown on its page, "
                        "inputs from it instead of stdin")
    add_force_arg(p)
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
        print(f"missionlog live: input {index} (stdin line {item.line}) rejected: {printable(reason or '')}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    start = resolve_start(scenario, args.start)
    if not (math.isfinite(args.step_seconds) and 0 < args.step_seconds <= MAX_STEP_SECONDS):
        raise InputError(f"--step-seconds: must be in (0, {MAX_STEP_SECONDS:g}], got {args.step_seconds!r}")
    spec = make_spec(scenario, planner=args.planner or "pomcp", start=start, rescuer=args.rescuer,
                     preset=args.preset or "default", overrides=parse_set_args(args.set_items), seed=args.seed,
                     features=args.features, mode="live", step_seconds=args.step_seconds,
                     start_ns=time.time_ns(), clock="wall-clock", record_timing=args.record_timing,
                     agl_m=args.agl, ground_speed_m_s=args.ground_speed)
    if not str(args.output).endswith(".mcap"):
        raise InputError(f"-o: {args.output!r} must end in .mcap")
    timed = read_inputs_file(args.inputs_file) if args.inputs_file else []
    check_recording_output(args.output, force=args.force, inputs=[("--inputs-file", args.inputs_file)])
    try:
        if getattr(args, "console", None):
            from missionlog.console.attach import run_attached

            if timed:
                raise InputError("--console: not with --inputs-file (the console is this mission's input source)")
            result = run_attached(spec, args.output, args.console)
        else:
            result = run_live(spec, args.output, stream=stdin_lines(), on_input=_report, timed=timed)
    except KeyboardInterrupt:  # a second Ctrl-C: stop now, the steps flushed so far stay in the .part
        print(f"missionlog live: interrupted twice; the recording is left unfinished in {part_of(args.output)}: "
              f"save it with `missionlog recover {part_of(args.output)} -o OUT.mcap`", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    if args.json:
        print_json(result.summary())
    else:
        print(format_result(result))
    return 0
