"""POMCP planner: :class:`POMCPPlanner` holds a problem and a :class:`PomcpConfig` and owns the tree.

Each call of ``plan`` rebuilds the tree (as the paper's runs did), samples the target of every
simulation from the belief's probabilities (root sampling), and runs the compiled simulations
of ``planner.pomcp._kernels``. With ``max_time_s == 0`` the number of simulations is exactly
``tree_queries`` and the same (problem, state, belief, seed) gives the same action and tree.
What it plays beyond the tree, what a simulation that reaches the depth is worth and how its
reward differs from the POMDP's are objects of :mod:`planner.pomcp.heuristics` (rollout
``random`` / ``mdp`` / ``greedy``, leaf ``zero`` / ``gap_penalty``, the reward shaping), each with
its settings section; the paper's POMCP is ``random`` + ``zero`` + no shaping. The kernels get
their parameters from them: greedy rollouts walk toward the uncredited goal of best
value/(distance + 1) among the section's ``candidates`` cells ranked by credited operator reward
+ r_target x posterior (following the sensor when the simulated target is in range); the
shaping's ``op_credit="sensed"`` credits the operator reward when a cell is first sensed,
``planning_discount``, ``target_weight`` and ``map_prior_floor`` change what the planner
optimises, never the scoring. The greedy fallback and the launch opening are wrappers
(``planner.wrappers``) that a preset may put around it.
Episodes are always scored by ``planner.model`` with the POMDP's own reward.
"""

from __future__ import annotations

import time
from functools import lru_cache
from typing import Any

import numpy as np

from planner.config import PomcpConfig
from planner.errors import PlannerConfigError
from planner.model import N_ACTIONS, AgentState, SearchProblem
from planner.pomcp import _kernels
from planner.pomcp.heuristics import (
    LeafEstimate,
    MdpRollout,
    RewardShaping,
    RolloutPolicy,
    ShapingConfig,
    leaf_estimate,
    reward_shaping,
    rollout_policy,
)

_TIME_CHUNK = 64  # simulations between clock checks under a time budget


def pack_visited(visited: np.ndarray) -> np.ndarray:
    """(rows, cols) bool -> uint64 words; cell i is bit i % 64 of word i // 64."""
    flat = np.ascontiguousarray(visited, dtype=bool).ravel()
    n_words = (flat.size + 63) // 64
    packed = np.packbits(flat, bitorder="little")
    buf = np.zeros(n_words * 8, dtype=np.uint8)
    buf[: packed.size] = packed
    return buf.view("<u8").astype(np.uint64)


def problem_params(problem: SearchProblem) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' (iparams int64, fparams float64) vectors of a problem."""
    cfg = problem.config
    rows, cols = problem.shape
    iparams = np.array(
        [rows, cols, problem.start[0], problem.start[1], cfg.battery_cost, cfg.home_margin, cfg.d_obs],
        dtype=np.int64,
    )
    fparams = np.array(
        [cfg.z_true, cfg.z_prox, cfg.z_neg, cfg.r_time, cfg.r_target, cfg.discount], dtype=np.float64
    )
    return iparams, fparams


def target_cdf(probs: np.ndarray) -> np.ndarray:
    """Cumulative distribution over flat cells, ending exactly at 1.0."""
    p = np.asarray(probs, dtype=np.float64).ravel()
    if p.size == 0 or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise PlannerConfigError("belief: probabilities must be finite, non-negative and not all zero")
    cdf = np.cumsum(p)
    return np.ascontiguousarray(cdf / cdf[-1])


def map_prior(op_reward: np.ndarray, floor: float) -> np.ndarray:
    """(rows, cols) weights ``max(r, 0) + floor * max(max(r), eps)``: the map as a prior (> 0 everywhere)."""
    r = np.asarray(op_reward, dtype=np.float64)
    return np.maximum(r, 0.0) + float(floor) * max(float(r.max()), 1e-12)


