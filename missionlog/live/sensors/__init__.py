"""The observation sources of a live mission, registered by name (``--sensor``): ``sim``, ``detections``, yours.

Public API::

    from missionlog.live.sensors import (ObservationSourceType, OpenedSensor, SensorContext, SensorRun,
                                         NoSettings, build_part, register_source, unregister_source, source_names,
                                         get_source, source_settings, source_dests, settings_of_flags,
                                         refresh_entry_points)
"""

from missionlog.live.sensors.registry import (
    BUILTIN_SOURCES,
    ENTRY_POINT_GROUP,
    NoSettings,
    ObservationSourceType,
    OpenedSensor,
    SensorContext,
    SensorRun,
    build_part,
    get_source,
    refresh_entry_points,
    register_source,
    settings_of_flags,
    source_dests,
    source_names,
    source_settings,
    unregister_source,
)

__all__ = ["BUILTIN_SOURCES", "ENTRY_POINT_GROUP", "NoSettings", "ObservationSourceType", "OpenedSensor",
           "SensorContext", "SensorRun", "build_part", "get_source", "refresh_entry_points", "register_source",
           "settings_of_flags", "source_dests", "source_names", "source_settings", "unregister_source"]
