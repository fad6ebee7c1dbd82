"""``missionlog evaluate alignment|search``: the paper's Table I (fusion) and Table II (search)."""

from __future__ import annotations

import argparse
import importlib


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="reproduce the paper's tables (alignment, search)")
    evsub = p.add_subparsers(dest="evaluation", metavar="<evaluation>")
    for name in ("evaluate_alignment", "evaluate_search"):  # missing = broken install, never skipped
        importlib.import_module(f"missionlog.cli.{name}").register(evsub)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
