"""A fleet flown live on MAVLink (issue 29): one link, one set of failsafes, one pilot override per aircraft.

``missionlog live --vehicle NAME=mavlink:URL`` once per aircraft (``NAME=sim`` for a simulated
one beside them) makes each named aircraft of the fleet its own :class:`MavlinkFlight`: its own
HEARTBEAT, position, battery, area and flight-mode watch (:meth:`MavlinkFlight.check`), its own
``--on-end`` action. A pilot taking one aircraft back, its failsafe (battery, position), or its
lost link takes that aircraft alone out of the search: the fleet engine (``vehicle_failure="out"``)
records a ``/fleet/sortie`` event of kind ``out``, plans no more moves for it and keeps the cell
where it was last known occupied; the others fly on over the one belief (the cells it did not
search are theirs to plan). Its end action is carried out at once (nothing on a pilot takeover or a
lost link: :meth:`MavlinkFlight.finish`); an aircraft whose sortie ends over its launch cell gets
its end action then. What each aircraft's link says is recorded on ``/uas/<name>/state`` and
``/uas/<name>/mavlink/in|out``. Aircraft i of the fleet's order flies ``--agl`` + i x ``--separation-m``
above the terrain (20 m by default, as the fleet's flight plans), so that two aircraft over the same
ground are that far apart in height besides the deconfliction's one aircraft a cell.

What is refused before anything is opened (exit 2, one line): names that are not the fleet's,
two aircraft on one link, flown aircraft sharing a launch cell (they would hover at one point),
a flown aircraft with more than one sortie (landing and battery swaps are not flown).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, replace
from typing import Any

from missionlog.core.errors import InputError
from missionlog.core.signals import StopFlag
from missionlog.live.flight import _end_on_error, flight_settings_json
from missionlog.live.parts import FlownVehicle
from missionlog.live.recorder import VehicleRecorder
from missionlog.live.vehicle import (
    FlightSettings,
    MavlinkFlight,
    MavlinkLink,
    Terrain,
    VehicleSpec,
    parse_vehicle,
)
from missionlog.live.vehicle.flight import EndReport
from missionlog.log import topics
from missionlog.log.schemas import LocationFix
from missionlog.log.schemas.base import LogModel
from missionlog.mission.fleet import MissionFleet, identical_aircraft
from missionlog.mission.recorder import Recorder
from missionlog.mission.spec import MissionSpec
from planner.engine import Executed, GridVehicle
from planner.fleet.engine import FleetListener, FleetResult, FleetStart, FleetStepRecord
from planner.model import AgentState, SearchProblem

DEFAULT_SEPARATION_M = 20.0  # as the fleet's flight plans (missionlog.views.fleet_flightplan)
_NAMED = re.compile(r"^([A-Za-z][A-Za-z0-9_-]{0,31})=(.+)$")


def parse_vehicles(values: Sequence[str] | None) -> tuple[VehicleSpec, dict[str, VehicleSpec] | None]:
    """``--vehicle`` given any number of times: (the one nameless vehicle, or sim; the named ones, or None)."""
    items = list(values or [])
    if not items:
        return VehicleSpec(kind="sim"), None
    named = [_NAMED.match(v) for v in items]
    if len(items) == 1 and named[0] is None:
        return parse_vehicle(items[0]), None
    if any(m is None for m in named):
        bad = next(v for v, m in zip(items, named, strict=True) if m is None)
        raise InputError(f"--vehicle: {bad!r} has no NAME=; with more than one --vehicle each is NAME=mavlink:URL "
                         "(or NAME=sim), NAME an aircraft of the fleet")
    out: dict[str, VehicleSpec] = {}
    devices: dict[str, str] = {}
    for m in named:
        assert m is not None
        name, value = m.group(1), m.group(2)
        if name in out:
            raise InputError(f"--vehicle: aircraft {name!r} is given twice")
        try:
            got = parse_vehicle(value)
        except InputError as exc:
            raise InputError(f"--vehicle: {name}: {str(exc).removeprefix('--vehicle: ')}") from None
        if got.kind == "mavlink":
            if got.device in devices:
                raise InputError(f"--vehicle: {name} and {devices[got.device]} are on one link {got.label!r}; "
                                 "each aircraft needs its own")
            devices[got.device] = name
        out[name] = got
    return VehicleSpec(kind="sim"), out


def fleet_for_vehicles(spec: MissionSpec, mfleet: MissionFleet | None, named: Mapping[str, VehicleSpec]
                       ) -> MissionFleet:
    """The fleet the named vehicles fly (``mfleet``, else one identical aircraft per name); InputError when they
    do not match it or cannot be flown safely (module docstring)."""
    if mfleet is None:
        base = identical_aircraft(spec, len(named))
        mfleet = replace(base, aircraft=tuple(replace(a, name=n) for a, n in zip(base.aircraft, named, strict=True)))
    names = [a.name for a in mfleet.aircraft]
    for n in named:
        if n not in names:
            raise InputError(f"--vehicle: {n!r} is no aircraft of the fleet ({', '.join(names)})")
    missing = [n for n in names if n not in named]
    if missing:
        raise InputError(f"--vehicle: aircraft {missing[0]!r} of the fleet has no --vehicle {missing[0]}=mavlink:URL "
                         f"(or {missing[0]}=sim)")
    pads: dict[tuple[int, int], str] = {}
    for a in mfleet.aircraft:
        if named[a.name].kind != "mavlink":
            continue
        if a.sorties != 1:
            raise InputError(f"--vehicle: {a.name} is flown on MAVLink: give it one sortie (--aircraft without "
                             "--endurance-min, or \"sorties\": 1 in --fleet); landing and battery swaps are not flown")
        if a.start in pads:
            raise InputError(f"--vehicle: {pads[a.start]} and {a.name} would both hover over launch cell {a.start}; "
                             "give each flown aircraft its own start (--fleet FILE.json)")
        pads[a.start] = a.name
    return mfleet


def aircraft_settings(settings: FlightSettings, mfleet: MissionFleet, separation_m: float
                      ) -> dict[str, FlightSettings]:
    """Each aircraft's flight settings: ``--agl`` + i x ``separation_m`` for aircraft i (InputError above 120 m)."""
    if not (isinstance(separation_m, int | float) and 0 <= separation_m <= 120):
        raise InputError(f"--separation-m: must be a number in [0, 120], got {separation_m!r}")
    out = {}
    for i, a in enumerate(mfleet.aircraft):
        mine = replace(settings, agl_m=settings.agl_m + i * float(separation_m))
        if mine.agl_m > 120.0:
            raise InputError(f"--separation-m: {a.name} would fly {mine.agl_m:g} m above the ground (--agl + {i} x "
                             f"{separation_m:g} m), above 120 m, the usual legal ceiling for small UAS")
        mine.check()
        out[a.name] = mine
    return out


