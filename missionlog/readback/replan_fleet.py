"""``replan REC --aircraft K``: a recorded single-aircraft incident flown again by K aircraft (issue 29).

The counterfactual "what if we had had a second drone": where the source holds a simulated truth
(``/sim/truth``), the mission is simulated again by a fleet of K identical aircraft at the
source's launch point, with the same target, seed, shipped inputs and timed operator inputs
(each arriving at the step it arrived at before), the source's settings (or ``--preset`` /
``--set``) and the source's clock. Without a truth the flight cannot be re-simulated (a real
mission's second drone would have seen what nobody saw): an InputError says so. The output is
a fleet recording (``replay`` checks it like any other) that records its source's sha256.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from missionlog.area.terrain import DEFAULT_AGL_M
from missionlog.core.errors import InputError
from missionlog.mission.arrivals import TimedInputs
from missionlog.mission.fleet import identical_aircraft, record_fleet_mission
from missionlog.mission.spec import MissionSpec
from missionlog.readback.fleet import is_fleet
from missionlog.readback.recording import file_sha256, load_recording, scenario_of
from missionlog.readback.replan import (
    ReplanReport,
    _poa_prior_of,
    _read_truth,
    _source_summary,
    _summary,
    new_settings_overrides,
    timed_inputs_of,
)
from planner.fleet.registry import fleet_planner_names

# the fleet planner a source's single planner becomes when --planner is not given
FLEET_OF: dict[str, str] = {"pomcp": "fleet_pomcp", "greedy": "fleet_greedy", "lawnmower": "fleet_lawnmower"}


def replan_fleet(source: str | Path, output: str | Path, *, aircraft: int, planner: str | None = None,
                 preset: str | None = None, overrides: dict[str, Any] | None = None,
                 scenario: str | Path | None = None, endurance_min: float | None = None,
                 swap_min: float | None = None, takeoff_landing_min: float | None = None) -> ReplanReport:
    """Fly the source's simulated incident again with ``aircraft`` aircraft, recording to ``output``."""
    src, out = Path(source), Path(output)
    if out.resolve() == src.resolve():
        raise InputError("-o: the output must not be the source recording")
    if out.suffix != ".mcap":
        raise InputError(f"-o: {str(out)!r} must end in .mcap")
    rec = load_recording(src)
    st = rec.start
    if is_fleet(st):
        raise InputError("--aircraft: the source is a fleet recording already; re-plan a single-aircraft one")
    truth = _read_truth(src)
    if truth is None:
        raise InputError("--aircraft: the source holds no simulated truth (/sim/truth), so another fleet's flight "
                         "cannot be simulated (a real mission's extra aircraft would have seen what nobody logged)")
    sc = scenario_of(st, scenario, recording=src)
    name = planner or FLEET_OF.get(st.planner, st.planner)
    if name not in fleet_planner_names():
        raise InputError(f"--planner: unknown planner {name!r}; use one of {', '.join(fleet_planner_names())}")
    label, merged = new_settings_overrides(rec, preset, overrides)
    digest = file_sha256(src)
    spec = MissionSpec(
        scenario=sc, planner=name, start=(st.start_row, st.start_col), start_name=st.start_name, rescuer=st.rescuer,
        preset=label, overrides=merged, seed=st.seed, features=st.fusion_features, mode="replan",
        step_seconds=st.step_seconds, start_ns=st.start_ns, source_recording_hash=digest,
        clock=st.clock if st.clock != "legacy" else "given", ground_speed_m_s=st.ground_speed_m_s,
        agl_m=st.agl_m or DEFAULT_AGL_M,
        initial_inputs=tuple(dict(m.raw_input) for m in rec.inputs if m.source == "rescuer-file"),
        poa_prior=_poa_prior_of(st, sc), target=(truth.target_row, truth.target_col),
        target_drawn_from=f"source:{truth.drawn_from}", target_seed=truth.target_seed)
    mfleet = identical_aircraft(spec, aircraft, endurance_min=endurance_min, swap_min=swap_min,
                                takeoff_landing_min=takeoff_landing_min)
    items, kind = timed_inputs_of(rec)
    result = record_fleet_mission(spec, mfleet, out, inputs=TimedInputs(items, kind))  # type: ignore[arg-type]
    replanned = _summary(name, label, result.found, result.steps, result.discounted_reward, result.undiscounted_reward)
    replanned.update(minutes=result.steps * st.step_seconds / 60.0, found_by=result.found_by, fleet=result.aircraft)
    source_summary = _source_summary(rec)
    source_summary["minutes"] = source_summary["steps"] * st.step_seconds / 60.0
    return ReplanReport(source=src, source_hash=digest, output=out, mode="resimulated",
                        source_summary=source_summary, replanned_summary=replanned)
