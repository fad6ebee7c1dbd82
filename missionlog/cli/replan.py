"""``missionlog replan IN.mcap [--planner ...] [--preset P] [--set k=v ...] -o OUT.mcap``: re-plan a past incident."""

from __future__ import annotations

import argparse

from missionlog.cli._common import add_json_arg, parse_set_args, print_json
from missionlog.cli.simulate import add_force_arg, add_planner_args
from missionlog.core.errors import InputError
from missionlog.core.outputs import check_recording_output
from missionlog.readback.replan import ReplanReport, replan


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replan", help="re-plan a recorded mission with another planner or settings")
    p.add_argument("recording", help="the source MCAP recording")
    add_planner_args(p)
    p.add_argument("--scenario", default=None, help="scenario name or folder (default: the recording's)")
    p.add_argument("--aircraft", type=int, default=None, metavar="K",
                   help="fly the source's simulated incident again with K identical aircraft from its launch point "
                   "(needs /sim/truth; default planner: the source's as a fleet planner, e.g. fleet_pomcp)")
    p.add_argument("--endurance-min", type=float, default=None,
                   help="with --aircraft: minutes of flight a battery (then sorties; default one sortie)")
    p.add_argument("--swap-min", type=float, default=None, help="with --aircraft: minutes on the ground between sorties")
    p.add_argument("--takeoff-landing-min", type=float, default=None,
                   help="with --aircraft and --endurance-min: minutes of each battery kept for take-off and landing")
    p.add_argument("-o", "--output", required=True, help="output recording OUT.mcap")
    add_force_arg(p)
    add_json_arg(p)
    p.set_defaults(func=run)


def _fmt(v: object, spec: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec)


def format_report(report: ReplanReport) -> str:
    """The comparison table: found, steps, rewards of the source and of the replanned mission."""
    how = ("re-simulated: same target, timed inputs and seed" if report.mode == "resimulated"
           else "counterfactual: no /sim/truth, the new planner asked at every logged step")
    rows = (("source", report.source_summary), ("replanned", report.replanned_summary))
    width = max([18] + [len(f"{s['planner']}/{s['preset']}") for _, s in rows])  # the column fits the names
    lines = [f"replan of {report.source} (sha256 {report.source_hash[:12]}) -> {report.output}", f"  {how}",
             f"  {'':<10} {'planner':<{width}} {'found':>5} {'steps':>6} {'reward':>10} {'reward/step':>12}"]
    for label, s in rows:
        who = f"{s['planner']}/{s['preset']}"
        lines.append(f"  {label:<10} {who:<{width}} {_fmt(s['found'], ''):>5} {s['steps']:>6} "
                     f"{_fmt(s['discounted_reward'], '.4g'):>10} {_fmt(s['reward_per_step'], '.4g'):>12}")
    fleet = report.replanned_summary.get("fleet")
    if fleet:  # replan --aircraft K: the source's and the fleet's minutes, then one line an aircraft
        src, new = report.source_summary, report.replanned_summary
        by = f", found by {new['found_by']}" if new.get("found_by") else ""
        lines.append(f"  minutes: source {src['minutes']:.1f}, fleet {new['minutes']:.1f}{by}")
        lines += [f"  {a['name']}: {a['sorties']} sorties, {a['steps']} steps flown ({a['minutes_flown']:.1f} min)"
                  for a in fleet]
    if report.agreement:
        a = report.agreement
        first = a["first_disagreement_step"]
        lines.append(f"  same action as logged at {a['same_action']} of {a['steps']} steps ({100 * a['share']:.1f}%)"
                     + (f"; first different at step {first}" if first is not None else ""))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_recording_output(args.output, force=args.force, inputs=[("recording", args.recording)])
    if args.aircraft is not None:
        from missionlog.readback.replan_fleet import replan_fleet

        report = replan_fleet(args.recording, args.output, aircraft=args.aircraft, planner=args.planner,
                              preset=args.preset, overrides=parse_set_args(args.set_items), scenario=args.scenario,
                              endurance_min=args.endurance_min, swap_min=args.swap_min,
                              takeoff_landing_min=args.takeoff_landing_min)
    else:
        for flag, v in (("--endurance-min", args.endurance_min), ("--swap-min", args.swap_min),
                        ("--takeoff-landing-min", args.takeoff_landing_min)):
            if v is not None:
                raise InputError(f"{flag}: only with --aircraft K")
        report = replan(args.recording, args.output, planner=args.planner, preset=args.preset,
                            overrides=parse_set_args(args.set_items), scenario=args.scenario)
    if args.json:
        print_json(report.to_json())
    else:
        print(format_report(report))
    return 0
