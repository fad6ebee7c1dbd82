"""Flight plans of a fleet recording (issue 29): one plan per aircraft per sortie.

Each sortie's path is the aircraft's launch cell, then the cells it flew from its launch to its
landing (``/fleet/aircraft``), so it starts and ends at its launch; a sortie the mission ended
in flight (found, the clock) gets the way home the engine flies (the longer axis first), which
its battery covers by the sortie rule. Each plan is flown at the aircraft's own speed and checked
against its own endurance (a warning when the estimate exceeds it), and aircraft ``i`` (the fleet's
order) flies ``agl_m + i * separation_m`` above the terrain, so that two aircraft are always at
least ``separation_m`` apart in height over the same ground; every leg is terrain-safe as in
:mod:`missionlog.views.flightplan` (the same writers, profile and checks). All plans are built
and checked before the first file is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from missionlog.area.terrain import geodesic_m
from missionlog.core.errors import InputError, RecordingError
from missionlog.log.writer import step_time_ns
from missionlog.readback.fleet import LoggedFleet, load_fleet
from missionlog.views.flightplan import (
    MAX_ALTITUDE_M,
    FlightPath,
    PlanOptions,
    PlanReport,
    build_flight_path,
    grid_of,
    plan_report,
    validate_format,
    validate_options,
    write_flight_path,
)
from planner.fleet.deconflict import home_moves
from planner.model import ACTION_DELTAS

DEFAULT_SEPARATION_M = 20.0
SUFFIX = {"plan": "plan", "kml": "kml", "gpx": "gpx", "caltopo": "geojson"}


@dataclass(frozen=True)
class SortiePlan:
    """One aircraft's sortie as a flight path, with the options it is flown with."""

    aircraft: str
    index: int
    sortie: int
    path: FlightPath
    opts: PlanOptions
    landed: bool  # False: the mission ended in flight; the way home was added
    cells_flown: int  # legs from launch to landing (or to the added way home's end)

    @property
    def horizontal_min(self) -> float:
        """Minutes of the legs at the aircraft's speed (what its battery in cells covers; no climbs)."""
        lon, lat = self.path.lon_deg, self.path.lat_deg
        metres = float(geodesic_m(lon[:-1], lat[:-1], lon[1:], lat[1:]).sum()) if len(lon) > 1 else 0.0
        return metres / self.opts.speed_m_s / 60.0

    def file_name(self, fmt: str) -> str:
        """``<aircraft>-sortie<N>.<format>``."""
        return f"{self.aircraft}-sortie{self.sortie}.{SUFFIX[fmt]}"


def _way_home(cell: tuple[int, int], home: tuple[int, int]) -> list[tuple[int, int]]:
    out = []
    while cell != home:
        dr, dc = ACTION_DELTAS[home_moves(cell, home)[0]]
        cell = (cell[0] + int(dr), cell[1] + int(dc))
        out.append(cell)
    return out


def sortie_cells(lf: LoggedFleet, name: str) -> list[tuple[list[tuple[int, int]], list[int], bool]]:
    """Per sortie of aircraft ``name``: (cells from launch, the step at each cell, landed)."""
    launch = next(a.start for a in lf.fleet.aircraft if a.name == name)
    by_sortie: dict[int, list[Any]] = {}
    for t in sorted(lf.aircraft):
        for a in lf.aircraft[t]:
            if a.aircraft == name:
                by_sortie.setdefault(a.sortie, []).append(a)
    out = []
    for _, steps in sorted(by_sortie.items()):
        first = steps[0]
        if (first.from_row, first.from_col) != launch:
            raise RecordingError(f"{lf.path}: {name}'s sortie {first.sortie} does not start at its launch {launch}")
        cells = [launch] + [(a.robot_row, a.robot_col) for a in steps]
        times = [first.step] + [a.step + 1 for a in steps]
        landed = cells[-1] == launch
        if not landed:
            home = _way_home(cells[-1], launch)
            times += [times[-1] + k + 1 for k in range(len(home))]
            cells += home
        out.append((cells, times, landed))
    return out


def fleet_plans(recording: str | Path, base: PlanOptions, *, separation_m: float = DEFAULT_SEPARATION_M,
                scenario: str | Path | None = None, aircraft: str | None = None, sortie: int | None = None
                ) -> list[SortiePlan]:
    """The sortie plans of a fleet recording (only ``aircraft``'s, only sortie ``sortie``, when given)."""
    if not (isinstance(separation_m, int | float) and math.isfinite(separation_m) and separation_m >= 0):
        raise InputError(f"--separation-m: must be a finite number >= 0, got {separation_m!r}")
    from missionlog.readback.scenario import scenario_for_recording

    lf = load_fleet(recording)
    names = [a.name for a in lf.fleet.aircraft]
    if aircraft is not None and aircraft not in names:
        raise InputError(f"--aircraft: {aircraft!r} is not an aircraft of the recording ({', '.join(names)})")
    top = base.agl_m + (len(names) - 1) * separation_m
    if top > MAX_ALTITUDE_M:
        raise InputError(f"--separation-m: the highest aircraft would fly {top:g} m above the terrain")
    elevation, problem = None, ""
    try:
        elevation = scenario_for_recording(lf.start, scenario, recording=recording).elevation_m
    except (InputError, RecordingError) as exc:
        problem = str(exc)
    start, grid = lf.start, grid_of(lf.start)
    out: list[SortiePlan] = []
    for i, plan in enumerate(lf.fleet.aircraft):
        if aircraft is not None and plan.name != aircraft:
            continue
        opts = validate_options(replace(base, agl_m=base.agl_m + i * separation_m, speed_m_s=plan.speed_m_s,
                                        endurance_min=plan.endurance_min))
        for k, (cells, steps, landed) in enumerate(sortie_cells(lf, plan.name), start=1):
            if sortie is not None and k != sortie:
                continue
            times = [step_time_ns(start.start_ns, start.step_seconds, t) for t in steps]
            path = build_flight_path(
                grid, cells, name=f"{plan.name} sortie {k}", times_ns=times, elevation_m=elevation,
                start_name=plan.start_name,
                extra={**({"scenario_problem": problem} if problem else {}), "clock": start.clock},
                description=(f"missionlog fleet sortie: {plan.name} sortie {k} of {Path(recording).name}, "
                             f"planner {start.planner}, {len(cells) - 1} moves at {plan.speed_m_s:g} m/s, "
                             f"{opts.agl_m:g} m above terrain" + ("" if landed else "; the way home added")))
            out.append(SortiePlan(plan.name, i, k, path, opts, landed, len(cells) - 1))
    if sortie is not None and not out:
        raise InputError(f"--sortie: {aircraft or 'no aircraft'} flew no sortie {sortie}")
    return out


def write_fleet_plans(plans: list[SortiePlan], fmt: str, outputs: list[Path]) -> list[PlanReport]:
    """Check every plan (profile, endurance, terrain), then write each to its output, atomically."""
    validate_format(fmt)
    reports = [plan_report(p.path, p.opts) for p in plans]  # every check before any file
    for p, out in zip(plans, outputs, strict=True):
        write_flight_path(p.path, out, fmt, p.opts)
    return reports
