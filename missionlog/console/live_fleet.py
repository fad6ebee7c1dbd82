"""A fleet flown on MAVLink by the console's live mission (issue 29): ``console --live --vehicle NAME=mavlink:URL``.

The console opens each named aircraft's link as ``missionlog live --vehicle NAME=mavlink:URL`` does
(:mod:`missionlog.live.fleet_vehicles`): one link, one set of failsafes, one pilot override and one
``--on-end`` action per aircraft; a pilot taking one back (or its failsafe, or its lost link) takes
that aircraft alone out of the search and the others fly on. Only the command line names the links:
``POST /api/mission`` flies simulated aircraft only (a page must not point the console at a link).
"""

from __future__ import annotations

from collections.abc import Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

from missionlog.core.signals import StopFlag
from missionlog.live.fleet_vehicles import (
    DEFAULT_SEPARATION_M,
    AircraftEnd,
    FlownFleetRecorder,
    aircraft_settings,
    fleet_for_vehicles,
    fleet_vehicles,
    live_settings,
    open_flights,
)
from missionlog.live.vehicle import FlightSettings, VehicleSpec
from missionlog.mission.fleet import MissionFleet
from missionlog.mission.recorder import Recorder
from missionlog.mission.spec import MissionSpec


@dataclass(frozen=True)
class FlownFleet:
    """What the command line gave: each aircraft's ``--vehicle``, the flight flags, ``--separation-m``."""

    vehicles: Mapping[str, VehicleSpec]
    flight: FlightSettings = field(default_factory=FlightSettings)
    separation_m: float = DEFAULT_SEPARATION_M


class OpenedFleet:
    """The flown fleet with every link open and each aircraft prepared over its launch cell (InputError if not)."""

    def __init__(self, spec: MissionSpec, mfleet: MissionFleet | None, flown: FlownFleet, stop: StopFlag,
                 stack: ExitStack) -> None:
        self.flown = flown
        self.mfleet = fleet_for_vehicles(spec, mfleet, flown.vehicles)
        per_aircraft = aircraft_settings(flown.flight, self.mfleet, flown.separation_m)
        self.flights = open_flights(spec, self.mfleet, flown.vehicles, per_aircraft, stop, stack)
        self.crafts = fleet_vehicles(self.mfleet, self.flights, stop)
        self._stop = stop
        self._recorders: list[FlownFleetRecorder] = []

    def settings(self, base: dict[str, Any]) -> dict[str, Any]:
        """``settings.live`` of the mission: ``base`` with each aircraft's link and autopilot, the flight's."""
        return live_settings(base, self.flown.vehicles, self.flights, self.flown.flight)

    def companions(self, recorder: Recorder) -> list[FlownFleetRecorder]:
        """The fleet engine's companion: each flown aircraft's ``/uas/<name>/...`` messages and its end action."""
        self._recorders.append(FlownFleetRecorder(recorder, self.crafts, self._stop))
        return self._recorders[-1:]

    def ends(self) -> list[AircraftEnd]:
        """Per flown aircraft: when it went out of the search (and why), and what its end commanded."""
        return self._recorders[0].ends() if self._recorders else []
