"""The compiled POMCP against the textbook version (naive.py), determinism, the MDP rollout, behaviour."""

from __future__ import annotations

import time

import naive
import numpy as np
import pytest
from _flat import flat_pomcp
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import make_policy
from planner.belief import DiscreteBelief, uniform_belief
from planner.config import PomcpConfig, SearchConfig
from planner.errors import PlannerConfigError
from planner.model import AgentState, SearchProblem
from planner.pomcp import POMCPPlanner, _kernels
from planner.pomcp.mdp import solve_mdp
from planner.pomcp.solver import ball_sum, credited_cells, pack_visited, sensor_ball


def _small_problem(seed: int = 0, battery: int = 25, **cfg) -> tuple[SearchProblem, AgentState, DiscreteBelief]:
    rng = np.random.default_rng(seed)
    reward = rng.normal(2.0, 3.0, size=(4, 5))
    p = SearchProblem(reward, (1, 2), SearchConfig(battery_max=battery, r_target=50.0, **cfg))
    s = p.initial_state()
    for a in (3, 1, 2):  # fly a little so the visited set and battery are not trivial
        s = p.transition(s, a)
    weights = rng.random((4, 5))
    weights[s.visited] = 0.0
    return p, s, DiscreteBelief.from_weights(weights)


@pytest.mark.parametrize(
    ("rollout", "op_credit", "extra"),
    [
        ("random", "visit", {}),
        ("greedy", "visit", {"greedy_candidates": 6, "greedy_epsilon": 0.2}),
        ("greedy", "sensed", {"greedy_candidates": 20, "greedy_epsilon": 0.0}),
        ("greedy", "sensed", {"greedy_candidates": 9, "greedy_epsilon": 0.1, "greedy_tail": True}),
        ("mdp", "visit", {"mdp_target_seed": 3}),
        ("random", "visit", {"gap_penalty": 3.0}),
        ("greedy", "sensed", {"greedy_candidates": 9, "greedy_epsilon": 0.1, "gap_penalty": 7.5}),
        ("greedy", "sensed", {"greedy_candidates": 9, "gap_penalty": 7.5, "gap_rollout": False}),
        ("greedy", "sensed", {"greedy_candidates": 9, "greedy_epsilon": 0.1, "expected_rollouts": True}),
        ("greedy", "visit", {"greedy_candidates": 6, "greedy_tail": True, "expected_rollouts": True}),
    ],
)
def test_kernel_tree_equals_naive_pomcp(rollout, op_credit, extra):
    p, s, b = _small_problem(z_neg=0.1, z_true=0.7, z_prox=0.1)
    planner = flat_pomcp(p, tree_queries=400, c=7.0, max_depth=9, rollout=rollout, op_credit=op_credit, **extra)
    roll = planner._roll
    info = planner.search(s, b, seed=42)
    ball = planner._ball
    credited = credited_cells(s.visited, *ball[:2]) if op_credit == "sensed" else s.visited
    cand_cells, cand_values = planner._candidates(credited, b.probabilities(), s.robot)
    ref = naive.naive_pomcp(
        p, s.robot, s.battery, {tuple(x) for x in np.argwhere(credited)}, b.probabilities(),
        n_sims=400, c=7.0, max_depth=9, seed=42, kind=rollout, mdp_policy=planner._mdp_policy,
        cand_cells=cand_cells.tolist(), cand_values=cand_values.tolist(), epsilon=roll.epsilon,
        ball=tuple(zip(ball[0].tolist(), ball[1].tolist(), ball[2].tolist(), strict=True)),
        tail=roll.tail, gap_penalty=planner._gap_penalty, gap_rollout=planner._gap_rollout,
        expected=roll.expected,
    )
    assert info["action_visits"] == [ref["n_ha"].get((a,), 0) for a in range(5)]
    np.testing.assert_allclose(info["action_values"], [ref["q_ha"].get((a,), 0.0) for a in range(5)], rtol=1e-12)
    assert info["nodes"] == len(ref["n_h"])
    assert info["depth"] == ref["depth"]
    assert info["queries"] == 400
    # the spread of each root action's returns: the sample standard deviation of the textbook's
    sd = [float(np.std(ref["root_returns"][a], ddof=1)) if len(ref["root_returns"].get(a, [])) > 1 else 0.0
          for a in range(5)]
    np.testing.assert_allclose(info["action_sd"], sd, rtol=1e-9, atol=1e-9)


