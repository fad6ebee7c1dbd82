"""``missionlog replay IN.mcap [--json]``: rebuild every map revision and planner step from the log and compare."""

from __future__ import annotations

import argparse

from missionlog.cli._common import add_json_arg, print_json
from missionlog.core.errors import CorruptRecordingError, IntegrityError, one_line, printable_lines
from missionlog.readback.compare import ReplayReport
from missionlog.readback.fleet import is_fleet, replay_fleet
from missionlog.readback.reader import Recording
from missionlog.readback.replay import replay


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recording deterministically (without /sim/truth) and compare")
    p.add_argument("recording", help="an MCAP recording")
    p.add_argument("--scenario", default=None,
                   help="scenario name or folder (default: the one the recording names; its hash must match)")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="also read an unfinished .part (prefer `missionlog recover` first)")
    p.add_argument("--strict", action="store_true",
                   help="also exit 1 when this version's planner does not make the recorded decisions "
                        "(or cannot be compared: another planner version)")
    add_json_arg(p)
    p.set_defaults(func=run)


def planner_line(report: ReplayReport) -> str:
    """One line on reproducibility: reproduced, not reproduced (at which step), or changed since the recording."""
    rep = report.planner_reproduced
    if rep is True:
        return f"  planner reproduced: every decision made again the same ({report.running_planner_version})"
    if rep is False:
        return (f"  planner NOT reproduced: {report.planner_steps_differing} of {report.planner_steps_compared} "
                f"decisions differ, first at step {report.first_planner_difference_step} "
                f"(same planner version {report.running_planner_version})")
    if not report.integrity:
        return "  planner not compared (integrity failed)"
    return (f"  planner changed since the recording: recorded {report.recorded_planner_version}, running "
            f"{report.running_planner_version}; {report.planner_steps_differing} of {report.planner_steps_compared} "
            "decisions differ (not comparable)")


def format_report(report: ReplayReport) -> str:
    """Short human summary: integrity holds or the first step where it fails, then the planner line."""
    if report.integrity:
        lines = [f"{report.path}: integrity holds: {report.steps} steps, {report.map_revisions} map revisions, "
                 f"{report.inputs} inputs"]
        if report.truncated:
            lines.append("  (no /mission/outcome: a recovered or unfinished recording; the logged steps all match)")
    else:
        first = next(d for d in report.divergences if d.kind == "integrity")
        where = f"step {first.step}" if first.step is not None else "the mission start or maps"
        lines = [f"{report.path}: integrity FAILS at {where} (after {report.steps} matching steps):"]
        lines += [f"  {d.line()}" for d in report.divergences if d.kind == "integrity"]
    lines.append(planner_line(report))
    lines += [f"  {d.line()}" for d in report.divergences if d.kind == "planner"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Exit 0 when integrity holds (``--strict``: and the planner was reproduced), 1 when it fails, 2 bad input.

    A recording whose bytes are damaged (a chunk's CRC fails) or whose values are out of range
    (a cell outside the grid, a duplicated step) fails integrity as it is read: reported as
    such, never as a planner divergence.
    """
    try:
        if is_fleet(Recording(args.recording, allow_incomplete=args.allow_incomplete).start):
            report = replay_fleet(args.recording, scenario=args.scenario, allow_incomplete=args.allow_incomplete)
        else:
            report = replay(args.recording, scenario=args.scenario, allow_incomplete=args.allow_incomplete)
    except (CorruptRecordingError, IntegrityError) as exc:
        kind = "corrupt" if isinstance(exc, CorruptRecordingError) else "integrity"
        if args.json:
            print_json({"recording": str(args.recording), "identical": False, "integrity": False,
                        "planner_reproduced": None, "integrity_failure": {"kind": kind, "message": one_line(exc)}})
        else:
            what = "the recording is damaged" if kind == "corrupt" else "a value read is out of range"
            print(f"{args.recording}: integrity FAILS as read ({what}):\n  {one_line(exc)}\n"
                  "  planner not compared (integrity failed)")
        return 1
    if args.json:
        print_json(report.to_json())
    else:
        print(printable_lines(format_report(report)))  # logged values are echoed: never raw
    return report.exit_code(strict=args.strict)