def planning_probabilities(probs: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """The planner's target distribution: ``probs * prior`` renormalised (``probs`` if that is all zero)."""
    p = np.asarray(probs, dtype=np.float64) * prior
    total = float(p.sum())
    if not np.isfinite(total) or total <= 0.0:
        return np.asarray(probs, dtype=np.float64)
    return p / total


def sensor_ball(problem: SearchProblem, op_credit: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets (drow, dcol) and weights of the cells credited on entering a cell."""
    if op_credit == "visit":
        return np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.float64)
    d = problem.config.d_obs
    offsets = [(dr, dc) for dr in range(-d, d + 1) for dc in range(-d, d + 1) if abs(dr) + abs(dc) <= d]
    offsets.sort(key=lambda o: (abs(o[0]) + abs(o[1]), o))
    dr = np.array([o[0] for o in offsets], dtype=np.int64)
    dc = np.array([o[1] for o in offsets], dtype=np.int64)
    w = np.where((dr == 0) & (dc == 0), 1.0, 1.0 - problem.config.z_neg)
    return dr, dc, w.astype(np.float64)


def credited_cells(visited: np.ndarray, ball_dr: np.ndarray, ball_dc: np.ndarray) -> np.ndarray:
    """(rows, cols) bool: the cells credited along a flight that visited ``visited``."""
    out = np.zeros_like(visited, dtype=bool)
    rows, cols = visited.shape
    for dr, dc in zip(ball_dr.tolist(), ball_dc.tolist(), strict=True):
        src = visited[max(0, -dr) : rows - max(0, dr), max(0, -dc) : cols - max(0, dc)]
        out[max(0, dr) : rows - max(0, -dr), max(0, dc) : cols - max(0, -dc)] |= src
    return out


def ball_sum(values: np.ndarray, ball_dr: np.ndarray, ball_dc: np.ndarray, ball_w: np.ndarray) -> np.ndarray:
    """(rows, cols): for every cell, the weighted sum of ``values`` over its ball (inside the grid)."""
    out = np.zeros_like(values, dtype=np.float64)
    rows, cols = values.shape
    for dr, dc, w in zip(ball_dr.tolist(), ball_dc.tolist(), ball_w.tolist(), strict=True):
        src = values[max(0, dr) : rows - max(0, -dr), max(0, dc) : cols - max(0, -dc)]
        out[max(0, -dr) : rows - max(0, dr), max(0, -dc) : cols - max(0, dc)] += w * src
    return out


def _top(score: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k largest scores (any order; all of them when k >= size)."""
    if k <= 0:
        return np.zeros(0, dtype=np.int64)
    if k >= score.size:
        return np.arange(score.size)
    return np.argpartition(-score, k - 1)[:k]


_EMPTY = np.zeros(0, dtype=np.float64)


@lru_cache(maxsize=8)
def _log_visits(n: int) -> np.ndarray:
    """The kernels' table of log N(h) for N(h) < n, shared by the planners of one budget (read-only)."""
    table = _kernels.log_table(n)
    table.flags.writeable = False
    return table


class POMCPPlanner:
    """POMCP on one SearchProblem; satisfies :class:`planner.policy.Policy`."""

    stateless = True  # each plan builds its tree anew: no answer depends on an earlier question

    def __init__(self, problem: SearchProblem, config: PomcpConfig | None = None, *,
                 rollout: RolloutPolicy | None = None, leaf: LeafEstimate | None = None,
                 shaping: RewardShaping | ShapingConfig | None = None) -> None:
        """Precompute the kernels' inputs (and the MDP rollout policy when configured).

        ``config`` holds the paper's settings; ``rollout`` and ``leaf`` are the heuristic objects
        (planner.pomcp.heuristics; default: those ``config.rollout`` / ``config.leaf`` name, with
        their default settings; an object given wins and its name is written into ``config``),
        ``shaping`` the planner's reward (default: the POMDP's). :meth:`from_settings` builds all
        of them from a PlannerSettings.
        """
        self.problem = problem
        config = config if config is not None else PomcpConfig()
        if not isinstance(config, PomcpConfig):
            raise PlannerConfigError(f"config: must be a PomcpConfig, got {type(config).__name__}")
        self.rollout = rollout if rollout is not None else rollout_policy(config.rollout)
        self.leaf = leaf if leaf is not None else leaf_estimate(config.leaf)
        if not isinstance(self.rollout, RolloutPolicy) or not isinstance(self.leaf, LeafEstimate):
            raise PlannerConfigError("rollout, leaf: must be a RolloutPolicy and a LeafEstimate "
                                     "(planner.pomcp.heuristics)")
        self.shaping = shaping if isinstance(shaping, RewardShaping) else RewardShaping(shaping or ShapingConfig())
        self.config = config.model_copy(update={"rollout": self.rollout.name, "leaf": self.leaf.name})
        self._iparams, self._fparams = problem_params(problem)
        shape = self.shaping.settings
        if shape.planning_discount is not None:
            self._fparams[_kernels.F_DISCOUNT] = shape.planning_discount
        self._fparams[_kernels.F_RTARGET] *= shape.target_weight
        self._r_target = float(self._fparams[_kernels.F_RTARGET])
        op = problem.op_reward.ravel()
        self._op = np.ascontiguousarray(np.maximum(op, 0.0) if shape.op_clip_negative else op, dtype=np.float64)
        self._prior = None if shape.map_prior_floor is None else map_prior(problem.op_reward, shape.map_prior_floor)
        self._op_pos = np.maximum(self._op, 0.0)
        self._ball = sensor_ball(problem, shape.op_credit)
        self._roll = self.rollout.kernel_params(problem)
        self._kind = self._roll.kind
        self._mdp_policy = self._roll.mdp_policy
        self.mdp_target = self.rollout.target(problem) if isinstance(self.rollout, MdpRollout) else None
        self._gap_penalty, self._gap_rollout = self.leaf.gap_params()
        cap = self.config.tree_queries + 1  # one new node per simulation at most, plus the root
        # the tree, flat arrays indexed by node id h (0 = root), see planner.pomcp._kernels
        self._h_visits = np.zeros(cap, dtype=np.int64)  # N(h)
        self._ha_visits = np.zeros(cap * N_ACTIONS, dtype=np.int64)  # N(h, a) at h * 5 + a
        self._ha_value = np.zeros(cap * N_ACTIONS, dtype=np.float64)  # Q(h, a) at h * 5 + a
        self._ha_child = np.full(cap * N_ACTIONS * 6, -1, dtype=np.int32)  # node of (h, a, o) or -1
        self._counters = np.zeros(3, dtype=np.int64)  # nodes used, simulations done, deepest level
        self._root_m2 = np.zeros(N_ACTIONS, dtype=np.float64)  # root returns' squared deviations
        self._tree = (self._h_visits, self._ha_visits, self._ha_value, self._ha_child, self._counters,
                      self._root_m2, _log_visits(cap))
        self._model = (self._iparams, self._fparams, self._op, *self._ball)
        self._last_inputs: tuple[AgentState, np.ndarray, tuple, tuple] | None = None
        self._cell_rc = np.divmod(np.arange(problem.shape[0] * problem.shape[1]), problem.shape[1])  # flat -> row, col

    def _reset_tree(self) -> None:
        """Clear the nodes used by the previous search."""
        used = max(int(self._counters[_kernels.C_NODES]), 1)
        self._h_visits[:used] = 0
        self._ha_visits[: used * N_ACTIONS] = 0
        self._ha_value[: used * N_ACTIONS] = 0.0
        self._ha_child[: used * N_ACTIONS * 6] = -1
        self._counters[:] = 0
        self._counters[_kernels.C_NODES] = 1  # the root
        self._root_m2[:] = 0.0

    def _candidates(
        self, credited: np.ndarray, probs: np.ndarray, robot: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Greedy-rollout goals, best value first: half the best cells of the grid, half the best near the robot.

        A cell's value is what entering it would credit (its ball's uncredited operator reward)
        plus r_target times its ball's posterior mass; "near" ranks by value / (distance + 1).
        """
        if self._kind != _kernels.ROLLOUT_GREEDY:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float64)
        gain = np.where(credited, 0.0, self._op_pos.reshape(credited.shape)) + self._r_target * probs
        value = ball_sum(gain, *self._ball).ravel()
        rr, cc = self._cell_rc
        near = value / (np.abs(rr - robot[0]) + np.abs(cc - robot[1]) + 1.0)
        k = self._roll.candidates
        picked = np.zeros(value.size, dtype=bool)
        picked[_top(value, k - k // 2)] = True
        picked[_top(near, k // 2)] = True
        idx = np.flatnonzero(picked)  # the union of both picks, in cell order (np.unique's answer)
        idx = idx[value[idx] > 0]
        idx = idx[np.lexsort((idx, -value[idx]))].astype(np.int64)  # best first, ties by cell
        return np.ascontiguousarray(idx), np.ascontiguousarray(value[idx])

    def _inputs(self, state: AgentState, belief: object) -> tuple[tuple, tuple]:
        """The kernels' ``root`` and ``settings`` tuples for (state, belief), built once per pair of objects.

        The fallback's paired check asks again for the (state, belief) just searched: the same
        state object (frozen, its visited cells read-only) and a belief with the same probabilities
        reuse the tuples instead of rebuilding them (about 0.3 ms).
        """
        last = self._last_inputs
        if last is not None and last[0] is state and np.array_equal(last[1], belief.probabilities()):  # type: ignore[attr-defined]
            return last[2], last[3]
        root, settings = self._build_inputs(state, belief)
        probs = np.array(belief.probabilities(), dtype=np.float64)  # type: ignore[attr-defined]
        self._last_inputs = (state, probs, root, settings)
        return root, settings

    def _build_inputs(self, state: AgentState, belief: object) -> tuple[tuple, tuple]:
        """The kernels' ``root`` and ``settings`` tuples for (state, belief), validated."""
        probs = np.asarray(belief.probabilities(), dtype=np.float64)  # type: ignore[attr-defined]
        if probs.shape != self.problem.shape:
            raise PlannerConfigError(f"belief: shape {probs.shape} != grid {self.problem.shape}")
        if state.visited.shape != self.problem.shape:
            raise PlannerConfigError(f"state.visited: shape {state.visited.shape} != grid {self.problem.shape}")
        if self._prior is not None:
            probs = planning_probabilities(probs, self._prior)
        cdf = target_cdf(probs)
        credited = (state.visited if self.shaping.settings.op_credit == "visit"
                    else credited_cells(state.visited, *self._ball[:2]))
        bits = pack_visited(credited)
        cand_cells, cand_values = self._candidates(credited, probs, state.robot)
        cfg, roll = self.config, self._roll
        root = (int(state.robot[0]), int(state.robot[1]), int(state.battery), bits, cdf)
        pflat, open_mass = _EMPTY, 0.0  # the posterior for expected rollouts; unread otherwise
        if roll.expected:
            total = float(probs.sum())
            pflat = np.ascontiguousarray(probs.ravel() / total if total > 0 else probs.ravel(), dtype=np.float64)
            open_mass = float(pflat[~credited.ravel()].sum())
        settings = (float(cfg.c), int(cfg.max_depth), self._kind, self._mdp_policy, cand_cells, cand_values,
                    float(roll.epsilon), bool(roll.tail), float(self._gap_penalty), bool(self._gap_rollout),
                    pflat, open_mass, bool(roll.expected))
        return root, settings

    @classmethod
    def from_settings(cls, problem: SearchProblem, settings: Any) -> POMCPPlanner:
        """POMCP with the ``pomcp`` section of ``settings`` (PlannerSettings), its rollout, leaf and shaping."""
        cfg = settings.pomcp
        return cls(problem, cfg, rollout=rollout_policy(cfg.rollout, settings), leaf=leaf_estimate(cfg.leaf, settings),
                   shaping=reward_shaping(settings))

    def paired_values(self, state: AgentState, belief: object, actions: list[int], n_pairs: int, *,
                      seed: int) -> np.ndarray:
        """(len(actions), n_pairs) returns of each root action then the rollout, on common random numbers.

        Pair k plays every action against the same target drawn from the belief and the same
        random stream, so row differences compare the actions free of the target draw's noise.
        """
        if n_pairs < 1 or not actions or any(not 0 <= int(a) < N_ACTIONS for a in actions):
            raise PlannerConfigError(f"paired_values: need n_pairs >= 1 and actions in 0..4, got {n_pairs}, {actions}")
        root, settings = self._inputs(state, belief)
        acts = np.asarray([int(a) for a in actions], dtype=np.int64)
        return _kernels.paired_returns(acts, int(n_pairs), root, self._model, settings, int(seed) & ((1 << 63) - 1))

    def search(self, state: AgentState, belief: object, *, seed: int) -> dict[str, Any]:
        """Build the tree for (state, belief) and return root statistics (no action choice)."""
        root, settings = self._inputs(state, belief)
        rng = np.array([int(seed) & ((1 << 64) - 1)], dtype=np.uint64)
        self._reset_tree()
        cfg = self.config
        t0 = time.perf_counter()
        if cfg.max_time_s <= 0:
            _kernels.search(cfg.tree_queries, root, self._model, settings, self._tree, rng)
        else:
            deadline = t0 + cfg.max_time_s
            done = 0
            while done < cfg.tree_queries:
                n = min(_TIME_CHUNK, cfg.tree_queries - done)
                _kernels.search(n, root, self._model, settings, self._tree, rng)
                done += n
                if time.perf_counter() >= deadline:
                    break
        elapsed_ms = (time.perf_counter() - t0) * 1e3
        visits = self._ha_visits[:N_ACTIONS].copy()
        values = np.where(visits > 0, self._ha_value[:N_ACTIONS], 0.0)
        sd = np.sqrt(np.maximum(self._root_m2, 0.0) / np.maximum(visits - 1, 1))
        sd = np.where(visits > 1, sd, 0.0)
        return {
            "queries": int(self._counters[_kernels.C_SIMS]),
            "action_visits": [int(v) for v in visits],
            "action_values": [float(v) for v in values],
            "action_sd": [float(v) for v in sd],
            "depth": int(self._counters[_kernels.C_DEPTH]),
            "nodes": int(self._counters[_kernels.C_NODES]),
            "plan_ms": float(elapsed_ms),
        }

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict[str, Any]]:
        """The root action of best value (ties: lowest index) and the search's info dict."""
        info = self.search(state, belief, seed=seed)
        visits = np.asarray(info["action_visits"])
        values = np.where(visits > 0, np.asarray(info["action_values"]), -np.inf)
        action = int(np.argmax(values))
        info["root_value"] = float(values[action])
        return action, info
