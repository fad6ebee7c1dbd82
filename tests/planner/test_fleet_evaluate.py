"""Table II per fleet size: K = 1 is today's table; eta_K is T_1 / (K T_K); the paired time-to-find test."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import PlannerConfigError
from planner.evaluate import RescuerCase, evaluate_search, settings_from
from planner.fleet.evaluate import (
    FleetOutcome,
    evaluate_fleet,
    fleet_pos,
    fleet_settings_from,
    time_to_find_test,
)
from planner.search_theory import pos_along


def _case() -> tuple[list[RescuerCase], dict, np.ndarray]:
    rng = np.random.default_rng(2)
    truth = rng.random((9, 9)) ** 3
    truth /= truth.sum()
    cases = [RescuerCase(1, truth * 10 + rng.random((9, 9)) * 0.1, np.zeros((0, 2), dtype=np.int64)),
             RescuerCase(2, rng.random((9, 9)), np.zeros((0, 2), dtype=np.int64))]
    return cases, {"a": (0, 0), "b": (8, 4)}, truth


OVER = {"battery_max": 60, "max_steps": 60}


def test_one_aircraft_is_todays_table_and_eta_is_t1_over_k_tk() -> None:
    cases, starts, truth = _case()
    today = evaluate_search(cases, starts, truth, settings_from(
        {"runs_per_start": 3, "planners": ["greedy"], "overrides": OVER, "seed": 5}), workers=1).summary()
    s = fleet_settings_from({"runs_per_start": 3, "planners": ["greedy", "fleet_lawnmower"], "aircraft": [2, 1],
                             "overrides": OVER, "seed": 5, "step_minutes": 0.25})
    d = evaluate_fleet(cases, starts, truth, s, workers=1)
    one = d["by_aircraft"]["1"]
    for row, ref in zip(one["rescuers"], today["rescuers"], strict=True):
        for key in ("localization_ratio", "reward_per_step", "mean_steps_to_find", "pos_at_steps"):
            assert row["greedy"][key] == ref["greedy"][key]
    two = d["by_aircraft"]["2"]
    for p in ("greedy", "fleet_lawnmower"):
        t1, t2 = one["average"][p]["mean_steps_to_find"], two["average"][p]["mean_steps_to_find"]
        assert d["scaling_efficiency"][p]["2"]["average"] == pytest.approx(t1 / (2 * t2))
        assert d["scaling_efficiency"][p]["1"]["average"] == pytest.approx(1.0)
        r1 = one["rescuers"][0][p]["mean_steps_to_find"]
        r2 = two["rescuers"][0][p]["mean_steps_to_find"]
        expect = None if r1 is None or r2 is None else r1 / (2 * r2)
        assert d["scaling_efficiency"][p]["2"]["rescuers"]["1"] == pytest.approx(expect)
        steps = one["average"][p]["mean_steps_to_find"]
        assert one["average"][p]["mean_minutes_to_find"] == pytest.approx(steps * 0.25)
    assert "comparisons" in two["average"]  # the same significance tests as today, against the reference
    assert two["average"]["comparisons"]["greedy"]["p_localization"] >= 0.0


def test_fleet_pos_of_one_aircraft_is_pos_along() -> None:
    cases, starts, truth = _case()
    from planner.config import SearchConfig

    cfg = SearchConfig()
    path = np.array([[0, 0], [0, 1], [1, 1], [1, 2], [2, 2]])
    looks = [[(int(r), int(c))] for r, c in path[1:]]
    assert np.allclose(fleet_pos(cfg, truth, looks, 6), pos_along(cfg, truth, path, horizon=6), rtol=0, atol=1e-15)


def _o(run: int, steps: int, found: bool) -> FleetOutcome:
    return FleetOutcome(1, "a", run, "x", (0, 0), found, steps, 0.0, 0.0, 0.0, 0.0)


def test_time_to_find_test_is_the_paired_wilcoxon() -> None:
    from scipy import stats

    a = [_o(i, s, True) for i, s in enumerate([10, 12, 9, 30, 8, 7])]
    b = [_o(i, s, f) for i, (s, f) in enumerate([(14, True), (20, True), (9, True), (60, False), (15, True),
                                                  (11, True)])]
    got = time_to_find_test(a, b, limit=60)
    assert got["p_time_to_find"] == pytest.approx(stats.wilcoxon([10, 12, 30, 8, 7], [14, 20, 61, 15, 11]).pvalue)
    assert (got["a_faster"], got["b_faster"], got["n_pairs"]) == (5, 0, 6)


def test_bad_settings_name_the_field() -> None:
    with pytest.raises(PlannerConfigError, match=r"^planners"):
        fleet_settings_from({"runs_per_start": 1, "planners": ["nope"]})
    with pytest.raises(PlannerConfigError, match=r"^aircraft"):
        fleet_settings_from({"runs_per_start": 1, "planners": ["greedy"], "aircraft": [0]})


def test_paired_scaling_efficiency_uses_the_episodes_both_found() -> None:
    from planner.fleet.evaluate import paired_scaling_efficiency

    s = fleet_settings_from({"runs_per_start": 3, "planners": ["greedy"], "aircraft": [1, 2]})

    def o(run: int, k: int, steps: int, found: bool) -> FleetOutcome:
        return FleetOutcome(1, "a", run, "greedy", (0, 0), found, steps, 0.0, 0.0, 0.0, 0.0, aircraft=k)

    outs = [o(0, 1, 100, True), o(1, 1, 40, True), o(2, 1, 1000, False),
            o(0, 2, 60, True), o(1, 2, 30, False), o(2, 2, 300, True)]
    got = paired_scaling_efficiency(s, outs)["greedy"]["2"]
    assert got["n"] == 1 and got["eta"] == pytest.approx(100 / (2 * 60))


def test_the_table_does_not_depend_on_the_workers() -> None:
    cases, starts, truth = _case()
    s = fleet_settings_from({"runs_per_start": 2, "planners": ["fleet_greedy", "fleet_lawnmower"],
                             "aircraft": [1, 2], "overrides": OVER, "seed": 3})
    one = evaluate_fleet(cases, starts, truth, s, workers=1)
    two = evaluate_fleet(cases, starts, truth, s, workers=2)
    for d in (one, two):
        d["settings"].pop("wall_s"), d["settings"].pop("workers")
        for t in d["by_aircraft"].values():
            t.pop("timing")
            t["settings"].pop("wall_s"), t["settings"].pop("workers")
    assert one == two


def test_one_aircraft_episodes_of_the_same_planner_are_flown_once_and_are_what_flying_gives() -> None:
    """fleet_pomcp and independent are both pomcp with one aircraft: at K = 1 independent's episodes are
    fleet_pomcp's, copied; flying independent alone gives them too (wall time aside)."""
    from dataclasses import replace

    from planner.fleet.evaluate import one_aircraft_copies

    assert one_aircraft_copies(["fleet_pomcp", "independent", "fleet_greedy", "greedy", "fleet_lawnmower"]) == {
        "independent": "fleet_pomcp", "greedy": "fleet_greedy"}
    cases, starts, truth = _case()
    over = {**OVER, "tree_queries": 40}
    both = fleet_settings_from({"runs_per_start": 2, "planners": ["fleet_pomcp", "independent"], "aircraft": [1, 2],
                                "overrides": over, "seed": 3})
    told: list[FleetOutcome] = []
    d = evaluate_fleet(cases, starts, truth, both, workers=1, on_outcome=told.append)
    assert len(told) == 32 == len(d["episodes"])  # 2 rescuers, 2 starts, 2 runs, 2 planners, 2 sizes; copies too
    alone = fleet_settings_from({"runs_per_start": 2, "planners": ["independent"], "aircraft": [1],
                                 "overrides": over, "seed": 3})
    flown: list[FleetOutcome] = []
    evaluate_fleet(cases, starts, truth, alone, workers=1, on_outcome=flown.append)
    copied = {(o.rescuer, o.start, o.run): o for o in told if o.aircraft == 1 and o.planner == "independent"}
    assert len(copied) == len(flown) == 8
    for o in flown:
        assert replace(copied[(o.rescuer, o.start, o.run)], wall_s=0.0) == replace(o, wall_s=0.0)
    # resumed with only the source done: the copies are made, nothing is flown
    src = {(o.rescuer, o.start, o.run, o.planner, o.aircraft): o for o in told
           if not (o.aircraft == 1 and o.planner == "independent")}
    again: list[FleetOutcome] = []
    d2 = evaluate_fleet(cases, starts, truth, both, workers=1, done=src, on_outcome=again.append)
    assert len(again) == 8 and {o.planner for o in again} == {"independent"}
    assert d2["episodes"] == d["episodes"]
    for k, table in d["by_aircraft"].items():
        assert {**d2["by_aircraft"][k], "timing": None} == {**table, "timing": None}


