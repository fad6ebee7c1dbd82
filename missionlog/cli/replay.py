"""``missionlog replay IN.mcap [--json]``: rebuild every map revision and planner step from the log and compare."""

from __future__ import annotations

import argparse

from missionlog.cli._common import add_json_arg, print_json
from missionlog.errors import CorruptRecordingError, IntegrityError, one_line
from missionlog.replay import ReplayReport, replay


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recording deterministically (without /sim/truth) and compare")
    p.add_argument("recording", help="an MCAP recording")
    p.add_argument("--scenario", default=None,
                   help="scenario name or folder (default: the one the recording names; its hash must match)")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="also read an unfinished .part (prefer `missionlog recover` first)")
    add_json_arg(p)
    p.set_defaults(func=run)


def format_report(report: ReplayReport) -> str:
    """Short human summary: identical or the first divergence, field by field."""
    head = (f"{report.path}: replay identical: {report.steps} steps, {report.map_revisions} map revisions, "
            f"{report.inputs} inputs")
    if report.identical:
        lines = [head]
        if report.truncated:
            lines.append("  (no /mission/outcome: a recovered or unfinished recording; the logged steps all match)")
        return "\n".join(lines)
    lines = [f"{report.path}: replay DIVERGES after {report.steps} matching steps:"]
    lines += [f"  {d.line()}" for d in report.divergences]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Exit 0 identical, 1 diverges, 2 bad input or a recording that cannot be trusted (damaged bytes,
    a value out of range, a duplicated step): that is not a divergence of the planner."""
    try:
        report = replay(args.recording, scenario=args.scenario, allow_incomplete=args.allow_incomplete)
    except (CorruptRecordingError, IntegrityError) as exc:
        if args.json:
            kind = "corrupt" if isinstance(exc, CorruptRecordingError) else "integrity"
            print_json({"recording": str(args.recording), "identical": False,
                        "integrity_failure": {"kind": kind, "message": one_line(exc)}})
        raise
    if args.json:
        print_json(report.to_json())
    else:
        print(format_report(report))
    return 0 if report.identical else 1
