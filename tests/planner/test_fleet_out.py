"""The fleet engine with ``vehicle_failure="out"`` (a fleet flown live): a failed vehicle takes its aircraft alone
out of the search, its last cell stays occupied, the others fly on; concurrent vehicles fly a step at once."""

from __future__ import annotations

import threading

import numpy as np
from _fleet_helpers import RandomMoves, Records, Scripted
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.belief import BayesUpdater
from planner.config import SearchConfig
from planner.engine import Executed, FixedMap, GridVehicle
from planner.fleet import fleet_from, identical_fleet
from planner.fleet.engine import (
    FleetEngine,
    FleetPolicyMoves,
    SimulatedFleetSensor,
)
from planner.fleet.episode import fleet_problems
from planner.fleet.planners import IndependentFleet


class FailsAt(GridVehicle):
    """Reports no cell at ``step`` (a lost link, a pilot's takeover) and from then on."""

    def __init__(self, step: int) -> None:
        self.step = step
        self.asked: list[int] = []

    def execute(self, step, state, action, problem):  # type: ignore[no-untyped-def]
        self.asked.append(step)
        return Executed(None, "pilot: mode changed") if step >= self.step else super().execute(step, state, action,
                                                                                                problem)


class Flag:
    def __init__(self) -> None:
        self.set_ = False

    def is_set(self) -> bool:
        return self.set_


def _engine(scripts, vehicles, mode="out", stop=None, rec=None):
    fleet = identical_fleet(len(scripts), (0, 0), 30)

    def build(rev):  # type: ignore[no-untyped-def]
        probs = fleet_problems(np.ones((5, 5)), fleet, SearchConfig(battery_max=30))
        return probs, IndependentFleet([Scripted(s) for s in scripts])

    return FleetEngine(build, fleet, BayesUpdater(), FleetPolicyMoves(9), vehicles, SimulatedFleetSensor((4, 4), 9), 9,
                       listeners=[rec] if rec is not None else [], stop=stop, vehicle_failure=mode)


def test_one_aircraft_out_leaves_the_other_flying_and_its_last_cell_occupied() -> None:
    # uas2 goes south to (2, 0) and is taken back at step 2; uas1 goes east, south twice, then asks west into (2, 0)
    rec = Records()
    failing = FailsAt(2)
    res = _engine([[3, 1, 1, 2, 2, 4, 4, 4], [1, 1, 4, 4]], [GridVehicle(), failing], rec=rec).run(FixedMap(), 8)
    assert (res.reason, res.steps) == ("max_steps", 8)
    assert failing.asked == [0, 1, 2]  # never asked again once out
    outs = [e for e in res.events if e.kind == "out"]
    assert [(e.step, e.aircraft, e.sortie) for e in outs] == [(2, "uas2", 1)]
    assert res.tracks[1].cells == [(1, 0), (2, 0)] and len(res.tracks[0].steps) == 8
    by_step = {r.step: r for r in rec.steps}
    assert [a.name for a in by_step[2].aircraft] == ["uas1"] and by_step[2].events == tuple(outs)
    a3 = by_step[3].aircraft[0]
    assert (a3.requested, a3.commanded, a3.held, a3.advance.state.robot) == (2, 4, True, (2, 1))  # (2, 0) is taken
    assert all((2, 0) not in [a.advance.state.robot for a in r.aircraft] for r in rec.steps if r.step >= 2)
    assert all(a.name == "uas1" for r in rec.steps if r.step > 2 for a in r.aircraft)


def test_the_default_still_ends_the_mission_on_a_vehicle_failure() -> None:
    res = _engine([[3, 1, 1, 2], [1, 1, 4, 4]], [GridVehicle(), FailsAt(2)], mode="end").run(FixedMap(), 8)
    assert (res.reason, res.steps, res.vehicle_error) == ("vehicle", 2, "pilot: mode changed")
    assert not [e for e in res.events if e.kind == "out"]


def test_every_aircraft_out_ends_the_mission_vehicle_and_a_stop_takes_nobody_out() -> None:
    res = _engine([[3, 3, 3], [1, 1, 1]], [FailsAt(3), FailsAt(1)]).run(FixedMap(), 10)
    assert (res.reason, res.steps) == ("vehicle", 4)
    assert [(e.step, e.aircraft) for e in res.events if e.kind == "out"] == [(1, "uas2"), (3, "uas1")]
    flag = Flag()

    class StopsThenFails(GridVehicle):
        def execute(self, step, state, action, problem):  # type: ignore[no-untyped-def]
            if step == 2:
                flag.set_ = True
                return Executed(None, "operator: SIGINT")
            return super().execute(step, state, action, problem)

    res = _engine([[3, 3, 3], [1, 1, 1]], [GridVehicle(), StopsThenFails()], stop=flag).run(FixedMap(), 10)
    assert (res.reason, res.steps) == ("interrupted", 2) and not [e for e in res.events if e.kind == "out"]


