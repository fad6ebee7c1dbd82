"""``missionlog export IN.mcap -o OUT.rrd [--compare OTHER.mcap] [--png FILE]``: Rerun file and Figure 7."""

from __future__ import annotations

import argparse
import sys

from missionlog.cli._common import add_json_arg, print_json, scenario_folder
from missionlog.core.errors import printable
from missionlog.core.outputs import check_outputs


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export`` verb."""
    p = sub.add_parser("export", help="write a Rerun .rrd (and optionally the trajectory PNG) or a Foxglove layout "
                       "from a recording")
    p.add_argument("recording", help="mission recording (.mcap)")
    p.add_argument("-o", "--output", required=True,
                   help="the file to write: .rrd (open it with `rerun FILE`) or, with --format foxglove-layout, JSON")
    p.add_argument("--format", choices=("rrd", "foxglove-layout"), default="rrd",
                   help="rrd (default) or foxglove-layout (the shipped Foxglove layout fitted to the recording; "
                   "import it in Foxglove, then open the .mcap)")
    p.add_argument("--compare", default=None, metavar="OTHER.mcap",
                   help="a second recording of the same incident, shown side by side")
    p.add_argument("--png", default=None, metavar="FILE", help="also write the trajectory figure (paper Figure 7)")
    p.add_argument("--scenario", default=None,
                   help="scenario name or folder for the map layers (default: the one named in the recording)")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="also export a recording whose mission did not finish (no MCAP summary)")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Export the .rrd (and PNG) or the Foxglove layout, print a short summary; exit code."""
    check_outputs([("-o", args.output), ("--png", args.png)],
                  inputs=[("recording", args.recording), ("--compare", args.compare),
                          ("--scenario", scenario_folder(args.scenario))])
    if args.format == "foxglove-layout":
        from missionlog.views.foxglove_layout import write_layout

        out = write_layout(args.recording, args.output)
        if args.json:
            print_json({"layout": str(out), "format": "foxglove-layout"})
        else:
            print(f"wrote {out}; in Foxglove: Layouts > Import from file, then open {args.recording}")
        return 0
    from missionlog.views.figures.trajectory import plot_trajectory
    from missionlog.views.rerun_export import export_rrd

    summary = export_rrd(args.recording, args.output, compare=args.compare, scenario=args.scenario,
                         allow_incomplete=args.allow_incomplete)
    png = None
    if args.png:
        paths = [args.recording] + ([args.compare] if args.compare else [])
        png = str(plot_trajectory(paths, args.png))
    for w in summary.warnings:
        print(printable(f"missionlog export: warning: {w}"), file=sys.stderr)  # may quote the recording
    if args.json:
        print_json({
            "rrd": str(summary.rrd_path), "png": png, "recordings": summary.labels, "steps": summary.steps,
            "beliefs": summary.beliefs, "maps": summary.maps, "inputs": summary.inputs, "warnings": summary.warnings,
        })
        return 0
    for label, steps, maps, inputs in zip(summary.labels, summary.steps, summary.maps, summary.inputs, strict=True):
        print(printable(f"{label}: {steps} steps, {maps} map revisions, {inputs} operator inputs"))
    print(f"wrote {summary.rrd_path}; open it with: rerun {summary.rrd_path}")
    if png:
        print(f"wrote {png}")
    return 0
