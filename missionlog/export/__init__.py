"""Offline views of a mission log: Rerun ``.rrd`` export and flight plans (.plan, KML, GPX).

Everything here reads the MCAP recording (``missionlog.log.iter_mission``), never in-memory
mission state, and runs headless.
"""