def test_transit_ideal_eta_is_hand_worked() -> None:
    """T_1 = 100 and 40 steps to targets 10 and 20 cells from the launch: with 2 aircraft the ideal is
    10 + 90 / 2 = 55 and 20 + 20 / 2 = 30, eta = 70 / (2 * 42.5)."""
    from planner.fleet.evaluate import paired_scaling_efficiency, transit_ideal_eta

    def o(run: int, k: int, steps: int, target: tuple[int, int]) -> FleetOutcome:
        return FleetOutcome(1, "a", run, "greedy", target, True, steps, 0.0, 0.0, 0.0, 0.0, aircraft=k)

    launches = {"a": (5, 5)}
    ones = [o(0, 1, 100, (5, 15)), o(1, 1, 40, (15, 15))]
    assert transit_ideal_eta(ones, launches, 2) == pytest.approx(70 / (2 * 42.5))
    assert transit_ideal_eta(ones, launches, 1) == pytest.approx(1.0)
    assert transit_ideal_eta([], launches, 2) is None
    s = fleet_settings_from({"runs_per_start": 2, "planners": ["greedy"], "aircraft": [1, 2]})
    got = paired_scaling_efficiency(s, [*ones, o(0, 2, 60, (5, 15)), o(1, 2, 30, (15, 15))], launches)
    assert got["greedy"]["2"]["eta_transit_ideal"] == pytest.approx(70 / 85)
    assert "eta_transit_ideal" not in paired_scaling_efficiency(s, ones)["greedy"]["2"]


