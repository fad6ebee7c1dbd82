"""A recording is read through one reader (issue #27): outside ``missionlog/log/`` only
``missionlog/readback/reader.py`` calls the log's message readers or opens an MCAP file with the mcap
library; replay, replan, poa, flightplan, the console replay and the Rerun export read through it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "missionlog"
READER = "missionlog/readback/reader.py"
# The log's own readers of messages (and the mcap library): nobody above the log calls them but the reader.
MESSAGE_READERS = frozenset({"iter_mission", "read_mission_start", "read_messages", "read_outcome",
                             "_iter_mission", "_iter_indexed", "_iter_linear"})
# The documented exceptions, each with its reason.
ALLOWED: dict[str, str] = {
    "missionlog/bench/log.py": "the log suite measures iter_mission itself (messages per second)",
}
# The six that issue #27 names, and the module of the reader each reaches it by.
PORTED = {
    "missionlog/readback/replay.py": "missionlog.readback.recording",
    "missionlog/readback/replan.py": "missionlog.readback.reader",
    "missionlog/readback/recording.py": "missionlog.readback.reader",
    "missionlog/views/poa.py": "missionlog.readback.reader",
    "missionlog/views/flightplan.py": "missionlog.readback.reader",
    "missionlog/views/rerun_export.py": "missionlog.readback.reader",
    "missionlog/console/replay_view.py": "missionlog.readback.reader",
}


def readings(source: str) -> list[str]:
    """What in ``source`` reads a recording past the reader: ``line: what``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names if a.name.split(".")[0] == "mcap"]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if mod.split(".")[0] == "mcap" or mod == "missionlog.log._mcap":
                found.append(f"{node.lineno}: from {mod} import ...")
            elif mod.startswith("missionlog.log"):
                found += [f"{node.lineno}: from {mod} import {a.name}" for a in node.names if a.name in MESSAGE_READERS]
        elif isinstance(node, ast.Attribute) and node.attr in MESSAGE_READERS:
            found.append(f"{node.lineno}: .{node.attr}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "__import__":
            found.append(f"{node.lineno}: __import__")
    return found


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "log" not in p.relative_to(PACKAGE).parts[:1])


def test_the_check_sees_each_way_of_reading() -> None:
    for bad in ("from missionlog.log import iter_mission", "from missionlog.log.reader import read_mission_start",
                "import missionlog.log as L\nL.iter_mission(p)", "from mcap.reader import make_reader",
                "import mcap.reader", "def f():\n    from missionlog.log import read_outcome as ro",
                "from missionlog.log._mcap import read_summary"):
        assert readings(bad), bad
    assert readings("from missionlog.log import topics\nfrom missionlog.readback.reader import Recording") == []


def test_only_the_reader_reads_recordings() -> None:
    modules = _modules()
    assert len(modules) > 100 and (ROOT / READER) in modules
    offenders = {}
    for path in modules:
        rel = path.relative_to(ROOT).as_posix()
        if rel == READER or rel in ALLOWED:
            continue
        found = readings(path.read_text(encoding="utf-8"))
        if found:
            offenders[rel] = found
    assert offenders == {}, "read recordings through missionlog.readback.reader.Recording"
    assert readings((ROOT / READER).read_text(encoding="utf-8")), "the reader reads through iter_mission"
    for rel in ALLOWED:  # an exception that no longer needs to be one is removed from the list
        assert readings((ROOT / rel).read_text(encoding="utf-8")), rel


@pytest.mark.parametrize(("rel", "reader"), sorted(PORTED.items()))
def test_the_six_import_the_reader(rel: str, reader: str) -> None:
    tree = ast.parse((ROOT / rel).read_text(encoding="utf-8"))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert reader in imported, f"{rel} reads recordings through {reader}"