def test_concurrent_vehicles_fly_a_step_at_once_and_are_booked_in_the_fleets_order() -> None:
    barrier = threading.Barrier(2, timeout=5)

    class AtOnce(GridVehicle):
        concurrent = True

        def execute(self, step, state, action, problem):  # type: ignore[no-untyped-def]
            barrier.wait()  # both legs are in flight together, or this times out
            return super().execute(step, state, action, problem)

    rec = Records()
    res = _engine([[3, 3, 3], [1, 1, 1]], [AtOnce(), AtOnce()], rec=rec).run(FixedMap(), 3)
    assert (res.reason, res.steps) == ("max_steps", 3)
    assert all(r.order == ("uas1", "uas2") for r in rec.steps)
    assert res.tracks[0].cells == [(0, 1), (0, 2), (0, 3)] and res.tracks[1].cells == [(1, 0), (2, 0), (3, 0)]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rows=st.integers(2, 6), cols=st.integers(2, 6), k=st.integers(1, 4), data=st.data())
def test_property_out_aircraft_blocked_cells_and_strict_deconfliction(rows, cols, k, data) -> None:
    """Random fleets, random moves, random failures: nobody enters a cell kept for an aircraft out of the search
    or a hovering aircraft's launch cell; strict: nobody enters a cell another was in; one aircraft a cell."""
    launches = [data.draw(st.tuples(st.integers(0, rows - 1), st.integers(0, cols - 1))) for _ in range(k)]
    fails = [data.draw(st.one_of(st.none(), st.integers(0, 14))) for _ in range(k)]
    strict, pad = data.draw(st.booleans()), data.draw(st.booleans())
    endurance = data.draw(st.integers(3, 16))
    fleet = fleet_from({"aircraft": [{"name": f"a{i}", "launch": list(c), "endurance_steps": endurance,
                                      "swap_steps": 0, "sorties": 1} for i, c in enumerate(launches)]})

    class V(FailsAt):
        occupies_pad = pad

    vehicles = [V(f) if f is not None else V(10**6) for f in fails]

    def build(rev):  # type: ignore[no-untyped-def]
        probs = fleet_problems(np.ones((rows, cols)), fleet, SearchConfig(battery_max=endurance))
        return probs, IndependentFleet([RandomMoves() for _ in range(k)])

    rec = Records()
    res = FleetEngine(build, fleet, BayesUpdater(), FleetPolicyMoves(4), vehicles,
                      SimulatedFleetSensor((rows - 1, cols - 1), 4), 4, listeners=[rec], vehicle_failure="out",
                      no_follow=strict).run(FixedMap(), 20)
    last: dict[str, tuple[int, int]] = {}  # where each airborne aircraft is
    out_cell: dict[str, tuple[int, int] | None] = {}
    grounded = {f"a{i}": launches[i] for i in range(k)}  # not (or no longer) in the grid
    for r in rec.steps:
        landed = {e.aircraft for e in r.events if e.kind == "landed"}
        starts = dict(last)
        kept = {c for c in out_cell.values() if c is not None}
        if pad:
            kept |= {c for n, c in grounded.items() if n not in out_cell}
        after: dict[str, tuple[int, int]] = {}
        for a in r.aircraft:
            assert a.name not in out_cell  # never flown once out
            before, cell = a.state.robot, a.advance.state.robot
            entered = cell != before or a.role == "launch"
            if a.name in landed:
                assert not strict or all(cell != c for n, c in starts.items() if n != a.name)
                continue
            if entered:
                assert cell not in {c for c in kept if c != grounded.get(a.name)}, (r.step, a.name, cell)
                if strict:
                    assert all(cell != c for n, c in starts.items() if n != a.name), (r.step, a.name, cell)
            after[a.name] = cell
        assert len(set(after.values())) == len(after)  # one airborne aircraft a cell
        for e in r.events:
            if e.kind == "out":
                out_cell[e.aircraft] = starts.get(e.aircraft, launches[int(e.aircraft[1:])] if pad else None)
                after.pop(e.aircraft, None)
            elif e.kind == "launched":
                grounded.pop(e.aircraft, None)
        for n in landed:
            grounded[n] = launches[int(n[1:])]
        last = {n: c for n, c in {**{n: c for n, c in last.items() if n not in landed}, **after}.items()
                if n not in out_cell}
    names_out = {e.aircraft for e in res.events if e.kind == "out"}
    assert (res.reason == "vehicle") == (len(names_out) == k and res.reason not in ("found", "max_steps"))
    for i, f in enumerate(fails):
        if f is None:
            assert f"a{i}" not in names_out
        elif f"a{i}" in names_out:
            assert [e.step for e in res.events if e.kind == "out" and e.aircraft == f"a{i}"][0] >= f
