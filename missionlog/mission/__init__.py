"""A mission: its spec, map revisions from operator inputs, the logged messages, the recorder, the run.

Uses core, area, log, fusion and planner. Public API::

    from missionlog.mission import MissionSpec, run_mission, record_mission, MissionParts, MissionResult
    from missionlog.mission.opening import open_mission     # start, truth, shipped inputs, revision 0
    from missionlog.mission.revisions import MapRevision, MapBook
    from missionlog.mission.recorder import Recorder        # a pure engine listener over a MessageSink
    from missionlog.mission.fleet import run_fleet_mission, record_fleet_mission, MissionFleet  # K aircraft
"""

from missionlog.core.lazy import lazy_api

__getattr__, __all__ = lazy_api(__name__, {
    "MissionSpec": "missionlog.mission.spec",
    "MissionParts": "missionlog.mission.run",
    "MissionResult": "missionlog.mission.run",
    "run_mission": "missionlog.mission.run",
    "record_mission": "missionlog.mission.run",
    "policy_for_revision": "missionlog.mission.run",
    "draw_target": "missionlog.mission.run",
    "initial_inputs": "missionlog.mission.run",
    "pos_recorder": "missionlog.mission.run",
}, renamed={"build_policy": ("policy_for_revision", "missionlog.mission.run")})