def test_same_seed_same_plan_and_seed_matters():
    p, s, b = _small_problem(seed=1)
    planner = POMCPPlanner(p, PomcpConfig(tree_queries=300, c=5.0, max_depth=12, rollout="greedy"))
    a1, i1 = planner.plan(s, b, seed=9)
    a2, i2 = POMCPPlanner(p, planner.config).plan(s, b, seed=9)  # a fresh planner too
    a3, i3 = planner.plan(s, b, seed=9)  # the same planner again (tree reset)
    for info in (i2, i3):
        assert info["action_visits"] == i1["action_visits"]
        assert info["action_values"] == i1["action_values"]
    assert a1 == a2 == a3
    others = [planner.plan(s, b, seed=k)[1]["action_visits"] for k in range(10, 15)]
    assert any(o != i1["action_visits"] for o in others)


def test_time_budget_stops_early():
    p, s, b = _small_problem(seed=2, battery=200)
    planner = POMCPPlanner(p, PomcpConfig(tree_queries=300_000, max_time_s=0.005, max_depth=30))
    planner.plan(s, b, seed=0)  # compile outside the timing
    t0 = time.perf_counter()
    _, info = planner.plan(s, b, seed=0)
    assert time.perf_counter() - t0 < 1.0
    assert 0 < info["queries"] < 300_000


def test_follows_a_direction_observation():
    # flat map, target certainly in the west neighbour (posterior 1): the planner must go west
    p = SearchProblem(np.zeros((5, 5)), (2, 2))
    s = p.initial_state()
    w = np.zeros((5, 5))
    w[2, 1] = 1.0
    for rollout in ("random", "greedy"):
        planner = POMCPPlanner(p, PomcpConfig(tree_queries=200, rollout=rollout, max_depth=10))
        action, info = planner.plan(s, DiscreteBelief.from_weights(w), seed=3)
        assert action == 2, (rollout, info)
        assert info["root_value"] == pytest.approx(-1.0 + 1000.0)


def test_prefers_the_rewarding_side():
    reward = np.zeros((1, 9))
    reward[0, 6:] = 10.0
    p = SearchProblem(reward, (0, 4), SearchConfig(battery_max=40, r_target=1.0))
    for rollout in ("random", "greedy", "mdp"):
        planner = POMCPPlanner(p, PomcpConfig(tree_queries=2000, c=10.0, rollout=rollout, max_depth=8))
        action, _ = planner.plan(p.initial_state(), uniform_belief(p), seed=1)
        assert action == 3, rollout  # east


def test_greedy_fallback_margin():
    # margin 0 keeps POMCP's choice unless greedy's action is as good; a huge margin is greedy
    from planner.baselines.greedy import GreedyPolicy
    from planner.wrappers import GreedyFallback

    p, s, b = _small_problem(seed=3, battery=40)
    base = PomcpConfig(tree_queries=300, c=5.0, max_depth=12, rollout="greedy")
    a0, i0 = POMCPPlanner(p, base).plan(s, b, seed=4)
    assert "fallback" not in i0
    g, _ = GreedyPolicy(p).plan(s, b)
    a_big, i_big = GreedyFallback(POMCPPlanner(p, base), p, margin=1e9).plan(s, b, seed=4)
    assert (a_big, i_big["fallback"]) == (g, True)
    assert i_big["action_visits"] == i0["action_visits"]  # the search itself is unchanged
    a_zero, i_zero = GreedyFallback(POMCPPlanner(p, base), p, margin=0.0).plan(s, b, seed=4)
    values = i0["action_values"]
    assert a_zero == (g if values[a0] - values[g] <= 0.0 else a0)
    assert a_zero == a0 or i_zero["fallback"]
    for key in ("greedy_fallback_margin", "greedy_fallback.margin"):
        with pytest.raises(PlannerConfigError, match="greedy_fallback.margin"):
            make_policy("pomcp", p, overrides={key: -1.0})


