"""Offline views of a mission log: Rerun ``.rrd`` export, Figure 7 and flight plans (.plan, KML, GPX).

Everything here reads the MCAP recording (through ``missionlog.readback.reader.Recording``), never in-memory
mission state, and runs headless. The entry points (imported lazily, so that importing one
submodule does not load Rerun or matplotlib)::

    export_rrd(mcap_path, rrd_path, *, compare=None, scenario=None, allow_incomplete=False)
    plot_trajectory(mcap_paths, png_path)
    write_flightplan(mcap_path, out_path, fmt, PlanOptions(agl_m=60.0), *, planned=False, merge_straight=False)
"""

from __future__ import annotations

import importlib
from typing import Any

_ENTRY_POINTS = {
    "export_rrd": "missionlog.views.rerun_export",
    "ExportSummary": "missionlog.views.rerun_export",
    "plot_trajectory": "missionlog.views.figures.trajectory",
    "write_flightplan": "missionlog.views.flightplan",
    "read_flight_path": "missionlog.views.flightplan",
    "PlanOptions": "missionlog.views.flightplan",
}

__all__ = sorted(_ENTRY_POINTS)


def __getattr__(name: str) -> Any:
    """Import an entry point on first use."""
    module = _ENTRY_POINTS.get(name)
    if module is None:
        raise AttributeError(f"module 'missionlog.views' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