class FleetFlownVehicle:
    """One flown aircraft of the fleet: its :class:`FlownVehicle`, flown beside the others' (``concurrent``);
    hovering over its launch cell while not in the grid (``occupies_pad``); its end action carried out the
    moment its flight stops (the pilot, its failsafe, its link, the operator)."""

    concurrent = True
    occupies_pad = True

    def __init__(self, name: str, flight: MavlinkFlight, stop: StopFlag) -> None:
        self.name = name
        self.inner = FlownVehicle(flight, stop)

    @property
    def flight(self) -> MavlinkFlight:
        return self.inner.flight

    @property
    def legs(self) -> dict[int, Any]:
        return self.inner.legs

    def execute(self, step: int, state: AgentState, action: int, problem: SearchProblem) -> Executed:
        done = self.inner.execute(step, state, action, problem)
        if done.cell is None:
            self.flight.finish(done.reason or "vehicle: could not carry out the move")
            return Executed(None, f"{self.name}: {done.reason}")
        return done


class SimAircraft(GridVehicle):
    """A simulated aircraft in a flown fleet (``NAME=sim``): the grid move, flown beside the others."""

    concurrent = True


def open_flights(spec: MissionSpec, mfleet: MissionFleet, named: Mapping[str, VehicleSpec],
                 settings: Mapping[str, FlightSettings], stop: StopFlag, stack: ExitStack,
                 told: Callable[[EndReport], None] | None = None) -> dict[str, MavlinkFlight]:
    """Open every flown aircraft's link and wait for it (all first), then prepare each over its launch cell."""
    terrain = Terrain.of(spec.scenario)
    flights: dict[str, MavlinkFlight] = {}
    for a in mfleet.aircraft:
        vspec = named[a.name]
        if vspec.kind != "mavlink":
            continue
        link = MavlinkLink(vspec).open()
        flight = MavlinkFlight(link, terrain, settings[a.name], stop=stop.is_set)
        stack.callback(flight.close)
        stack.push(_end_on_error(flight, told))
        flights[a.name] = flight
    for name, flight in flights.items():
        try:
            flight.connect()
        except InputError as exc:
            raise InputError(f"{exc} ({name})") from None
    for a in mfleet.aircraft:
        if a.name in flights:
            try:
                flights[a.name].prepare(a.start)
            except InputError as exc:
                raise InputError(f"{exc} ({a.name})") from None
    return flights


