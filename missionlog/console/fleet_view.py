"""A fleet in the console (issue 29): every aircraft's name, colour, sortie, battery, cell and path.

:class:`FleetBoard` is built from a fleet recording's ``/mission/start`` (``settings.fleet``) and
fed the logged JSON of ``/fleet/aircraft`` and ``/fleet/sortie``; :meth:`FleetBoard.data` is the
console event ``/console/fleet`` the page draws: ``{"aircraft": [{"name", "index", "colour"
("#rrggbb", views/fleet_colours.py), "sortie" (0 before its first launch), "battery", "cell"
[row, col], "status" (on the ground, searching, launching, returning, landed, ready, out), "step" (the
last step it flew, null before), "paths" (one list of [row, col] a sortie, from its launch cell)}]}``.
The live view and the replay send one after every fleet message / with every replay frame.
"""

from __future__ import annotations

from typing import Any

from missionlog.log import topics
from missionlog.views.fleet_colours import fleet_colour_hex

FLEET_TOPIC = "/console/fleet"  # console event: every aircraft of a fleet mission
FLEET_TOPICS = (topics.FLEET_AIRCRAFT, topics.FLEET_SORTIE)
_ROLE_STATUS = {"search": "searching", "launch": "launching", "return": "returning"}
_EVENT_STATUS = {"landed": "landed", "ready": "ready", "return": "returning", "out": "out"}  # out: taken out


def fleet_aircraft(start: dict[str, Any]) -> list[dict[str, Any]]:
    """The aircraft of a fleet mission's ``/mission/start`` JSON ([] for a single-aircraft mission)."""
    settings = start.get("settings")
    fleet = settings.get("fleet") if isinstance(settings, dict) else None
    crafts = fleet.get("aircraft") if isinstance(fleet, dict) else None
    return [a for a in crafts if isinstance(a, dict)] if isinstance(crafts, list) else []


class FleetBoard:
    """The newest state of every aircraft of a fleet mission, from its logged fleet messages."""

    def __init__(self, start: dict[str, Any]) -> None:
        self.aircraft: dict[str, dict[str, Any]] = {}
        for i, a in enumerate(fleet_aircraft(start)):
            cell = [int(a["start"][0]), int(a["start"][1])]
            self.aircraft[str(a["name"])] = {
                "name": str(a["name"]), "index": i, "colour": fleet_colour_hex(i), "sortie": 0, "battery": None,
                "cell": cell, "status": "on the ground", "step": None, "paths": []}

    def ingest(self, topic: str, data: dict[str, Any]) -> bool:
        """Take one ``/fleet/aircraft`` or ``/fleet/sortie`` message; whether it was one of this fleet's."""
        a = self.aircraft.get(str(data.get("aircraft")))
        if a is None or topic not in FLEET_TOPICS:
            return False
        if topic == topics.FLEET_AIRCRAFT:
            sortie = int(data["sortie"])
            if sortie != a["sortie"] or not a["paths"]:
                a["paths"].append([[int(data["from_row"]), int(data["from_col"])]])
            cell = [int(data["robot_row"]), int(data["robot_col"])]
            a["paths"][-1].append(cell)
            a.update(sortie=sortie, battery=int(data["battery"]), cell=cell, step=int(data["step"]),
                     status=_ROLE_STATUS.get(str(data["role"]), str(data["role"])))
        else:
            kind = str(data["kind"])
            a["battery"] = int(data["battery"])
            a["sortie"] = max(a["sortie"], int(data["sortie"]))
            a["status"] = _EVENT_STATUS.get(kind, a["status"])
        return True

    def data(self) -> dict[str, Any]:
        """The ``/console/fleet`` event (a copy: later messages do not change what was sent)."""
        return {"aircraft": [{**a, "cell": list(a["cell"]), "paths": [list(p) for p in a["paths"]]}
                             for a in self.aircraft.values()]}

    def summary(self) -> list[dict[str, Any]]:
        """``GET /api/state``'s ``fleet``: each aircraft without its paths."""
        return [{k: v for k, v in a.items() if k != "paths"} for a in self.aircraft.values()]
