"""A mission in real time: the flight's wiring, its parts (vehicle, sensor, inputs), feeds, detections.

Sub-packages: ``vehicle/`` (MAVLink link, state, guidance), ``viewers/`` (Foxglove, Rerun live) and
``sensors/`` (the observation sources ``--sensor`` names: registry, ``sim``, ``detections``).
Uses core, area, log, mission and views. Public API::

    from missionlog.live.flight import fly_live
    from missionlog.live.detections import Calibration, judge_report
    from missionlog.live.pacing import StepPacer
    from missionlog.live.sensors import ObservationSourceType, register_source, get_source
    from missionlog.live.fleet import fly_live_fleet     # K simulated aircraft in real time
"""
