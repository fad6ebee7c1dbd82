"""A fleet attached to a running console: ``missionlog live --aircraft K | --fleet F --console URL`` (issue 29).

The single aircraft's attach (:mod:`missionlog.console.attach`) carries a fleet's messages as they
are: every message the recording logs goes to the console as a ``{"topic", "step", "data"}`` frame,
and the console's page shows the fleet's ``/fleet/aircraft`` and ``/fleet/sortie`` as it does for its
own fleet (console/fleet_view.py). So a fleet attaches the same way: the hello first (nothing is
flown when the console refuses), then, with ``--vehicle NAME=mavlink:URL`` once per aircraft, each
aircraft's link is opened and prepared (:class:`~missionlog.console.live_fleet.OpenedFleet`), and the
fleet flies with the page's inputs; a flown fleet's steps are paced by its legs.
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

from missionlog.console.attach import ConsoleLink, hello_frame
from missionlog.console.live_fleet import FlownFleet, OpenedFleet
from missionlog.console.live_mission import PageSink
from missionlog.core.outputs import check_recording_output
from missionlog.core.signals import StopFlag, stop_on_signals
from missionlog.live.fleet_vehicles import AircraftEnd
from missionlog.live.pacing import StepPacer
from missionlog.mission.fleet import FleetMissionResult, MissionFleet, record_fleet_mission
from missionlog.mission.spec import MissionSpec


def run_attached_fleet(spec: MissionSpec, mfleet: MissionFleet | None, output: str | Path, console_url: str, *,
                       flown: FlownFleet | None = None, stop: StopFlag | None = None,
                       ) -> tuple[FleetMissionResult, list[AircraftEnd]]:
    """Fly the fleet in real time, recorded to ``output``, shown on and fed by the console at ``console_url``:
    (the mission's result, each flown aircraft's end)."""
    out = check_recording_output(output)  # the caller (missionlog live) has applied --force already
    if mfleet is None and flown is None:
        raise ValueError("run_attached_fleet: give the fleet, its flown aircraft, or both")
    flag = stop if stop is not None else StopFlag()
    hello = hello_frame(spec.scenario.content_hash, spec.scenario.name)
    with ExitStack() as stack, stop_on_signals(flag):
        link = ConsoleLink(console_url, StepPacer(0.0 if flown else spec.step_seconds, flag), hello=hello)
        stack.callback(link.close)  # closed last: each aircraft's end action is carried out before
        opened = OpenedFleet(spec, mfleet, flown, flag, stack) if flown is not None else None
        live: dict[str, Any] = {"vehicle": "sim", "sensor": "sim", "inputs": "console"}
        more: dict[str, Any] = {} if opened is None else {
            "vehicles": opened.crafts, "companions": opened.companions, "vehicle_failure": "out", "no_follow": True}
        fleet = opened.mfleet if opened is not None else mfleet
        assert fleet is not None
        result = record_fleet_mission(spec, fleet, out, inputs=link.inputs, stop=flag, on_input=link.inputs.on_input,
                                      sinks=[PageSink(link.listener)],
                                      start_settings={"live": live if opened is None else opened.settings(live)},
                                      **more)
        return result, [] if opened is None else opened.ends()
    raise AssertionError("unreachable")  # pragma: no cover
