"""Table II evaluation: statistics against hand-worked values, seeds, worker independence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import PlannerConfigError
from planner.evaluate import (
    EpisodeOutcome,
    RescuerCase,
    SearchEvaluation,
    baseline_style_score,
    binomial_test_p,
    draw_run_target,
    evaluate_search,
    mission_seed,
    paired_test_p,
    sem,
    settings_from,
    summarize,
    z_test_p,
)


# --- statistics ------------------------------------------------------------------------------------
def test_binomial_test_by_hand() -> None:
    # P(X >= 7) + P(X <= 3) for X ~ B(10, 1/2) = 2 * (1 + 10 + 45 + 120) / 1024
    assert binomial_test_p(7, 10, 0.5) == pytest.approx(352 / 1024)
    assert binomial_test_p(10, 10, 0.5) == pytest.approx(2 / 1024)
    # against a certain baseline any failure is impossible: p = 0; all successes: p = 1
    assert binomial_test_p(9, 10, 1.0) == 0.0
    assert binomial_test_p(10, 10, 1.0) == 1.0
    with pytest.raises(PlannerConfigError, match="^successes"):
        binomial_test_p(11, 10, 0.5)


def test_z_test_by_hand() -> None:
    # means 2 and 3.5, variances 1 and 5/3: se = sqrt(1/3 + 5/12) = sqrt(3/4)
    z = 1.5 / math.sqrt(0.75)
    expected = math.erfc(z / math.sqrt(2.0))
    assert z_test_p([1, 2, 3], [2, 3, 4, 5]) == pytest.approx(expected, rel=1e-12)
    assert z_test_p([1, 1], [1, 1]) == 1.0
    assert z_test_p([1, 1], [2, 2]) == 0.0


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-50, 50), min_size=2, max_size=30),
    st.lists(st.floats(-50, 50), min_size=2, max_size=30),
)
def test_z_test_is_symmetric_and_a_probability(a, b) -> None:
    p = z_test_p(a, b)
    assert 0.0 <= p <= 1.0
    assert p == pytest.approx(z_test_p(b, a))


def test_sem_by_hand() -> None:
    # the paper's average row: the sem of the five rescuers' means is its "3.58 +- 0.67"
    means = [4.56, 2.05, 4.72, 4.70, 1.85]
    assert float(np.mean(means)) == pytest.approx(3.576)
    assert sem(means) == pytest.approx(0.665, abs=5e-4)
    assert sem([0.490, 0.195, 0.173, 0.101, 0.201]) == pytest.approx(0.067, abs=5e-4)
    assert sem([3.0]) == 0.0


def test_baseline_style_score_by_hand() -> None:
    op = np.array([[0.0, 1.0, 2.0], [4.0, 8.0, 16.0]])
    # steps: (0,1) new +1, (0,2) new +2 g, (0,1) old, (1,1) new +8 g^3, (1,0) new +4 g^4
    path = np.array([[0, 0], [0, 1], [0, 2], [0, 1], [1, 1], [1, 0]])
    g = 0.5
    assert baseline_style_score(op, path, g) == pytest.approx(1 + 2 * g + 8 * g**3 + 4 * g**4)


# --- summary against hand-made outcomes ------------------------------------------------------------
def _o(rescuer: int, planner: str, run: int, found: bool, steps: int, rps: float) -> EpisodeOutcome:
    return EpisodeOutcome(
        rescuer=rescuer, start="north", run=run, planner=planner, target=(0, 0), found=found,
        steps=steps, discounted_reward=rps * steps, reward_per_step=rps,
        baseline_score_per_step=rps / 2, wall_s=0.0,
    )


def test_summary_by_hand() -> None:
    outcomes = [
        _o(1, "pomcp", 0, True, 10, 4.0),
        _o(1, "pomcp", 1, True, 30, 2.0),
        _o(1, "lawnmower", 0, True, 50, 1.0),
        _o(1, "lawnmower", 1, False, 100, 0.0),
        _o(2, "pomcp", 0, True, 20, 3.0),
        _o(2, "pomcp", 1, False, 100, 1.0),
        _o(2, "lawnmower", 0, False, 100, 0.5),
        _o(2, "lawnmower", 1, False, 100, 0.5),
    ]
    ev = SearchEvaluation(
        settings=settings_from({"runs_per_start": 2, "planners": ["pomcp", "lawnmower"]}),
        rescuers=(1, 2),
        starts=("north",),
        outcomes=tuple(outcomes),
    )
    table = summarize(ev)
    r1, r2 = table["rescuers"]
    assert r1["rescuer"] == 1
    assert r1["pomcp"]["localization_ratio"] == 1.0
    assert r1["pomcp"]["reward_per_step"] == 3.0
    assert r1["pomcp"]["reward_per_step_sem"] == pytest.approx(1.0)  # sd sqrt(2) / sqrt(2)
    assert r1["pomcp"]["mean_steps_to_find"] == 20.0
    assert r1["lawnmower"]["localization_ratio"] == 0.5
    assert r1["lawnmower"]["mean_steps_to_find"] == 50.0
    assert r1["lawnmower"]["baseline_score_per_step"] == 0.25
    assert r1["p_localization"] == pytest.approx(0.5)  # 2 of 2 vs p0 = 1/2: P(X=2) + P(X=0)
    assert r1["p_reward"] == pytest.approx(z_test_p([4, 2], [1, 0]))
    assert r2["lawnmower"]["mean_steps_to_find"] is None
    assert r2["p_localization"] == 0.0  # a success against a baseline that never succeeds
    avg = table["average"]
    assert avg["pomcp"]["localization_ratio"] == 0.75
    assert avg["pomcp"]["reward_per_step"] == pytest.approx(2.5)  # mean of 3.0 and 2.0
    assert avg["pomcp"]["reward_per_step_sem"] == pytest.approx(sem([3.0, 2.0]))
    assert avg["pomcp"]["mean_steps_to_find"] == pytest.approx(20.0)  # mean of 20 and 20
    assert avg["lawnmower"]["mean_steps_to_find"] == pytest.approx(50.0)  # rescuer 2 has none
    for key in ("localization_ratio", "reward_per_step", "reward_per_step_sem", "mean_steps_to_find"):
        assert key in avg["lawnmower"]
    # share found within t steps: pomcp found at 10, 30, 20 of 4 runs
    curve = ev.found_curve("pomcp", horizon=40)
    assert curve[9] == 0.0 and curve[10] == 0.25 and curve[20] == 0.5 and curve[30] == 0.75
    assert curve[40] == 0.75


def test_paired_test_by_hand() -> None:
    assert paired_test_p(0, 0) == 1.0  # no discordant pair: no evidence either way
    assert paired_test_p(3, 3) == pytest.approx(1.0)
    assert paired_test_p(0, 6) == pytest.approx(2 / 64)  # 2 x P(X = 0), X ~ Bin(6, 1/2)
    assert paired_test_p(1, 5) == pytest.approx(2 * 7 / 64)  # 2 x P(X <= 1)
    assert paired_test_p(5, 1) == paired_test_p(1, 5)
    with pytest.raises(PlannerConfigError, match="discordant"):
        paired_test_p(-1, 2)


def test_vs_greedy_is_paired_on_the_same_targets() -> None:
    # greedy finds all 8, POMCP misses one of them: the binomial against greedy's ratio 1.0 would
    # say p = 0; on the same targets one discordant pair is no evidence (p = 1)
    outcomes = [_o(1, "greedy", k, True, 50, 1.0) for k in range(8)]
    outcomes += [_o(1, "pomcp", k, k != 7, 20 if k != 7 else 100, 2.0) for k in range(8)]
    outcomes += [_o(1, "lawnmower", k, k < 4, 80, 0.5) for k in range(8)]
    ev = SearchEvaluation(
        settings=settings_from({"runs_per_start": 8, "planners": ["pomcp", "lawnmower", "greedy"]}),
        rescuers=(1,),
        starts=("north",),
        outcomes=tuple(outcomes),
    )
    row = summarize(ev)["rescuers"][0]
    assert row["p_localization_vs_greedy"] == 1.0
    assert binomial_test_p(7, 8, 1.0) == 0.0
    # against the lawnmower: POMCP alone found runs 4, 5, 6 (3 discordant, none the other way)
    assert row["comparisons"]["pomcp"]["p_localization_paired"] == pytest.approx(2 / 8)
    assert row["comparisons"]["pomcp"]["p_localization"] == pytest.approx(binomial_test_p(7, 8, 0.5))


# --- seeds and the runner ---------------------------------------------------------------------------
def test_target_draws_follow_the_truth_and_the_seed() -> None:
    truth = np.zeros((4, 5))
    truth[2, 3] = 1.0
    assert draw_run_target(truth, 0, 1, "north", 0) == (2, 3)
    truth = np.full((4, 5), 1 / 20)
    a = [draw_run_target(truth, 0, 1, "north", r) for r in range(30)]
    assert a == [draw_run_target(truth, 0, 1, "north", r) for r in range(30)]
    assert len(set(a)) > 5
    assert a != [draw_run_target(truth, 1, 1, "north", r) for r in range(30)]
    assert mission_seed(0, 1, "north", 0) != mission_seed(0, 1, "west", 0)
    assert 0 <= mission_seed(0, 1, "north", 0) < 2**63


def _tiny_cases() -> tuple[list[RescuerCase], dict[str, tuple[int, int]], np.ndarray]:
    rng = np.random.default_rng(3)
    cases = [
        RescuerCase(
            rescuer=k,
            reward=rng.random((5, 6)) * 3.0,
            visit_cells=np.array([[4, 5], [0, 5]]),
            sketch_polygons=(np.array([[1.0, 1.0], [1.0, 3.0], [3.0, 3.0]]),),
        )
        for k in (1, 2)
    ]
    truth = rng.random((5, 6))
    return cases, {"a": (0, 0), "b": (4, 2)}, truth / truth.sum()


TINY = {
    "runs_per_start": 2,
    "overrides": {"tree_queries": 100, "battery_max": 60, "max_steps": 60},
    "seed": 5,
}


def test_same_seed_same_table_whatever_the_workers() -> None:
    cases, starts, truth = _tiny_cases()
    s = settings_from(TINY)
    one = evaluate_search(cases, starts, truth, s, workers=1).summary()
    two = evaluate_search(cases, starts, truth, s, workers=2).summary()
    assert one["rescuers"] == two["rescuers"]
    assert one["average"] == two["average"]
    # every planner saw the same targets
    ev = evaluate_search(cases, starts, truth, settings_from({**TINY, "planners": ["lawnmower", "greedy"]}), workers=1)
    targets = {(o.rescuer, o.start, o.run): set() for o in ev.outcomes}
    for o in ev.outcomes:
        targets[(o.rescuer, o.start, o.run)].add(o.target)
    assert all(len(t) == 1 for t in targets.values())
    # a different seed gives a different table
    other = evaluate_search(cases, starts, truth, settings_from({**TINY, "seed": 6}), workers=1).summary()
    assert other["rescuers"] != one["rescuers"]


def test_runner_validates_inputs() -> None:
    cases, starts, truth = _tiny_cases()
    s = settings_from(TINY)
    with pytest.raises(PlannerConfigError, match="^truth"):
        evaluate_search(cases, starts, truth[:4], s, workers=1)
    with pytest.raises(PlannerConfigError, match="^starts.z"):
        evaluate_search(cases, {"z": (9, 9)}, truth, s, workers=1)
    with pytest.raises(PlannerConfigError, match="^rescuers"):
        evaluate_search([cases[0], cases[0]], starts, truth, s, workers=1)
    with pytest.raises(PlannerConfigError, match="^workers"):
        evaluate_search(cases, starts, truth, s, workers=0)
    with pytest.raises(PlannerConfigError, match="^preset"):
        evaluate_search(cases, starts, truth, settings_from({**TINY, "preset": "fast"}), workers=1)


def test_settings_validation_names_the_field() -> None:
    with pytest.raises(PlannerConfigError, match="^planners"):
        settings_from({"runs_per_start": 1, "planners": ["greedy", "greedy"]})
    with pytest.raises(PlannerConfigError, match="^planners"):
        settings_from({"runs_per_start": 1, "planners": ["random"]})
    with pytest.raises(PlannerConfigError, match="^runs_per_start"):
        settings_from({"runs_per_start": 0})
    with pytest.raises(PlannerConfigError, match="^colour"):
        settings_from({"runs_per_start": 1, "colour": "red"})


# --- search theory: pos_at_steps -------------------------------------------------------------------
def test_pos_at_steps_by_hand() -> None:
    # POS every 10 steps; the second run found its target at step 120 (1 from there on, as evaluate writes it)
    curve_a = tuple(min(1.0, t / 1000) for t in range(0, 1001, 10))
    curve_b = tuple(min(0.4, t / 300) if t < 120 else 1.0 for t in range(0, 130, 10))
    outs = [
        EpisodeOutcome(rescuer=1, start="north", run=r, planner="greedy", target=(0, 0), found=r == 1,
                       steps=1000 if r == 0 else 120, discounted_reward=0.0, reward_per_step=0.0,
                       baseline_score_per_step=0.0, wall_s=0.0, pos_curve=c)
        for r, c in enumerate((curve_a, curve_b))
    ]
    ev = SearchEvaluation(settings=settings_from({"runs_per_start": 2, "planners": ["greedy"]}),
                          rescuers=(1,), starts=("north",), outcomes=tuple(outs))
    row = summarize(ev)["rescuers"][0]["greedy"]
    assert row["pos_at_steps"] == pytest.approx({"100": (0.1 + 1 / 3) / 2, "250": (0.25 + 1) / 2, "500": 0.75})
    assert row["found_at_steps"] == {"100": 0.0, "250": 0.5, "500": 0.5}
    assert summarize(ev)["average"]["greedy"]["pos_at_steps"] == pytest.approx(row["pos_at_steps"])
    steps, mean = ev.pos_curve("greedy")
    assert steps[10] == 100 and mean[10] == pytest.approx((0.1 + 1 / 3) / 2)


def test_episode_pos_is_the_truth_mass_its_looks_covered() -> None:
    from planner import make_problem, make_updater
    from planner.baselines.lawnmower import LawnmowerPolicy
    from planner.simulate import run_episode

    cases, starts, truth = _tiny_cases()
    s = settings_from({**TINY, "planners": ["lawnmower"], "runs_per_start": 3})
    ev = evaluate_search(cases[:1], starts, truth, s, workers=1)
    assert {o.found for o in ev.outcomes} == {True, False}  # both kinds are checked
    for o in ev.outcomes:
        # an independent replay of the same episode: cells within d_obs = 1 of every cell entered
        problem = make_problem(cases[0].reward, starts[o.start], overrides=TINY["overrides"])
        pol = LawnmowerPolicy(problem, visit_cells=cases[0].visit_cells,
                              sketch_polygons=list(cases[0].sketch_polygons))
        res = run_episode(problem, pol, make_updater(), o.target, seed=mission_seed(5, 1, o.start, o.run),
                          max_steps=60)
        assert res.steps == o.steps

        def covered_mass(t: int, path=res.path) -> float:
            covered = np.zeros(truth.shape, dtype=bool)
            for r, c in path[1 : t + 1]:
                for dr, dc in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
                    if 0 <= r + dr < 5 and 0 <= c + dc < 6:
                        covered[r + dr, c + dc] = True
            return float(truth[covered].sum())

        for i, t in enumerate(range(0, 501, 10)):
            if o.found and t >= o.steps:
                assert o.pos_curve[i] == 1.0
            else:
                assert o.pos_curve[i] == pytest.approx(covered_mass(min(t, o.steps)), abs=1e-12)
        assert all(b >= a for a, b in zip(o.pos_curve, o.pos_curve[1:], strict=False))
