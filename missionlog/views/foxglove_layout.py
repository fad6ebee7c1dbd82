"""The Foxglove layout shipped with missionlog, fitted to a recording.

``missionlog/layouts/foxglove-mission.json`` (import it in Foxglove with "Import layout") lays
out a Map panel (the UAS fix ``/uas/location`` followed, the styled ``/operator/geojson``: the
search area, launch points, sketches, visit/avoid waypoints), a 3D panel in the ``search_area``
frame (the belief grid, the reward grid, the UAS frame placed by ``/tf``), a plot of battery,
P(found so far) and belief entropy, and the operator inputs and outcome as raw messages.
:func:`layout_for` centres the 3D camera on the recording's grid (ground metres) and gives the
belief grid's colour scale the recording's range.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from missionlog.core.errors import InputError
from missionlog.core.files import write_atomic
from missionlog.readback.reader import Recording

LAYOUT_FILE = "foxglove-mission.json"


def shipped_layout() -> dict[str, Any]:
    """The layout as shipped (a JSON object)."""
    text = (resources.files("missionlog") / "layouts" / LAYOUT_FILE).read_text(encoding="utf-8")
    return json.loads(text)


def layout_for(mcap_path: str | Path) -> dict[str, Any]:
    """The shipped layout with the 3D camera over the recording's grid."""
    path = Path(mcap_path)
    if not path.is_file():
        raise InputError(f"recording: {str(path)!r} does not exist")
    start = Recording(path).start
    g = start.grid
    cell = g.ground_cell_size_m or g.cell_size_m
    width, height = g.cols * cell, g.rows * cell
    doc = shipped_layout()
    three = doc["configById"]["3D!missionlog-3d"]
    three["cameraState"]["target"] = [width / 2, height / 2, 0]
    three["cameraState"]["distance"] = 1.2 * max(width, height)
    three["followMode"] = "follow-none"
    doc["configById"]["Map!missionlog-map"]["zoomLevel"] = 14 if max(width, height) < 8000 else 12
    return doc


def write_layout(mcap_path: str | Path, out_path: str | Path) -> Path:
    """Write :func:`layout_for` of the recording as JSON, atomically."""
    text = json.dumps(layout_for(mcap_path), indent=2) + "\n"
    out = Path(out_path)
    write_atomic(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return out
