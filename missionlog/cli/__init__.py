"""The ``missionlog`` command line: one thin module per verb under ``missionlog.cli``.

Each verb module defines ``register(subparsers)``, which adds its parser and sets
``func=run``; ``run(args) -> int`` is the exit code. Bad input anywhere becomes one line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from missionlog import __version__
from missionlog.errors import BAD_INPUT_ERRORS, one_line

# Verb modules, in the order `missionlog --help` lists them.
VERB_MODULES: tuple[str, ...] = (
    "demo",
    "scenario",
    "fuse",
    "simulate",
    "live",
    "replay",
    "replan",
    "info",
    "recover",
    "export",
    "flightplan",
    "console",
    "evaluate",
    "bench",
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every verb registered."""
    parser = argparse.ArgumentParser(
        prog="missionlog",
        description="Human-centered UAS target search: fuse operator inputs, plan, record, replay, export.",
    )
    parser.add_argument("--version", action="version", version=f"missionlog {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="<verb>")
    for name in VERB_MODULES:  # a verb whose module is missing is a broken install: never skipped
        importlib.import_module(f"missionlog.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``missionlog`` console script."""
    try:
        parser = build_parser()
    except ImportError as exc:
        print(f"missionlog: broken installation: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BAD_INPUT_ERRORS as exc:
        print(f"missionlog {args.verb}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except ImportError as exc:  # a module of this install is missing: loud, one line, never a silent skip
        print(f"missionlog {args.verb}: broken installation: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"missionlog {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
