"""``missionlog poa REC.mcap [--step N] [--poa-prior map|truth|uniform] --format geojson|kml|csv|caltopo -o FILE``.

Per-cell probability of area (POA), cumulative probability of detection (POD) and the searched
cells of a recording at a step (default: the last), for incident command tools (CalTopo imports
GeoJSON and KML). The numbers come from ``missionlog.views.poa``; docs/search.md defines them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from missionlog.cli._common import add_json_arg, print_json
from missionlog.core.errors import InputError
from missionlog.core.outputs import check_outputs
from missionlog.views.poa import POA_FORMATS, logged_prior, poa_snapshot, write_poa
from planner.search_theory import POA_PRIORS


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``poa`` verb."""
    p = sub.add_parser("poa", help="per-cell POA, cumulative POD and searched cells of a recording (GeoJSON, KML, CSV)",
                       description="Search-theory outputs of a recorded mission at a step: POA of every cell under "
                       "a prior, shifted by the looks flown so far; cumulative POD; searched cells; cumulative POS.")
    p.add_argument("recording", help="mission recording (.mcap)")
    p.add_argument("--step", type=int, default=None, help="after the look of this step (default: the last)")
    p.add_argument("--poa-prior", choices=POA_PRIORS, default=None,
                   help="map: the operator's fused map as probabilities; truth: the scenario's truth model "
                   "(simulation); uniform (default: the prior the recording logged, else map)")
    p.add_argument("--format", choices=POA_FORMATS, default=None,
                   help="geojson, kml, csv or caltopo (a GeoJSON CalTopo/SARTopo imports: the team's segments and "
                   "the searched cells with POA/POD/POS, titled; default: from the output's suffix)")
    p.add_argument("-o", "--output", required=True, help="file to write")
    add_json_arg(p)
    p.set_defaults(func=run)


def _format(args: argparse.Namespace) -> str:
    if args.format:
        return args.format
    suffix = Path(args.output).suffix.lstrip(".").lower()
    fmt = {"json": "geojson"}.get(suffix, suffix)
    if fmt not in POA_FORMATS:
        raise InputError(f"--format: cannot tell the format from {args.output!r}; give one of {', '.join(POA_FORMATS)}")
    return fmt


def run(args: argparse.Namespace) -> int:
    """Compute the snapshot, write the file, print a short summary."""
    fmt = _format(args)
    out = Path(args.output)
    check_outputs([("-o", args.output)], inputs=[("recording", args.recording)])
    if args.step is not None and args.step < 0:
        raise InputError(f"--step: must be >= 0, got {args.step}")
    prior = args.poa_prior or logged_prior(args.recording)
    snap = poa_snapshot(args.recording, step=args.step, prior=prior)
    write_poa(snap, out, fmt)
    if args.json:
        print_json({**snap.summary(), "output": str(out), "format": fmt})
    else:
        print(f"wrote {out}: {fmt}, {snap.grid.rows * snap.grid.cols} cells, {snap.prior} prior, step {snap.step}, "
              f"cumulative POS {snap.pos:.4f}, {int(snap.searched.sum())} cells searched")
    return 0
