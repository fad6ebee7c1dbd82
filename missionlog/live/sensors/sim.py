"""The ``sim`` observation source: the paper's simulated sensor against a target drawn as ``simulate`` draws it.

It opens nothing and builds no engine part of its own: the mission's simulated sensor
(:class:`planner.engine.SimulatedSensor`) observes, against the target logged on ``/sim/truth``
(with a MAVLink vehicle, at the cell the vehicle reached). It has no settings and no flags.
"""

from __future__ import annotations

from pydantic import BaseModel

from missionlog.live.sensors.registry import ObservationSourceType, OpenedSensor, SensorContext


class SimSource(ObservationSourceType):
    """The simulated sensor (``--sensor sim``, the default with ``--vehicle sim``)."""

    name = "sim"
    help = "the simulated sensor against a drawn target (/sim/truth)"
    simulated = True

    def open(self, settings: BaseModel, ctx: SensorContext) -> OpenedSensor:
        """Nothing to open: the mission's simulated sensor observes."""
        return OpenedSensor(build=lambda run: None)


SOURCE = SimSource()
