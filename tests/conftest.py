"""Test-suite hooks shared by every package's tests."""

from __future__ import annotations

import pytest


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Print the seed and the count of every bounded fuzz run (``fuzz`` user properties), also under xdist."""
    lines = []
    for key in ("passed", "failed"):
        for report in terminalreporter.stats.get(key, []):
            for name, value in getattr(report, "user_properties", []):
                if name == "fuzz":
                    lines.append(f"{report.nodeid}: {value}")
    if lines:
        terminalreporter.write_sep("-", "fuzz targets (rerun one with MISSIONLOG_FUZZ_SEED=<seed>)")
        for line in sorted(lines):
            terminalreporter.write_line(line)
