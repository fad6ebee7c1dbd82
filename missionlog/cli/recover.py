"""``missionlog recover IN -o OUT.mcap``: rebuild a valid, indexed recording from a crashed one."""

from __future__ import annotations

import argparse
import sys

from missionlog.cli._common import add_json_arg, print_json
from missionlog.log.recover import recover

_SHOWN = 20  # skipped parts listed in the text output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recover", help="recover every complete chunk of a crashed recording (.part)")
    p.add_argument("recording", help="the damaged or unfinished MCAP file (e.g. OUT.mcap.part)")
    p.add_argument("-o", "--output", required=True, help="where to write the recovered MCAP")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Exit 0 when something was recovered, 1 when the input held no complete chunk."""
    report = recover(args.recording, args.output)
    if args.json:
        print_json({"output": args.output, **report.to_json()})
    else:
        print(f"{args.output}: {report.summary_line()}")
        for skip in report.skipped[:_SHOWN]:
            print(f"  {skip.line()}")
        if len(report.skipped) > _SHOWN:
            print(f"  ... and {len(report.skipped) - _SHOWN} more damaged parts skipped (--json lists them all)")
        for topic, n in sorted(report.topic_counts.items()):
            print(f"  {topic}  {n}")
    if report.messages == 0:
        print(f"missionlog recover: {args.recording} holds no complete chunk; nothing recovered", file=sys.stderr)
        return 1
    return 0