def test_greedy_fallback_z_standard_errors_hand_worked():
    # values 30 (inner) and 10 (greedy), sd 100 and 60, 100 and 36 visits: se = sqrt(100 + 100) = 14.14;
    # margin 10: z = 1 keeps the inner action (20 > 14.14), z = 2 falls back (20 <= 28.28)
    from planner.baselines.greedy import GreedyPolicy
    from planner.wrappers import GreedyFallback

    p, s, b = _small_problem(seed=3, battery=40)
    g, _ = GreedyPolicy(p).plan(s, b)
    mine = (g + 1) % 5

    class Fixed:
        def plan(self, state, belief, *, seed):
            values, visits, sd = [0.0] * 5, [1] * 5, [0.0] * 5
            values[mine], values[g] = 30.0, 10.0
            visits[mine], visits[g] = 100, 36
            sd[mine], sd[g] = 100.0, 60.0
            return mine, {"action_values": values, "action_visits": visits, "action_sd": sd}

    assert GreedyFallback(Fixed(), p, margin=10.0).plan(s, b, seed=0)[0] == mine  # the margin alone
    assert GreedyFallback(Fixed(), p, margin=10.0, z=1.0).plan(s, b, seed=0)[0] == mine
    assert GreedyFallback(Fixed(), p, margin=10.0, z=2.0).plan(s, b, seed=0)[0] == g
    assert GreedyFallback(Fixed(), p, margin=25.0, z=1.0).plan(s, b, seed=0)[0] == g  # the margin binds
    with pytest.raises(PlannerConfigError, match="greedy_fallback.z"):
        make_policy("pomcp", p, overrides={"greedy_fallback.z": -1.0})
    policy = make_policy("pomcp", p, overrides={"greedy_fallback.z": 2.0, "tree_queries": 50})
    assert policy.inner.z == 2.0  # the default preset: launch_opening around greedy_fallback


def test_greedy_fallback_refuses_an_idle_stay_while_greedy_explores():
    # the inner policy stays with a value far above greedy's: kept by default, refused with
    # allow_stay_exploring=False while greedy explores (uniform belief: no cell singled out)
    from planner.baselines.greedy import GreedyPolicy
    from planner.wrappers import GreedyFallback

    p, s, _ = _small_problem(seed=3, battery=40)
    weights = np.ones(p.shape)
    weights[s.visited] = 0.0
    b = DiscreteBelief.from_weights(weights)
    g, ginfo = GreedyPolicy(p).plan(s, b)
    assert ginfo["mode"] == "explore" and g != 4

    class Stays:
        def plan(self, state, belief, *, seed):
            values = [0.0] * 5
            values[4] = 500.0
            return 4, {"action_values": values, "action_visits": [10] * 5}

    assert GreedyFallback(Stays(), p, margin=10.0).plan(s, b, seed=0)[0] == 4
    assert GreedyFallback(Stays(), p, margin=10.0, allow_stay_exploring=False).plan(s, b, seed=0)[0] == g