def fleet_topics(mfleet: MissionFleet, named: Mapping[str, VehicleSpec] | None) -> dict[str, type[LogModel]]:
    """The fleet's topics a live viewer announces from the start: ``/fleet/*``, each aircraft's location, and each
    flown aircraft's ``/uas/<name>/state`` and ``mavlink/in|out``."""
    out: dict[str, type[LogModel]] = dict(topics.FLEET_TOPIC_MODELS)
    for a in mfleet.aircraft:
        out[topics.aircraft_location(a.name)] = LocationFix
        if named is not None and named[a.name].kind == "mavlink":
            out.update({topics.aircraft_topic(a.name, leaf): m for leaf, m in topics.AIRCRAFT_VEHICLE_LEAVES.items()})
    return out


def fleet_vehicles(mfleet: MissionFleet, flights: Mapping[str, MavlinkFlight], stop: StopFlag) -> list[Any]:
    """The fleet engine's vehicles, in the fleet's order: flown ones, and simulated ones beside them."""
    return [FleetFlownVehicle(a.name, flights[a.name], stop) if a.name in flights else SimAircraft()
            for a in mfleet.aircraft]


def live_settings(base: dict[str, Any], named: Mapping[str, VehicleSpec], flights: Mapping[str, MavlinkFlight],
                  settings: FlightSettings) -> dict[str, Any]:
    """``settings.live`` of a flown fleet: the live options, each aircraft's link and autopilot, the flight's."""
    out = dict(base, vehicle="fleet")
    out["vehicles"] = {n: {"link": v.label, "autopilot": (flights[n].guidance.name if n in flights
                                                          and flights[n].guidance else None),
                           "agl_m": flights[n].settings.agl_m if n in flights else None}
                       for n, v in named.items()}
    out.update(flight_settings_json(settings))
    return out


@dataclass
class AircraftEnd:
    """How one flown aircraft's part ended: out of the search at a step (or not), and its end action."""

    name: str
    out_step: int | None
    why: str | None
    end: EndReport | None

    def to_json(self) -> dict[str, Any]:
        e = self.end
        return {"aircraft": self.name, "out_step": self.out_step, "why": self.why,
                "end_action": None if e is None else {"action": e.action, "cause": e.cause,
                                                      "commanded": e.commanded, "result": e.result}}


class FlownFleetRecorder(FleetListener):
    """Each flown aircraft's messages on its own topics (``/uas/<name>/...``), and its end action when due."""

    def __init__(self, recorder: Recorder, vehicles: Sequence[Any], stop: StopFlag) -> None:
        self.flown = {v.name: v for v in vehicles if isinstance(v, FleetFlownVehicle)}
        self.writers = {n: VehicleRecorder(recorder, v.flight, v.legs, aircraft=n) for n, v in self.flown.items()}
        self.stop = stop
        self.out: dict[str, int] = {}
        self.written: set[str] = set()  # whose end report is already on its /uas/<name>/state

    def _write(self, name: str, step: int, **kw: Any) -> None:
        end = self.flown[name].flight.end
        if end is not None and name not in self.written:
            kw["end"] = end
            self.written.add(name)
        self.writers[name].vehicle_messages(step, **kw)

    def on_start(self, start: FleetStart) -> None:
        for name in self.writers:
            self._write(name, -1)

    def on_step(self, record: FleetStepRecord) -> None:
        for e in record.events:
            if e.aircraft not in self.flown:
                continue
            if e.kind == "out":
                self.out[e.aircraft] = e.step
            elif e.kind == "landed":  # its one sortie is over: back over its launch cell
                self.flown[e.aircraft].flight.finish(f"search ended: {e.aircraft}'s sortie ended over its launch cell")
        for name, v in self.flown.items():
            self._write(name, record.step, leg=v.legs.get(record.step))

    def on_end(self, result: FleetResult) -> None:
        cause = (f"operator: {self.stop.reason or 'stop'}" if result.reason == "interrupted"
                 else f"search ended: {result.reason}")
        last = max(result.steps - 1, 0)
        for name, v in self.flown.items():
            v.flight.finish(cause)  # once: an aircraft out already has its own
            self._write(name, last, event=f"mission ended: {result.reason}")

    def ends(self) -> list[AircraftEnd]:
        """Per flown aircraft: when it went out (and why), and what its end commanded."""
        return [AircraftEnd(n, self.out.get(n), v.flight.interruption if n in self.out else None, v.flight.end)
                for n, v in self.flown.items()]