def test_every_coordinated_planner_is_tested_against_independent_and_the_ones_before() -> None:
    from planner.fleet.evaluate import coordination_tests

    s = fleet_settings_from({"runs_per_start": 3, "planners": ["fleet_pomcp", "independent", "fleet_wedges"],
                             "aircraft": [2]})

    def o(run: int, planner: str, steps: int) -> FleetOutcome:
        return FleetOutcome(1, "a", run, planner, (0, 0), True, steps, 0.0, 0.0, 0.0, 0.0, aircraft=2)

    outs = [o(r, "independent", 50) for r in range(3)] + [o(r, "fleet_pomcp", 40) for r in range(3)]
    outs += [o(0, "fleet_wedges", 30), o(1, "fleet_wedges", 45), o(2, "fleet_wedges", 40)]
    got = coordination_tests(s, outs, limit=100)["2"]
    assert list(got) == ["fleet_pomcp_vs_independent", "fleet_wedges_vs_independent", "fleet_wedges_vs_fleet_pomcp"]
    assert (got["fleet_wedges_vs_fleet_pomcp"]["a_faster"], got["fleet_wedges_vs_fleet_pomcp"]["b_faster"]) == (1, 1)
    assert got["fleet_wedges_vs_independent"]["a_faster"] == 3


def test_no_coordination_test_between_two_names_of_one_planner_at_one_aircraft() -> None:
    from planner.fleet.evaluate import coordination_tests

    s = fleet_settings_from({"runs_per_start": 2, "planners": ["fleet_pomcp", "independent"], "aircraft": [1, 2]})
    outs = [FleetOutcome(1, "a", r, p, (0, 0), True, 10 + r, 0.0, 0.0, 0.0, 0.0, aircraft=k)
            for r in range(2) for p in ("fleet_pomcp", "independent") for k in (1, 2)]
    got = coordination_tests(s, outs, limit=100)
    assert list(got) == ["2"] and list(got["2"]) == ["fleet_pomcp_vs_independent"]