def test_pack_visited_bit_layout():
    rng = np.random.default_rng(0)
    v = rng.random((7, 19)) < 0.3
    words = pack_visited(v)
    assert words.dtype == np.uint64 and words.shape == ((7 * 19 + 63) // 64,)
    flat = v.ravel()
    for i in range(flat.size):
        assert bool((int(words[i // 64]) >> (i % 64)) & 1) == flat[i]


def test_sensor_ball_credit_and_sum():
    p = SearchProblem(np.zeros((3, 4)), (0, 0), SearchConfig(z_true=0.7, z_prox=0.1, z_neg=0.1))
    dr, dc, w = sensor_ball(p, "sensed")
    assert sorted(zip(dr.tolist(), dc.tolist(), strict=True)) == [(-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)]
    assert w.tolist() == [1.0, 0.9, 0.9, 0.9, 0.9]
    v = np.arange(12.0).reshape(3, 4)
    s = ball_sum(v, dr, dc, w)
    assert s[0, 0] == pytest.approx(0 + 0.9 * (1 + 4))
    assert s[1, 1] == pytest.approx(5 + 0.9 * (1 + 4 + 6 + 9))
    vis = np.zeros((3, 4), dtype=bool)
    vis[2, 3] = True
    assert np.argwhere(credited_cells(vis, dr, dc)).tolist() == [[1, 3], [2, 2], [2, 3]]


def test_mdp_policy_matches_naive_value_iteration():
    p = SearchProblem(np.zeros((3, 4)), (0, 0), SearchConfig(battery_max=12))
    target = (2, 3)
    fast = solve_mdp(p, target)
    policy, values = naive.naive_mdp_policy(p, target)
    assert fast.shape == policy.shape == (13, 12)
    np.testing.assert_array_equal(fast, policy)
    # a hand-worked value: at battery 12 from (0, 0) the target is 5 steps away
    g = p.config.discount
    assert values[12, 0] == pytest.approx(sum(-g**k for k in range(4)) + g**4 * 999.0)
    # and with too little battery to come back it only waits (stay, value -1 per step)
    assert fast[4, p.flat((1, 1))] == 4 or values[4, p.flat((1, 1))] <= 0


def test_make_policy_pomcp_and_errors():
    p, s, b = _small_problem()
    pol = make_policy("pomcp", p, preset="paper", overrides={"tree_queries": 50})
    assert isinstance(pol, POMCPPlanner) and pol.config.tree_queries == 50  # the paper's POMCP alone
    wrapped = make_policy("pomcp", p, overrides={"tree_queries": 50})  # default: inside its two wrappers
    assert (type(wrapped).__name__, type(wrapped.inner).__name__) == ("LaunchOpening", "GreedyFallback")
    assert isinstance(wrapped.inner.inner, POMCPPlanner)
    action, info = pol.plan(s, b, seed=0)
    assert 0 <= action < 5 and set(info) >= {"queries", "action_visits", "action_values", "depth", "plan_ms"}
    with pytest.raises(PlannerConfigError, match=r"^planner: unknown planner 'astar'"):
        make_policy("astar", p)
    with pytest.raises(PlannerConfigError, match=r"^belief:"):
        pol.plan(s, DiscreteBelief.from_weights(np.ones((2, 2))), seed=0)


def _search_stats(planner: POMCPPlanner, s: AgentState, b: DiscreteBelief, seed: int = 11) -> tuple:
    info = planner.search(s, b, seed=seed)
    return info["action_visits"], info["action_values"], info["nodes"], info["depth"]


def test_planning_discount_is_the_problem_discount_for_the_planner_only():
    # the planner with planning_discount g on a problem discounted at 0.95 builds exactly the tree
    # of the plain planner on the same problem discounted at g; None keeps the problem's discount
    p, s, b = _small_problem(seed=4, battery=30)
    p_low, _, _ = _small_problem(seed=4, battery=30, discount=0.6)
    cfg = dict(tree_queries=400, c=7.0, max_depth=10, rollout="greedy", op_credit="sensed")
    assert _search_stats(flat_pomcp(p, **cfg, planning_discount=0.6), s, b) == _search_stats(
        flat_pomcp(p_low, **cfg), s, b
    )
    assert _search_stats(flat_pomcp(p, **cfg, planning_discount=0.95), s, b) == _search_stats(
        flat_pomcp(p, **cfg), s, b
    )
    assert _search_stats(flat_pomcp(p, **cfg, planning_discount=0.6), s, b) != _search_stats(
        flat_pomcp(p, **cfg), s, b
    )
    assert p.config.discount == 0.95  # the problem (which scores episodes) is untouched


def test_steep_planning_discount_prefers_the_near_reward():
    # 10 one step west, 100 five steps east; the battery (10) allows one side only: with the
    # problem's discount the far reward is worth more (100 * 0.95**4 = 81 > 10), with 0.3 the near one
    reward = np.zeros((1, 11))
    reward[0, 4] = 10.0
    reward[0, 10] = 100.0
    p = SearchProblem(reward, (0, 5), SearchConfig(battery_max=10, r_target=1.0))
    base = dict(tree_queries=3000, c=20.0, rollout="greedy", greedy_epsilon=0.0, max_depth=8)
    far, _ = flat_pomcp(p, **base).plan(p.initial_state(), uniform_belief(p), seed=2)
    near, _ = flat_pomcp(p, **base, planning_discount=0.3).plan(
        p.initial_state(), uniform_belief(p), seed=2
    )
    assert (far, near) == (3, 2)  # east, west


def test_target_weight_scales_the_planners_r_target_only():
    p, s, b = _small_problem(seed=5, battery=30)  # r_target 50
    p4 = SearchProblem(p.op_reward, p.start, p.config.model_copy(update={"r_target": 200.0}))
    cfg = dict(tree_queries=400, c=7.0, max_depth=10, rollout="greedy", op_credit="sensed")
    weighted = flat_pomcp(p, **cfg, target_weight=4.0)
    assert _search_stats(weighted, s, b) == _search_stats(flat_pomcp(p4, **cfg), s, b)
    assert _search_stats(weighted, s, b) != _search_stats(flat_pomcp(p, **cfg), s, b)
    credited = credited_cells(s.visited, *weighted._ball[:2])
    cells, values = weighted._candidates(credited, b.probabilities(), s.robot)
    cells4, values4 = flat_pomcp(p4, **cfg)._candidates(credited, b.probabilities(), s.robot)
    np.testing.assert_array_equal(cells, cells4)
    np.testing.assert_allclose(values, values4)
    assert p.config.r_target == 50.0


def test_map_prior_samples_targets_from_belief_times_map():
    from planner.pomcp.solver import map_prior, planning_probabilities

    p, s, b = _small_problem(seed=6, battery=30)
    floor = 0.2
    prior = map_prior(p.op_reward, floor)
    r = np.asarray(p.op_reward)
    np.testing.assert_allclose(prior, np.maximum(r, 0.0) + floor * r.max())
    assert prior.min() > 0.0
    cfg = dict(tree_queries=400, c=7.0, max_depth=10, rollout="greedy", op_credit="sensed")
    with_prior = flat_pomcp(p, **cfg, map_prior_floor=floor)
    reweighted = DiscreteBelief.from_weights(b.probabilities() * prior)
    assert _search_stats(with_prior, s, b) == _search_stats(flat_pomcp(p, **cfg), s, reweighted)
    assert _search_stats(with_prior, s, b) != _search_stats(flat_pomcp(p, **cfg), s, b)
    q = planning_probabilities(b.probabilities(), prior)
    assert q.sum() == pytest.approx(1.0)
    assert np.all((q > 0) == (b.probabilities() > 0))  # the prior never revives an excluded cell
    # a belief singling out one cell stays certain whatever the map says
    one = np.zeros(p.shape)
    one[0, 0] = 1.0
    np.testing.assert_allclose(planning_probabilities(one, prior), one)


@pytest.mark.parametrize(
    ("key", "value"),
    [("planning_discount", 0.0), ("planning_discount", 1.5), ("target_weight", 0.0), ("target_weight", -2.0),
     ("map_prior_floor", 0.0), ("map_prior_floor", float("nan")), ("gap_penalty", -1.0),
     ("gap_penalty", float("inf"))],
)
def test_planner_only_knobs_are_validated(key, value):
    p, _, _ = _small_problem()
    with pytest.raises(PlannerConfigError, match=key):
        make_policy("pomcp", p, overrides={key: value})


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 7), st.integers(2, 7), st.data())
def test_gap_count_follows_crediting(rows, cols, data):
    """The kernel's running gap count equals a full recount after every credited ball, from any start."""
    cells = [(r, c) for r in range(rows) for c in range(cols)]
    start = data.draw(st.sets(st.sampled_from(cells)))
    visited = np.zeros((rows, cols), dtype=bool)
    for r, c in start:
        visited[r, c] = True
    bits = pack_visited(visited)
    credited = set(start)
    gaps = np.zeros(1, dtype=np.int64)
    dr = np.array([0, -1, 0, 0, 1], dtype=np.int64)
    dc = np.array([0, 0, -1, 1, 0], dtype=np.int64)
    w = np.ones(5)
    op = np.arange(rows * cols, dtype=np.float64)
    root = naive.count_gaps((rows, cols), credited)
    probs = np.linspace(0.5, 1.5, rows * cols) / (rows * cols)
    mass = np.zeros(1)
    for r, c in data.draw(st.lists(st.sampled_from(cells), max_size=12)):
        got = _kernels.credit(r, c, rows, cols, bits, op, dr, dc, w, gaps, True, probs, mass, True)
        fresh = {(r + a, c + b) for a, b in zip(dr, dc, strict=True)
                 if 0 <= r + a < rows and 0 <= c + b < cols} - credited
        assert got == sum(op[i * cols + j] for i, j in fresh)
        credited |= fresh
        assert int(gaps[0]) == naive.count_gaps((rows, cols), credited) - root
        # the posterior mass sensed so far (expected rollouts): the probabilities of every cell credited since the start
        assert mass[0] == pytest.approx(sum(probs[i * cols + j] for i, j in credited - set(start)), abs=1e-12)


def test_gap_cells_by_hand():
    """A 3 x 5 grid: credited column 1 and 3 leave column 2 as gaps; border columns 0 and 4 too."""
    visited = np.zeros((3, 5), dtype=bool)
    visited[:, 1] = visited[:, 3] = True
    bits = pack_visited(visited)
    gap = [[bool(_kernels.is_gap(bits, r, c, 3, 5)) for c in range(5)] for r in range(3)]
    assert gap == [[True, False, True, False, True]] * 3
    assert naive.count_gaps((3, 5), {tuple(x) for x in np.argwhere(visited)}) == 9
    visited[:, 1] = False  # column 1 open: column 0 has no covered W-E pair, column 2 neither
    bits = pack_visited(visited)
    assert [bool(_kernels.is_gap(bits, 1, c, 3, 5)) for c in range(5)] == [False, False, False, False, True]


def test_gap_penalty_changes_the_search_and_zero_is_the_plain_search():
    """A positive penalty moves the root values; 0 reproduces the unpriced search bit for bit."""
    p, s, b = _small_problem(seed=3, battery=60)
    base = dict(tree_queries=300, c=7.0, max_depth=12, rollout="greedy", op_credit="sensed")
    plain = flat_pomcp(p, **base).search(s, b, seed=5)
    zero = flat_pomcp(p, **base, gap_penalty=0.0).search(s, b, seed=5)
    priced = flat_pomcp(p, **base, gap_penalty=20.0).search(s, b, seed=5)
    tree_only = flat_pomcp(p, **base, gap_penalty=20.0, gap_rollout=False).search(s, b, seed=5)
    assert zero["action_values"] == plain["action_values"]
    assert priced["action_values"] != plain["action_values"]
    assert tree_only["action_values"] not in (plain["action_values"], priced["action_values"])
