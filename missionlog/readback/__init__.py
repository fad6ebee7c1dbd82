"""A recording read back: its one reader (``Recording``), replay (integrity, reproducibility), compare, re-plan.

Uses core, area, log and mission. Public API::

    from missionlog.readback import Recording, load_recording, replay, replan
    from missionlog.readback.reader import LoggedStep, map_in_force  # the one reader of a recording
    from missionlog.readback.recording import LoggedMission       # the replay topics, typed
    from missionlog.readback.scenario import scenario_for_recording
    from missionlog.readback.fleet import load_fleet, replay_fleet, fleet_summary   # a fleet recording
    from missionlog.readback.replan_fleet import replan_fleet   # replan REC --aircraft K
"""

from missionlog.core.lazy import lazy_api

__getattr__, __all__ = lazy_api(__name__, {
    "replay": "missionlog.readback.replay",
    "replan": "missionlog.readback.replan",
    "load_recording": "missionlog.readback.recording",
    "Recording": "missionlog.readback.reader",
})
