"""The target-search POMDP of the paper's section III-B: grid moves, a noisy direction sensor, operator reward.

State = robot cell, target cell (hidden, static), battery, visited set. The agent's observable
part is :class:`AgentState`; the target is passed separately. Conventions (docs/ARCHITECTURE.md):
cells are ``(row, col)``, row 0 north, flat index ``row * cols + col``.

Actions: 0 north (row-1), 1 south (row+1), 2 west (col-1), 3 east (col+1), 4 stay; clamped.
Observations: 0 none, 1 same cell (found), 2 target west, 3 east, 4 south, 5 north.

Sensor (D_obs, Z_true, Z_prox, Z_neg): target in the robot's cell -> "found" with probability 1;
target within Manhattan distance ``d_obs`` -> "none" with ``z_neg``, the true direction with
``z_true`` and each perpendicular direction with ``z_prox``; farther -> "none". When the target
lies on a diagonal (|drow| == |dcol|) both axes are "true" and the sensor is the 50/50 mix of
the two axis models. Reward of a step into s': ``r_time`` + ``r_target`` if found + the
operator reward of the new cell if not yet visited. Terminal: found, or
``battery - manhattan(robot, start) <= home_margin``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from planner.config import SearchConfig
from planner.errors import PlannerConfigError


class Action(IntEnum):
    """The five moves; clamped to the grid."""

    NORTH = 0
    SOUTH = 1
    WEST = 2
    EAST = 3
    STAY = 4


class Obs(IntEnum):
    """The six observations."""

    NONE = 0
    FOUND = 1
    WEST = 2
    EAST = 3
    SOUTH = 4
    NORTH = 5


N_ACTIONS = 5
N_OBS = 6
# The one action table of the project: (drow, dcol) and the name of each action, by action code.
ACTION_DELTAS: np.ndarray = np.array([[-1, 0], [1, 0], [0, -1], [0, 1], [0, 0]], dtype=np.int64)
ACTION_DELTAS.setflags(write=False)
ACTION_NAMES: tuple[str, ...] = tuple(a.name.lower() for a in Action)


@dataclass(frozen=True)
class AgentState:
    """What the agent knows of the state: its cell, battery, the visited cells, the step count."""

    robot: tuple[int, int]  # (row, col)
    battery: int  # battery units left
    visited: np.ndarray  # (rows, cols) bool, read-only; True where the robot has been
    step: int = 0  # steps taken since launch


@dataclass(frozen=True)
class Step:
    """The outcome of one step of the true POMDP."""

    state: AgentState
    obs: int
    reward: float
    terminal: bool
    found: bool


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class SearchProblem:
    """A target-search POMDP on a ``(rows, cols)`` operator reward map, launched from ``start``."""

    def __init__(
        self,
        reward: np.ndarray,
        start: tuple[int, int],
        config: SearchConfig | None = None,
    ) -> None:
        """Validate the map (2-D, finite) and the start cell (inside the grid)."""
        arr = np.asarray(reward, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
            raise PlannerConfigError(f"reward: must be a non-empty 2-D array, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise PlannerConfigError("reward: contains NaN or infinite values")
        try:
            r0, c0 = (int(start[0]), int(start[1]))
        except (TypeError, ValueError, IndexError):
            raise PlannerConfigError(f"start: must be (row, col), got {start!r}") from None
        if len(start) != 2 or not (0 <= r0 < arr.shape[0] and 0 <= c0 < arr.shape[1]):
            raise PlannerConfigError(f"start: cell {tuple(start)!r} is outside the {arr.shape[0]} x {arr.shape[1]} grid")
        self.config: SearchConfig = config if config is not None else SearchConfig()
        if not isinstance(self.config, SearchConfig):
            raise PlannerConfigError(f"config: must be a SearchConfig, got {type(config).__name__}")
        self.reward_map: np.ndarray = _readonly(arr.copy())  # as given (signed)
        self.op_reward: np.ndarray = _readonly(np.abs(arr) if self.config.abs_reward else arr.copy())
        self.start: tuple[int, int] = (r0, c0)
        rr, cc = np.indices(arr.shape)
        # Manhattan distance of every cell to the start: the battery needed to fly home.
        self.home_distance: np.ndarray = _readonly((np.abs(rr - r0) + np.abs(cc - c0)).astype(np.int64))
        self._windows: dict[tuple[int, int, int, int], np.ndarray] = {}  # _window_table's, read-only

    # --- shape -------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.reward_map.shape  # type: ignore[return-value]

    @property
    def n_cells(self) -> int:
        return int(self.reward_map.size)

    def flat(self, cell: tuple[int, int]) -> int:
        """Flat index ``row * cols + col``."""
        return int(cell[0]) * self.shape[1] + int(cell[1])

    def cell(self, index: int) -> tuple[int, int]:
        """(row, col) of a flat index."""
        r, c = divmod(int(index), self.shape[1])
        return (r, c)

    # --- dynamics -----------------------------------------------------------------------------
    def initial_state(self) -> AgentState:
        """At the start cell (marked visited, its reward not collected), full battery, step 0."""
        visited = np.zeros(self.shape, dtype=bool)
        visited[self.start] = True
        return AgentState(robot=self.start, battery=self.config.battery_max, visited=_readonly(visited), step=0)

    def move(self, robot: tuple[int, int], action: int) -> tuple[int, int]:
        """The cell reached from ``robot`` by ``action`` (clamped to the grid)."""
        if not 0 <= int(action) < N_ACTIONS:
            raise PlannerConfigError(f"action: must be 0..4, got {action!r}")
        dr, dc = ACTION_DELTAS[int(action)]
        rows, cols = self.shape
        return (min(max(robot[0] + int(dr), 0), rows - 1), min(max(robot[1] + int(dc), 0), cols - 1))

    def transition(self, state: AgentState, action: int) -> AgentState:
        """Deterministic agent transition: move, spend battery, mark the new cell visited."""
        nxt = self.move(state.robot, action)
        visited = state.visited
        if not visited[nxt]:
            visited = state.visited.copy()
            visited[nxt] = True
            visited = _readonly(visited)
        return AgentState(
            robot=nxt, battery=state.battery - self.config.battery_cost, visited=visited, step=state.step + 1
        )

    def reward(self, state: AgentState, next_state: AgentState, target: tuple[int, int]) -> float:
        """R(s, a, s') = r_time + r_target [found] + operator reward [new cell not yet visited]."""
        return self.step_reward(state, next_state, found=next_state.robot == tuple(target))

    def step_reward(self, state: AgentState, next_state: AgentState, *, found: bool) -> float:
        """R(s, a, s') when all that is known of the target is whether it was found in s' (the sensor says).

        The one reward formula: :meth:`reward` and the mission engine (which never sees the
        target of a real mission) both use it.
        """
        cfg = self.config
        r = cfg.r_time
        if found:
            r += cfg.r_target
        if not state.visited[next_state.robot]:
            r += float(self.op_reward[next_state.robot])
        return float(r)

    def battery_terminal(self, state: AgentState) -> bool:
        """True when the battery only just suffices to fly home."""
        return state.battery - int(self.home_distance[state.robot]) <= self.config.home_margin

    def is_terminal(self, state: AgentState, target: tuple[int, int] | None = None) -> bool:
        """Found (when ``target`` is given) or battery terminal."""
        return (target is not None and state.robot == tuple(target)) or self.battery_terminal(state)

    # --- sensor -------------------------------------------------------------------------------
    def _window_bounds(self, robot: tuple[int, int]) -> tuple[int, int, int, int]:
        """(row lo, row hi, col lo, col hi) of the cells within d_obs of ``robot``, clipped to the grid."""
        rows, cols = self.shape
        d = self.config.d_obs
        r0, c0 = int(robot[0]), int(robot[1])
        return max(0, r0 - d), min(rows, r0 + d + 1), max(0, c0 - d), min(cols, c0 + d + 1)

    def _likelihood_table(self, robot: tuple[int, int]) -> np.ndarray:
        """(6, rows, cols): P(obs | robot, target) for every obs and target cell."""
        rows, cols = self.shape
        table = np.zeros((N_OBS, rows, cols), dtype=np.float64)
        table[Obs.NONE] = 1.0
        rlo, rhi, clo, chi = self._window_bounds(robot)
        # only the window of cells within d_obs differs from "none with probability 1"
        table[:, rlo:rhi, clo:chi] = self._window(int(robot[0]) - rlo, int(robot[1]) - clo, rhi - rlo, chi - clo)
        return table

    def _window(self, r0: int, c0: int, h: int, w: int) -> np.ndarray:
        """:meth:`_window_table`, computed once per window shape (a handful: the border clips it)."""
        key = (r0, c0, h, w)
        table = self._windows.get(key)
        if table is None:
            table = self._windows[key] = _readonly(self._window_table(r0, c0, h, w))
        return table

    def _window_table(self, r0: int, c0: int, h: int, w: int) -> np.ndarray:
        """(6, h, w) sensor table of a window with the robot at (r0, c0) inside it."""
        cfg = self.config
        rr, cc = np.indices((h, w))
        dr = rr - r0
        dc = cc - c0
        m = np.abs(dr) + np.abs(dc)
        table = np.zeros((N_OBS, h, w), dtype=np.float64)
        same = m == 0
        near = (m > 0) & (m <= cfg.d_obs)
        table[Obs.NONE][m > cfg.d_obs] = 1.0
        table[Obs.FOUND][same] = 1.0
        table[Obs.NONE][near] = cfg.z_neg
        vert = np.abs(dr) > np.abs(dc)
        horiz = np.abs(dc) > np.abs(dr)
        tie = (np.abs(dr) == np.abs(dc)) & near
        # weight of the vertical-axis model and of the horizontal-axis model
        w_vert = np.where(vert, 1.0, np.where(tie, 0.5, 0.0)) * near
        w_horiz = np.where(horiz, 1.0, np.where(tie, 0.5, 0.0)) * near
        south = dr > 0
        east = dc > 0
        # vertical model: true N/S with z_true, W and E with z_prox each
        table[Obs.SOUTH] += w_vert * np.where(south, cfg.z_true, 0.0)
        table[Obs.NORTH] += w_vert * np.where(south, 0.0, cfg.z_true)
        table[Obs.WEST] += w_vert * cfg.z_prox
        table[Obs.EAST] += w_vert * cfg.z_prox
        # horizontal model: true W/E with z_true, N and S with z_prox each
        table[Obs.EAST] += w_horiz * np.where(east, cfg.z_true, 0.0)
        table[Obs.WEST] += w_horiz * np.where(east, 0.0, cfg.z_true)
        table[Obs.NORTH] += w_horiz * cfg.z_prox
        table[Obs.SOUTH] += w_horiz * cfg.z_prox
        return table

    def observation_probabilities(self, robot: tuple[int, int], target: tuple[int, int]) -> np.ndarray:
        """P(obs | robot, target) as a (6,) vector (sums to 1)."""
        d = self.config.d_obs
        dr, dc = int(target[0]) - int(robot[0]), int(target[1]) - int(robot[1])
        if abs(dr) + abs(dc) > d:
            out = np.zeros(N_OBS)
            out[Obs.NONE] = 1.0
            return out
        return self._window(d, d, 2 * d + 1, 2 * d + 1)[:, d + dr, d + dc].copy()

    def observation_likelihood(self, robot: tuple[int, int], obs: int) -> np.ndarray:
        """P(obs | robot, target) for every target cell, as (rows, cols) float64."""
        if not 0 <= int(obs) < N_OBS:
            raise PlannerConfigError(f"obs: must be 0..5, got {obs!r}")
        o = int(obs)
        layer = np.full(self.shape, 1.0 if o == Obs.NONE else 0.0)  # outside the window: "none", surely
        rlo, rhi, clo, chi = self._window_bounds(robot)
        layer[rlo:rhi, clo:chi] = self._window(int(robot[0]) - rlo, int(robot[1]) - clo, rhi - rlo, chi - clo)[o]
        return layer

    def certain_observation(self, robot: tuple[int, int], target: tuple[int, int]) -> int | None:
        """The observation when the sensor model allows only one (out of range: "none"), else None.

        :meth:`sample_observation` returns it for every draw, so a caller may skip making the draw.
        """
        d = self.config.d_obs
        if abs(int(target[0]) - int(robot[0])) + abs(int(target[1]) - int(robot[1])) > d:
            return int(Obs.NONE)
        p = self.observation_probabilities(robot, target)
        nonzero = np.flatnonzero(p)
        return int(nonzero[0]) if nonzero.size == 1 and p[nonzero[0]] == 1.0 else None

    def sample_observation(self, robot: tuple[int, int], target: tuple[int, int], rng: np.random.Generator) -> int:
        """Draw an observation from the sensor model."""
        p = self.observation_probabilities(robot, target)
        u = rng.random()
        return int(min(np.searchsorted(np.cumsum(p), u, side="right"), N_OBS - 1))

    def step(self, state: AgentState, target: tuple[int, int], action: int, rng: np.random.Generator) -> Step:
        """One step of the true POMDP: (s, a) -> s', o, r, terminal."""
        nxt = self.transition(state, action)
        target = (int(target[0]), int(target[1]))
        obs = self.sample_observation(nxt.robot, target, rng)
        r = self.reward(state, nxt, target)
        found = nxt.robot == target
        return Step(state=nxt, obs=obs, reward=r, terminal=found or self.battery_terminal(nxt), found=found)
